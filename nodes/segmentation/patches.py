"""Patches as face labels over the dual graph: what every segmentation variant shares.

Labels are (F,) int64 patch numbers; the dual graph's edges are the pairs of faces that
share an edge (``geometry.face_adjacency``). Everything is
vectorized over faces and dual edges; loops run over rounds (merges: tens) or patches,
never over faces; numpy work over many rows is shared out to threads (``threaded``,
``Helpers``) so that its figures do not depend on the thread count.
"""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from ebdt.nodes.geometry import (
    require_vertices,
    shared_edge_lengths,
)
from ebdt.nodes.types import Vertices
from ebdt.runner.types import Frames

if TYPE_CHECKING:
    import networkx as nx

Item = TypeVar("Item")
Result = TypeVar("Result")

MAX_THREADS = 4
"""Most threads of ``threaded`` (each holds a frame's worth of per-face arrays)."""

MIN_FACES_FRACTION = 0.01
"""Automatic minimum patch size: this fraction of the face count (at least 1 face)."""


class SegmentationError(ValueError):
    """Segmentation input is inconsistent (label count, frames, file contents)."""


def automatic_min_faces(face_count: int) -> int:
    """Default minimum patch size: ``MIN_FACES_FRACTION`` of the faces, at least 1."""
    return max(1, math.ceil(MIN_FACES_FRACTION * face_count))


def mask_components(mask: np.ndarray, pairs: np.ndarray, face_count: int) -> np.ndarray:
    """Connected components of the faces in ``mask`` over dual edges inside the mask.

    Returns (F,) int64 labels 0..C-1 for faces in the mask, −1 elsewhere.
    """
    import scipy.sparse as sp
    from scipy.sparse import csgraph

    inside = mask[pairs[:, 0]] & mask[pairs[:, 1]]
    a, b = pairs[inside, 0], pairs[inside, 1]
    graph = sp.coo_matrix((np.ones(a.size), (a, b)), shape=(face_count, face_count))
    _, component = csgraph.connected_components(graph, directed=False)
    labels = np.full(face_count, -1, dtype=np.int64)
    _, labels[mask] = np.unique(component[mask], return_inverse=True)
    return labels


def dilate(mask: np.ndarray, pairs: np.ndarray, rings: int) -> np.ndarray:
    """Faces in ``mask`` plus every face within ``rings`` dual-graph steps of one, (F,) bool."""
    mask = mask.copy()
    for _ in range(rings):
        grown = mask.copy()
        grown[pairs[mask[pairs[:, 1]], 0]] = True
        grown[pairs[mask[pairs[:, 0]], 1]] = True
        mask = grown
    return mask


def grow(labels: np.ndarray, pairs: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """Give every unlabelled face (−1) the label of its most similar labelled neighbour.

    Front propagation: in each round, every unlabelled face next to a labelled one takes
    the label across its cheapest such dual edge (``cost``; ties: the first pair); rounds
    repeat until no face changes. Faces in components without any label stay −1.

    A round looks only at the dual edges of the faces labelled in the round before (the
    others' unlabelled neighbours were all labelled then): the rounds cost the band they
    fill, not the mesh, however wide the band is.
    """
    labels = labels.copy()
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])  # directed dual edges a <- b
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    c = np.concatenate([cost, cost])
    by_source = np.argsort(b, kind="stable")  # the edges out of every face, in edge order
    degree = np.bincount(b, minlength=len(labels))
    start = np.cumsum(degree) - degree
    front = np.flatnonzero((labels[a] < 0) & (labels[b] >= 0))
    while front.size:
        fa, fb, fc = a[front], b[front], c[front]
        order = np.lexsort((fc, fa))  # per face, cheapest edge first
        faces, first = np.unique(fa[order], return_index=True)
        labels[faces] = labels[fb[order][first]]
        count = degree[faces]  # next front: the edges out of the faces just labelled
        offset = np.repeat(start[faces] - (np.cumsum(count) - count), count)
        front = np.sort(by_source[offset + np.arange(count.sum())])
        front = front[labels[a[front]] < 0]
    return labels


