"""Marker-driven triangle correspondence (Sumner & Popović 2004, §5).

Two meshes of different connectivity (a cat and a lion) need a list of triangle pairs
before deformation transfer can run. Sumner & Popović build it in two steps:

1. **Fit** (``fit_source_to_target``): deform the source reference towards the target,
   keeping user markers pinned to their target vertices, by minimizing

       w_S·E_S + w_I·E_I + w_C·E_C                                     (§5, Eq. 11–14)

   over the deformed source vertices and one extra "4th" vertex per triangle, where
   T_f = Ṽ_f V_f^−1 is the (affine part of the) deformation of triangle f,
   E_S = Σ_{f~g adjacent} ||T_f − T_g||²_F (smoothness), E_I = Σ_f ||T_f − I||²_F
   (identity) and E_C = Σ_i ||ṽ_i − c_i||² (closeness), c_i the closest *compatible*
   point of the target surface (normals within 90°). E_C is first off, then its weight
   grows over a few steps, each a sparse linear least-squares solve with c_i fixed. The
   last steps release the markers (``RELEASE``): hand-placed markers are not exactly
   consistent between the meshes, and one pinned to the end distorts the fit around it.
2. **Pair** (``triangle_correspondence``): triangles of the fitted source and of the
   target whose centroids are close and whose normals are compatible.

Closeness distances are measured in units of the target's bounding-box diagonal, so the
published weights (tuned on meshes whose diagonal is about 1) mean the same on any mesh.
"""

from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import scipy.sparse as sp
import yaml
from scipy.spatial import cKDTree

from ebdt.nodes.geometry import (
    bbox_diagonal,
    best_rotation,
    edge_lengths,
    face_adjacency,
    face_areas,
    face_normals,
    frames,
    vertex_faces,
)
from ebdt.nodes.transfer import factorize, gradient_operator
from ebdt.nodes.types import Correspondence, Mesh
from ebdt.runner.node import node
from ebdt.runner.types import InputFile

MIN_MARKERS = 3
"""Fewest marker pairs accepted: fewer cannot fix a rotation of the source."""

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

ALIGNMENTS = ("rigid", "similarity", "none")
ALIGN = "rigid"
"""Default pre-alignment of the source to the markers: a rotation and a translation (E_I
penalizes rotations; a scale would make E_I favour the target's size, which fits Sumner's
cat → lion worse: mean 0.0072 against 0.0067)."""

CANDIDATES = 12
"""Target triangles (nearest centroids) examined per closest-point query."""

THRESHOLD = 1.5
"""Default triangle-pairing radius, in mean edge lengths of the target. On cat → lion
with the default fit (markers released for the last two steps), mean / max error
0.0060 / 0.058 at 0.5, 0.0058 / 0.051 at 0.75, 0.0063 / 0.050 at 1, 0.0070 / 0.047 at
1.5 (470k pairs), 0.0070 / 0.048 at 2 (960k pairs). A wider radius averages the source
gradients over more triangles, which lowers the max (strongly deformed folds) and raises
the mean; 1.5 is the widest before the mean grows further. With the transfer system
weighting each target face by its area instead of its pair count (proposed for
``ebdt.nodes.transfer``; ``bench/cat_lion.py --area-weighted 1.5``) the same pairs give
0.0057 / 0.044."""


class MarkerError(ValueError):
    """A marker file is malformed or does not fit the meshes; the message names file:line."""


# --------------------------------------------------------------------------- marker files


