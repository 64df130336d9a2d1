"""Stage ``blend``: the examples' corrections blended into every transferred frame (seed §5.2).

Contract (every variant, so that ``--set blend.node=...`` swaps one line)::

    target: Mesh, transferred: Frames[Vertices], examples: Frames[Vertices],
    segmentation: Segmentation, weights: Frame[Weights]  ->  out: Gradients   (per frame)

``transferred`` is the whole transferred animation: a blend reads its key frames (those
of ``examples``) once in its setup and each frame i when it blends frame i, so the graph
wires the transfer once. The output is frame i's refined deformation gradients relative
to the target reference, [F,3,3]; ``reconstruct.poisson`` turns them into vertices. At a
key frame (weights e_j) every variant gives exactly the example's gradients, so the
reconstruction gives the example back.

Variants, one module each:

- ``blend.polar_exp`` (``polar_exp``; seed Eq. 7–8): M = R S (polar),
  exp(Σ w log R) · (Σ w S + (1 − Σ w) I);
- ``blend.linear`` (``linear``; Eq. 6): Σ w M + (1 − Σ w) I;
- ``blend.displacement`` (``displacement``; Pyun et al. 2003): the gradients of the
  per-vertex T_i + Σ w (E_j − T_j).

The shared math (rotation log / exp, corrections on either ``side``, blend laws) is in
``corrections``; the invariants every variant must pass are in ``checks``.
"""

from ebdt.nodes.blend.corrections import (
    SIDES,
    SMALL_ANGLE,
    BlendError,
    KeyCorrections,
    Side,
    apply,
    blend_linear,
    blend_polar_exp,
    corrections,
    face_weights,
    key_models,
    rotation_exp,
    rotation_log,
)
from ebdt.nodes.blend.displacement import displaced, displacement, prepare_displacement
from ebdt.nodes.blend.linear import linear, prepare_linear
from ebdt.nodes.blend.linear import refine as refine_linear
from ebdt.nodes.blend.polar_exp import polar_exp, prepare_polar_exp
from ebdt.nodes.blend.polar_exp import refine as refine_polar_exp
from ebdt.nodes.types import Gradients, Mesh, Segmentation, Vertices, Weights
from ebdt.runner.stages import stage
from ebdt.runner.types import Frame, Frames

STAGE = stage(
    "blend",
    inputs={
        "target": Mesh,
        "transferred": Frames[Vertices],
        "examples": Frames[Vertices],
        "segmentation": Segmentation,
        "weights": Frame[Weights],
    },
    outputs={"out": Gradients},
    kind="per-frame",
    doc="refined deformation gradients of every frame, relative to the target reference",
    checks="ebdt.nodes.blend.checks",
)

__all__ = [
    "SIDES",
    "SMALL_ANGLE",
    "STAGE",
    "BlendError",
    "KeyCorrections",
    "Side",
    "apply",
    "blend_linear",
    "blend_polar_exp",
    "corrections",
    "displaced",
    "displacement",
    "face_weights",
    "key_models",
    "linear",
    "polar_exp",
    "prepare_displacement",
    "prepare_linear",
    "prepare_polar_exp",
    "refine_linear",
    "refine_polar_exp",
    "rotation_exp",
    "rotation_log",
]
