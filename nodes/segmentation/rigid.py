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
from typing import TYPE_CHECKING, Annotated

import numpy as np

from ebdt.nodes.geometry import (
    face_areas,
    polar,
)
from ebdt.nodes.segmentation.patches import (
    Helpers,
    checked_poses,
    evenly_spaced,
    keep_connected,
    merge_small,
    patch_sums,
    renumber,
    threaded,
)
from ebdt.nodes.types import Mesh, Vertices
from ebdt.runner.types import Frames

if TYPE_CHECKING:
    import scipy.sparse as sp

REFINE_ITERATIONS = 100
"""Most rounds of ``refine_rigid`` (it stops earlier once no face moves)."""

MOMENT_CHUNK = 1024
"""``face_moments`` fills the moments of this many faces at a time (one thread's task;
their corners in every pose: 1024 · 9 N floats, 1.8 MB at N = 24)."""

RESIDUAL_CHUNK = 256
"""``_refine`` shares a round's candidate moves out to threads in slices of at least this
many (smaller rounds stay in the calling thread: handing over costs tens of µs)."""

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
    N = number of poses, K = number of faces (or of patches, after ``patch_moments``).

    Stored packed, one row per item (``data``, (K, 5 + 13 N): n, Sx, Sxx, then per pose
    Sy, Syy, Syx), so that the moments of some items (``take``) and the sums over a patch
    (``patch_moments``) are one gather or one sparse product of contiguous rows; the
    attributes below are views of it.

    Attributes
    ----------
    n : (K,) float64, total weight (area, length²)
    Sx : (K, 3) float64, Σ w x
    Sxx : (K,) float64, Σ w |x|²
    Sy : (N, K, 3) float64, Σ w y
    Syy : (N, K) float64, Σ w |y|²
    Syx : (N, K, 3, 3) float64, Σ w y xᵀ
    """

    data: np.ndarray

    @classmethod
    def pack(
        cls,
        n: np.ndarray,
        Sx: np.ndarray,
        Sxx: np.ndarray,
        Sy: np.ndarray,
        Syy: np.ndarray,
        Syx: np.ndarray,
    ) -> RigidMoments:
        """The moments from their parts (shapes as the attributes)."""
        count, poses = len(n), Sy.shape[0]
        data = np.empty((count, 5 + 13 * poses))
        data[:, 0], data[:, 1:4], data[:, 4] = n, Sx, Sxx
        block = data[:, 5:].reshape(count, poses, 13)
        block[..., 0:3] = np.moveaxis(Sy, 0, 1)
        block[..., 3] = Syy.T
        block[..., 4:] = np.moveaxis(Syx, 0, 1).reshape(count, poses, 9)
        return cls(data)

    @property
    def poses(self) -> int:
        """N, the number of poses."""
        return (self.data.shape[1] - 5) // 13

    def _block(self) -> np.ndarray:  # (K, N, 13) view: Sy, Syy, Syx per pose
        return self.data[:, 5:].reshape(len(self.data), self.poses, 13)

    @property
    def n(self) -> np.ndarray:
        return self.data[:, 0]

    @property
    def Sx(self) -> np.ndarray:  # noqa: N802 (the moments' names)
        return self.data[:, 1:4]

    @property
    def Sxx(self) -> np.ndarray:  # noqa: N802 (the moments' names)
        return self.data[:, 4]

    @property
    def Sy(self) -> np.ndarray:  # noqa: N802 (the moments' names)
        return self._block()[..., 0:3].transpose(1, 0, 2)

    @property
    def Syy(self) -> np.ndarray:  # noqa: N802 (the moments' names)
        return self._block()[..., 3].T

    @property
    def Syx(self) -> np.ndarray:  # noqa: N802 (the moments' names)
        block = self._block()
        return block[..., 4:].reshape(len(self.data), self.poses, 3, 3).transpose(1, 0, 2, 3)

    def take(self, index: np.ndarray) -> RigidMoments:
        """The moments of the faces (or patches) ``index`` (int or bool array)."""
        return RigidMoments(self.data[index])


def face_moments(V_ref: np.ndarray, poses: Iterable[np.ndarray], F: np.ndarray) -> RigidMoments:
    """Per-face point moments over all poses (``RigidMoments``).

    Parameters
    ----------
    V_ref : (V, 3) float64, reference vertices
    poses : iterable of (V, 3) float64 posed vertices (all read first and held side by
        side: they take 3 V floats each, the moments 13 F)
    F : (F, 3) int64

    Returns
    -------
    RigidMoments with N = number of poses.
    """
    w = face_areas(V_ref, F) / 3.0
    # every pose's vertices side by side, (V, N, 3): a corner's positions in all poses
    # are one contiguous row, and a face's Syx in all poses one small product
    stacked = _side_by_side(poses, len(V_ref))
    count, N = len(F), stacked.shape[1]
    data = np.empty((count, 5 + 13 * N))
    block = data[:, 5:].reshape(count, N, 13)

    def fill(start: int) -> None:  # the rows of a chunk of faces, every pose
        rows = slice(start, min(start + MOMENT_CHUNK, count))
        corners, weight = F[rows], w[rows]
        m = len(corners)
        X = V_ref[corners]  # (m, 3 corners, 3)
        wX = weight[:, None, None] * X
        data[rows, 0] = 3.0 * weight
        data[rows, 1:4] = wX[:, 0] + wX[:, 1] + wX[:, 2]  # Sx
        data[rows, 4] = np.einsum("fcj,fcj->f", wX, X)  # Sxx
        Y = stacked[corners]  # (m, 3 corners, N, 3)
        out = block[rows]  # (m, N, 13)
        out[..., 0:3] = (Y[:, 0] + Y[:, 1] + Y[:, 2]) * weight[:, None, None]  # Sy
        Z = np.square(Y)
        Z = Z[:, 0] + Z[:, 1] + Z[:, 2]  # (m, N, 3): Σ over the corners
        out[..., 3] = (Z[..., 0] + Z[..., 1] + Z[..., 2]) * weight[:, None]  # Syy
        # Syx = Σ_c y_c (w x_c)ᵀ: per face, (3 N × 3 corners) @ (3 corners × 3)
        Yt = Y.reshape(m, 3, 3 * N).transpose(0, 2, 1)
        out[..., 4:] = np.matmul(Yt, wX).reshape(m, N, 9)

    for _ in threaded(fill, range(0, count, MOMENT_CHUNK)):  # chunks of faces, all cores
        pass
    return RigidMoments(data)


def _side_by_side(poses: Iterable[np.ndarray], vertex_count: int) -> np.ndarray:
    """The poses' vertices as one (V, N, 3) float64 array (the poses themselves freed)."""
    posed = [np.asarray(V, dtype=np.float64) for V in poses]
    if not posed:
        return np.zeros((vertex_count, 0, 3))
    return np.stack(posed, axis=1)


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
    return RigidMoments(_sums(moments, labels, count))


