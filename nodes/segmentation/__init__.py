"""Stage ``segmentation``: near-rigid patches of the target (seed §5.1, "Model Decomposition").

Contract (every variant)::

    target: Mesh, transferred: Frames[Vertices]  ->  out: Segmentation   (whole)

The output labels every face of the target with a patch 0..P-1 and holds the patch
adjacency graph (edge ``length``: the shared boundary length). ``transferred`` (the
target in every transferred pose, read one frame at a time) is what the automatic
variants segment; ``segmentation.from_file`` takes it and ignores it.

Variants, one module each:

- ``segmentation.deformation_distance`` (``deformation_distance``; the seed, after Lee,
  Wang & Chen 2006);
- ``segmentation.rotation_clusters`` (``rotation_clusters``): faces with alike rotation
  sequences, made connected;
- ``segmentation.from_file`` (``from_file``): labels from a file.

Both automatic variants end with the same rigid steps (``rigid.rigid_tail``: refine,
split and merge by the patches' best rigid motions, seed Eq. 3). ``patches`` holds the
label operations they share; the invariants are in ``checks``.
"""

from ebdt.nodes.segmentation.deformation_distance import (
    BOUNDARY_RINGS,
    RIGID_DISTANCE,
    automatic_threshold,
    deformation_distance,
    deformation_distances,
    face_distances,
    segment_by_distance,
)
from ebdt.nodes.segmentation.from_file import from_file, read_labels
from ebdt.nodes.segmentation.patches import (
    MIN_FACES_FRACTION,
    SegmentationError,
    automatic_min_faces,
    checked_poses,
    dilate,
    evenly_spaced,
    grow,
    keep_connected,
    mask_components,
    merge_small,
    patch_graph,
    patch_sums,
    renumber,
)
from ebdt.nodes.segmentation.rigid import (
    REFINE_ITERATIONS,
    RIGID_MERGE_RATIO,
    RIGID_POSES,
    ROUND_OFF,
    SIDE_FACTOR,
    RigidMoments,
    face_moments,
    merge_rigid,
    misfit,
    patch_moments,
    refine_rigid,
    rigid_moments,
    rigid_motions,
    rigid_residuals,
    rigid_tail,
    split_rigid,
)
from ebdt.nodes.segmentation.rotation_clusters import (
    ROTATION_TOLERANCE,
    agglomerate,
    rotation_clusters,
    rotation_sequences,
)
from ebdt.nodes.types import Mesh, Segmentation, Vertices
from ebdt.runner.stages import stage
from ebdt.runner.types import Frames

STAGE = stage(
    "segmentation",
    inputs={"target": Mesh, "transferred": Frames[Vertices]},
    outputs={"out": Segmentation},
    doc="near-rigid patches of the target's faces and their adjacency",
    checks="ebdt.nodes.segmentation.checks",
)

__all__ = [
    "BOUNDARY_RINGS",
    "MIN_FACES_FRACTION",
    "REFINE_ITERATIONS",
    "RIGID_DISTANCE",
    "RIGID_MERGE_RATIO",
    "RIGID_POSES",
    "ROTATION_TOLERANCE",
    "ROUND_OFF",
    "SIDE_FACTOR",
    "STAGE",
    "RigidMoments",
    "SegmentationError",
    "agglomerate",
    "automatic_min_faces",
    "automatic_threshold",
    "checked_poses",
    "deformation_distance",
    "deformation_distances",
    "dilate",
    "evenly_spaced",
    "face_distances",
    "face_moments",
    "from_file",
    "grow",
    "keep_connected",
    "mask_components",
    "merge_rigid",
    "merge_small",
    "misfit",
    "patch_graph",
    "patch_moments",
    "patch_sums",
    "read_labels",
    "refine_rigid",
    "renumber",
    "rigid_moments",
    "rigid_motions",
    "rigid_residuals",
    "rigid_tail",
    "rotation_clusters",
    "rotation_sequences",
    "segment_by_distance",
    "split_rigid",
]
