"""Stage ``transfer``: the source's deformation of every frame, carried onto the target.

Contract (every variant)::

    source_ref: Mesh, target: Mesh, correspondence: Correspondence,
    source: Frame[Vertices]  ->  out: Vertices   (per frame)

Frame i's output is the target's vertices [V,3] in the source's pose i (the translation
fixed by the variant's anchor); every connected component of the target is placed (a
piece rides on the body it sits on) and loose vertices ride with their nearest face.

Variant: ``transfer.sumner`` (``sumner``; Sumner & Popović 2004), factorized once per
target. ``system`` holds the least-squares gradient system it shares with
``reconstruct.poisson`` and the marker fit; the invariants are in ``checks``.
"""

from ebdt.nodes.transfer.sumner import DeformationTransfer, transfer_sumner
from ebdt.nodes.transfer.system import (
    SOLVERS,
    WEIGHTINGS,
    GradientSystem,
    Solve,
    UnconstrainedVertexError,
    face_weights,
    factorize,
    gradient_operator,
    stack_columns,
    stacked_frames,
)
from ebdt.nodes.types import Correspondence, Mesh, Vertices
from ebdt.runner.stages import stage
from ebdt.runner.types import Frame

STAGE = stage(
    "transfer",
    inputs={
        "source_ref": Mesh,
        "target": Mesh,
        "correspondence": Correspondence,
        "source": Frame[Vertices],
    },
    outputs={"out": Vertices},
    kind="per-frame",
    doc="the target posed like each source frame",
    checks="ebdt.nodes.transfer.checks",
)

__all__ = [
    "SOLVERS",
    "STAGE",
    "WEIGHTINGS",
    "DeformationTransfer",
    "GradientSystem",
    "Solve",
    "UnconstrainedVertexError",
    "face_weights",
    "factorize",
    "gradient_operator",
    "stack_columns",
    "stacked_frames",
    "transfer_sumner",
]
