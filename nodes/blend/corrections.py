"""The math the blend variants share: rotation log / exp, corrections, blend laws (seed §5.2).

Per key frame j and face f, the correction from the transferred key model T_j to its
example E_j is expressed in one of two frames (``side``):

- ``left`` (the seed literally): D_jf = V_f(E_j) V_f(T_j)^−1 (Eq. 1 between T_j and E_j),
  applied as G_if = D_if Q_if. It lives in world orientation.
- ``right`` (rest frame): C_jf = Q_jf^−1 Q_f(T_ref → E_j), applied as G_if = Q_if C_if;
  it rides along with the limb's rotation.

Q_if is the gradient of transferred frame i relative to the target reference (seed
Eq. 1). ``KeyCorrections`` is the one-time state of every blend node: the key frames, the
transferred frames (read one at a time) and what the variant precomputes from the
examples.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated, Literal, TypeGuard

import numpy as np

from ebdt.nodes.geometry import (
    bbox_diagonal,
    columns,
    face_adjacency,
    frame_columns,
    gradient_columns,
    inverse_frame_columns,
    product3,
    require_vertices,
)
from ebdt.nodes.parameterize import quaternions
from ebdt.nodes.types import Mesh, Segmentation, Vertices
from ebdt.runner.types import Frames

if TYPE_CHECKING:
    import scipy.sparse as sp

Side = Literal["right", "left"]
SIDES = ("right", "left")

SideParam = Annotated[Side, "correction frame: right (rest frame) or left (the paper, world)"]
"""The ``side`` parameter of the gradient blends."""

SmoothParam = Annotated[
    float,
    "width of the weights' blend across patch boundaries, fraction of the target's "
    "bounding-box diagonal; 0 = constant per patch",
]
"""The ``smooth`` parameter of every blend (``patch_coefficients``), default 0.

Measured (bench/truth.py, ebdt/dt worst / mean): on the broad benchmark's tuning seeds
0.08 gives 0.401 / 0.308 against 0.404 / 0.311 per patch, on its held-out seeds
0.325 / 0.277 against 0.326 / 0.278; on the classic creature it costs (worst 0.260
against 0.233), so per patch stays the default."""

SMALL_ANGLE = 1e-6
"""Below this rotation angle (radians) log/exp use their Taylor series."""


class BlendError(ValueError):
    """Blending inputs are inconsistent (missing key frame, weight shape, side)."""


# -- rotations: batched log / exp --------------------------------------------------------


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ω = θ n of rotation matrices (matrix logarithm, seed Eq. 8).

    Through the unit quaternion (q0, q) with q0 ≥ 0 (``parameterize.quaternions``):
    θ = 2 atan2(|q|, q0) ∈ [0, π], n = q / |q|; stable near 0 (θ / |q| → 2 / q0) and
    near π (|q| → 1).

    Parameters
    ----------
    R : (..., 3, 3) float64, proper rotations

    Returns
    -------
    (..., 3) float64, radians.
    """
    q = quaternions(R)
    s = np.linalg.norm(q[..., 1:], axis=-1)
    theta = 2.0 * np.arctan2(s, q[..., 0])
    small = s < SMALL_ANGLE
    factor = np.where(small, 2.0 / np.maximum(q[..., 0], 0.5), theta / np.where(small, 1.0, s))
    return factor[..., None] * q[..., 1:]


def rotation_exp(omega: np.ndarray) -> np.ndarray:
    """Rotation matrices of rotation vectors (Rodrigues: matrix exponential, seed Eq. 8).

    ``rotation_exp_columns`` in the faces-first layout.

    Parameters
    ----------
    omega : (..., 3) float64, radians

    Returns
    -------
    (..., 3, 3) float64, proper rotations.
    """
    omega = np.asarray(omega, dtype=np.float64)
    R = np.empty(omega.shape + (3,))
    rotation_exp_columns(np.moveaxis(omega, -1, 0), out=columns(R))
    return R