def _sums(
    moments: RigidMoments, labels: np.ndarray, count: int, rows: np.ndarray | None = None
) -> np.ndarray:
    """``patch_moments``' packed rows, (count, 5 + 13 N); with ``rows``, ``labels`` are
    those of the faces ``rows`` of ``moments`` (a part of the mesh, not copied)."""
    import scipy.sparse as sp

    inside = labels >= 0
    faces = np.flatnonzero(inside) if rows is None else rows[inside]
    M = sp.csr_matrix(
        (np.ones(faces.size), (labels[inside], faces)), shape=(count, len(moments.data))
    )
    return np.asarray(M @ moments.data)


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
    return _residuals(_coefficients(R, t), moments)


Coefficients = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Rigid motions per pose as the coefficients of their squared misfit in the moments:
(K, N, 13) for the packed Sy, Syy, Syx of each pose, (K, N, 3) Rᵀ t and (K, N) |t|²."""


def _coefficients(R: np.ndarray, t: np.ndarray) -> Coefficients:
    """``Coefficients`` of the motions R (N, K, 3, 3), t (N, K, 3)."""
    poses, count = t.shape[:2]
    c = np.empty((count, poses, 13))
    c[..., 0:3] = -2.0 * t.transpose(1, 0, 2)
    c[..., 3] = 1.0
    c[..., 4:] = -2.0 * R.transpose(1, 0, 2, 3).reshape(count, poses, 9)
    u = np.einsum("nkji,nkj->kni", R, t)  # Rᵀ t
    return c, u, (t * t).sum(-1).T


def _residuals(coefficients: Coefficients, moments: RigidMoments) -> np.ndarray:
    """``rigid_residuals`` from the motions' ``Coefficients``: per pose
    Sxx + Syy + n |t|² − 2 R : Syx + 2 (Rᵀ t) · Sx − 2 t · Sy, clamped at 0."""
    c, u, tt = coefficients
    m = moments
    squared = np.einsum("knd,knd->kn", c, m._block())
    squared += m.Sxx[:, None] + m.n[:, None] * tt + 2.0 * np.einsum("kni,ki->kn", u, m.Sx)
    return np.maximum(squared, 0.0).sum(axis=1) / m.n


def neighbour_table(pairs: np.ndarray, face_count: int) -> np.ndarray:
    """Dual-graph neighbours of every face, (F, k) int64, k = the largest degree (3 on a
    triangle mesh); rows with fewer neighbours are padded with the face itself."""
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    degree = np.bincount(a, minlength=face_count)
    width = int(degree.max()) if degree.size else 0
    table = np.repeat(np.arange(face_count)[:, None], max(width, 1), axis=1)
    order = np.argsort(a, kind="stable")
    a, b = a[order], b[order]
    start = np.concatenate([[0], np.cumsum(degree)[:-1]]) if face_count else degree
    table[a, np.arange(a.size) - start[a]] = b
    return table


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

    Each round costs what the boundary costs, not the mesh: the patches' moments are
    updated by the moments of the faces that moved, and the boundary faces by the moved
    faces' neighbourhoods.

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
    labels, _, _ = _refine(
        renumber(labels), neighbour_table(pairs, len(labels)), moments, iterations
    )
    return keep_connected(labels, pairs)


def _refine(
    labels: np.ndarray,
    table: np.ndarray,
    moments: RigidMoments,
    iterations: int,
    changed: np.ndarray | None = None,
    patch: np.ndarray | None = None,
    rows: np.ndarray | None = None,
) -> tuple[np.ndarray, bool, np.ndarray]:
    """``refine_rigid``'s rounds on labels 0..P-1 (``table``: ``neighbour_table``).

    A face whose own and neighbouring patches kept their faces since it was last looked
    at meets the same motions again and stays: each round looks only at the boundary
    faces next to a patch that changed in the round before (in the first round, the
    patches ``changed``; None = all). ``patch``: the patches' packed moments if known;
    ``rows``: the faces are the rows ``rows`` of ``moments`` (a part of the mesh).
    Returns the labels (the same array, updated; a patch may have vanished, a patch may
    be in pieces), whether no face moves any more (False: ``iterations`` ran out) and
    the patches' packed moments, (P, 5 + 13 N).
    """
    count = int(labels.max()) + 1 if labels.size else 0
    patch = _sums(moments, labels, count, rows) if patch is None else patch.copy()
    sizes = np.bincount(labels, minlength=count)
    on_boundary = (labels[table] != labels[:, None]).any(axis=1)
    c = np.zeros((count, moments.poses, 13))
    u = np.zeros((count, moments.poses, 3))
    tt = np.zeros((count, moments.poses))
    fit = sizes > 0  # the patches whose motions are to be fitted
    dirty = np.ones(count, dtype=bool) if changed is None else changed.copy()
    with Helpers() as helpers:  # threads for the candidates' misfits
        for _ in range(iterations):
            if fit.any():
                index = np.flatnonzero(fit)
                motions = rigid_motions(RigidMoments(patch[index]))
                c[index], u[index], tt[index] = _coefficients(*motions)
            boundary = np.flatnonzero(on_boundary)
            other = labels[table[boundary]]
            active = dirty[labels[boundary]] | dirty[other].any(axis=1)
            boundary, other = boundary[active], other[active]
            row, column = np.nonzero(other != labels[boundary, None])
            if row.size == 0:
                return labels, True, patch
            # (face, neighbouring patch) candidates, each once, sorted by face then patch
            key = np.unique(boundary[row] * count + other[row, column])
            face, other_patch = key // count, key % count
            where = face if rows is None else rows[face]
            cost, own = _misfits((c, u, tt), moments, where, other_patch, labels[face], helpers)
            order = np.lexsort((cost, face))  # per face, best neighbouring patch first
            faces, first = np.unique(face[order], return_index=True)
            best = order[first]
            move = cost[best] < own[best]
            if not move.any():
                return labels, True, patch
            moved, to, source = faces[move], other_patch[best][move], labels[faces[move]]
            following = moments.data[moved if rows is None else rows[moved]]
            patch += _transfers(to, source, count) @ following  # the moments follow the faces
            sizes += np.bincount(to, minlength=count) - np.bincount(source, minlength=count)
            labels[moved] = to
            dirty[:] = False
            dirty[to] = dirty[source] = True
            fit = dirty & (sizes > 0)
            touched = np.unique(np.concatenate([moved, table[moved].ravel()]))
            on_boundary[touched] = (labels[table[touched]] != labels[touched, None]).any(axis=1)
    return labels, False, patch


def _misfits(
    coefficients: Coefficients,
    moments: RigidMoments,
    faces: np.ndarray,
    other: np.ndarray,
    own: np.ndarray,
    helpers: Helpers,
) -> tuple[np.ndarray, np.ndarray]:
    """``_refine``'s candidate moves: the misfit (``_residuals``) of the moments' rows
    ``faces`` under the motions of the patches ``other`` and of the patches ``own``
    (each (K,); ``coefficients`` of every patch), both (K,) float64, in slices of at
    least ``RESIDUAL_CHUNK`` rows on ``helpers``' threads (row by row: the same figures
    whatever the slices)."""
    c, u, tt = coefficients

    def part(piece: slice) -> tuple[np.ndarray, np.ndarray]:
        sub = moments.take(faces[piece])
        there, here = other[piece], own[piece]
        return (
            _residuals((c[there], u[there], tt[there]), sub),
            _residuals((c[here], u[here], tt[here]), sub),
        )

    parts = helpers.map(part, len(faces), RESIDUAL_CHUNK)
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _transfers(to: np.ndarray, source: np.ndarray, count: int) -> np.ndarray | sp.csr_matrix:
    """(count, M) matrix: +1 at (to[j], j), −1 at (source[j], j) (to[j] ≠ source[j]);
    dense while small (a product with it is then one BLAS call)."""
    import scipy.sparse as sp

    column = np.arange(to.size)
    if count * to.size > 2**22:
        values = np.concatenate([np.ones(to.size), -np.ones(to.size)])
        where = (np.concatenate([to, source]), np.concatenate([column, column]))
        return sp.csr_matrix((values, where), shape=(count, to.size))
    matrix = np.zeros((count, to.size))
    matrix[to, column] = 1.0
    matrix[source, column] = -1.0
    return matrix


def _sum_moments(moments: RigidMoments, a: np.ndarray, b: np.ndarray) -> RigidMoments:
    """Moments of the unions of items ``a[k]`` and ``b[k]`` (index arrays of equal length)."""
    return RigidMoments(moments.data[a] + moments.data[b])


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
    Sx / n, area-weighted), the cut is moved by ``refine_rigid`` inside the patch to where
    the two pieces' rigid motions hand over, and the split is kept if ``merge_rigid`` would
    not join the pieces again (E(P) > ``ratio`` · (E(P1) + E(P2)), or the side test fails).
    Pieces are split again until none splits.

    The patches waiting for a cut are cut together: one refinement moves the cuts of all
    of them at once (``_refine`` over their faces without the dual edges from one patch
    to another, so that each patch's faces see only its own two halves and each cut moves
    as it would on its own), in the rounds of the slowest patch instead of the sum over
    the patches; the merge test of all the cut patches is one batch too. (``polar`` picks
    its method by the size of a batch, so the motions' last bits may differ from those
    of one patch at a time; on the tests and benchmarks the labels are the same.)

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
    pending = np.arange(int(labels.max()) + 1 if labels.size else 0)
    while pending.size:  # one pass per generation of pieces (a few), never per face
        pending = pending[np.bincount(labels)[pending] >= 2]
        if pending.size == 0:
            break
        faces, starts, sub_pairs = _pieces(labels, pending, pairs)
        group = np.repeat(np.arange(len(pending)), np.diff(starts))  # patch of each face
        halves = 2 * group + _cuts(moments, faces, starts)  # patch k: halves 2 k, 2 k + 1
        table = neighbour_table(sub_pairs, len(faces))  # refine_rigid on the patches' faces
        halves, _, _ = _refine(halves, table, moments, REFINE_ITERATIONS, rows=faces)
        halves = keep_connected(halves, sub_pairs)
        # per patch: 0 = the half of its first face, 1 = the other one if it survived
        second = (halves != halves[starts[:-1]][group]).astype(np.int64)
        pieces = np.bincount(group, weights=second, minlength=len(pending)) > 0
        split = _separate(moments, faces, group, second, pieces, ratio)
        new = int(labels.max()) + 1 + np.arange(split.size)
        moving = np.isin(group, split) & (second == 1)
        labels[faces[moving]] = new[np.searchsorted(split, group[moving])]
        pending = np.concatenate([pending[split], new])
    return renumber(labels)


def _pieces(
    labels: np.ndarray, patches: np.ndarray, pairs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The faces of ``patches`` (sorted, (K,)) patch after patch, each patch's ascending,
    (M,); where each patch's faces start, (K + 1,); and the dual edges inside each patch
    in the numbering of that list, (E', 2), in the order of ``pairs``."""
    chosen = np.zeros(int(labels.max()) + 1, dtype=bool)
    chosen[patches] = True
    order = np.argsort(labels, kind="stable")  # faces patch after patch, each ascending
    faces = order[chosen[labels[order]]]
    starts = np.concatenate([[0], np.cumsum(np.bincount(labels[faces])[patches])])
    local = np.full(len(labels), -1)
    local[faces] = np.arange(len(faces))
    la, lb = labels[pairs[:, 0]], labels[pairs[:, 1]]
    inside = (la == lb) & chosen[la]
    return faces, starts, local[pairs[inside]]