def read_markers(
    path: str | Path,
    source_vertex_count: int | None = None,
    target_vertex_count: int | None = None,
    index_base: int = 0,
) -> np.ndarray:
    """Read marker pairs (source vertex, target vertex) from a file.

    Formats (chosen by suffix):

    - plain text (any suffix but the ones below): one ``source target`` pair per line,
      separated by blanks or a comma; ``#`` starts a comment; blank lines are skipped;
    - ``.yaml`` / ``.yml`` / ``.json``: a list of ``[source, target]`` pairs or of
      ``{source: s, target: t}`` mappings, optionally under a top-level ``markers:`` key.

    Parameters
    ----------
    path : str or Path
        The marker file.
    source_vertex_count, target_vertex_count : int, optional
        Vertex counts of the meshes the markers index; when given, every index is checked
        against them (markers written for another mesh are caught here).
    index_base : int
        0 if the file's indices are 0-based, 1 if 1-based (OBJ style).

    Returns
    -------
    (M, 2) int64
        0-based (source vertex, target vertex) rows, in file order.

    Raises
    ------
    MarkerError
        Naming ``file:line``: unparsable line, index out of range, a source or target
        vertex used twice, or fewer than 3 markers.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise MarkerError(f"{path}: cannot read marker file ({error.strerror})") from None
    if path.suffix.lower() in (".yaml", ".yml", ".json"):
        rows = _parse_structured(text, path)
    else:
        rows = _parse_text(text, path)
    return _check_markers(rows, path, source_vertex_count, target_vertex_count, index_base)


_INTEGER = re.compile(r"[+-]?\d+")


def _parse_text(text: str, path: Path) -> list[tuple[int, int, int]]:
    """(source, target, line) per marker line of a plain-text marker file."""
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        content = line.split("#", 1)[0].strip()
        if not content:
            continue
        fields = [f for f in re.split(r"[\s,]+", content) if f]
        if len(fields) != 2 or not all(_INTEGER.fullmatch(f) for f in fields):
            raise MarkerError(
                f"{path}:{number}: expected 'source_vertex target_vertex' (two integers), "
                f"got {content!r}"
            )
        rows.append((int(fields[0]), int(fields[1]), number))
    return rows


def _parse_structured(text: str, path: Path) -> list[tuple[int, int, int]]:
    """(source, target, line) per marker of a YAML / JSON marker file."""
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        problem = getattr(error, "problem", None) or error
        raise MarkerError(f"{where}: not valid YAML/JSON ({problem})") from None
    if root is None:
        return []
    if isinstance(root, yaml.MappingNode):
        entries = {k.value: v for k, v in root.value if isinstance(k, yaml.ScalarNode)}
        if "markers" not in entries:
            raise MarkerError(f"{path}:{root.start_mark.line + 1}: expected a list of markers")
        root = entries["markers"]
    if not isinstance(root, yaml.SequenceNode):
        raise MarkerError(f"{path}:{root.start_mark.line + 1}: expected a list of markers")
    rows = []
    for item in root.value:
        line = item.start_mark.line + 1
        if isinstance(item, yaml.SequenceNode) and len(item.value) == 2:
            pair = item.value
        elif isinstance(item, yaml.MappingNode):
            entries = {k.value: v for k, v in item.value if isinstance(k, yaml.ScalarNode)}
            if set(entries) != {"source", "target"}:
                raise MarkerError(
                    f"{path}:{line}: a marker mapping needs exactly 'source' and 'target', "
                    f"got {sorted(entries)}"
                )
            pair = [entries["source"], entries["target"]]
        else:
            raise MarkerError(
                f"{path}:{line}: expected [source, target] or {{source: s, target: t}}"
            )
        values = [v.value if isinstance(v, yaml.ScalarNode) else None for v in pair]
        if not all(isinstance(v, str) and _INTEGER.fullmatch(v.strip()) for v in values):
            raise MarkerError(f"{path}:{line}: marker vertices must be integers, got {values}")
        rows.append((int(values[0]), int(values[1]), line))
    return rows


def _check_markers(
    rows: list[tuple[int, int, int]],
    path: Path,
    source_vertex_count: int | None,
    target_vertex_count: int | None,
    index_base: int,
) -> np.ndarray:
    """Validate parsed markers (range, duplicates, count); (M, 2) int64 0-based."""
    first_use: dict[tuple[str, int], int] = {}
    for source, target, line in rows:
        for side, index, count in (
            ("source", source, source_vertex_count),
            ("target", target, target_vertex_count),
        ):
            zero_based = index - index_base
            if zero_based < 0 or (count is not None and zero_based >= count):
                limit = f"{index_base}..{count - 1 + index_base}" if count is not None else ""
                mesh = (
                    f"the {side} mesh has {count} vertices, {index_base}-based indices: "
                    f"valid {limit}; markers for another mesh?"
                    if count is not None
                    else f"indices are {index_base}-based"
                )
                raise MarkerError(f"{path}:{line}: {side} vertex {index} out of range ({mesh})")
            if (side, index) in first_use:
                raise MarkerError(
                    f"{path}:{line}: {side} vertex {index} is already a marker "
                    f"on line {first_use[side, index]}"
                )
            first_use[side, index] = line
    if len(rows) < MIN_MARKERS:
        raise MarkerError(
            f"{path}: {len(rows)} marker(s), need at least {MIN_MARKERS} to place the source"
        )
    return np.array([(s, t) for s, t, _ in rows], dtype=np.int64).reshape(-1, 2) - index_base


def _require_markers(markers: np.ndarray, source: Mesh, target: Mesh) -> np.ndarray:
    """Check an in-memory (M, 2) marker array against the meshes; return it as int64."""
    markers = np.asarray(markers)
    if markers.ndim != 2 or markers.shape[1] != 2 or len(markers) < MIN_MARKERS:
        raise MarkerError(
            f"markers must be an (M, 2) array with M ≥ {MIN_MARKERS}, got {markers.shape}"
        )
    markers = markers.astype(np.int64)
    for column, mesh in ((0, source), (1, target)):
        side = ("source", "target")[column]
        bad = np.flatnonzero((markers[:, column] < 0) | (markers[:, column] >= len(mesh.vertices)))
        if bad.size:
            raise MarkerError(
                f"marker {bad[0]}: {side} vertex {markers[bad[0], column]} out of range "
                f"({mesh.name or side} has {len(mesh.vertices)} vertices)"
            )
        values, counts = np.unique(markers[:, column], return_counts=True)
        if (counts > 1).any():
            raise MarkerError(f"{side} vertex {values[counts > 1][0]} is used by two markers")
    return markers


# --------------------------------------------------------------------------- closest points


def closest_points_on_triangles(P: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """Closest point of triangle (A, B, C) to P, batched over any leading axes.

    Parameters
    ----------
    P, A, B, C : (..., 3) float64
        Query points and triangle corners (same units).

    Returns
    -------
    (..., 3) float64
        The closest points (on the triangle, edges and corners included), by the Voronoi
        regions of the triangle's corners, edges and interior.
    """
    ab, ac, ap = B - A, C - A, P - A
    bp, cp = P - B, P - C

    def dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.einsum("...k,...k->...", x, y)

    d1, d2 = dot(ab, ap), dot(ac, ap)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2

    def ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
        return np.divide(num, den, out=np.zeros_like(num), where=np.abs(den) > 0)[..., None]

    total = va + vb + vc
    result = A + ab * ratio(vb, total) + ac * ratio(vc, total)  # interior
    # Overwrite by region, lowest priority first, so that corners win over edges.
    region_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    result = np.where(
        region_bc[..., None], B + (C - B) * ratio(d4 - d3, (d4 - d3) + (d5 - d6)), result
    )
    region_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    result = np.where(region_ac[..., None], A + ac * ratio(d2, d2 - d6), result)
    region_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    result = np.where(region_ab[..., None], A + ab * ratio(d1, d1 - d3), result)
    result = np.where(((d6 >= 0) & (d5 <= d6))[..., None], C, result)
    result = np.where(((d3 >= 0) & (d4 <= d3))[..., None], B, result)
    result = np.where(((d1 <= 0) & (d2 <= 0))[..., None], A, result)
    return result


class TargetSurface:
    """Closest compatible points on a fixed target mesh (KD-tree over face centroids).

    Parameters
    ----------
    target : Mesh
    candidates : int
        How many nearest triangles (by centroid) are examined per query; the exact closest
        point is computed on each.
    """

    def __init__(self, target: Mesh, candidates: int = CANDIDATES) -> None:
        self.corners = target.vertices[target.faces]  # (F, 3 corners, 3)
        self.normals = face_normals(target.vertices, target.faces)
        self.tree = cKDTree(self.corners.mean(axis=1))
        self.candidates = min(candidates, len(target.faces))

    def closest(self, points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest target point of each point among triangles with a compatible normal.

        Parameters
        ----------
        points : (N, 3) float64
        normals : (N, 3) float64
            Unit normals at the points; a triangle is compatible when its normal makes an
            angle below 90° with it (§5).

        Returns
        -------
        closest : (N, 3) float64
            Closest compatible points (undefined where ``found`` is False).
        found : (N,) bool
            False where none of the candidate triangles is compatible.
        """
        _, faces = self.tree.query(points, k=self.candidates)
        faces = faces.reshape(len(points), -1)  # (N, k)
        corners = self.corners[faces]  # (N, k, 3, 3)
        Q = closest_points_on_triangles(
            points[:, None, :], corners[..., 0, :], corners[..., 1, :], corners[..., 2, :]
        )
        distance = np.linalg.norm(Q - points[:, None, :], axis=-1)
        compatible = np.einsum("nkd,nd->nk", self.normals[faces], normals) > 0  # < 90°
        distance = np.where(compatible, distance, np.inf)
        best = distance.argmin(axis=1)
        rows = np.arange(len(points))
        return Q[rows, best], np.isfinite(distance[rows, best])


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals, (V, 3) float64 (zero for isolated vertices)."""
    N = vertex_faces(F, len(V)) @ (face_normals(V, F) * face_areas(V, F)[:, None])
    length = np.linalg.norm(N, axis=1, keepdims=True)
    return np.divide(N, length, out=np.zeros_like(N), where=length > 0)


# --------------------------------------------------------------------------- the fit (§5)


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
    markers = _require_markers(markers, source, target)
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
    F = source.faces
    V0 = align_to_markers(source.vertices, markers, target.vertices, align)
    scale = bbox_diagonal(target.vertices) or 1.0
    nv, nf = len(V0), len(F)

    # Work in units of the target diagonal: E_S and E_I are scale-free, E_C then is too.
    A = gradient_operator(V0 / scale, F, source.name)  # x -> T_f(x), Sumner & Popović Eq. 4
    adjacency = face_adjacency(F)
    rows = (3 * adjacency[:, :, None] + np.arange(3)).reshape(len(adjacency), 2, 3)
    S = A[rows[:, 0].ravel()] - A[rows[:, 1].ravel()]  # T_f − T_g  (E_S, Eq. 11)
    identity_rhs = np.tile(np.eye(3), (nf, 1))  # T_f = I rows  (E_I, Eq. 12)

    smooth_identity = (w_smooth * (S.T @ S) + w_identity * (A.T @ A)).tocsc()
    identity_rhs = w_identity * (A.T @ identity_rhs)  # (n, 3)
    pinned = markers[:, 0]
    x_pinned = target.vertices[markers[:, 1]] / scale
    pinned_system = _FitSystem(smooth_identity, identity_rhs, pinned, x_pinned)
    released_system = None
    surface = TargetSurface(
        Mesh(target.vertices / scale, target.faces, target.name), candidates=candidates
    )

    fourth = V0[F[:, 0]] + frames(V0, F)[:, :, 2]  # v4 = v1 + n / sqrt(|n|), seed §4
    x = np.vstack([V0, fourth]) / scale
    for step, w_c in enumerate(w_closest):
        start = time.perf_counter()
        system = pinned_system
        if step >= len(w_closest) - release:
            if released_system is None:  # markers become unknowns under E_C
                released_system = _FitSystem(
                    smooth_identity, identity_rhs, pinned[:0], x_pinned[:0]
                )
            system = released_system
        closest = weight = None
        if w_c > 0:
            # Closest compatible target points c_i for the current fit (E_C, Eq. 13).
            points = x[:nv]
            closest, found = surface.closest(points, vertex_normals(points, F))
            weight = np.where(found, w_c, 0.0)
        x = system.solve(weight, closest)  # normal equations of Eq. 14
        if records is not None:
            points = x[:nv]
            c, found = surface.closest(points, vertex_normals(points, F))
            records.append(
                {
                    "w_closest": float(w_c),
                    "markers": "pinned" if system.pinned.size else "released",
                    "seconds": time.perf_counter() - start,
                    "distance": float(np.linalg.norm(points - c, axis=1)[found].mean()),
                    "vertices": points * scale,
                }
            )
    return x[:nv] * scale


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


# --------------------------------------------------------------------------- pairing (§5)


def triangle_correspondence(fitted: Mesh, target: Mesh, threshold: float = THRESHOLD) -> np.ndarray:
    """Pair triangles of a fitted source and a target (Sumner & Popović 2004, §5).

    Two triangles are compatible when their normals make an angle below 90°. Pairs are
    (a) every compatible pair whose centroids lie within ``threshold`` mean target edge
    lengths, (b) each source triangle with its closest compatible target triangle and
    (c) each target triangle with its closest compatible source triangle (so every
    triangle of either mesh is paired), deduplicated.

    Parameters
    ----------
    fitted : Mesh
        The source deformed onto the target (``fit_source_to_target``), source faces.
    target : Mesh
    threshold : float
        Pairing radius in mean edge lengths of the target (≥ 0).

    Returns
    -------
    (K, 2) int64
        Rows (source face, target face), sorted.
    """
    if threshold < 0:
        raise ValueError(f"threshold must be ≥ 0 (mean target edge lengths), got {threshold}")
    source_c = fitted.vertices[fitted.faces].mean(axis=1)
    target_c = target.vertices[target.faces].mean(axis=1)
    source_n = face_normals(fitted.vertices, fitted.faces)
    target_n = face_normals(target.vertices, target.faces)
    radius = threshold * float(edge_lengths(target.vertices, target.faces).mean())
    source_tree, target_tree = cKDTree(source_c), cKDTree(target_c)

    pairs = [np.zeros((0, 2), dtype=np.int64)]
    if radius > 0:
        near = source_tree.sparse_distance_matrix(target_tree, radius, output_type="ndarray")
        st = np.column_stack([near["i"], near["j"]]).astype(np.int64)
        pairs.append(st[np.einsum("kd,kd->k", source_n[st[:, 0]], target_n[st[:, 1]]) > 0])
    pairs.append(_closest_compatible(source_c, source_n, target_tree, target_n))
    pairs.append(_closest_compatible(target_c, target_n, source_tree, source_n)[:, ::-1])
    return np.unique(np.vstack(pairs), axis=0)


def _closest_compatible(
    centroids: np.ndarray, normals: np.ndarray, tree: cKDTree, tree_normals: np.ndarray
) -> np.ndarray:
    """(i, j) for each query triangle i and its closest compatible triangle j in ``tree``.

    The search widens (8, 64, ... nearest) until a compatible triangle is found; query
    triangles with no compatible triangle at all are left out.
    """
    count = tree.n
    query = np.arange(len(centroids))
    found = [np.zeros((0, 2), dtype=np.int64)]
    k = 8
    while query.size:
        k = min(k, count)
        _, nearest = tree.query(centroids[query], k=k)
        nearest = nearest.reshape(len(query), -1)
        ok = np.einsum("nkd,nd->nk", tree_normals[nearest], normals[query]) > 0
        hit = ok.any(axis=1)
        first = ok.argmax(axis=1)
        found.append(np.column_stack([query[hit], nearest[hit, first[hit]]]))
        query = query[~hit]
        if k == count:
            break
        k *= 8
    return np.vstack(found).astype(np.int64)


# --------------------------------------------------------------------------- nodes


def _weights(weights: dict[str, float] | None) -> tuple[float, float]:
    """(w_smooth, w_identity) from a node's ``weights`` parameter."""
    weights = dict(weights or {})
    unknown = set(weights) - {"smooth", "identity"}
    if unknown:
        raise ValueError(f"unknown weights {sorted(unknown)}: expected 'smooth' and 'identity'")
    return float(weights.get("smooth", W_SMOOTH)), float(weights.get("identity", W_IDENTITY))