def rotation_exp_columns(omega: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Rodrigues' formula, component-major: omega (3, ...) -> R (3, 3, ...) (seed Eq. 8).

    R = exp([ω]×) = I + a [ω]× + b [ω]×², a = sin θ / θ, b = (1 − cos θ) / θ², θ = |ω|,
    with Taylor series of a and b below ``SMALL_ANGLE``: the closed form of the 3×3
    exponential of a skew matrix, no generic ``expm``. ``out`` may be any (3, 3, ...) view.
    """
    x, y, z = omega[0], omega[1], omega[2]
    xx, yy, zz = x * x, y * y, z * z
    theta2 = xx + yy + zz
    theta = np.sqrt(theta2)
    small = theta < SMALL_ANGLE
    t = np.where(small, 1.0, theta)
    a = np.sin(t)
    a /= t
    b = 1.0 - np.cos(t)
    b /= t * t
    if small.any():  # Taylor series of a and b near 0
        a = np.where(small, 1.0 - theta2 / 6.0, a)
        b = np.where(small, 0.5 - theta2 / 24.0, b)
    if out is None:
        out = np.empty((3, 3) + theta.shape)
    # R = I + a K + b K², K = [ω]×, K² = ω ωᵀ − θ² I: written out entry by entry
    ax, ay, az = a * x, a * y, a * z
    bx, by = b * x, b * y
    bxy, bxz, byz = bx * y, bx * z, by * z
    np.subtract(1.0, b * (yy + zz), out=out[0, 0, ...])
    np.subtract(bxy, az, out=out[0, 1, ...])
    np.add(bxz, ay, out=out[0, 2, ...])
    np.add(bxy, az, out=out[1, 0, ...])
    np.subtract(1.0, b * (xx + zz), out=out[1, 1, ...])
    np.subtract(byz, ax, out=out[1, 2, ...])
    np.subtract(bxz, ay, out=out[2, 0, ...])
    np.add(byz, ax, out=out[2, 1, ...])
    np.subtract(1.0, b * (xx + yy), out=out[2, 2, ...])
    return out


# -- corrections and their blends ------------------------------------------------------


def corrections(
    V_ref: np.ndarray,
    key_transferred: np.ndarray,
    examples: np.ndarray,
    F: np.ndarray,
    side: Side,
    keys: Sequence[int] | None = None,
) -> np.ndarray:
    """Per key frame and face, the correction from the transferred key model to its example.

    Parameters
    ----------
    V_ref : (V, 3) float64, target reference
    key_transferred : (K, V, 3) float64, transferred key models T_j
    examples : (K, V, 3) float64, examples E_j
    F : (F, 3) int64
    side : "left" or "right"
    keys : the key frames' numbers, for error messages (default 0 .. K − 1)

    Returns
    -------
    (K, F, 3, 3) float64, dimensionless
        left: D_jf = V_f(E_j) V_f(T_j)^−1 (seed §5, Eq. 1 between T_j and E_j);
        right: C_jf = Q_jf^−1 Q_f(T_ref → E_j), Q_jf = Q_f(T_ref → T_j).

    Raises
    ------
    DegenerateFaceError
        A face of the reference or of a transferred key model has zero area (its frame
        cannot be inverted), named with the key frame.
    """
    out = np.empty((len(examples), len(F), 3, 3))
    O_ref = frame_columns(V_ref, F)  # component-major frames (3, 3, F)
    inverse_ref = inverse_frame_columns(V_ref, F, "reference")
    scratch = np.empty((3, 3, len(F)))
    numbers = list(keys) if keys is not None else list(range(len(examples)))
    for j, (T, E) in enumerate(zip(key_transferred, examples, strict=True)):  # key frames
        # D_j = V(E_j) V(T_j)^-1 (seed §5 via Eq. 1), and in the rest frame
        # C_j = Q_j^-1 Q(T_ref -> E_j) = V(ref) V(T_j)^-1 V(E_j) V(ref)^-1
        inverse_T = inverse_frame_columns(T, F, f"transferred key frame {numbers[j]}")
        if side == "left":
            gradient_columns(E, F, inverse_T, out=columns(out[j]))  # Q(T_j -> E_j)
        else:
            product3(inverse_T, frame_columns(E, F), out=scratch)
            product3(product3(O_ref, scratch), inverse_ref, out=columns(out[j]))
    return out


def face_weights(
    weights: np.ndarray, labels: np.ndarray, coefficients: sp.csr_matrix | None = None
) -> np.ndarray:
    """Weights of each face, (F, K): w_f = Σ_p c_fp w_p, or its patch's (no coefficients).

    A view of ``key_face_weights``' key-major (K, F) array.

    Parameters
    ----------
    weights : (P, K) float64, per-patch weights
    labels : (F,) int64, patch of each face
    coefficients : (F, P) sparse, rows summing to 1 (``patch_coefficients``), or None
    """
    return key_face_weights(weights, labels, coefficients).T


def key_face_weights(
    weights: np.ndarray, labels: np.ndarray, coefficients: sp.csr_matrix | None = None
) -> np.ndarray:
    """``face_weights`` key-major, (K, F) contiguous: row j = every face's weight of key j."""
    weights = np.asarray(weights, dtype=np.float64)
    if coefficients is None:  # np.take on the contiguous (K, P): several times faster
        return np.take(np.ascontiguousarray(weights.T), labels, axis=1)
    return np.ascontiguousarray((coefficients @ weights).T)  # a few entries a row


def smooth_falloff(x: np.ndarray) -> np.ndarray:
    """1 − (3x² − 2x³) on [0, 1] (1 at 0, 0 at 1, flat at both ends), 0 beyond 1."""
    x = np.clip(x, 0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)


def patch_coefficients(
    V: np.ndarray, F: np.ndarray, labels: np.ndarray, width: float
) -> sp.csr_matrix:
    """Per-face coefficients of the patches, blending smoothly across patch boundaries.

    Like diffused skinning weights: c_fp ∝ h(d_p(f) / r), d_p(f) the shortest path from
    face f to patch p over the face adjacency graph (centroid to centroid, 0 on p
    itself), r = ``width`` × the bounding-box diagonal and h = ``smooth_falloff``; each
    row is divided by its sum. A face farther than r from every other patch keeps
    exactly its own patch (c = e_label); on a boundary its two patches weigh about
    equally, so a frame's per-face weights w_f = Σ_p c_fp w_p change over a band about
    2r wide instead of jumping. At a key frame every patch weighs e_j and rows sum to 1,
    so w_f = e_j: the blend still reproduces the examples.

    Parameters
    ----------
    V : (V, 3) float64, target reference
    F : (F, 3) int64
    labels : (F,) int64, patch of each face, 0 … P−1
    width : r as a fraction of the bounding-box diagonal; ≤ 0: c_fp = [labels_f = p]

    Returns
    -------
    (F, P) sparse csr float64, rows summing to 1.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra  # imported on use: keeps the CLI start fast

    labels = np.asarray(labels, dtype=np.int64)
    count, P = len(labels), int(labels.max()) + 1
    rows, cols, values = [np.arange(count)], [labels], [np.ones(count)]
    radius = float(width) * bbox_diagonal(V)
    if radius > 0.0:
        pairs = face_adjacency(F)
        centroids = np.asarray(V)[np.asarray(F)].mean(axis=1)
        length = np.linalg.norm(centroids[pairs[:, 0]] - centroids[pairs[:, 1]], axis=1)
        graph = sp.csr_matrix(
            (np.maximum(length, 1e-12 * radius), (pairs[:, 0], pairs[:, 1])), shape=(count, count)
        )
        for p in range(P):  # patches (few): one bounded multi-source search each
            d = dijkstra(
                graph,
                directed=False,
                indices=np.flatnonzero(labels == p),
                min_only=True,
                limit=radius,
            )
            near = np.flatnonzero((d < radius) & (labels != p))
            rows.append(near)
            cols.append(np.full(len(near), p))
            values.append(smooth_falloff(d[near] / radius))
    C = sp.csr_matrix(
        (np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))), shape=(count, P)
    )
    total = np.asarray(C.sum(axis=1)).ravel()  # ≥ 1: every face has its own patch at 1
    return sp.csr_matrix(sp.diags(1.0 / total) @ C)


def blend_linear(M: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Entrywise blend Σ_j w_j M_j + (1 − Σ w) I (seed Eq. 6 plus "no correction").

    Parameters
    ----------
    M : (K, F, 3, 3) float64, corrections
    w : (F, K) float64, per-face weights, Σ ≤ 1

    Returns
    -------
    (F, 3, 3) float64
    """
    return _plus_identity(np.einsum("fk,kfab->fab", w, M), 1.0 - _total(w))  # Eq. 6


def blend_polar_exp(log_rotations: np.ndarray, S: np.ndarray, w: np.ndarray) -> np.ndarray:
    """exp(Σ w log R) · (Σ w S + (1 − Σ w) I) (seed Eq. 7–8 plus "no correction").

    ``blend_polar_exp_columns`` in the faces-first layout.

    Parameters
    ----------
    log_rotations : (K, F, 3) float64, rotation vectors of the corrections' rotations (Eq. 7)
    S : (K, F, 3, 3) float64, their symmetric factors (Eq. 7)
    w : (F, K) float64, per-face weights, Σ ≤ 1

    Returns
    -------
    (F, 3, 3) float64
    """
    out = np.empty(S.shape[1:])
    factors = polar_factors(log_rotations, S)
    blend_polar_exp_columns(factors, np.ascontiguousarray(w.T), out=columns(out))
    return out


POLAR_ROWS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
"""Entries of the symmetric factor S kept in rows 3–8 of ``polar_factors``."""


def polar_factors(log_rotations: np.ndarray, S: np.ndarray) -> np.ndarray:
    """The polar factors of the corrections packed component-major, (K, 9, F).

    Rows 0–2: the rotation vector ω = log R (Eq. 7–8); rows 3–8: the entries
    ``POLAR_ROWS`` of the symmetric S. One array, so that a frame's weighted sums over the
    key frames (Eq. 8) are one product.

    Parameters
    ----------
    log_rotations : (K, F, 3) float64, radians
    S : (K, F, 3, 3) float64, symmetric
    """
    factors = np.empty((len(S), 9, S.shape[1]))
    factors[:, :3] = log_rotations.transpose(0, 2, 1)
    for row, (a, b) in enumerate(POLAR_ROWS, start=3):
        factors[:, row] = S[:, :, a, b]
    return factors


def blend_polar_exp_columns(
    factors: np.ndarray, w: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """Eq. 8 component-major: exp(Σ w log R) (Σ w S + (1 − Σ w) I), (3, 3, F).

    Parameters
    ----------
    factors : (K, 9, F) float64, ``polar_factors`` of the key corrections
    w : (K, F) float64, per-face weights of the key frames, Σ ≤ 1
    out : (3, 3, F) view to write into, optional

    Returns
    -------
    (3, 3, F) float64, the blended corrections ([r, c] = entry (r, c) of every face's).
    """
    blended = w[0] * factors[0]  # Σ_j w_j [log R_j; S_j], (9, F): K products
    for k in range(1, len(w)):  # key frames (few)
        blended += w[k] * factors[k]
    rest = 1.0 - np.ones(len(w)) @ w  # 1 − Σ w, "no correction"
    stretch = np.empty((3, 3, w.shape[1]))
    for row, (a, b) in enumerate(POLAR_ROWS, start=3):
        stretch[a, b] = blended[row]
        if a != b:
            stretch[b, a] = blended[row]
        else:
            stretch[a, a] += rest
    rotation = rotation_exp_columns(blended[:3])  # exp(Σ w log R), Rodrigues
    return product3(rotation, stretch, out=out)  # Eq. 8


def _total(w: np.ndarray) -> np.ndarray:
    """Σ_k w_fk, (F,), for w (F, K): as one product (much faster than ``sum(axis=1)``)."""
    return w @ np.ones(w.shape[1])


def _plus_identity(M: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """M_f + rest_f I in place, for M (F, 3, 3) contiguous and rest (F,); returns M."""
    M.reshape(len(M), 9)[:, ::4] += rest[:, None]  # the diagonal entries 0, 4, 8
    return M


def apply(D: np.ndarray, Q: np.ndarray, side: Side) -> np.ndarray:
    """Refined gradients: G = D Q (left, seed §5.2) or G = Q C (right), (F, 3, 3)."""
    return D @ Q if side == "left" else Q @ D


# -- the one-time state of the blend nodes ---------------------------------------------


@dataclass(frozen=True)
class KeyCorrections:
    """One-time state of the blend nodes (computed once per worker process).

    Attributes
    ----------
    keys : the key frame numbers, ascending (column order of the weights)
    reference : (V, 3) target reference vertices
    faces : (F, 3) target faces
    labels : (F,) patch of each face
    side : "left" | "right"
    transferred : the transferred frames T_i (may be lazy: each frame is read on use)
    M : (K, F, 3, 3) corrections (linear only)
    factors : (K, 9, F) ``polar_factors`` of the corrections: log R and S (polar_exp only)
    displacement : (K, V, 3) E_j − T_j (displacement only)
    vertex_patch : (V, P) sparse, row-normalized face-patch incidence (displacement only)
    coefficients : (F, P) sparse per-face patch coefficients (``patch_coefficients``,
        ``smooth`` > 0), or None: each face takes its patch's weights
    reference_inverse : (3, 3, F) V_f(T_ref)^−1 component-major (``geometry.columns``);
        computed once when not given
    """

    keys: list[int]
    reference: np.ndarray
    faces: np.ndarray
    labels: np.ndarray
    side: Side
    transferred: Frames[Vertices]
    M: np.ndarray | None = None
    factors: np.ndarray | None = None
    displacement: np.ndarray | None = None
    vertex_patch: sp.csr_matrix | None = None
    coefficients: sp.csr_matrix | None = None
    reference_inverse: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.reference_inverse is None:  # V_f(ref)^-1 once: a frame's Q is one product
            inverse = inverse_frame_columns(self.reference, self.faces, "reference")
            object.__setattr__(self, "reference_inverse", inverse)

    def frame(self, number: int) -> np.ndarray:
        """T_i, the transferred frame ``number``, (V, 3), checked."""
        if number not in self.transferred:
            raise BlendError(f"frame {number} has weights but no transferred frame")
        return require_vertices(
            self.transferred[number], len(self.reference), f"transferred frame {number}"
        )

    def weights(self, weights: np.ndarray, number: int) -> np.ndarray:
        """Frame ``number``'s per-patch weights (P, K) checked, as per-face weights (F, K).

        w_f = Σ_p c_fp w_p with the ``coefficients`` (smooth), else the weights of f's patch.
        """
        return self.key_weights(weights, number).T

    def key_weights(self, weights: np.ndarray, number: int) -> np.ndarray:
        """``weights`` key-major, (K, F) contiguous: row j = every face's weight of key j."""
        return key_face_weights(self.patch_weights(weights, number), self.labels, self.coefficients)

    def patch_weights(self, weights: np.ndarray, number: int) -> np.ndarray:
        """Frame ``number``'s per-patch weights, (P, K) float64, their shape checked."""
        w = np.asarray(weights, dtype=np.float64)
        P = int(self.labels.max()) + 1
        if w.shape != (P, len(self.keys)):
            raise BlendError(
                f"weights of frame {number}: expected ({P}, {len(self.keys)}) "
                f"(patches, key frames {self.keys}), got {w.shape}"
            )
        return w

    def gradients(self, V: np.ndarray) -> np.ndarray:
        """Q_i = Q(T_ref → V) of a frame's vertices V (V, 3), (F, 3, 3) (seed Eq. 1)."""
        Q = np.empty((len(self.faces), 3, 3))
        self.gradient_columns(V, out=columns(Q))
        return Q

    def gradient_columns(self, V: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Q_i = V_f(V) V_f(ref)^−1 component-major, (3, 3, F) (seed Eq. 1)."""
        assert self.reference_inverse is not None  # __post_init__
        return gradient_columns(V, self.faces, self.reference_inverse, out=out)


def key_models(
    target: Mesh, transferred: Frames[Vertices], examples: Frames[Vertices]
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The key frame numbers and the stacked T_j and E_j, each (K, V, 3).

    The key frames are the examples' frame numbers; only those frames of ``transferred``
    are read.
    """
    keys = examples.numbers
    if not keys:
        raise BlendError("blending needs at least one example frame")
    count = len(target.vertices)
    T, E = [], []
    for k in keys:  # only the key frames are read
        if k not in transferred:
            raise BlendError(f"example frame {k} has no transferred frame to correct")
        T.append(require_vertices(transferred[k], count, f"transferred key frame {k}"))
        E.append(require_vertices(examples[k], count, f"example frame {k}"))
    return keys, np.stack(T), np.stack(E)


def is_side(side: str) -> TypeGuard[Side]:
    """Whether ``side`` is one of ``SIDES``."""
    return side in SIDES


def check_inputs(target: Mesh, segmentation: Segmentation, side: str, smooth: float = 0.0) -> Side:
    """``side``, checked: ``BlendError`` unless it is known, ``smooth`` is finite and ≥ 0
    and the labels cover the faces."""
    if not is_side(side):
        raise BlendError(f"side must be one of {SIDES}, got {side!r}")
    if not (np.isfinite(smooth) and smooth >= 0.0):
        raise BlendError(f"smooth must be a finite width >= 0, got {smooth!r}")
    if len(segmentation.labels) != len(target.faces):
        raise BlendError(
            f"segmentation has {len(segmentation.labels)} labels but "
            f"{target.name or 'the target'} has {len(target.faces)} faces"
        )
    return side


def key_corrections(
    target: Mesh,
    transferred: Frames[Vertices],
    examples: Frames[Vertices],
    segmentation: Segmentation,
    side: str,
    smooth: float = 0.0,
) -> tuple[KeyCorrections, np.ndarray]:
    """The state shared by the gradient blends and the corrections M (K, F, 3, 3).

    ``smooth`` > 0 sets the state's per-face ``coefficients`` (``patch_coefficients``).
    """
    checked = check_inputs(target, segmentation, side, smooth)
    keys, T, E = key_models(target, transferred, examples)
    M = corrections(target.vertices, T, E, target.faces, checked, keys)
    state = KeyCorrections(
        keys,
        target.vertices,
        target.faces,
        segmentation.labels,
        checked,
        transferred,
        coefficients=smooth_coefficients(target, segmentation, smooth),
    )
    return state, M


def smooth_coefficients(
    target: Mesh, segmentation: Segmentation, smooth: float
) -> sp.csr_matrix | None:
    """``patch_coefficients`` of the target for ``smooth`` > 0, None for 0 (per patch)."""
    if smooth <= 0.0:
        return None
    return patch_coefficients(target.vertices, target.faces, segmentation.labels, smooth)
