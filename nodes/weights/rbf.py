"""``weights.rbf``: per-patch radial basis weights of the key frames (seed Eq. 4–5).

Per patch P, with the key features F_1 … F_K (the transferred frames that have examples),
the cardinal RBF interpolants y_j(F) = Σ_k c_jk φ(||F − F_k||), φ(d) = exp(−β d²)
(Eq. 5), satisfy y_j(F_k) = δ_jk (Eq. 4 with Φ c = I), so at key frame j the weight
vector is exactly e_j. Weights are clamped to [0, 1] and scaled so that Σ_j w_j ≤ 1; the
remainder 1 − Σ w is the share of "no correction".

β per patch is given (``beta``), or from the spread of the key features
(``automatic_beta``, the default), or chosen by leaving one key frame out (``loo_beta``:
the β whose weights of the other key frames best predict the left-out one's features)
or by reproducing every frame's features (``frames_beta``: linear precision).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Literal, TypeGuard

import numpy as np

from ebdt.nodes.types import Features, Vertices, Weights
from ebdt.runner.node import node
from ebdt.runner.types import Frames

PINV_RCOND = 1e-10
"""Relative singular-value cut-off of the pseudo-inverse of Φ (identical key features)."""

ZERO_DISTANCE = 1e-12
"""Key-feature distances at or below this count as identical (no spread)."""

BetaRule = Literal["spread", "loo", "frames"]
BETA_RULES = ("spread", "loo", "frames")
"""How ``weights.rbf`` chooses β when ``beta`` is 0 (``automatic_beta``, ``loo_beta``,
``frames_beta``)."""

LOO_SCALES = 2.0 ** np.arange(-4.0, 4.5, 0.5)
"""Factors of the spread β searched by ``search_beta`` (1/16 … 16, half octaves)."""

LOO_REFINE = 40
"""Golden-section steps of ``search_beta`` around the best factor (bracket × 0.618 each)."""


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


def loo_error(key_features: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Per patch, how badly the other key frames' weights predict each left-out key's features.

    For each key frame j, the cardinal RBF weights of the other K − 1 key frames
    (``cardinal_coefficients``, ``rbf_weights``: clamped, Σ ≤ 1) at F_j predict
    F̂_j = Σ_k w_k F_k (+ (1 − Σ w) · 0: the remainder, "no correction", stands for the
    rest pose, whose features are 0 for the built-in feature variants, identity
    rotations). The error is Σ_j ||F_j − F̂_j||².

    Parameters
    ----------
    key_features : (K, P, D) float64, K ≥ 2
    beta : (P,) float64

    Returns
    -------
    (P,) float64, in (feature unit)².
    """
    K = len(key_features)
    error = np.zeros(key_features.shape[1])
    for j in range(K):  # key frames (a few)
        others = key_features[np.arange(K) != j]
        C = cardinal_coefficients(others, beta)
        w = rbf_weights(key_features[j], others, beta, C)  # (P, K − 1)
        predicted = np.einsum("pk,kpd->pd", w, others)
        error += ((key_features[j] - predicted) ** 2).sum(axis=1)
    return error


def loo_beta(key_features: np.ndarray) -> np.ndarray:
    """β of each patch chosen by leaving one key frame out (``loo_error``), (P,).

    ``search_beta`` of ``loo_error``. Fewer than two key frames keep the spread β.

    Parameters
    ----------
    key_features : (K, P, D) float64

    Returns
    -------
    (P,) float64, in 1 / (feature unit)², within [β_spread / 16, 16 β_spread].
    """
    if len(key_features) < 2:
        return automatic_beta(key_features)
    return search_beta(key_features, lambda beta: loo_error(key_features, beta))


def reproduction_error(
    features: np.ndarray, key_features: np.ndarray, beta: np.ndarray
) -> np.ndarray:
    """Per patch, how badly every frame's weights reproduce its own features (linear precision).

    Frame i's weights (``rbf_weights`` with all K key frames) give F̂_i = Σ_k w_k F_k
    (the remainder stands for the rest pose, features 0, as in ``loo_error``); the error
    is Σ_i ||F_i − F̂_i||². A correction that is linear in the features is blended
    exactly where the weights reproduce the features.

    Parameters
    ----------
    features : (N, P, D) float64, every frame's features
    key_features : (K, P, D) float64
    beta : (P,) float64

    Returns
    -------
    (P,) float64, in (feature unit)².
    """
    C = cardinal_coefficients(key_features, beta)
    d = np.linalg.norm(features[:, None] - key_features[None], axis=-1)  # (N, K, P)
    phi = np.exp(-beta[None, :, None] * np.transpose(d, (0, 2, 1)) ** 2)  # (N, P, K)
    w = np.clip(np.einsum("npk,pkj->npj", phi, C), 0.0, 1.0)
    w = w / np.maximum(w.sum(axis=2, keepdims=True), 1.0)  # as rbf_weights
    predicted = np.einsum("npk,kpd->npd", w, key_features)
    return ((features - predicted) ** 2).sum(axis=(0, 2))


