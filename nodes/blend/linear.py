"""``blend.linear``: corrections blended entrywise (seed Eq. 6; a baseline).

Σ_j w_j M_j + (1 − Σ w) I: simple, exact at the key frames, but it shrinks what it
averages when the corrections differ by large rotations (two rotations 90° apart blend to
a matrix of determinant 1/2).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ebdt.nodes.blend.corrections import (
    KeyCorrections,
    SideParam,
    SmoothParam,
    apply,
    blend_linear,
    key_corrections,
)
from ebdt.nodes.types import Gradients, Mesh, Segmentation, Vertices, Weights
from ebdt.runner.node import node
from ebdt.runner.types import Frame, Frames


def prepare_linear(
    target: Mesh,
    transferred: Frames[Vertices],
    examples: Frames[Vertices],
    segmentation: Segmentation,
    *,
    side: SideParam = "right",
    smooth: SmoothParam = 0.0,
) -> KeyCorrections:
    """Setup of ``blend.linear``: the per-key, per-face corrections (K, F, 3, 3).

    Ports and parameters as in ``blend.polar_exp``'s setup (``prepare_polar_exp``).
    """
    state, M = key_corrections(target, transferred, examples, segmentation, side, smooth)
    return dataclasses.replace(state, M=M)


def refine(state: KeyCorrections, V: np.ndarray, weights: np.ndarray, frame: int) -> np.ndarray:
    """Refined gradients of one transferred frame V (V, 3) with per-patch weights (P, K).

    Returns
    -------
    (F, 3, 3) float64, G_i = D_i Q_i (left) or Q_i C_i (right), D or C = Σ w M + (1 − Σ w) I.
    """
    assert state.M is not None  # set by prepare_linear
    w = state.weights(weights, frame)
    return apply(blend_linear(state.M, w), state.gradients(V), state.side)  # Eq. 6


@node("blend.linear", version=2, setup=prepare_linear)
def linear(state: KeyCorrections, weights: Frame[Weights], *, frame: int) -> Gradients:
    """Refined gradients with entrywise-blended corrections (seed Eq. 6; a baseline).

    Parameters
    ----------
    state : KeyCorrections
        From the setup (ports target, transferred, examples, segmentation; param side).
    weights : (P, K) float64, frame i's weights of the key frames

    Returns
    -------
    (F, 3, 3) float64, dimensionless: G_i = D_i Q_i (left) or Q_i C_i (right).
    """
    return refine(state, state.frame(frame), weights, frame)