@node(
    "correspondence.markers", version=2, outputs={"correspondence": Correspondence, "fitted": Mesh}
)
def correspondence_markers(
    source: Mesh,
    target: Mesh,
    *,
    markers: Annotated[InputFile, "marker file: 'source target' vertex pairs per line"],
    index_base: Annotated[int, "0 if the marker file's indices are 0-based, 1 if 1-based"] = 0,
    weights: Annotated[
        dict[str, float] | None, "{smooth: w_S, identity: w_I}; default {smooth: 1, identity: 3}"
    ] = None,
    schedule: Annotated[
        list[float] | None, "w_C per fitting step; default [0, 1, 20, 300, 5000, 5000]"
    ] = None,
    threshold: Annotated[float, "triangle pairing radius, in mean target edge lengths"] = THRESHOLD,
    align: Annotated[
        str, "pre-align the source to the markers: 'rigid', 'similarity' or 'none'"
    ] = ALIGN,
) -> dict[str, Any]:
    """Triangle correspondence from markers: fit the source onto the target, then pair.

    Sumner & Popović 2004 §5: the source reference is deformed towards the target with the
    markers pinned (released for the last ``RELEASE`` steps; ``fit_source_to_target``),
    then triangles with close centroids and compatible normals are paired both ways
    (``triangle_correspondence``).
    """
    pairs_in = read_markers(markers, len(source.vertices), len(target.vertices), index_base)
    w_smooth, w_identity = _weights(weights)
    start = time.perf_counter()
    fitted_V = fit_source_to_target(
        source,
        target,
        pairs_in,
        w_smooth=w_smooth,
        w_identity=w_identity,
        w_closest=W_CLOSEST if schedule is None else tuple(schedule),
        align=align,
    )
    fitted = Mesh(fitted_V, source.faces, f"{source.name} fitted to {target.name}")
    pairs = triangle_correspondence(fitted, target, threshold)
    return {
        "correspondence": Correspondence(
            pairs,
            "correspondence.markers",
            _info(fitted, target, pairs, pairs_in, time.perf_counter() - start),
        ),
        "fitted": fitted,
    }