def frames_beta(features: np.ndarray, key_features: np.ndarray) -> np.ndarray:
    """β of each patch that best reproduces every frame's features (``reproduction_error``).

    ``search_beta`` of ``reproduction_error`` over all N frames.

    Parameters
    ----------
    features : (N, P, D) float64, every frame's features
    key_features : (K, P, D) float64

    Returns
    -------
    (P,) float64, in 1 / (feature unit)², within [β_spread / 16, 16 β_spread].
    """
    return search_beta(key_features, lambda beta: reproduction_error(features, key_features, beta))


def search_beta(key_features: np.ndarray, error: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """The per-patch β with the least ``error`` (a function (P,) β -> (P,) error), (P,).

    The spread β of ``automatic_beta`` times the factor of ``LOO_SCALES`` (1/16 … 16)
    with the least error, refined by golden-section search between its neighbouring
    factors (in log β). A patch whose error does not depend on β (e.g. coinciding key
    features) keeps the spread β. Deterministic; within [β_spread / 16, 16 β_spread].
    """
    base = automatic_beta(key_features)
    logs = np.log(LOO_SCALES)
    errors = np.stack([error(base * s) for s in LOO_SCALES], axis=1)
    best = np.argmin(errors, axis=1)  # the first minimum: deterministic
    flat = errors.max(axis=1) - errors.min(axis=1) <= 1e-12 * (1.0 + errors.min(axis=1))
    lo = logs[np.maximum(best - 1, 0)]
    hi = logs[np.minimum(best + 1, len(logs) - 1)]

    def error_at(log_scale: np.ndarray) -> np.ndarray:
        return error(base * np.exp(log_scale))

    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    fa, fb = error_at(a), error_at(b)
    for _ in range(LOO_REFINE):  # golden section, all patches at once
        left = fa < fb  # the minimum lies in [lo, b]
        hi, lo = np.where(left, b, hi), np.where(left, lo, a)
        a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        fa, fb = error_at(a), error_at(b)
    middle = 0.5 * (lo + hi)
    # keep the grid's best where the refinement did not do better (clamped plateaus)
    refined = error_at(middle) <= errors[np.arange(len(best)), best]
    scale = np.exp(np.where(refined, middle, logs[best]))
    return np.where(flat, base, base * scale)


def is_beta_rule(rule: str) -> TypeGuard[BetaRule]:
    """Whether ``rule`` is one of ``BETA_RULES``."""
    return rule in BETA_RULES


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
    beta_rule: Annotated[
        BetaRule,
        "automatic β: spread (of the key features), loo (leave one key out) or frames "
        "(reproduce every frame's features)",
    ] = "spread",
) -> Frames[Weights]:
    """Per-patch cardinal RBF weights of the key frames for every frame (seed Eq. 4–5).

    Parameters
    ----------
    features : Frames[Features]
        (P, D) per frame (``parameterize.patch_rotations``).
    examples : Frames[Vertices]
        Only its frame numbers are used: they are the key frames, in ascending order.
    beta : float
        φ(d) = exp(−β d²); 0 = automatic per patch, by ``beta_rule``.
    beta_rule : "spread", "loo" or "frames"
        spread: 1 / (mean nonzero pairwise key distance)² (``automatic_beta``); loo: the
        β whose weights best predict each left-out key frame's features from the others
        (``loo_beta``); frames: the β whose weights best reproduce every frame's own
        features from the key frames' (``frames_beta``). Ignored when ``beta`` > 0.

    Returns
    -------
    Frames[Weights]
        (P, K) per frame of ``features``; row P is e_j at key frame j.

    Raises
    ------
    WeightsError
        If a key frame has no features (names the frame), shapes disagree or
        ``beta_rule`` is unknown.
    """
    if not is_beta_rule(beta_rule):
        raise WeightsError(f"beta_rule must be one of {BETA_RULES}, got {beta_rule!r}")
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
    if beta > 0:
        betas = np.full(len(first), float(beta))
    elif beta_rule == "loo":
        betas = loo_beta(key_features)
    elif beta_rule == "frames":
        every = [_features(features, n, first.shape) for n in features.numbers]
        betas = frames_beta(np.stack(every), key_features)
    else:
        betas = automatic_beta(key_features)
    C = cardinal_coefficients(key_features, betas)
    out = {}
    for number in features.numbers:  # read one frame at a time (lazy Frames)
        value = _features(features, number, first.shape)
        out[number] = rbf_weights(value, key_features, betas, C)
    return Frames(out)
