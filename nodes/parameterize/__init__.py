"""Stage ``parameterize``: the pose features of every transferred frame (seed §5.1).

Contract (every variant)::

    target: Mesh, segmentation: Segmentation, transferred: Frame[Vertices]
        ->  out: Features   (per frame)

Frame i's output is one feature row per patch, [P,D]: where the pose sits in each patch's
pose space (``weights.rbf`` interpolates between the key frames' features).

Variant: ``parameterize.patch_rotations`` (``patch_rotations``): quaternions of the
patches' best rotations (seed Eq. 3) and of up to four neighbours'.
``parameterize.relative_rotations`` (``relative_rotations``): joint-like features, each
neighbour's rotation relative to the patch (R_Pᵀ R_n), unchanged by a global turn. The
invariants are in ``checks``.
"""

from ebdt.nodes.parameterize.patch_rotations import (
    NEIGHBOURS,
    PatchRotations,
    features_of,
    neighbour_order,
    patch_membership,
    patch_rotations,
    patch_rotations_of,
    prepare_patch_rotations,
    quaternions,
)
from ebdt.nodes.parameterize.relative_rotations import (
    relative_features_of,
    relative_quaternions,
    relative_rotations,
)
from ebdt.nodes.types import Features, Mesh, Segmentation, Vertices
from ebdt.runner.stages import stage
from ebdt.runner.types import Frame

STAGE = stage(
    "parameterize",
    inputs={"target": Mesh, "segmentation": Segmentation, "transferred": Frame[Vertices]},
    outputs={"out": Features},
    kind="per-frame",
    doc="per-patch pose features of every transferred frame",
    checks="ebdt.nodes.parameterize.checks",
)

__all__ = [
    "NEIGHBOURS",
    "STAGE",
    "PatchRotations",
    "features_of",
    "neighbour_order",
    "patch_membership",
    "patch_rotations",
    "patch_rotations_of",
    "prepare_patch_rotations",
    "quaternions",
    "relative_features_of",
    "relative_quaternions",
    "relative_rotations",
]
