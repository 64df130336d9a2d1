"""Planted contacts found in the source: vertices that stay still over a span of frames,
carried to the target through the correspondence.

Thresholds (``contacts.auto``'s parameters):

- a source vertex is **still** over frames ``a..b`` when every position in the span lies
  within ``tolerance`` x the source's bounding-box diagonal of the span's first position
  (default ``TOLERANCE`` = 0.1 %: a foot in its stance; a swinging foot moves several
  percent a frame);
- a span counts when it lasts at least ``min_frames`` frames (default 0: automatic,
  ``max(MIN_FRAMES, ceil(MIN_SHARE x frame count))``: 3 frames, or 10 % of the shot).

The target vertices of a contact are those whose corresponding source vertex
(``vertex_map``) is still.
"""

from __future__ import annotations

import math

import numpy as np

from ebdt.nodes.geometry import bbox_diagonal
from ebdt.nodes.types import Mesh

TOLERANCE = 1e-3
"""Largest movement of a still vertex over its span, as a fraction of the diagonal."""
MIN_FRAMES = 3
"""Fewest frames of a contact span (automatic ``min_frames``)."""
MIN_SHARE = 0.1
"""... or this share of the frame count, if more."""


def automatic_min_frames(frame_count: int) -> int:
    """Fewest frames of a detected contact span for a shot of ``frame_count`` frames."""
    return max(MIN_FRAMES, math.ceil(MIN_SHARE * frame_count))


def vertex_map(source_ref: Mesh, target: Mesh, pairs: np.ndarray) -> np.ndarray:
    """The source vertex that corresponds to each target vertex, through face pairs.

    Where every pair joins a face with itself (identity, in any face order or from any
    corner), vertex i is vertex i. Otherwise each pair
    (source face s, target face t) gives each corner of t one vote for each corner of s;
    a target vertex takes the source vertex with the most votes (on a tie, the one
    nearest after both reference meshes are scaled to unit bounding boxes).

    Parameters
    ----------
    source_ref, target : the reference meshes
    pairs : (K, 2) int64 (source face, target face)

    Returns
    -------
    (V_t,) int64 source vertex index, -1 for a target vertex in no paired face.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    Vt = len(target.vertices)
    S, T = source_ref.faces[pairs[:, 0]], target.faces[pairs[:, 1]]
    if len(pairs) and np.array_equal(np.sort(S, axis=1), np.sort(T, axis=1)):
        # every pair joins a face with itself (identity, in any face order and from any
        # corner): vertex i is vertex i (votes would tie where a vertex has few faces)
        mapped = np.full(Vt, -1, dtype=np.int64)
        used = np.unique(T)
        mapped[used] = used
        return mapped
    import scipy.sparse as sp

    Vs = len(source_ref.vertices)
    rows = np.repeat(T, 3, axis=1).ravel()  # each target corner x each source corner
    cols = np.tile(S, (1, 3)).ravel()
    votes = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(Vt, Vs))
    votes.sum_duplicates()
    unit_s = _unit(source_ref.vertices)
    unit_t = _unit(target.vertices)
    mapped = np.full(Vt, -1, dtype=np.int64)
    if not votes.nnz:
        return mapped
    target_of = np.repeat(np.arange(Vt), np.diff(votes.indptr))  # each vote's target
    distance = np.linalg.norm(unit_s[votes.indices] - unit_t[target_of], axis=1)
    order = np.lexsort((distance, -votes.data, target_of))  # most votes, then nearest
    first = order[np.r_[True, target_of[order][1:] != target_of[order][:-1]]]
    mapped[target_of[first]] = votes.indices[first]
    return mapped


def _unit(V: np.ndarray) -> np.ndarray:
    """V moved to its bounding box's centre and scaled to a unit diagonal."""
    centre = (V.max(axis=0) + V.min(axis=0)) / 2
    return (V - centre) / max(bbox_diagonal(V), np.finfo(float).tiny)


def still_spans(
    positions: np.ndarray, diagonal: float, tolerance: float, min_frames: int
) -> list[tuple[int, int, int]]:
    """Spans over which vertices stay still (module text).

    Parameters
    ----------
    positions : (T, U, 3) float64, U vertices over T consecutive frames
    diagonal : the length ``tolerance`` is a fraction of
    tolerance : largest distance from the span's first position, fraction of ``diagonal``
    min_frames : fewest frames of a span

    Returns
    -------
    (vertex u, first frame index, last frame index) rows, indices into the axes of
    ``positions``; a vertex's spans do not overlap (greedy, from the first frame on).
    """
    T, U = positions.shape[:2]
    radius = tolerance * diagonal
    start = np.zeros(U, dtype=np.int64)
    spans: list[tuple[int, int, int]] = []
    for t in range(1, T + 1):
        if t < T:
            moved = np.linalg.norm(positions[t] - positions[start, np.arange(U)], axis=1)
            ending = np.flatnonzero(moved > radius)
        else:
            ending = np.arange(U)
        long = ending[t - start[ending] >= min_frames]
        spans.extend((int(u), int(start[u]), t - 1) for u in long)
        start[ending] = t
    return sorted(spans)
