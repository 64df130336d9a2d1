"""``blend.polar_exp``: corrections blended by polar decomposition and exp / log (seed Eq. 7–8).

Each key correction is split once into M = R S (polar, Eq. 7); a frame's blended
correction is exp(Σ w log R) · (Σ w S + (1 − Σ w) I) (Eq. 8) with the weights of the
face's patch (with ``smooth`` > 0: per-face weights blended across patch boundaries),
so rotations blend as rotations (no shrinking where the corrections differ by large
angles, unlike ``blend.linear``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ebdt.nodes.blend.corrections import (
    KeyCorrections,
    SideParam,
    SmoothParam,
    blend_polar_exp_columns,
    key_corrections,
    polar_factors,
    rotation_log,
)
from ebdt.nodes.geometry import columns, polar, product3
from ebdt.nodes.types import Gradients, Mesh, Segmentation, Vertices, Weights
from ebdt.runner.node import node
from ebdt.runner.types import Frame, Frames


def prepare_polar_exp(
    target: Mesh,
    transferred: Frames[Vertices],
    examples: Frames[Vertices],
    segmentation: Segmentation,
    *,
    side: SideParam = "right",
    smooth: SmoothParam = 0.0,
) -> KeyCorrections:
    """Setup of ``blend.polar_exp``: corrections, polar-decomposed once (seed Eq. 7).

    Parameters
    ----------
    target : Mesh, the target reference
    transferred : Frames[Vertices], every transferred frame (V, 3); the key frames are
        read here, the others one at a time by the frame function
    examples : Frames[Vertices], the examples E_j (V, 3) at the key frames
    segmentation : Segmentation of the target's faces
    side : "right" (rest frame, default) or "left" (world, the paper literally)
    smooth : width of the weights' blend across patch boundaries, a fraction of the
        target's bounding-box diagonal (``corrections.patch_coefficients``); 0 (default)
        = every face takes its patch's weights (the paper)
    """
    state, M = key_corrections(target, transferred, examples, segmentation, side, smooth)
    R, S = polar(M)  # Eq. 7: M = R S
    return dataclasses.replace(state, factors=polar_factors(rotation_log(R), S))


def refine(state: KeyCorrections, V: np.ndarray, weights: np.ndarray, frame: int) -> np.ndarray:
    """Refined gradients of one transferred frame V (V, 3) with per-patch weights (P, K).

    Per frame only what depends on the frame: the weighted sums, one exp and the products,
    batched over the faces component-major (``geometry.columns``).

    Returns
    -------
    (F, 3, 3) float64, G_i = D_i Q_i (left) or Q_i C_i (right), with the blended
    correction exp(Σ w log R) (Σ w S + (1 − Σ w) I) (seed Eq. 8).
    """
    assert state.factors is not None  # prepare_polar_exp
    w = state.key_weights(weights, frame)  # (K, F)
    correction = blend_polar_exp_columns(state.factors, w)  # Eq. 8, (3, 3, F)
    Q = state.gradient_columns(V)  # Q_i = V_f(T_i) V_f(ref)^-1, Eq. 1
    G = np.empty((len(state.faces), 3, 3))
    pair = (correction, Q) if state.side == "left" else (Q, correction)
    product3(*pair, out=columns(G))  # G = D Q (left) or Q C (right), seed §5.2
    return G


@node("blend.polar_exp", version=2, setup=prepare_polar_exp)
def polar_exp(state: KeyCorrections, weights: Frame[Weights], *, frame: int) -> Gradients:
    """Refined gradients with corrections blended by polar decomposition (seed Eq. 7–8).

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