@node(
    "correspondence.trimesh_nricp",
    version=2,
    outputs={"correspondence": Correspondence, "fitted": Mesh},
)
def correspondence_trimesh_nricp(
    source: Mesh,
    target: Mesh,
    *,
    markers: Annotated[InputFile, "marker file: 'source target' vertex pairs per line"],
    index_base: Annotated[int, "0 if the marker file's indices are 0-based, 1 if 1-based"] = 0,
    weights: Annotated[
        dict[str, float] | None, "{smooth: w_S, identity: w_I}; default trimesh's (1, 0.001)"
    ] = None,
    schedule: Annotated[
        list[float] | None, "w_C per step; default trimesh's [1, 1, 10, 100]"
    ] = None,
    threshold: Annotated[float, "triangle pairing radius, in mean target edge lengths"] = THRESHOLD,
) -> dict[str, Any]:
    """Baseline: the same correspondence, fitted by ``trimesh.registration.nricp_sumner``.

    The markers are trimesh's landmarks (a soft term, weight 1000, not hard constraints);
    the pairing is ``triangle_correspondence``, as in ``correspondence.markers``.
    """
    pairs_in = read_markers(markers, len(source.vertices), len(target.vertices), index_base)
    start = time.perf_counter()
    fitted_V = fit_with_trimesh(
        source,
        target,
        pairs_in,
        w_smooth=_weights(weights)[0] if weights else 1.0,
        w_identity=_weights(weights)[1] if weights else 0.001,
        w_closest=None if schedule is None else tuple(schedule),
    )
    fitted = Mesh(fitted_V, source.faces, f"{source.name} fitted to {target.name} (trimesh)")
    pairs = triangle_correspondence(fitted, target, threshold)
    return {
        "correspondence": Correspondence(
            pairs,
            "correspondence.trimesh_nricp",
            _info(fitted, target, pairs, pairs_in, time.perf_counter() - start),
        ),
        "fitted": fitted,
    }


