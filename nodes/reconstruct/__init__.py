"""Stage ``reconstruct``: vertices from the refined deformation gradients of every frame.

Contract (every variant)::

    target: Mesh, gradients: Frame[Gradients], placement: Frame[Vertices]
        ->  out: Vertices   (per frame)

``gradients`` are frame i's per-face gradients [F,3,3] relative to the target reference
(any blend's output); ``placement`` fixes the free translation (the result's main body,
its component of largest area, is put at the placement's: the transferred frame keeps
transfer's anchor); separate pieces ride on the reconstructed body and loose vertices
(in no face) on their nearest face (``ebdt.nodes.pieces``). The reconstruction of a
mesh's own gradients is that mesh.

Variant: ``reconstruct.poisson`` (``poisson``; seed Eq. 9), factorized once per target.
The invariants are in ``checks``.
"""

from ebdt.nodes.reconstruct.poisson import GradientSolver, reconstruct_poisson
from ebdt.nodes.types import Gradients, Mesh, Vertices
from ebdt.runner.stages import stage
from ebdt.runner.types import Frame

STAGE = stage(
    "reconstruct",
    inputs={"target": Mesh, "gradients": Frame[Gradients], "placement": Frame[Vertices]},
    outputs={"out": Vertices},
    kind="per-frame",
    doc="the vertices whose gradients best match the refined gradients",
    checks="ebdt.nodes.reconstruct.checks",
)

__all__ = ["STAGE", "GradientSolver", "reconstruct_poisson"]