def patch_sums(
    labels: np.ndarray, pairs: np.ndarray, value: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Patch pairs that touch, (M, 2) with p < q, and the sum and count of ``value``
    over the dual edges they share, each (M,)."""
    la, lb = labels[pairs[:, 0]], labels[pairs[:, 1]]
    crossing = la != lb
    both = np.stack([np.minimum(la, lb)[crossing], np.maximum(la, lb)[crossing]], axis=1)
    key, inverse = np.unique(both, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    total = np.bincount(inverse, weights=value[crossing], minlength=len(key))
    count = np.bincount(inverse, minlength=len(key))
    return key.reshape(-1, 2), total, count


def merge_small(
    labels: np.ndarray, pairs: np.ndarray, cost: np.ndarray, min_faces: int
) -> np.ndarray:
    """Merge every patch smaller than ``min_faces`` into its most similar neighbour.

    Similarity of two patches = mean ``cost`` over the dual edges they share (lower is
    more similar). Each round, every small patch is joined to its most similar neighbour
    (groups formed by these links merge at once); rounds repeat until no small patch has
    a neighbour. Returns labels renumbered 0..P-1.
    """
    import scipy.sparse as sp
    from scipy.sparse import csgraph

    labels = renumber(labels)
    while True:
        sizes = np.bincount(labels)
        small = sizes < min_faces
        if not small.any():
            return labels
        key, total, count = patch_sums(labels, pairs, cost)
        mean_cost = total / np.maximum(count, 1)
        if len(key) == 0:
            return labels
        # directed links small patch -> neighbour, cheapest first
        src = np.concatenate([key[:, 0], key[:, 1]])
        dst = np.concatenate([key[:, 1], key[:, 0]])
        c = np.concatenate([mean_cost, mean_cost])
        keep = small[src]
        if not keep.any():
            return labels
        src, dst, c = src[keep], dst[keep], c[keep]
        order = np.lexsort((c, src))
        patches, first = np.unique(src[order], return_index=True)
        target = dst[order][first]
        n = len(sizes)
        graph = sp.coo_matrix((np.ones(patches.size), (patches, target)), shape=(n, n))
        _, group = csgraph.connected_components(graph, directed=False)
        labels = renumber(group[labels])


def renumber(labels: np.ndarray) -> np.ndarray:
    """Labels renumbered 0..P-1 in the order of each patch's first face.

    Labels in 0..F−1 (the usual case: patch numbers) take a linear pass (the first face
    of every label by ``np.minimum.at``), other values a sort; the same result.
    """
    labels = np.asarray(labels)
    count = len(labels)
    if count == 0 or labels.min() < 0 or labels.max() >= count:
        _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
        rank = np.empty(len(first), dtype=np.int64)
        rank[np.argsort(first, kind="stable")] = np.arange(len(first))
        return rank[inverse.ravel()]
    first = np.full(int(labels.max()) + 1, count)
    np.minimum.at(first, labels, np.arange(count))  # first face of every label
    present = np.flatnonzero(first < count)
    rank = np.empty(len(first), dtype=np.int64)
    rank[present[np.argsort(first[present], kind="stable")]] = np.arange(present.size)
    return rank[labels]


def patch_graph(labels: np.ndarray, V: np.ndarray, F: np.ndarray, pairs: np.ndarray) -> nx.Graph:
    """Patch adjacency graph: nodes 0..P-1, edge attribute ``length`` = shared boundary length.

    Parameters
    ----------
    labels : (F,) int64, patches 0..P-1
    V : (V, 3) float64, reference vertices (lengths in their unit)
    F : (F, 3) int64
    pairs : (E, 2) int64, adjacent face pairs
    """
    import networkx as nx

    graph = nx.Graph()
    graph.add_nodes_from(range(int(labels.max()) + 1 if labels.size else 0))
    lengths = shared_edge_lengths(V, F, pairs)
    key, total, _ = patch_sums(labels, pairs, lengths)
    graph.add_edges_from(
        (int(p), int(q), {"length": float(t)}) for (p, q), t in zip(key, total, strict=True)
    )
    return graph


def checked_poses(transferred: Frames[Vertices], vertex_count: int) -> Iterable[np.ndarray]:
    """The transferred poses one at a time, each checked (error names the frame)."""
    for number in transferred.numbers:
        yield require_vertices(transferred[number], vertex_count, f"transferred frame {number}")


def worker_threads() -> int:
    """Threads for the per-frame loops of segmentation: the CPUs this process may use,
    at most ``MAX_THREADS``."""
    try:
        available = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        available = os.cpu_count() or 1
    return max(1, min(MAX_THREADS, available))


def threaded(
    function: Callable[[Item], Result], items: Iterable[Item], threads: int = 0
) -> Iterator[Result]:
    """``map(function, items)`` on ``threads`` threads (0 = ``worker_threads``), in order.

    The items are drawn here, in the calling thread (a lazy sequence of frames is read one
    at a time, its errors raised where they occur), and at most twice as many as there are
    threads wait: memory stays that of a few frames. Pays where ``function`` is numpy
    work that releases the GIL (batched 3×3 algebra over the faces of one frame).
    """
    count = threads if threads > 0 else worker_threads()
    if count <= 1:
        yield from map(function, items)
        return
    with ThreadPoolExecutor(count) as pool:
        pending: deque[Future[Result]] = deque()
        for item in items:
            pending.append(pool.submit(function, item))
            if len(pending) >= 2 * count:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


class Helpers:
    """Threads that help the calling thread through numpy work on slices (``map``).

    A context manager: ``threads`` in all, the caller included (0 = ``worker_threads``),
    so a pool of ``threads`` − 1 that lives as long as the block (pools do not survive a
    fork, so none is kept between calls).
    """

    def __init__(self, threads: int = 0) -> None:
        self.threads = threads if threads > 0 else worker_threads()
        self._pool: ThreadPoolExecutor | None = None

    def __enter__(self) -> Helpers:
        if self.threads > 1:
            self._pool = ThreadPoolExecutor(self.threads - 1)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def map(self, function: Callable[[slice], Result], size: int, smallest: int) -> list[Result]:
        """``function`` on consecutive slices of range(``size``), as many as there are
        threads but none shorter than ``smallest`` (all of it in this thread when small);
        the results in the slices' order.

        ``function`` must compute every item on its own (row-wise numpy), so that the
        figures do not depend on the slices, hence not on the thread count.
        """
        count = max(1, min(self.threads if self._pool else 1, size // max(smallest, 1)))
        bounds = np.linspace(0, size, count + 1).round().astype(int)
        pieces = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        if self._pool is None or count == 1:
            return [function(piece) for piece in pieces]
        futures = [self._pool.submit(function, piece) for piece in pieces[1:]]
        first = function(pieces[0])  # the calling thread takes the first slice
        return [first] + [future.result() for future in futures]


def evenly_spaced(numbers: list[int], count: int) -> list[int]:
    """At most ``count`` of the frame ``numbers``, evenly spaced, first and last included.

    The rigid steps keep per-face moments of every pose they use ((N, F, 13) floats), so
    they use a bounded subset: memory stays flat however long the animation is, while
    Lee et al.'s deformation distances still see every frame. ``count`` ≤ 0: all.
    """
    if count <= 0 or len(numbers) <= count:
        return list(numbers)
    picks = np.unique(np.linspace(0, len(numbers) - 1, count).round().astype(int))
    return [numbers[i] for i in picks]


def keep_connected(labels: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Keep each patch's largest connected piece; the other pieces join a neighbour."""
    import scipy.sparse as sp
    from scipy.sparse import csgraph

    count = len(labels)
    inside = labels[pairs[:, 0]] == labels[pairs[:, 1]]
    a, b = pairs[inside, 0], pairs[inside, 1]
    graph = sp.coo_matrix((np.ones(a.size), (a, b)), shape=(count, count))
    _, piece = csgraph.connected_components(graph, directed=False)
    size = np.bincount(piece)
    owner = np.empty(len(size), dtype=np.int64)
    owner[piece] = labels  # the label of every piece (one per piece)
    # per label, the piece with most faces (ties: lowest piece number)
    order = np.lexsort((np.arange(len(size)), -size, owner))
    _, first = np.unique(owner[order], return_index=True)
    keep = np.zeros(len(size), dtype=bool)
    keep[order[first]] = True
    out = np.where(keep[piece], labels, -1)
    if (out < 0).any():
        out = grow(out, pairs, np.ones(len(pairs)))
    return renumber(out)
