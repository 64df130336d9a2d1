"""Rigid motions of patches (seed Eq. 3): the refine / split / merge steps of segmentation.

On top of either automatic variant's patches, the rigid steps judge patches by the best
rigid motion per pose of their vertices (seed Eq. 3, Kabsch, from area-weighted moments so
that any union of faces is fitted without revisiting them): ``refine_rigid`` moves
boundary faces to the neighbouring patch whose motion fits them best, ``split_rigid``
cuts patches that span a joint and ``merge_rigid`` joins neighbours that one rigid motion
fits nearly as well as two (the same test both ways: E(A ∪ B) ≤ 4 (E(A) + E(B)), 4 being
the two halves of a uniformly twisting tube). ``rigid_tail`` is the sequence both
variants end with.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Annotated

import numpy as np
import scipy.sparse as sp

from ebdt.nodes.geometry import (
    face_areas,
    polar,
)
from ebdt.nodes.segmentation.patches import (
    checked_poses,
    evenly_spaced,
    keep_connected,
    merge_small,
    patch_sums,
    renumber,
)
from ebdt.nodes.types import Mesh, Vertices
from ebdt.runner.types import Frames

REFINE_ITERATIONS = 100
"""Most rounds of ``refine_rigid`` (it stops earlier once no face moves)."""

RIGID_POSES = 24
"""Default number of poses the rigid steps fit (``evenly_spaced``): bounded memory."""

ROUND_OFF = 1e-12
"""``merge_rigid``: relative squared misfit that counts as exactly rigid (1e-6 of the size)."""

RIGID_MERGE_RATIO = 4.0
"""``merge_rigid``: adjacent patches merge when one rigid motion leaves at most this many
times their separate misfit (4 = the two halves of a uniformly twisting tube)."""

# The parameters of the rigid tail, shared by the automatic segmentation variants.
RefineParam = Annotated[bool, "move boundaries to where the patches' rigid motions fit"]
MergeRatioParam = Annotated[
    float, "merge neighbours if one rigid motion leaves <= this x their misfit; 0 = off"
]
RigidPosesParam = Annotated[int, "rigid fits use at most this many poses, evenly spaced; 0 = all"]

SIDE_FACTOR = 3.0
"""``merge_rigid``: neither patch's misfit may grow more than SIDE_FACTOR · ratio-fold."""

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
    cut off from their patch by the moves rejoin a neighbour (``grow``).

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
    labels = renumber(labels)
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
        labels = renumber(labels)
    return keep_connected(labels, pairs)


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
    labels = renumber(labels)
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
    return renumber(labels)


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
        key, _, _ = patch_sums(labels, pairs, np.ones(len(pairs)))
        if len(key) == 0:
            return labels
        patch = patch_moments(moments, labels, int(labels.max()) + 1)
        a, b = key[:, 0], key[:, 1]
        growth = _merge_growth(patch, a, b, ratio)
        best = int(np.argmin(growth))  # smallest E(A ∪ B) / (E(A) + E(B))
        if not growth[best] <= ratio:
            return labels
        labels = renumber(np.where(labels == b[best], a[best], labels))


# -- the rigid tail both variants end with ----------------------------------------------


def rigid_moments(target: Mesh, transferred: Frames[Vertices], poses: int) -> RigidMoments:
    """Face moments (``face_moments``) over at most ``poses`` evenly spaced frames (0 = all).

    The rigid steps keep (N, F, 13) floats per pose, so they fit a bounded subset
    (``evenly_spaced``): memory does not grow with the animation's length.
    """
    subset = transferred.select(evenly_spaced(transferred.numbers, poses))
    count = len(target.vertices)
    return face_moments(target.vertices, checked_poses(subset, count), target.faces)


def rigid_tail(
    labels: np.ndarray,
    pairs: np.ndarray,
    moments: RigidMoments,
    cost: np.ndarray,
    *,
    min_faces: int,
    merge_ratio: float = RIGID_MERGE_RATIO,
) -> np.ndarray:
    """The rigid steps that end every automatic segmentation (seed Eq. 3).

    ``refine_rigid`` moves the boundaries to where the patches' rigid motions per pose fit
    the faces best; with ``merge_ratio`` > 0, ``split_rigid`` cuts patches that span a
    joint and ``merge_rigid`` joins neighbours that one rigid motion fits nearly as well
    as two; last, patches that became smaller than ``min_faces`` merge into their most
    similar neighbour by ``cost`` (``merge_small``).

    Parameters
    ----------
    labels : (F,) int64, patches 0..P-1 (every face labelled)
    pairs : (E, 2) int64, adjacent face pairs
    moments : RigidMoments of the F faces (``rigid_moments``)
    cost : (E,) float64, dissimilarity of each dual edge's two faces (for ``merge_small``)
    min_faces : int, smallest patch kept (faces)
    merge_ratio : float, split / merge ratio (dimensionless); 0 = refinement only

    Returns
    -------
    (F,) int64 labels 0..P'-1.
    """
    labels = refine_rigid(labels, pairs, moments)
    if merge_ratio > 0:
        labels = split_rigid(labels, pairs, moments, ratio=merge_ratio)
        labels = merge_rigid(labels, pairs, moments, ratio=merge_ratio)
    return merge_small(labels, pairs, cost, min_faces)  # a patch may have shrunk
