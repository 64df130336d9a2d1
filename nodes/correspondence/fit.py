"""Fitting the source reference onto the target (Sumner & Popović 2004, §5, Eq. 11–14).

Deform the source reference towards the target, keeping user markers pinned to their
target vertices, by minimizing

    w_S·E_S + w_I·E_I + w_C·E_C                                     (§5, Eq. 11–14)

over the deformed source vertices and one extra "4th" vertex per triangle, where
T_f = Ṽ_f V_f^−1 is the (affine part of the) deformation of triangle f,
E_S = Σ_{f~g adjacent} ||T_f − T_g||²_F (smoothness), E_I = Σ_f ||T_f − I||²_F
(identity) and E_C = Σ_i ||ṽ_i − c_i||² (closeness), c_i the closest *compatible*
point of the target surface (normals within 90°). E_C is first off, then its weight
grows over a few steps, each a sparse linear least-squares solve with c_i fixed. The
last steps release the markers (``RELEASE``): hand-placed markers are not exactly
consistent between the meshes, and one pinned to the end distorts the fit around it.

Closeness distances are measured in units of the target's bounding-box diagonal, so the
published weights (tuned on meshes whose diagonal is about 1) mean the same on any mesh.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from ebdt.nodes.correspondence.marker_files import require_markers
from ebdt.nodes.correspondence.surface import CANDIDATES, TargetSurface, vertex_normals
from ebdt.nodes.geometry import (
    bbox_diagonal,
    best_rotation,
    face_adjacency,
    frames,
)
from ebdt.nodes.transfer.system import factorize, gradient_operator
from ebdt.nodes.types import Mesh

if TYPE_CHECKING:
    import scipy.sparse as sp

W_SMOOTH = 1.0
"""Default w_S (Sumner & Popović 2004 §5)."""

W_IDENTITY = 3.0
"""Default w_I. The paper's 0.001 leaves the fit too soft between sparse markers: on
Sumner's cat → lion (defaults otherwise; bench/cat_lion.py) the transfer's mean / max
error against his lion is 0.0083 / 0.067 of the lion's diagonal with 0.001, 0.0075 /
0.063 with 0.1, 0.0073 / 0.061 with 0.3, 0.0069 / 0.059 with 1, 0.0067 / 0.060 with 3
and 0.0068 / 0.060 with 10."""

W_CLOSEST = (0.0, 1.0, 20.0, 300.0, 5000.0, 5000.0)
"""Default w_C schedule: markers only first, then 1 → 5000 (§5: "over four steps"), and
one more step at 5000 (the first of the two ``RELEASE`` steps)."""

RELEASE = 2
"""Default number of final fitting steps solved with the markers released (free unknowns
under E_C like every other vertex). Markers placed by hand are not exactly consistent
between the meshes (on Sumner's cat → lion the left/right twins of a marker pair differ
by up to 2–3 edge lengths while the lion is mirror symmetric), and a pinned inconsistent
marker distorts the fit around it: the worst error of the transfer (frame 4, lion groin)
is one edge from the marker "right back leg to belly". Releasing the markers once they
have guided the fit lets the closest-point steps settle: cat → lion with the pairing at
0.75 edges, mean / max 0.0067 / 0.060 with the markers pinned to the end (schedule
without the extra step), 0.0063 / 0.055 releasing them for the last of those five steps,
0.0058 / 0.051 for the last two of six (the default)."""

W_SMOOTH_RELEASED = 100.0
"""Default w_S of the steps with the markers released (``RELEASE``): a smoothness prior
for the final fit. The pinned steps leave the fit distorted around markers that are not
exactly consistent between the meshes; once released, a stiffer E_S lets the closest-point
steps relax that distortion instead of freezing it at the surface. On Sumner's cat → lion
(bench/cat_lion.py, issue 11), the worst vertex (frame 4, lion groin, next to the marker
"right back leg to belly"), mean / max with the pairing at 1.5 edges: w_S 1 (as in
the pinned steps) 0.00567 / 0.0438, 30: 0.00542 / 0.0428, 100: 0.00539 / 0.0406, 300:
0.00550 / 0.0416, 1000: 0.00602 / 0.0493; at 1.75 edges (``pairing.MARKERS_THRESHOLD``): w_S 1
0.00565 / 0.0436, 100: 0.00540 / 0.0396, 300: 0.00562 / 0.0405. Raising E_S only on
face pairs within 9 vertex rings of a marker does as well as everywhere (0.00537 /
0.0403 at 1.5 edges; 6 rings 0.00539 / 0.0411, 4 rings 0.00539 / 0.0443), so the
simpler global prior is kept."""
ALIGNMENTS = ("rigid", "similarity", "none")
ALIGN = "rigid"
"""Default pre-alignment of the source to the markers: a rotation and a translation (E_I
penalizes rotations; a scale would make E_I favour the target's size, which fits Sumner's
cat → lion worse: mean 0.0072 against 0.0067)."""


def align_to_markers(
    V: np.ndarray, markers: np.ndarray, target_V: np.ndarray, kind: str = ALIGN
) -> np.ndarray:
    """The source moved by the rigid motion that best maps its markers onto the target's.

    Least squares over rotation R (det +1), translation t and (``kind="similarity"``)
    scale s of Σ_m ||s R p_m + t − q_m||² (Besl–McKay / Kabsch for R, Umeyama for s).

    Parameters
    ----------
    V : (V, 3) float64
        Source vertices.
    markers : (M, 2) int
        (source vertex, target vertex) pairs.
    target_V : (V', 3) float64
        Target vertices.
    kind : {"rigid", "similarity", "none"}
        What to fit; "none" returns ``V`` unchanged.

    Returns
    -------
    (V, 3) float64, s R V + t (s = 1 unless "similarity").
    """
    if kind not in ALIGNMENTS:
        raise ValueError(f"unknown alignment {kind!r}; choose one of {ALIGNMENTS}")
    if kind == "none":
        return V
    P, Q = V[markers[:, 0]], target_V[markers[:, 1]]
    p0, q0 = P.mean(axis=0), Q.mean(axis=0)
    R = best_rotation(P, Q)
    spread = float(np.sum((P - p0) ** 2))
    s = 1.0
    if kind == "similarity" and spread > 0:
        s = float(np.sum((Q - q0) * ((P - p0) @ R.T)) / spread)
    return s * (V - p0) @ R.T + q0


def fit_source_to_target(
    source: Mesh,
    target: Mesh,
    markers: np.ndarray,
    *,
    w_smooth: float = W_SMOOTH,
    w_identity: float = W_IDENTITY,
    w_closest: tuple[float, ...] | list[float] = W_CLOSEST,
    align: str = ALIGN,
    candidates: int = CANDIDATES,
    release: int = RELEASE,
    records: list[dict[str, Any]] | None = None,
    w_smooth_released: float | None = W_SMOOTH_RELEASED,
) -> np.ndarray:
    """Deform the source reference onto the target (Sumner & Popović 2004, §5).

    Minimizes w_S·E_S + w_I·E_I + w_C·E_C (§5 Eq. 11–14) over the deformed source
    vertices and the 4th vertex of every source triangle, with the marker vertices pinned
    to their target vertices (hard constraints: eliminated from the unknowns). Each entry
    of ``w_closest`` is one step: closest compatible target points c_i are found for the
    current fit, then one sparse linear least-squares solve. The last ``release`` steps
    are solved with the markers released: their vertices become unknowns under E_C like
    the others, so a marker placed slightly inconsistently on the two meshes no longer
    pinches the fit around it.

    Parameters
    ----------
    source : Mesh
        Source reference (no degenerate triangles).
    target : Mesh
        Target reference.
    markers : (M, 2) int
        (source vertex, target vertex) pairs, M ≥ 3, 0-based.
    w_smooth : float
        w_S, weight of E_S = Σ over edge-adjacent face pairs ||T_f − T_g||²_F.
    w_identity : float
        w_I, weight of E_I = Σ_f ||T_f − I||²_F.
    w_closest : sequence of float
        w_C per step (E_C = Σ_i ||ṽ_i − c_i||² / L², L = target bbox diagonal).
        A 0 step uses the markers alone.
    align : {"rigid", "similarity", "none"}
        First move the source by the rigid motion (or similarity) that best maps its
        markers onto the target's (``align_to_markers``), and measure E_S and E_I from
        that pose: E_I penalizes any rotation, so without this the fit fails when the two
        meshes are not modelled in the same orientation.
    candidates : int
        Nearest target triangles examined per closest-point query.
    release : int
        How many of the last steps are solved without the marker constraints (0: markers
        pinned throughout, as published). Must leave at least one pinned step.
    w_smooth_released : float or None
        w_S of the released steps (``W_SMOOTH_RELEASED``: a smoothness prior for the
        final fit); None: ``w_smooth``.
    records : list, optional
        If given, one dict per step is appended: ``w_closest``, ``seconds``,
        ``distance`` (mean distance to the target / L) and ``vertices`` ((V, 3) fit).

    Returns
    -------
    (V, 3) float64
        The fitted source vertices, in the target's units.

    Raises
    ------
    MarkerError
        Markers malformed or out of range.
    DegenerateFaceError
        A source triangle has zero area.
    ValueError
        ``release`` is negative or not smaller than the number of steps.
    """
    markers = require_markers(markers, source, target)
    _check_schedule(w_closest, release)
    F = source.faces
    V0 = align_to_markers(source.vertices, markers, target.vertices, align)
    scale = bbox_diagonal(target.vertices) or 1.0
    nv = len(V0)
    # Work in units of the target diagonal: E_S and E_I are scale-free, E_C then is too.
    K, rhs = _smooth_identity(V0 / scale, F, w_smooth, w_identity, source.name)
    pinned, x_pinned = markers[:, 0], target.vertices[markers[:, 1]] / scale
    systems = [_FitSystem(K, rhs, pinned, x_pinned), None]  # pinned, released (on demand)
    surface = TargetSurface(
        Mesh(target.vertices / scale, target.faces, target.name), candidates=candidates
    )
    fourth = V0[F[:, 0]] + frames(V0, F)[:, :, 2]  # v4 = v1 + n / sqrt(|n|), seed §4
    x = np.vstack([V0, fourth]) / scale
    for step, w_c in enumerate(w_closest):
        start = time.perf_counter()
        released = step >= len(w_closest) - release
        if released and systems[1] is None:  # markers become unknowns under E_C
            K_r, rhs_r = K, rhs
            if w_smooth_released is not None and w_smooth_released != w_smooth:
                K_r, rhs_r = _smooth_identity(
                    V0 / scale, F, w_smooth_released, w_identity, source.name
                )
            systems[1] = _FitSystem(K_r, rhs_r, pinned[:0], x_pinned[:0])
        system = systems[1] if released else systems[0]
        assert system is not None  # the released system is built on the first released step
        closest = weight = None
        if w_c > 0:
            # Closest compatible target points c_i for the current fit (E_C, Eq. 13).
            closest, found = surface.closest(x[:nv], vertex_normals(x[:nv], F))
            weight = np.where(found, w_c, 0.0)
        x = system.solve(weight, closest)  # normal equations of Eq. 14
        if records is not None:
            records.append(_record(x[:nv], F, surface, scale, w_c, released, start))
    return x[:nv] * scale


def _check_schedule(w_closest: tuple[float, ...] | list[float], release: int) -> None:
    """``ValueError`` unless ``release`` leaves a pinned step and released steps use E_C."""
    if not 0 <= release < len(w_closest):
        raise ValueError(
            f"release must be in 0..{len(w_closest) - 1} (steps in w_closest: "
            f"{len(w_closest)}), got {release}"
        )
    if release and min(w_closest[len(w_closest) - release :]) <= 0:
        raise ValueError(
            "the steps with released markers need w_closest > 0 (nothing else places the "
            f"source), got {list(w_closest[len(w_closest) - release :])}"
        )


def _smooth_identity(
    V0: np.ndarray, F: np.ndarray, w_smooth: float, w_identity: float, name: str
) -> tuple[sp.csc_matrix, np.ndarray]:
    """The normal equations of w_S·E_S + w_I·E_I (§5 Eq. 11–12) over vertices + 4th vertices.

    Returns
    -------
    K : (n, n) sparse, w_S SᵀS + w_I AᵀA, A: x -> T_f(x) (Sumner & Popović Eq. 4)
    rhs : (n, 3) float64, w_I Aᵀ I (the rows T_f = I)
    """
    A = gradient_operator(V0, F, name)  # x -> T_f(x), Sumner & Popović Eq. 4
    adjacency = face_adjacency(F)
    rows = (3 * adjacency[:, :, None] + np.arange(3)).reshape(len(adjacency), 2, 3)
    S = A[rows[:, 0].ravel()] - A[rows[:, 1].ravel()]  # T_f − T_g  (E_S, Eq. 11)
    identity_rows = np.tile(np.eye(3), (len(F), 1))  # T_f = I rows  (E_I, Eq. 12)
    K = (w_smooth * (S.T @ S) + w_identity * (A.T @ A)).tocsc()
    return K, w_identity * (A.T @ identity_rows)


def _record(
    points: np.ndarray,
    F: np.ndarray,
    surface: TargetSurface,
    scale: float,
    w_c: float,
    released: bool,
    start: float,
) -> dict[str, Any]:
    """What ``fit_source_to_target(records=...)`` keeps of one step (units: the target's)."""
    c, found = surface.closest(points, vertex_normals(points, F))
    return {
        "w_closest": float(w_c),
        "markers": "released" if released else "pinned",
        "seconds": time.perf_counter() - start,
        "distance": float(np.linalg.norm(points - c, axis=1)[found].mean()),
        "vertices": points * scale,
    }


class _FitSystem:
    """One fitting step's normal equations with some unknowns held (pinned) at given values.

    ``K = w_S SᵀS + w_I AᵀA`` over all unknowns (vertices, then 4th vertices); the held
    unknowns are eliminated: K_ff x_f = b_f − K_fp x_p, plus the E_C diagonal on free
    surface vertices.
    """

    def __init__(
        self, K: sp.csc_matrix, rhs: np.ndarray, pinned: np.ndarray, x_pinned: np.ndarray
    ) -> None:
        self.pinned, self.x_pinned = pinned, x_pinned  # (P,) unknown indices, (P, 3) values
        free = np.ones(K.shape[0], dtype=bool)
        free[pinned] = False
        self.free = free
        K = K.tocsr()
        self.K_ff = K[free][:, free].tocsc()
        self.rhs = rhs[free]
        if pinned.size:
            self.rhs = self.rhs - K[free][:, pinned] @ x_pinned

    def solve(self, weight: np.ndarray | None, closest: np.ndarray | None) -> np.ndarray:
        """All unknowns (n, 3) for E_C weights (V,) and closest points (V, 3), or none."""
        import scipy.sparse as sp

        K, rhs = self.K_ff, self.rhs
        if weight is not None and closest is not None:
            surface = self.free[: len(weight)]  # free unknowns that are surface vertices
            diagonal = np.zeros(len(rhs))
            diagonal[: int(surface.sum())] = weight[surface]
            K = K + sp.diags(diagonal, format="csc")
            rhs = rhs.copy()
            rhs[: int(surface.sum())] += weight[surface, None] * closest[surface]
        x = np.empty((len(self.free), 3))
        x[self.free] = factorize(K)(rhs)
        x[self.pinned] = self.x_pinned
        return x


def fit_weights(weights: dict[str, float] | None) -> tuple[float, float]:
    """(w_smooth, w_identity) from a node's ``weights`` parameter {smooth, identity}."""
    weights = dict(weights or {})
    unknown = set(weights) - {"smooth", "identity", "smooth_released"}
    if unknown:
        raise ValueError(
            f"unknown weights {sorted(unknown)}: expected 'smooth', 'identity' "
            "and 'smooth_released'"
        )
    return float(weights.get("smooth", W_SMOOTH)), float(weights.get("identity", W_IDENTITY))
