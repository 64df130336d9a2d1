"""``weights.rbf``: per-patch radial basis weights of the key frames (seed Eq. 4–5).

Per patch P, with the key features F_1 … F_K (the transferred frames that have examples),
the cardinal RBF interpolants y_j(F) = Σ_k c_jk φ(||F − F_k||), φ(d) = exp(−β d²)
(Eq. 5), satisfy y_j(F_k) = δ_jk (Eq. 4 with Φ c = I), so at key frame j the weight
vector is exactly e_j. Weights are clamped to [0, 1] and scaled so that Σ_j w_j ≤ 1; the
remainder 1 − Σ w is the share of "no correction".
"""

from __future__ import annotations

from typing import Annotated

import numpy as np

from ebdt.nodes.types import Features, Vertices, Weights
from ebdt.runner.node import node
from ebdt.runner.types import Frames

PINV_RCOND = 1e-10
"""Relative singular-value cut-off of the pseudo-inverse of Φ (identical key features)."""

ZERO_DISTANCE = 1e-12
"""Key-feature distances at or below this count as identical (no spread)."""


class WeightsError(ValueError):
    """Inputs of the weights are inconsistent (missing key frame, feature shapes)."""


def pairwise_distances(key_features: np.ndarray) -> np.ndarray:
    """Per patch, distances between the key features, (P, K, K).

    Parameters
    ----------
    key_features : (K, P, D) float64
    """
    X = np.transpose(key_features, (1, 0, 2))  # (P, K, D)
    return np.linalg.norm(X[:, :, None, :] - X[:, None, :, :], axis=-1)


def automatic_beta(key_features: np.ndarray) -> np.ndarray:
    """β of each patch from the spread of its key features (seed Eq. 5).

    β_P = 1 / (mean nonzero pairwise key distance of P)², so that φ = e^−1 at the
    typical key separation. A patch whose key features all coincide takes β from the
    pooled nonzero distances of all patches (or 1 if there are none).

    Parameters
    ----------
    key_features : (K, P, D) float64

    Returns
    -------
    (P,) float64, in 1 / (feature unit)².
    """
    D = pairwise_distances(key_features)
    upper = np.triu(np.ones(D.shape[1:], dtype=bool), k=1)
    d = D[:, upper]  # (P, K(K−1)/2)
    nonzero = d > ZERO_DISTANCE
    count = nonzero.sum(axis=1)
    mean = np.where(count > 0, (d * nonzero).sum(axis=1) / np.maximum(count, 1), 0.0)
    pooled = float(d[nonzero].mean()) if nonzero.any() else 1.0
    mean = np.where(count > 0, mean, pooled)
    return 1.0 / mean**2


def cardinal_coefficients(key_features: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """RBF coefficients c with Φ c = I for every patch (seed Eq. 4), (P, K, K).

    Φ_P[a, b] = exp(−β_P ||F_a − F_b||²) (Eq. 5). Solved by the pseudo-inverse, so
    coinciding key features (singular Φ) give the average of their corrections instead
    of NaN.
    """
    D = pairwise_distances(key_features)
    Phi = np.exp(-beta[:, None, None] * D**2)  # Eq. 5
    return np.linalg.pinv(Phi, rcond=PINV_RCOND, hermitian=True)  # Eq. 4: Φ c = I


def rbf_weights(
    features: np.ndarray, key_features: np.ndarray, beta: np.ndarray, C: np.ndarray
) -> np.ndarray:
    """Weights of the K key frames for one frame's features, (P, K) in [0, 1], Σ ≤ 1.

    Parameters
    ----------
    features : (P, D) float64, the frame's features
    key_features : (K, P, D) float64
    beta : (P,) float64
    C : (P, K, K) float64, ``cardinal_coefficients``

    Returns
    -------
    (P, K) float64
        w_P = φ(||F_P − F_k,P||)_k · C_P, clamped to [0, 1], divided by Σ w when Σ w > 1.
    """
    d = np.linalg.norm(features[None, :, :] - key_features, axis=-1).T  # (P, K)
    phi = np.exp(-beta[:, None] * d**2)  # Eq. 5
    w = np.einsum("pk,pkj->pj", phi, C)  # Eq. 4, one interpolant per key frame
    w = np.clip(w, 0.0, 1.0)
    total = w.sum(axis=1, keepdims=True)
    return w / np.maximum(total, 1.0)  # Σ w ≤ 1; the rest is "no correction"


def _features(features: Frames[Features], number: int, shape: tuple[int, ...] | None):
    value = np.asarray(features[number], dtype=np.float64)
    if value.ndim != 2 or (shape is not None and value.shape != shape):
        expected = f"{shape}" if shape is not None else "(P, D)"
        raise WeightsError(f"features of frame {number}: expected {expected}, got {value.shape}")
    if not np.isfinite(value).all():
        raise WeightsError(f"features of frame {number} are not finite")
    return value


@node("weights.rbf", version=1)
def rbf(
    features: Frames[Features],
    examples: Frames[Vertices],
    *,
    beta: Annotated[float, "Gaussian width β of Eq. 5; 0 = automatic per patch"] = 0.0,
) -> Frames[Weights]:
    """Per-patch cardinal RBF weights of the key frames for every frame (seed Eq. 4–5).

    Parameters
    ----------
    features : Frames[Features]
        (P, D) per frame (``parameterize.patch_rotations``).
    examples : Frames[Vertices]
        Only its frame numbers are used: they are the key frames, in ascending order.
    beta : float
        φ(d) = exp(−β d²); 0 = 1 / (mean nonzero pairwise key distance)² per patch.

    Returns
    -------
    Frames[Weights]
        (P, K) per frame of ``features``; row P is e_j at key frame j.

    Raises
    ------
    WeightsError
        If a key frame has no features (names the frame), or shapes disagree.
    """
    keys = examples.numbers
    if not keys:
        raise WeightsError("weights.rbf needs at least one example frame")
    missing = [k for k in keys if k not in features]
    if missing:
        raise WeightsError(
            f"example frame {missing[0]} has no transferred features (feature frames: {features!r})"
        )
    first = _features(features, keys[0], None)
    key_features = np.stack([first] + [_features(features, k, first.shape) for k in keys[1:]])
    betas = np.full(len(first), float(beta)) if beta > 0 else automatic_beta(key_features)
    C = cardinal_coefficients(key_features, betas)
    out = {}
    for number in features.numbers:  # read one frame at a time (lazy Frames)
        value = _features(features, number, first.shape)
        out[number] = rbf_weights(value, key_features, betas, C)
    return Frames(out)
