"""Near-rigid patches of the target from its transferred poses (seed §5.1, "Model Decomposition").

The seed decomposes the target with the method of Lee, Wang & Chen 2006 (its ref. [14]):
the *deformation distance* of two adjacent faces is the largest difference of their
deformation gradients (seed Eq. 1, target reference → transferred pose) over all poses;
faces with a large distance are boundary candidates, the low-distance regions connected
over the dual graph become patches, boundary faces join the most similar neighbouring
patch and patches that are too small merge into their most similar neighbour.

On top of either variant's patches, the rigid steps judge patches by the best rigid motion
per pose of their vertices (seed Eq. 3, Kabsch, from area-weighted moments so that any
union of faces is fitted without revisiting them): ``refine_rigid`` moves boundary faces
to the neighbouring patch whose motion fits them best, ``split_rigid`` cuts patches that
span a joint and ``merge_rigid`` joins neighbours that one rigid motion fits nearly as
well as two (the same test both ways: E(A ∪ B) ≤ 4 (E(A) + E(B)), 4 being the two halves
of a uniformly twisting tube).

Variants: ``segmentation.deformation_distance`` (the seed), ``segmentation.rotation_clusters``
(clusters of faces with alike rotation sequences, made connected) and
``segmentation.from_file`` (labels from a file).

Everything is vectorized over faces and dual edges; loops run over frames, over patches,
over merge and refinement rounds (agglomeration: tens), never over faces.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import networkx as nx
import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ebdt.nodes.geometry import (
    face_adjacency,
    face_areas,
    gradients,
    polar,
    require_vertices,
    shared_edge_lengths,
)
from ebdt.nodes.types import Mesh, Segmentation, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames, InputFile

MIN_FACES_FRACTION = 0.01
"""Automatic minimum patch size: this fraction of the face count (at least 1 face)."""

BOUNDARY_RINGS = 1
"""Rings of faces added around the boundary candidates before taking the patches."""

RIGID_DISTANCE = 1e-3
"""Automatic threshold never below this: gradients (dimensionless) that differ by less
are equal up to round-off and solver noise (0.1 % strain)."""

REFINE_ITERATIONS = 100
"""Most rounds of ``refine_rigid`` (it stops earlier once no face moves)."""

RIGID_POSES = 24
"""Default number of poses the rigid steps fit (``evenly_spaced``): bounded memory."""

ROUND_OFF = 1e-12
"""``merge_rigid``: relative squared misfit that counts as exactly rigid (1e-6 of the size)."""

RIGID_MERGE_RATIO = 4.0
SIDE_FACTOR = 3.0
"""``merge_rigid``: neither patch's misfit may grow more than SIDE_FACTOR · ratio-fold."""
"""``merge_rigid``: adjacent patches merge when one rigid motion leaves at most this many
times their separate misfit (4 = the two halves of a uniformly twisting tube)."""

ROTATION_TOLERANCE = 0.15
"""rotation_clusters: RMS rotation angle (radians) of a face from its cluster centre."""


class SegmentationError(ValueError):
    """Segmentation input is inconsistent (label count, frames, file contents)."""


# -- shared pieces -------------------------------------------------------------------


def deformation_distances(
    V_ref: np.ndarray, poses: Iterable[np.ndarray], F: np.ndarray, pairs: np.ndarray
) -> np.ndarray:
    """Deformation distance of adjacent faces: max over poses of ||Q_f − Q_g||_F.

    Parameters
    ----------
    V_ref : (V, 3) float64
        Target reference vertices.
    poses : iterable of (V, 3) float64
        Deformed poses (read one at a time; a lazy sequence stays lazy).
    F : (F, 3) int64
    pairs : (E, 2) int64
        Adjacent face pairs (``geometry.face_adjacency``).

    Returns
    -------
    (E,) float64
        Dimensionless (gradients are unit-free); 0 when there is no pose.
    """
    distance = np.zeros(len(pairs))
    for V in poses:
        Q = gradients(V_ref, V, F)  # seed Eq. 1, target reference → pose
        difference = np.linalg.norm(Q[pairs[:, 0]] - Q[pairs[:, 1]], axis=(1, 2))
        np.maximum(distance, difference, out=distance)  # max over all poses (Lee et al.)
    return distance


def face_distances(distance: np.ndarray, pairs: np.ndarray, face_count: int) -> np.ndarray:
    """Per face, the largest deformation distance over its incident dual edges, (F,)."""
    per_face = np.zeros(face_count)
    np.maximum.at(per_face, pairs[:, 0], distance)
    np.maximum.at(per_face, pairs[:, 1], distance)
    return per_face


def automatic_threshold(per_face: np.ndarray) -> float:
    """Boundary threshold from the distribution of per-face deformation distances.

    The median of the per-face distances: near-rigid parts make up most of an
    articulated surface, so faces deforming more than the typical face are boundary
    candidates. A robust statistic of the distribution itself (no per-dataset
    constant), but never below ``RIGID_DISTANCE``, so that exactly rigid regions (whose
    distances are round-off) stay whole. (Otsu's threshold, tried too, sits in the long
    tail of joint distances and merges weakly moving parts such as a head.)

    Parameters
    ----------
    per_face : (F,) float64

    Returns
    -------
    float, same unit as ``per_face``.
    """
    if per_face.size == 0:
        return RIGID_DISTANCE
    return max(float(np.median(per_face)), RIGID_DISTANCE)