def fit_with_trimesh(
    source: Mesh,
    target: Mesh,
    markers: np.ndarray,
    *,
    w_smooth: float = 1.0,
    w_identity: float = 0.001,
    w_closest: tuple[float, ...] | None = None,
) -> np.ndarray:
    """Fit the source onto the target with ``trimesh.registration.nricp_sumner``.

    Parameters
    ----------
    source, target : Mesh
    markers : (M, 2) int
        Landmarks: (source vertex, target vertex), 0-based.
    w_smooth, w_identity : float
        trimesh's ws and wi.
    w_closest : sequence of float, optional
        trimesh's wc per step; ``None`` keeps trimesh's [1, 1, 10, 100].

    Returns
    -------
    (V, 3) float64 fitted source vertices.
    """
    import trimesh
    from trimesh.registration import nricp_sumner

    markers = _require_markers(markers, source, target)
    schedule = (1.0, 1.0, 10.0, 100.0) if w_closest is None else w_closest
    steps = [[w_c, w_identity, w_smooth, 1000.0, 0.0] for w_c in schedule]
    return np.asarray(
        nricp_sumner(
            trimesh.Trimesh(source.vertices, source.faces, process=False),
            trimesh.Trimesh(target.vertices, target.faces, process=False),
            source_landmarks=markers[:, 0],
            target_positions=target.vertices[markers[:, 1]],
            steps=steps,
        ),
        dtype=np.float64,
    )


def _info(
    fitted: Mesh, target: Mesh, pairs: np.ndarray, markers: np.ndarray, seconds: float
) -> dict[str, Any]:
    """What a correspondence node reports: sizes, coverage, fit distance, timing."""
    surface = TargetSurface(target)
    c, found = surface.closest(fitted.vertices, vertex_normals(fitted.vertices, fitted.faces))
    distance = np.linalg.norm(fitted.vertices - c, axis=1)[found]
    scale = bbox_diagonal(target.vertices) or 1.0
    return {
        "pairs": len(pairs),
        "markers": len(markers),
        "source_faces_paired": float(np.unique(pairs[:, 0]).size / len(fitted.faces)),
        "target_faces_paired": float(np.unique(pairs[:, 1]).size / len(target.faces)),
        "fit_distance_mean": float(distance.mean() / scale) if distance.size else float("nan"),
        "fit_distance_max": float(distance.max() / scale) if distance.size else float("nan"),
        "seconds": seconds,
    }