def _cuts(moments: RigidMoments, faces: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """``split_rigid``'s first cut of each patch (``_pieces``' ``faces`` and ``starts``):
    0 / 1 for the faces below / above the median along the longest principal axis of the
    reference face centroids (area-weighted), 0 on the patch's first face, (M,) int64."""
    centroid = moments.Sx[faces] / moments.n[faces, None]  # reference face centroids
    halves = np.empty(len(faces), dtype=np.int64)
    for start, end in zip(starts[:-1], starts[1:], strict=True):  # loops over patches
        x, weight = centroid[start:end], moments.n[faces[start:end]]
        weight = weight / weight.sum()
        x = x - weight @ x
        _, _, axes = np.linalg.svd(x * np.sqrt(weight)[:, None], full_matrices=False)
        along = x @ axes[0]
        halves[start:end] = renumber((along > np.median(along)).astype(np.int64))
    return halves


def _separate(
    moments: RigidMoments,
    faces: np.ndarray,
    group: np.ndarray,
    second: np.ndarray,
    pieces: np.ndarray,
    ratio: float,
) -> np.ndarray:
    """The patches (indices into ``pieces``, (K,) bool: cut in two) whose two pieces
    ``merge_rigid`` would not join again, ascending; ``faces``, ``group``: the patches'
    faces and the patch of each, ``second``: 0 / 1 the piece of each."""
    cut = np.flatnonzero(pieces)
    rank = np.full(len(pieces), -1)
    rank[cut] = np.arange(cut.size)
    halves = np.where(pieces[group], 2 * rank[group] + second, -1)
    two = RigidMoments(_sums(moments, halves, 2 * cut.size, faces))
    first = 2 * np.arange(cut.size)
    growth = _merge_growth(two, first, first + 1, ratio)
    return cut[~(growth <= ratio)]  # otherwise the pieces would merge again: no joint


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
    table = neighbour_table(pairs, len(labels))
    labels = renumber(labels)
    changed: np.ndarray | None = None
    known: np.ndarray | None = None  # the patches' packed moments, if carried over
    while True:  # one merge per round: fewer rounds than patches
        refined, settled, moved = _refine(labels, table, moments, REFINE_ITERATIONS, changed, known)
        labels = keep_connected(refined, pairs)
        # settled: no face moves and no piece rejoined another patch; then the next
        # round's refinement starts from the merged patch alone, and the moments carry
        count = int(labels.max()) + 1
        if settled and np.array_equal(labels, renumber(refined)):
            old = np.empty(count, dtype=np.int64)
            old[labels] = refined
            patch = moved[old]
        else:
            settled, patch = False, patch_moments(moments, labels, count).data
        key, _, _ = patch_sums(labels, pairs, np.ones(len(pairs)))
        if len(key) == 0:
            return labels
        a, b = key[:, 0], key[:, 1]
        growth = _merge_growth(RigidMoments(patch), a, b, ratio)
        best = int(np.argmin(growth))  # smallest E(A ∪ B) / (E(A) + E(B))
        if not growth[best] <= ratio:
            return labels
        joined = renumber(np.where(labels == b[best], a[best], labels))
        new = np.empty(count, dtype=np.int64)
        new[labels] = joined
        known = np.zeros((int(joined.max()) + 1, patch.shape[1]))
        np.add.at(known, new, patch)  # the pair's rows summed, the others copied
        changed = None
        if settled:
            changed = np.zeros(len(known), dtype=bool)
            changed[new[a[best]]] = True
        labels = joined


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