def automatic_min_faces(face_count: int) -> int:
    """Default minimum patch size: ``MIN_FACES_FRACTION`` of the faces, at least 1."""
    return max(1, math.ceil(MIN_FACES_FRACTION * face_count))


def _components(mask: np.ndarray, pairs: np.ndarray, face_count: int) -> np.ndarray:
    """Connected components of the faces in ``mask`` over dual edges inside the mask.

    Returns (F,) int64 labels 0..C-1 for faces in the mask, −1 elsewhere.
    """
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


def _grow(labels: np.ndarray, pairs: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """Give every unlabelled face (−1) the label of its most similar labelled neighbour.

    Front propagation: in each round, every unlabelled face next to a labelled one takes
    the label across its cheapest such dual edge (``cost``); rounds repeat until no face
    changes. Faces in components without any label stay −1.
    """
    labels = labels.copy()
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    c = np.concatenate([cost, cost])
    while True:
        front = (labels[a] < 0) & (labels[b] >= 0)
        if not front.any():
            return labels
        fa, fb, fc = a[front], b[front], c[front]
        order = np.lexsort((fc, fa))  # per face, cheapest edge first
        faces, first = np.unique(fa[order], return_index=True)
        labels[faces] = labels[fb[order][first]]


def _patch_sums(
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


def _merge_small(
    labels: np.ndarray, pairs: np.ndarray, cost: np.ndarray, min_faces: int
) -> np.ndarray:
    """Merge every patch smaller than ``min_faces`` into its most similar neighbour.

    Similarity of two patches = mean ``cost`` over the dual edges they share (lower is
    more similar). Each round, every small patch is joined to its most similar neighbour
    (groups formed by these links merge at once); rounds repeat until no small patch has
    a neighbour. Returns labels renumbered 0..P-1.
    """
    labels = _renumber(labels)
    while True:
        sizes = np.bincount(labels)
        small = sizes < min_faces
        if not small.any():
            return labels
        key, total, count = _patch_sums(labels, pairs, cost)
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
        labels = _renumber(group[labels])


def _renumber(labels: np.ndarray) -> np.ndarray:
    """Labels renumbered 0..P-1 in the order of each patch's first face."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[inverse.ravel()]


def patch_graph(labels: np.ndarray, V: np.ndarray, F: np.ndarray, pairs: np.ndarray) -> nx.Graph:
    """Patch adjacency graph: nodes 0..P-1, edge attribute ``length`` = shared boundary length.

    Parameters
    ----------
    labels : (F,) int64, patches 0..P-1
    V : (V, 3) float64, reference vertices (lengths in their unit)
    F : (F, 3) int64
    pairs : (E, 2) int64, adjacent face pairs
    """
    graph = nx.Graph()
    graph.add_nodes_from(range(int(labels.max()) + 1 if labels.size else 0))
    lengths = shared_edge_lengths(V, F, pairs)
    key, total, _ = _patch_sums(labels, pairs, lengths)
    graph.add_edges_from(
        (int(p), int(q), {"length": float(t)}) for (p, q), t in zip(key, total, strict=True)
    )
    return graph


def _poses(transferred: Frames[Vertices], vertex_count: int) -> Iterable[np.ndarray]:
    """The transferred poses one at a time, each checked (error names the frame)."""
    for number in transferred.numbers:
        yield require_vertices(transferred[number], vertex_count, f"transferred frame {number}")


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


# -- rigid motions of patches (seed Eq. 3) -------------------------------------------


@dataclass(frozen=True)
class RigidMoments:
    """Area-weighted point moments of every face, from which any union of faces gets its
    best rigid motion per pose (seed Eq. 3, Kabsch) and its residual without revisiting
    the vertices.

    Each face contributes its three corners with weight area / 3 (so a face counts by its
    area, whatever the resolution). ``x`` are reference positions, ``y`` posed positions;
    N = number of poses, F = number of faces (or of patches, after ``patch_moments``).

    Attributes
    ----------
    n : (F,) float64, total weight (area, length²)
    Sx : (F, 3) float64, Σ w x
    Sxx : (F,) float64, Σ w |x|²
    Sy : (N, F, 3) float64, Σ w y
    Syy : (N, F) float64, Σ w |y|²
    Syx : (N, F, 3, 3) float64, Σ w y xᵀ
    """

    n: np.ndarray
    Sx: np.ndarray
    Sxx: np.ndarray
    Sy: np.ndarray
    Syy: np.ndarray
    Syx: np.ndarray

    def take(self, index: np.ndarray) -> RigidMoments:
        """The moments of the faces (or patches) ``index`` (int or bool array)."""
        return RigidMoments(
            self.n[index],
            self.Sx[index],
            self.Sxx[index],
            self.Sy[:, index],
            self.Syy[:, index],
            self.Syx[:, index],
        )


def face_moments(V_ref: np.ndarray, poses: Iterable[np.ndarray], F: np.ndarray) -> RigidMoments:
    """Per-face point moments over all poses (``RigidMoments``).

    Parameters
    ----------
    V_ref : (V, 3) float64, reference vertices
    poses : iterable of (V, 3) float64 posed vertices (read one at a time)
    F : (F, 3) int64

    Returns
    -------
    RigidMoments with N = number of poses.
    """
    w = face_areas(V_ref, F) / 3.0
    X = V_ref[F]  # (F, 3 corners, 3)
    Sy, Syy, Syx = [], [], []
    for V in poses:
        Y = V[F]
        Sy.append(np.einsum("f,fcj->fj", w, Y))
        Syy.append(np.einsum("f,fcj,fcj->f", w, Y, Y))
        Syx.append(np.einsum("f,fci,fcj->fij", w, Y, X))
    count = len(F)
    return RigidMoments(
        3.0 * w,
        np.einsum("f,fcj->fj", w, X),
        np.einsum("f,fcj,fcj->f", w, X, X),
        np.array(Sy).reshape(-1, count, 3),
        np.array(Syy).reshape(-1, count),
        np.array(Syx).reshape(-1, count, 3, 3),
    )


def patch_moments(moments: RigidMoments, labels: np.ndarray, count: int) -> RigidMoments:
    """Moments of every patch 0..count-1: the sums of its faces' moments.

    Parameters
    ----------
    moments : RigidMoments of the F faces
    labels : (F,) int64, patch of each face; faces with a negative label are left out
    count : number of patches P

    Returns
    -------
    RigidMoments over the P patches.
    """
    inside = labels >= 0
    faces = np.flatnonzero(inside)
    M = sp.csr_matrix((np.ones(faces.size), (labels[inside], faces)), shape=(count, len(labels)))
    N = moments.Sy.shape[0]

    def total(a: np.ndarray) -> np.ndarray:  # sum over faces on axis 1 of (N, F, ...)
        flat = np.moveaxis(a, 1, 0).reshape(len(labels), -1)
        return np.moveaxis((M @ flat).reshape((count, N) + a.shape[2:]), 0, 1)

    return RigidMoments(
        M @ moments.n,
        M @ moments.Sx,
        M @ moments.Sxx,
        total(moments.Sy),
        total(moments.Syy),
        total(moments.Syx),
    )


def rigid_motions(moments: RigidMoments) -> tuple[np.ndarray, np.ndarray]:
    """Best rigid motion y ≈ R x + t of every patch in every pose (seed Eq. 3, Kabsch).

    Parameters
    ----------
    moments : RigidMoments of P patches (each with positive weight) over N poses

    Returns
    -------
    R : (N, P, 3, 3) float64 rotations, det R = +1
    t : (N, P, 3) float64 translations, the vertices' unit
    """
    x_mean = moments.Sx / moments.n[:, None]
    y_mean = moments.Sy / moments.n[None, :, None]
    H = moments.Syx - np.einsum("npi,pj->npij", moments.Sy, x_mean)  # cross-covariance
    R, _ = polar(H)  # seed Eq. 3: the rotation factor of the cross-covariance (Kabsch)
    t = y_mean - np.einsum("npij,pj->npi", R, x_mean)
    return R, t


def rigid_residuals(R: np.ndarray, t: np.ndarray, moments: RigidMoments) -> np.ndarray:
    """Σ over frames of Σ w |R x + t − y|² / Σ w: mean squared misfit of each item under
    the motion paired with it.

    Parameters
    ----------
    R : (N, K, 3, 3), t : (N, K, 3)
        One rigid motion per pose for each of K items.
    moments : RigidMoments of the K items (faces or patches)

    Returns
    -------
    (K,) float64, squared length (vertex unit²), summed over the N poses.
    """
    m = moments
    squared = (
        m.Sxx[None]
        + m.Syy
        + m.n[None] * (t * t).sum(-1)
        - 2.0 * np.einsum("nkij,nkij->nk", R, m.Syx)
        + 2.0 * np.einsum("nki,nkij,kj->nk", t, R, m.Sx)
        - 2.0 * (t * m.Sy).sum(-1)
    )
    return np.maximum(squared, 0.0).sum(axis=0) / m.n


def refine_rigid(
    labels: np.ndarray,
    pairs: np.ndarray,
    moments: RigidMoments,
    *,
    iterations: int = REFINE_ITERATIONS,
) -> np.ndarray:
    """Move patch boundaries to where the patches' rigid motions stop explaining the faces.

    Lloyd iteration with a connectivity constraint: fit every patch's rigid motion in
    every pose (seed Eq. 3); a face on a patch boundary moves to the neighbouring patch
    whose motions fit its corners better (smaller squared misfit summed over the poses)
    than its own patch's; repeat until no face moves (or ``iterations``). Each step can
    only lower the total misfit of the moved faces, so boundary bands that Lee et al.'s
    threshold left to chance end up where one rigid part hands over to the next. Pieces
    cut off from their patch by the moves rejoin a neighbour (``_grow``).

    Parameters
    ----------
    labels : (F,) int64, patches 0..P-1 (every face labelled)
    pairs : (E, 2) int64, adjacent face pairs
    moments : RigidMoments of the F faces
    iterations : int, most rounds

    Returns
    -------
    (F,) int64 labels 0..P'-1 (P' ≤ P: a patch may vanish), each patch connected.
    """
    labels = _renumber(labels)
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    for _ in range(iterations):
        R, t = rigid_motions(patch_moments(moments, labels, int(labels.max()) + 1))
        crossing = labels[a] != labels[b]
        candidates = np.unique(np.stack([a[crossing], labels[b[crossing]]], axis=1), axis=0)
        if len(candidates) == 0:
            break
        face, other = candidates[:, 0], candidates[:, 1]
        cost = rigid_residuals(R[:, other], t[:, other], moments.take(face))
        own = rigid_residuals(R[:, labels[face]], t[:, labels[face]], moments.take(face))
        order = np.lexsort((cost, face))  # per face, best neighbouring patch first
        faces, first = np.unique(face[order], return_index=True)
        best = order[first]
        move = cost[best] < own[best]
        if not move.any():
            break
        labels = labels.copy()
        labels[faces[move]] = other[best][move]
        labels = _renumber(labels)
    return _connected(labels, pairs)


def _sum_moments(moments: RigidMoments, a: np.ndarray, b: np.ndarray) -> RigidMoments:
    """Moments of the unions of items ``a[k]`` and ``b[k]`` (index arrays of equal length)."""
    return RigidMoments(
        moments.n[a] + moments.n[b],
        moments.Sx[a] + moments.Sx[b],
        moments.Sxx[a] + moments.Sxx[b],
        moments.Sy[:, a] + moments.Sy[:, b],
        moments.Syy[:, a] + moments.Syy[:, b],
        moments.Syx[:, a] + moments.Syx[:, b],
    )


def misfit(moments: RigidMoments) -> np.ndarray:
    """Total misfit of each item under its own best rigid motion per pose (seed Eq. 3):
    Σ over poses of Σ w |R x + t − y|², (K,) float64 in area · length²."""
    R, t = rigid_motions(moments)
    return rigid_residuals(R, t, moments) * moments.n


def _merge_growth(patch: RigidMoments, a: np.ndarray, b: np.ndarray, ratio: float) -> np.ndarray:
    """``merge_rigid``'s test for the patch pairs (a[k], b[k]): E(A ∪ B) / (E(A) + E(B)),
    or inf where a side's misfit would grow more than ``SIDE_FACTOR`` · ``ratio``-fold
    under the shared motion; 0 where the union is rigid up to round-off. (K,) float64."""
    poses = patch.Sy.shape[0]
    own = misfit(patch)
    joined = _sum_moments(patch, a, b)
    R, t = rigid_motions(joined)
    union = rigid_residuals(R, t, joined) * joined.n
    spread = joined.Sxx - (joined.Sx**2).sum(-1) / joined.n  # Σ w |x − x̄|²
    excess = np.maximum(union - ROUND_OFF * poses * spread, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        growth = np.where(excess > 0, excess / (own[a] + own[b]), 0.0)
        side_a = rigid_residuals(R, t, patch.take(a)) * patch.n[a] / own[a]
        side_b = rigid_residuals(R, t, patch.take(b)) * patch.n[b] / own[b]
    side = np.where(excess > 0, np.maximum(side_a, side_b), 0.0)
    return np.where(side <= SIDE_FACTOR * ratio, growth, np.inf)


def split_rigid(
    labels: np.ndarray,
    pairs: np.ndarray,
    moments: RigidMoments,
    *,
    ratio: float = RIGID_MERGE_RATIO,
) -> np.ndarray:
    """Split every patch that spans a joint: the converse of ``merge_rigid``.

    Each patch is cut in two across its longest principal axis (reference face centroids
    Sx / n, area-weighted), the cut is moved by ``refine_rigid`` inside the patch to where the two
    pieces' rigid motions hand over, and the split is kept if ``merge_rigid`` would not
    join the pieces again (E(P) > ``ratio`` · (E(P1) + E(P2)), or the side test fails).
    Pieces are split again until none splits.

    Parameters
    ----------
    labels : (F,) int64, patches 0..P-1
    pairs : (E, 2) int64, adjacent face pairs
    moments : RigidMoments of the F faces
    ratio : float, dimensionless

    Returns
    -------
    (F,) int64 labels 0..P'-1 (P' ≥ P), each patch connected.
    """
    labels = _renumber(labels)
    centroid = moments.Sx / moments.n[:, None]  # reference face centroids
    pending = list(range(int(labels.max()) + 1))
    while pending:  # loops over patches, never over faces
        patch = pending.pop()
        faces = np.flatnonzero(labels == patch)
        if len(faces) < 2:
            continue
        local = np.full(len(labels), -1)
        local[faces] = np.arange(len(faces))
        inside = (local[pairs[:, 0]] >= 0) & (local[pairs[:, 1]] >= 0)
        sub_pairs = local[pairs[inside]]
        sub = moments.take(faces)
        weight = sub.n / sub.n.sum()
        x = centroid[faces] - weight @ centroid[faces]
        _, _, axes = np.linalg.svd(x * np.sqrt(weight)[:, None], full_matrices=False)
        along = x @ axes[0]
        halves = (along > np.median(along)).astype(np.int64)
        halves = refine_rigid(halves, sub_pairs, sub)
        if halves.max() != 1:
            continue
        two = patch_moments(sub, halves, 2)
        if _merge_growth(two, np.array([0]), np.array([1]), ratio)[0] <= ratio:
            continue  # the pieces would merge again: no joint inside
        new = int(labels.max()) + 1
        labels[faces[halves == 1]] = new
        pending += [patch, new]
    return _renumber(labels)


def merge_rigid(
    labels: np.ndarray,
    pairs: np.ndarray,
    moments: RigidMoments,
    *,
    ratio: float = RIGID_MERGE_RATIO,
) -> np.ndarray:
    """Merge adjacent patches that one rigid motion per pose fits nearly as well as two.

    For adjacent patches A, B let E(·) be the misfit under the best rigid motion per pose
    (seed Eq. 3, summed over the poses). Rule: refine the boundaries (``refine_rigid``),
    then merge the adjacent pair with the smallest E(A ∪ B) / (E(A) + E(B)) if that is at
    most ``ratio``; repeat until no pair qualifies. The default ratio 4 is what a
    uniformly twisting or stretching tube gives for its two halves (the misfit of a
    length-L piece grows as L³; any other split of it gives less): a split where the
    motion changes no faster than that is not a joint, while at a joint the change is
    concentrated and E(A ∪ B) is many times E(A) + E(B) (without bound as the parts
    become rigid). A pair qualifies only if, in addition, neither patch's own misfit grows
    more than ``SIDE_FACTOR`` · ``ratio``-fold under the shared motion (for a uniformly
    twisting tube: pieces up to 2 : 1 in length), so that a near-rigid part is not
    absorbed by a non-rigid neighbour whose own misfit dwarfs the joint; refining after
    every merge keeps a grown patch from absorbing the next neighbour through its
    inflated E. Pieces whose union is rigid up to round-off (misfit below ``ROUND_OFF``
    times their spread Σ w |x − x̄|² per pose) merge whatever the ratio.

    The rule presumes every input patch is near-rigid on its own (rotation clusters are;
    a core of Lee et al.'s can span a joint on a coarse mesh): ``split_rigid`` first.

    Parameters
    ----------
    labels : (F,) int64, patches 0..P-1
    pairs : (E, 2) int64, adjacent face pairs
    moments : RigidMoments of the F faces
    ratio : float, dimensionless

    Returns
    -------
    (F,) int64 labels 0..P'-1, each patch connected, boundaries refined.
    """
    while True:  # one merge per round: fewer rounds than patches
        labels = refine_rigid(labels, pairs, moments)
        key, _, _ = _patch_sums(labels, pairs, np.ones(len(pairs)))
        if len(key) == 0:
            return labels
        patch = patch_moments(moments, labels, int(labels.max()) + 1)
        a, b = key[:, 0], key[:, 1]
        growth = _merge_growth(patch, a, b, ratio)
        best = int(np.argmin(growth))  # smallest E(A ∪ B) / (E(A) + E(B))
        if not growth[best] <= ratio:
            return labels
        labels = _renumber(np.where(labels == b[best], a[best], labels))


def _connected(labels: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Keep each patch's largest connected piece; the other pieces join a neighbour."""
    count = len(labels)
    inside = labels[pairs[:, 0]] == labels[pairs[:, 1]]
    a, b = pairs[inside, 0], pairs[inside, 1]
    graph = sp.coo_matrix((np.ones(a.size), (a, b)), shape=(count, count))
    _, piece = csgraph.connected_components(graph, directed=False)
    size = np.bincount(piece)
    # per label, the piece with most faces (ties: lowest piece number)
    order = np.lexsort((piece, -size[piece], labels))
    _, first = np.unique(labels[order], return_index=True)
    keep = np.zeros(len(size), dtype=bool)
    keep[piece[order][first]] = True
    out = np.where(keep[piece], labels, -1)
    if (out < 0).any():
        out = _grow(out, pairs, np.ones(len(pairs)))
    return _renumber(out)


# -- segmentation.deformation_distance -------------------------------------------------


def segment_by_distance(
    distance: np.ndarray,
    pairs: np.ndarray,
    face_count: int,
    *,
    threshold: float = 0.0,
    min_faces: int = 0,
    rings: int = BOUNDARY_RINGS,
    moments: RigidMoments | None = None,
    merge_ratio: float = RIGID_MERGE_RATIO,
) -> tuple[np.ndarray, dict]:
    """Near-rigid patches from the deformation distances of adjacent faces (Lee et al.).

    Steps: (1) faces whose largest incident distance exceeds ``threshold`` are boundary
    candidates, widened by ``rings``; (2) the other faces, connected over the dual graph,
    are the near-rigid cores; (3) boundary faces join the most similar neighbouring core
    (front propagation over the cheapest dual edges); (4) patches smaller than
    ``min_faces`` merge into their most similar neighbour; (5) with ``moments``, the patch
    boundaries move to where the patches' rigid motions stop explaining the faces
    (``refine_rigid``), patches that span a joint split (``split_rigid``), adjacent
    patches that one rigid motion fits nearly as well as two merge one pair at a time,
    refined after each (``merge_rigid``), and step (4) is repeated.

    Parameters
    ----------
    distance : (E,) float64
        Deformation distance of each dual edge (``deformation_distances``).
    pairs : (E, 2) int64
        The dual edges (adjacent face pairs).
    face_count : int
    threshold : float
        Faces whose largest incident distance exceeds it are boundary candidates;
        0 = ``automatic_threshold``.
    min_faces : int
        Patches with fewer faces merge into their most similar neighbour;
        0 = ``automatic_min_faces``.
    rings : int
        The boundary candidates are widened by this many rings of faces before the
        near-rigid regions are taken, so that a chance bridge of low-distance faces
        across a joint does not weld two parts together.
    moments : RigidMoments of the faces, optional
        Enables step (5); None = Lee et al.'s assignment by distance only.
    merge_ratio : float
        ``split_rigid`` / ``merge_rigid``'s ratio in step (5); 0 = neither.

    Returns
    -------
    labels : (F,) int64, 0..P-1
    info : dict with the threshold and minimum size used and the patch counts.
    """
    per_face = face_distances(distance, pairs, face_count)
    used = float(threshold) if threshold > 0 else automatic_threshold(per_face)
    smallest = int(min_faces) if min_faces > 0 else automatic_min_faces(face_count)
    boundary = dilate(per_face > used, pairs, rings)  # boundary candidates (Lee et al.)
    labels = _components(~boundary, pairs, face_count)
    cores = int(labels.max()) + 1 if (labels >= 0).any() else 0
    if cores == 0:  # everything is boundary: one patch per dual component
        labels = _components(np.ones(face_count, dtype=bool), pairs, face_count)
    labels = _grow(labels, pairs, distance)
    # faces in dual components without any core (isolated pieces) form their own patches
    orphan = labels < 0
    if orphan.any():
        extra = _components(orphan, pairs, face_count)
        labels[orphan] = labels.max() + 1 + extra[orphan]
    labels = _merge_small(labels, pairs, distance, smallest)
    merged = int(labels.max()) + 1
    if moments is not None:
        labels = refine_rigid(labels, pairs, moments)
        if merge_ratio > 0:
            labels = split_rigid(labels, pairs, moments, ratio=merge_ratio)
            labels = merge_rigid(labels, pairs, moments, ratio=merge_ratio)
        labels = _merge_small(labels, pairs, distance, smallest)  # a patch may have shrunk
    info = {
        "threshold": used,
        "min_faces": smallest,
        "rings": int(rings),
        "boundary_faces": int(boundary.sum()),
        "core_patches": cores,
        "merged_patches": merged,
        "rigid_refinement": moments is not None,
        "merge_ratio": float(merge_ratio) if moments is not None else 0.0,
        "patches": int(labels.max()) + 1,
        "max_distance": float(per_face.max()) if per_face.size else 0.0,
    }
    return labels, info


@node("segmentation.deformation_distance", version=5)
def deformation_distance(
    target: Mesh,
    transferred: Frames[Vertices],
    *,
    threshold: Annotated[
        float, "boundary if a face's max deformation distance exceeds this; 0 = automatic"
    ] = 0.0,
    min_faces: Annotated[int, "smaller patches merge into a neighbour; 0 = 1% of faces"] = 0,
    rings: Annotated[int, "widen the boundary candidates by this many face rings"] = (
        BOUNDARY_RINGS
    ),
    refine: Annotated[bool, "move boundaries to where the patches' rigid motions fit"] = True,
    merge_ratio: Annotated[
        float, "merge neighbours if one rigid motion leaves <= this x their misfit; 0 = off"
    ] = RIGID_MERGE_RATIO,
    rigid_poses: Annotated[
        int, "rigid fits use at most this many poses, evenly spaced; 0 = all"
    ] = RIGID_POSES,
) -> Segmentation:
    """Near-rigid patches by deformation distance (seed §5.1, Lee, Wang & Chen 2006).

    Lee et al.'s steps (``segment_by_distance``): boundary candidates where the deformation
    distance is high, connected near-rigid cores, boundary faces to the most similar core,
    small patches merged; then ``refine`` moves every boundary face to the neighbouring
    patch whose best rigid motion per pose (seed Eq. 3) fits it best, until nothing moves
    (``refine_rigid``), splits patches that span a joint (``split_rigid``), merges
    adjacent patches that one rigid motion per pose fits within ``merge_ratio`` times
    their separate misfit (``merge_rigid``) and merges the patches that became too small.
    Split and merge apply one test: two pieces belong together when one rigid motion
    leaves at most ``merge_ratio`` times their separate misfit (4 = the two halves of a
    uniformly twisting tube; a joint concentrates the change of motion and gives more).

    Parameters
    ----------
    target : Mesh
        Target reference (gradients are taken relative to it).
    transferred : Frames[Vertices]
        Transferred poses, each (V, 3); read one at a time.
    threshold : float
        Boundary threshold on the per-face deformation distance (dimensionless);
        0 = the median per-face distance, at least 1e-3 (``automatic_threshold``).
    min_faces : int
        Minimum patch size in faces; 0 = 1 % of the face count.
    rings : int
        Face rings added around the boundary candidates (closes one-face bridges).
    refine : bool
        Rigid-motion refinement, split and merge (False = Lee et al. as published).
    merge_ratio : float
        Rigid split / merge ratio (dimensionless; ``RIGID_MERGE_RATIO`` = 4 = two halves
        of a uniformly twisting tube); 0 = refinement only.
    rigid_poses : int
        Poses the rigid steps fit, evenly spaced over the frames (``evenly_spaced``;
        memory does not grow with the animation's length); 0 = all.

    Returns
    -------
    Segmentation
        ``info`` holds the threshold and minimum size used.
    """
    F = target.faces
    pairs = face_adjacency(F)
    distance = deformation_distances(
        target.vertices, _poses(transferred, len(target.vertices)), F, pairs
    )
    moments = None
    if refine:
        subset = transferred.select(evenly_spaced(transferred.numbers, rigid_poses))
        moments = face_moments(target.vertices, _poses(subset, len(target.vertices)), F)
    labels, info = segment_by_distance(
        distance,
        pairs,
        len(F),
        threshold=threshold,
        min_faces=min_faces,
        rings=rings,
        moments=moments,
        merge_ratio=merge_ratio,
    )
    info["method"] = "segmentation.deformation_distance"
    info["frames"] = len(transferred)
    return Segmentation(labels, patch_graph(labels, target.vertices, F, pairs), info)


# -- segmentation.rotation_clusters ----------------------------------------------------


def rotation_sequences(V_ref: np.ndarray, poses: Iterable[np.ndarray], F: np.ndarray) -> np.ndarray:
    """Per face, the rotation part of its gradient in every pose, flattened.

    Returns
    -------
    (F, 9·N) float64
        Row f = the N rotation matrices R_f (polar factor of Q_f, seed Eq. 1 and 7),
        each flattened row-major; dimensionless.
    """
    columns = [polar(gradients(V_ref, V, F))[0].reshape(len(F), 9) for V in poses]
    if not columns:
        return np.zeros((len(F), 0))
    return np.concatenate(columns, axis=1)


def agglomerate(
    X: np.ndarray, pairs: np.ndarray, *, tolerance: float = ROTATION_TOLERANCE
) -> np.ndarray:
    """Connectivity-constrained Ward agglomeration of rotation sequences.

    Every face starts as its own cluster; adjacent clusters (over the dual graph) merge in
    order of Ward's cost n_a n_b / (n_a + n_b) · ||μ_a − μ_b||², as long as the merged
    cluster's mean squared deviation per pose stays within the chordal equivalent of
    ``tolerance`` (8 sin²(θ/2) for an RMS rotation angle θ). Merges are made in rounds
    of reciprocal nearest neighbours (each cluster's cheapest admissible neighbour; the
    mutual pairs merge at once), which for Ward's cost gives the same hierarchy as
    one-at-a-time merging; clusters are connected by construction.

    Parameters
    ----------
    X : (F, 9·N) float64, flattened rotation matrices (``rotation_sequences``)
    pairs : (E, 2) int64, adjacent face pairs
    tolerance : float, radians

    Returns
    -------
    (F,) int64 labels 0..P-1, each patch connected.
    """
    face_count, width = X.shape
    poses = max(width // 9, 1)
    limit = poses * 8.0 * math.sin(tolerance / 2.0) ** 2
    n = np.ones(face_count)
    total = X.astype(np.float64).copy()
    sse = np.zeros(face_count)
    labels = np.arange(face_count)
    edges = pairs.copy()
    while True:  # rounds of reciprocal-nearest-neighbour merges (tens, not per face)
        edges = np.unique(np.sort(edges, axis=1), axis=0)
        edges = edges[edges[:, 0] != edges[:, 1]]
        if len(edges) == 0:
            break
        a, b = edges[:, 0], edges[:, 1]
        mean_a, mean_b = total[a] / n[a, None], total[b] / n[b, None]
        ward = n[a] * n[b] / (n[a] + n[b]) * ((mean_a - mean_b) ** 2).sum(axis=1)
        admissible = (sse[a] + sse[b] + ward) / (n[a] + n[b]) <= limit
        if not admissible.any():
            break
        src = np.concatenate([a[admissible], b[admissible]])
        dst = np.concatenate([b[admissible], a[admissible]])
        cost = np.concatenate([ward[admissible], ward[admissible]])
        order = np.lexsort((dst, cost, src))
        clusters, first = np.unique(src[order], return_index=True)
        best = np.full(face_count, -1)
        best[clusters] = dst[order][first]
        mutual = (best[best[clusters]] == clusters) & (clusters < best[clusters])
        keep, gone = clusters[mutual], best[clusters][mutual]
        merged_ward = (
            n[keep]
            * n[gone]
            / (n[keep] + n[gone])
            * ((total[keep] / n[keep, None] - total[gone] / n[gone, None]) ** 2).sum(axis=1)
        )
        sse[keep] += sse[gone] + merged_ward
        n[keep] += n[gone]
        total[keep] += total[gone]
        n[gone], total[gone], sse[gone] = 1.0, 0.0, 0.0  # dead clusters, never referenced
        mapping = np.arange(face_count)
        mapping[gone] = keep
        labels, edges = mapping[labels], mapping[edges]
    return _renumber(labels)


@node("segmentation.rotation_clusters", version=5)
def rotation_clusters(
    target: Mesh,
    transferred: Frames[Vertices],
    *,
    tolerance: Annotated[float, "RMS rotation angle (radians) of a face from its cluster"] = (
        ROTATION_TOLERANCE
    ),
    min_faces: Annotated[int, "smaller patches merge into a neighbour; 0 = 1% of faces"] = 0,
    refine: Annotated[bool, "move boundaries to where the patches' rigid motions fit"] = True,
    merge_ratio: Annotated[
        float, "merge neighbours if one rigid motion leaves <= this x their misfit; 0 = off"
    ] = RIGID_MERGE_RATIO,
    rigid_poses: Annotated[
        int, "rigid fits use at most this many poses, evenly spaced; 0 = all"
    ] = RIGID_POSES,
) -> Segmentation:
    """Patches of faces that rotate alike over all poses, made connected.

    Each face is described by its rotation sequence (polar factor of its gradient
    relative to the target reference in every transferred pose); connectivity-constrained
    Ward agglomeration (``agglomerate``) groups adjacent faces while each group's RMS
    rotation deviation stays within ``tolerance``; groups smaller than ``min_faces``
    merge into the neighbour whose mean rotation sequence is closest; then, with
    ``refine``, the boundaries move to where the patches' rigid motions per pose (seed
    Eq. 3) fit the faces best (``refine_rigid``), patches spanning a joint split
    (``split_rigid``), adjacent patches that one rigid motion fits nearly as well as two
    merge one pair at a time, refined after each (``merge_rigid``), and patches that
    became too small merge.

    Parameters
    ----------
    target : Mesh
    transferred : Frames[Vertices], each (V, 3)
    tolerance : float, radians
    min_faces : int, 0 = 1 % of the face count
    refine : bool, rigid-motion refinement, split and merge of the patches
    merge_ratio : float, ``split_rigid`` / ``merge_rigid``'s ratio (dimensionless);
        0 = refinement only
    rigid_poses : int, poses the rigid steps fit, evenly spaced (``evenly_spaced``); 0 = all

    Returns
    -------
    Segmentation
    """
    F = target.faces
    pairs = face_adjacency(F)
    X = rotation_sequences(target.vertices, _poses(transferred, len(target.vertices)), F)
    labels = agglomerate(X, pairs, tolerance=tolerance)
    clusters = int(labels.max()) + 1 if labels.size else 0
    cost = np.linalg.norm(X[pairs[:, 0]] - X[pairs[:, 1]], axis=1)
    smallest = int(min_faces) if min_faces > 0 else automatic_min_faces(len(F))
    labels = _merge_small(labels, pairs, cost, smallest)
    merged = int(labels.max()) + 1 if labels.size else 0
    if refine:
        subset = transferred.select(evenly_spaced(transferred.numbers, rigid_poses))
        moments = face_moments(target.vertices, _poses(subset, len(target.vertices)), F)
        labels = refine_rigid(labels, pairs, moments)
        if merge_ratio > 0:
            labels = split_rigid(labels, pairs, moments, ratio=merge_ratio)
            labels = merge_rigid(labels, pairs, moments, ratio=merge_ratio)
        labels = _merge_small(labels, pairs, cost, smallest)  # a patch may have shrunk
    info = {
        "method": "segmentation.rotation_clusters",
        "merged_patches": merged,
        "rigid_refinement": bool(refine),
        "merge_ratio": float(merge_ratio) if refine else 0.0,
        "clusters": clusters,
        "patches": int(labels.max()) + 1 if labels.size else 0,
        "min_faces": smallest,
        "tolerance": float(tolerance),
        "frames": len(transferred),
    }
    return Segmentation(labels, patch_graph(labels, target.vertices, F, pairs), info)


# -- segmentation.from_file ------------------------------------------------------------


def read_labels(path: str | Path) -> np.ndarray:
    """Face labels from a ``.npy`` file or a text file (whitespace-separated integers).

    Returns
    -------
    (N,) int64

    Raises
    ------
    SegmentationError
        If the file cannot be read or holds non-integer values (names the file).
    """
    path = Path(path)
    try:
        raw = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, ndmin=1)
    except (OSError, ValueError) as error:
        raise SegmentationError(f"{path}: cannot read face labels ({error})") from error
    raw = np.asarray(raw).ravel()
    if raw.size and not np.all(np.isfinite(raw) & (raw == np.round(raw))):
        raise SegmentationError(f"{path}: face labels must be integers")
    return raw.astype(np.int64)


@node("segmentation.from_file", version=1)
def from_file(
    target: Mesh,
    *,
    path: Annotated[InputFile, "face labels: .npy or text, one integer per face"],
) -> Segmentation:
    """Patches read from a file of per-face labels (any integers; renumbered 0..P-1).

    Parameters
    ----------
    target : Mesh
        The labels must have one entry per face of this mesh.
    path : InputFile
        ``.npy`` array or text file of F integers.

    Returns
    -------
    Segmentation

    Raises
    ------
    SegmentationError
        If the file's label count differs from the face count (names the file).
    """
    labels = read_labels(path)
    F = target.faces
    if len(labels) != len(F):
        raise SegmentationError(
            f"{path}: {len(labels)} labels but {target.name or 'the target'} has {len(F)} faces"
        )
    labels = _renumber(labels)
    pairs = face_adjacency(F)
    info = {"method": "segmentation.from_file", "path": str(path), "patches": int(labels.max()) + 1}
    return Segmentation(labels, patch_graph(labels, target.vertices, F, pairs), info)
