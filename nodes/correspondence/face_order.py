"""Face matching up to face order: the same mesh written with its faces in another order.

A DCC may write a mesh's polygons in its own order (Blender's OBJ exporter groups them by
material) and start a polygon at another corner. Such a target has the source's vertices
and the source's faces, as cyclic sequences of corners. ``match_faces`` finds which target
triangle is which source triangle, vectorized: each face is rotated to start at its
smallest vertex (a canonical rotation; a reversed face stays different, its normal flips),
then equal rows are paired through one sort (``np.unique`` over rows).

A polygon (quad, n-gon) that starts at another corner triangulates differently (its fan
runs from another corner). Where both meshes keep their polygons (``Surface``), polygons
are matched as cyclic sequences; within a matched polygon, triangles equal on both sides
pair exactly, and the others pair in fan order (the same polygon, another diagonal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ebdt.nodes.geometry import canonical_rotation
from ebdt.nodes.types import Mesh, Surface


@dataclass(frozen=True)
class FaceMatch:
    """The target face of every source face.

    Attributes
    ----------
    target_of : (F,) int64, source triangle i is target triangle ``target_of[i]`` (a
        permutation of 0..F-1), or None when some source face has no match
    unmatched : the first source triangle without a match (-1 when all match)
    reversed : whether that triangle is in the target with the opposite orientation
    refanned : how many matched polygons start at another corner with another fan
        (their triangles pair within the polygon; 0 when every triangle is the source's)
    polygon : the first unmatched source polygon (-1 when none, or no ``Surface``)
    """

    target_of: np.ndarray | None
    unmatched: int = -1
    reversed: bool = False
    refanned: int = 0
    polygon: int = -1


def match_rows(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pair equal rows of ``source`` (S, k) and ``target`` (T, k) int, each row used once.

    Returns
    -------
    source_rows, target_rows : (M,) int64, source row ``source_rows[j]`` equals target row
        ``target_rows[j]`` (repeated rows pair in order of appearance)
    source_matched : (S,) bool, which source rows found a partner
    """
    S = len(source)
    both = np.concatenate([source, target]).astype(np.int64, copy=False)
    if len(both) == 0:
        empty = np.empty(0, np.int64)
        return empty, empty, np.zeros(S, bool)
    ids = row_keys(both)
    source_order = np.argsort(ids[:S], kind="stable")
    target_order = np.argsort(ids[S:], kind="stable")
    if np.array_equal(ids[:S][source_order], ids[S:][target_order]):  # the same rows
        return source_order, target_order, np.ones(S, bool)
    most = len(both) + 1  # more than any occurrence count
    source_keys = _occurrence_keys(ids[:S], source_order, most)
    target_keys = _occurrence_keys(ids[S:], target_order, most)
    _, source_rows, target_rows = np.intersect1d(
        source_keys, target_keys, assume_unique=True, return_indices=True
    )
    matched = np.zeros(S, bool)
    matched[source_rows] = True
    return source_rows.astype(np.int64), target_rows.astype(np.int64), matched


def row_keys(rows: np.ndarray) -> np.ndarray:
    """(n,) int64 key of each row of ``rows`` (n, k) non-negative int: equal rows, equal
    keys, and a key below 2**62 / (n + 1) (room for an occurrence count).

    The rows as numbers in base max + 1 when they fit; otherwise one column at a time:
    the ids so far times the column's range plus the column, made dense again by a 1-D
    sort (``np.unique`` over int64, far faster than over rows)."""
    base, k = int(rows.max()) + 1, rows.shape[1]
    if base**k * (len(rows) + 1) < 2**62:
        return rows @ (base ** np.arange(k - 1, -1, -1, dtype=np.int64))
    ids = np.zeros(len(rows), np.int64)
    for column in rows.T:
        combined = ids * (int(column.max()) + 1) + column  # ids < n: no overflow
        _, ids = np.unique(combined, return_inverse=True)
        ids = ids.ravel().astype(np.int64, copy=False)
    return ids


def _occurrence_keys(keys: np.ndarray, order: np.ndarray, most: int) -> np.ndarray:
    """(n,) int64 unique key per entry of ``keys`` (n,), sorted by ``order`` (stable): the
    pair (key, how many earlier entries have the same key, below ``most``), so that the
    j-th copy of a row pairs with the j-th copy."""
    sorted_keys = keys[order]
    first = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    rank_sorted = np.arange(len(keys)) - np.repeat(first, np.diff(np.r_[first, len(keys)]))
    rank = np.empty(len(keys), np.int64)
    rank[order] = rank_sorted
    return keys * most + rank


def match_faces(source: Mesh, target: Mesh) -> FaceMatch:
    """Match the triangles of ``source`` and ``target`` up to face order and rotation.

    Triangles first: when every source triangle is a target triangle (as a cyclic
    sequence of corners), the match is exact. Otherwise, when both meshes keep their
    polygons (``Surface``), polygons are matched as cyclic sequences and triangles within
    each pair (see the module's docstring).

    Parameters
    ----------
    source, target : Mesh with the same vertex and face counts

    Returns
    -------
    FaceMatch
    """
    triangles = _match_triangles(source.faces, target.faces)
    if triangles.target_of is not None or source.surface is None or target.surface is None:
        return triangles
    polygons = _match_polygons(source.surface, target.surface)
    found = polygons.target_of is not None or polygons.polygon >= 0  # or: not polygon meshes alike
    return polygons if found else triangles


def same_connectivity(source: Mesh, target: Mesh) -> bool:
    """Whether ``correspondence.identity`` accepts the two meshes: the same faces in any
    order and from any starting corner (``match_faces``); vertices in no face may differ."""
    if source.faces.shape != target.faces.shape:
        return False
    if np.array_equal(source.faces, target.faces):
        return True
    return match_faces(source, target).target_of is not None


def _match_triangles(source: np.ndarray, target: np.ndarray) -> FaceMatch:
    A, B = canonical_rotation(source), canonical_rotation(target)
    source_rows, target_rows, matched = match_rows(A, B)
    if matched.all() and len(source) == len(target):
        target_of = np.empty(len(source), np.int64)
        target_of[source_rows] = target_rows
        return FaceMatch(target_of)
    first = int(np.flatnonzero(~matched)[0]) if not matched.all() else len(source)
    return FaceMatch(None, first, _has_row(canonical_rotation(source[first : first + 1, ::-1]), B))


def _has_row(row: np.ndarray, rows: np.ndarray) -> bool:
    """Whether the row ``row`` (1, k) is one of ``rows`` (n, k)."""
    return bool(len(row)) and bool((rows == row).all(axis=1).any())


def _match_polygons(source: Surface, target: Surface) -> FaceMatch:
    """Polygons matched as cyclic sequences, then triangles within each matched pair."""
    if len(source.counts) != len(target.counts):
        return FaceMatch(None)
    target_polygon = np.full(len(source.counts), -1, np.int64)
    for size in np.unique(source.counts):  # one pass per polygon size, not per polygon
        s, t = np.flatnonzero(source.counts == size), np.flatnonzero(target.counts == size)
        A, B = (
            _polygon_rows(surface, ids, int(size)) for surface, ids in ((source, s), (target, t))
        )
        source_rows, target_rows, _ = match_rows(A, B)
        target_polygon[s[source_rows]] = t[target_rows]
    if (target_polygon < 0).any():
        first = int(np.flatnonzero(target_polygon < 0)[0])
        size = int(source.counts[first])
        row = _polygon_rows(source, np.array([first]), size)[:, ::-1]
        return FaceMatch(None, polygon=first, reversed=_reversed_polygon(row, target, size))
    # triangles keyed by (target polygon, triangle): equal ones pair exactly
    source_polygon = target_polygon[source.triangle_polygons()]
    polygon_of = target.triangle_polygons()
    keyed = [
        np.column_stack([polygon, canonical_rotation(surface.triangles())])
        for polygon, surface in ((source_polygon, source), (polygon_of, target))
    ]
    source_rows, target_rows, matched = match_rows(*keyed)
    target_matched = np.zeros(len(polygon_of), bool)
    target_matched[target_rows] = True
    target_of = np.empty(len(source_polygon), np.int64)
    target_of[source_rows] = target_rows
    # the others (another diagonal of the same polygon) pair in fan order
    rest_source = np.flatnonzero(~matched)
    rest_target = np.flatnonzero(~target_matched)
    rest_source = rest_source[np.argsort(source_polygon[rest_source], kind="stable")]
    rest_target = rest_target[np.argsort(polygon_of[rest_target], kind="stable")]
    target_of[rest_source] = rest_target
    refanned = len(np.unique(source_polygon[rest_source]))
    return FaceMatch(target_of, refanned=refanned)


def _polygon_rows(surface: Surface, polygons: np.ndarray, size: int) -> np.ndarray:
    """The corners (n, size) int64 of ``polygons`` (n,), all of ``size`` corners, each
    rotated to its canonical start."""
    corners = surface.starts[polygons][:, None] + np.arange(size)
    return canonical_rotation(surface.corners[corners])


def _reversed_polygon(row: np.ndarray, target: Surface, size: int) -> bool:
    """Whether the polygon ``row`` (1, size), reversed, is a polygon of ``target``."""
    same = np.flatnonzero(target.counts == size)
    return _has_row(canonical_rotation(row), _polygon_rows(target, same, size))
