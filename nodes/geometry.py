"""Geometry core: per-triangle frames, deformation gradients, polar decomposition, adjacency.

Notation (SPEC §3, seed §4): for triangle f with vertices v1, v2, v3 let
n = (v2 − v1) × (v3 − v1), v4 = v1 + n / sqrt(|n|) and V_f = [v2 − v1, v3 − v1, v4 − v1]
(columns). The deformation gradient of f from mesh A to mesh B is
Q_f = V_f(B) V_f(A)^−1 (seed Eq. 1).

Everything here is batched over faces (no Python loops over faces or vertices) and takes
plain arrays: ``V`` (V, 3) float64 vertex positions, ``F`` (F, 3) int64 vertex indices.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ebdt.nodes.types import MeshError

if TYPE_CHECKING:
    import scipy.sparse as sp

DEGENERATE_AREA = 1e-14
"""Relative area (face area / bbox diagonal²) under which a triangle counts as degenerate."""


class DegenerateFaceError(MeshError):
    """A triangle has (near) zero area, so its frame V_f cannot be inverted."""

    def __init__(self, faces: np.ndarray, where: str = "") -> None:
        faces = np.asarray(faces)
        shown = ", ".join(str(int(f)) for f in faces[:10])
        more = f" and {len(faces) - 10} more" if len(faces) > 10 else ""
        at = f" in {where}" if where else ""
        super().__init__(
            f"degenerate triangle(s){at}: face {shown}{more} (zero area): in Blender, "
            "Mesh > Clean Up > Degenerate Dissolve, or Merge by Distance, then export again"
        )
        self.faces = faces


def _edges(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two edge vectors v2 − v1, v3 − v1 of every face, each (F, 3)."""
    v1 = V[..., F[:, 0], :]
    return V[..., F[:, 1], :] - v1, V[..., F[:, 2], :] - v1


def frames(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Per-triangle frame matrices V_f = [v2 − v1, v3 − v1, v4 − v1] (seed §4).

    ``frame_columns`` in the faces-first layout.

    Parameters
    ----------
    V : (V, 3) float64
        Vertex positions.
    F : (F, 3) int64
        Triangles.

    Returns
    -------
    (F, 3, 3) float64
        Column k of ``frames[f]`` is edge k of face f; the third column is
        n / sqrt(|n|), n = (v2 − v1) × (v3 − v1), the same unit as the vertices.
        Degenerate triangles give a singular frame (zero third column); see
        ``degenerate_faces``.
    """
    O = np.empty((len(F), 3, 3))
    frame_columns(V, F, out=columns(O))
    return O  # third column v4 − v1 = n / sqrt(|n|), seed §4


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Triangle areas, (F,) float64 in squared vertex units."""
    e1, e2 = _edges(np.asarray(V, dtype=np.float64), np.asarray(F))
    return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=-1)


def face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unit face normals (F, 3) float64, right-handed in the face's vertex order.

    Degenerate triangles get a zero normal.
    """
    e1, e2 = _edges(np.asarray(V, dtype=np.float64), np.asarray(F))
    n = np.cross(e1, e2)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def bbox_diagonal(V: np.ndarray) -> float:
    """Length of the axis-aligned bounding-box diagonal of (V, 3) points (vertex units)."""
    V = np.asarray(V, dtype=np.float64)
    if len(V) == 0:
        return 0.0
    return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))


def degenerate_faces(
    V: np.ndarray, F: np.ndarray, tolerance: float = DEGENERATE_AREA
) -> np.ndarray:
    """Indices (D,) int64 of triangles whose area is below ``tolerance`` · bbox diagonal².

    The areas are measured on the mesh scaled to a unit diagonal, so the same faces count
    as degenerate at every scale (1e-20 or 1e20 units alike, no under- or overflow).
    """
    return np.flatnonzero(relative_areas(V, F) <= tolerance)


def relative_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Triangle areas of the mesh scaled to a unit bounding-box diagonal, (F,) float64."""
    diagonal = bbox_diagonal(V)
    return face_areas(V / diagonal if diagonal > 0 and np.isfinite(diagonal) else V, F)


def require_nondegenerate(
    V: np.ndarray, F: np.ndarray, where: str = "", face_ids: np.ndarray | None = None
) -> None:
    """Raise ``DegenerateFaceError`` naming the faces (and ``where``) if any has zero area.

    ``face_ids`` (F,) gives the faces' indices in the whole mesh when ``F`` is a subset.
    """
    bad = degenerate_faces(V, F)
    if bad.size:
        raise DegenerateFaceError(bad if face_ids is None else np.asarray(face_ids)[bad], where)


def require_vertices(V: np.ndarray, count: int, where: str) -> np.ndarray:
    """Check that ``V`` is a finite (count, 3) array; return it as float64.

    Raises
    ------
    MeshError
        Naming ``where`` (e.g. "source frame 12") and what is wrong.
    """
    V = np.asarray(V, dtype=np.float64)
    if V.shape != (count, 3):
        raise MeshError(f"{where}: expected ({count}, 3) vertices, got {V.shape}")
    if not np.isfinite(V).all():
        bad = int(np.flatnonzero(~np.isfinite(V).all(axis=1))[0])
        raise MeshError(f"{where}: vertex {bad} is not finite")
    return V


def inverse_frames(
    V: np.ndarray, F: np.ndarray, where: str = "", face_ids: np.ndarray | None = None
) -> np.ndarray:
    """V_f^−1 for every face, (F, 3, 3) in 1 / vertex unit.

    Raises ``DegenerateFaceError`` on zero-area faces, naming them by ``face_ids`` (their
    indices in the whole mesh, when ``F`` is a subset) and ``where``.
    """
    require_nondegenerate(V, F, where, face_ids)
    return inverse3(frames(V, F))


def inverse_frame_columns(
    V: np.ndarray, F: np.ndarray, where: str = "", face_ids: np.ndarray | None = None
) -> np.ndarray:
    """``inverse_frames`` component-major: V_f^−1, (3, 3, F) in 1 / vertex unit.

    The one-time half of gradients from a fixed reference (``gradient_columns``); raises
    ``DegenerateFaceError`` like ``inverse_frames``.
    """
    require_nondegenerate(V, F, where, face_ids)
    return inverse_columns(frame_columns(V, F))


# -- batched 3×3 algebra, component-major ------------------------------------------------
# numpy's batched matmul / inv / solve loop over the matrices one by one (a few µs each
# for 3×3); written out entry by entry over all faces at once they are 5–10× faster. The
# "columns" layout is component-major: M[r, c] is the (F,) array of entry (r, c) of every
# face's matrix, i.e. an (F, 3, 3) array M_f seen as ``M_f.transpose(1, 2, 0)`` (a view).


def columns(M: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> the component-major view (3, 3, ...) with [r, c] = entry (r, c)."""
    return np.moveaxis(M, (-2, -1), (0, 1))


def product3(A: np.ndarray, B: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Batched 3×3 product C = A B of component-major matrices, (3, 3, ...) each.

    ``out`` (3, 3, ...) may be any view (e.g. ``columns`` of an (F, 3, 3) array, to write
    the result in the faces-first layout without a copy); it must not share memory with
    A or B.
    """
    if out is None:
        out = np.empty(np.broadcast_shapes(A.shape, B.shape), dtype=np.float64)
    scratch = np.empty(out.shape[2:])
    for r in range(3):
        for c in range(3):
            np.multiply(A[r, 0], B[0, c], out=out[r, c, ...])
            for k in (1, 2):
                np.multiply(A[r, k], B[k, c], out=scratch)
                out[r, c, ...] += scratch
    return out


def inverse_columns(M: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Batched 3×3 inverse of component-major matrices (3, 3, ...): adjugate / determinant.

    The closed form M^−1 = adj(M) / det M (Cramer); for the well-conditioned frames of
    non-degenerate triangles it agrees with LU (``np.linalg.inv``) to a few ulps times the
    condition number. Singular matrices give inf / nan entries (no exception).
    """
    if out is None:
        out = np.empty(M.shape, dtype=np.float64)
    for r in range(3):  # adj(M)[r, c] = cofactor (c, r)
        r1, r2 = (r + 1) % 3, (r + 2) % 3
        for c in range(3):
            c1, c2 = (c + 1) % 3, (c + 2) % 3
            np.subtract(M[c1, r1] * M[c2, r2], M[c1, r2] * M[c2, r1], out=out[r, c, ...])
    det = M[0, 0] * out[0, 0] + M[0, 1] * out[1, 0] + M[0, 2] * out[2, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        np.divide(out, det, out=out)
    return out


def inverse3(M: np.ndarray) -> np.ndarray:
    """Batched 3×3 inverse of (..., 3, 3) float64 matrices, (..., 3, 3) contiguous.

    ``inverse_columns`` (adjugate / determinant) in the faces-first layout.
    """
    M = np.asarray(M, dtype=np.float64)
    out = np.empty(M.shape)
    inverse_columns(columns(M), out=columns(out))
    return out


def frame_columns(V: np.ndarray, F: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``frames(V, F)`` component-major, (3, 3, F): [r, c] = row r of column c (seed §4).

    Column 0 = v2 − v1, 1 = v3 − v1, 2 = n / sqrt(|n|) with n = (v2 − v1) × (v3 − v1); a
    degenerate face gets a zero third column. ``out`` may be any (3, 3, F) view.
    """
    Vt = np.ascontiguousarray(np.asarray(V, dtype=np.float64).T)  # (3, V)
    F = np.asarray(F)
    if out is None:
        out = np.empty((3, 3, len(F)))
    first = np.take(Vt, F[:, 0], axis=1)
    np.subtract(np.take(Vt, F[:, 1], axis=1), first, out=out[:, 0])
    np.subtract(np.take(Vt, F[:, 2], axis=1), first, out=out[:, 1])
    a, b, n = out[:, 0], out[:, 1], out[:, 2]
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):  # n = a × b
        np.multiply(a[j], b[k], out=n[i])
        n[i] -= a[k] * b[j]
    length = np.sqrt(np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]))  # sqrt(|n|)
    np.divide(n, length, out=n, where=length > 0)
    return out


def gradients(V_ref: np.ndarray, V_def: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Deformation gradients Q_f = V_f(def) V_f(ref)^−1 (seed Eq. 1).

    Parameters
    ----------
    V_ref : (V, 3) float64
        Reference (rest) vertex positions; no degenerate triangle.
    V_def : (V, 3) float64
        Deformed vertex positions, same connectivity.
    F : (F, 3) int64

    Returns
    -------
    (F, 3, 3) float64
        Dimensionless; Q_f maps the reference frame of f onto its deformed frame.

    Raises
    ------
    DegenerateFaceError
        If a reference triangle has zero area (named by face index).
    """
    out = np.empty((len(F), 3, 3))
    gradient_columns(V_def, F, inverse_frame_columns(V_ref, F, "reference"), out=columns(out))
    return out


def gradient_columns(
    V: np.ndarray, F: np.ndarray, inverse: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """Q_f = V_f(V) V_f(ref)^−1 component-major, (3, 3, F), dimensionless (seed Eq. 1).

    Parameters
    ----------
    V : (V, 3) float64, deformed vertices
    F : (F, 3) int64
    inverse : (3, 3, F) float64, ``inverse_frame_columns`` of the reference (computed once)
    out : (3, 3, F) view to write into (e.g. ``columns`` of an (F, 3, 3) array), optional
    """
    return product3(frame_columns(V, F), inverse, out=out)


POLAR_NEWTON_MIN = 256
"""Batches of at least this many matrices take ``polar``'s Newton iteration, smaller ones
the SVD alone (the iteration's fixed cost per numpy call outweighs LAPACK's per matrix)."""

POLAR_CHUNK = 8192
"""``polar``'s Newton iteration runs over chunks of this many matrices (0.6 MB an array)."""


def polar(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched polar decomposition M = R S with R a rotation and S symmetric.

    Parameters
    ----------
    M : (..., 3, 3) float64

    Returns
    -------
    R : (..., 3, 3) float64
        Proper rotation, det R = +1 (seed Eq. 7).
    S : (..., 3, 3) float64
        Symmetric; positive semi-definite when det M ≥ 0, otherwise its smallest
        eigenvalue carries the reflection (negative).

    Notes
    -----
    From the SVD M = U Σ Wᵀ: R = U D Wᵀ and S = W D Σ Wᵀ with D = diag(1, 1, det(U Wᵀ)),
    so R S = U Σ Wᵀ = M exactly (``polar_svd``). For a large batch, the matrices with a
    clearly positive determinant (R = U Wᵀ, the orthogonal polar factor) take the scaled
    Newton iteration instead (``polar_newton``, 5–10× faster, the same R and S to
    rounding); the others, and any that did not converge, the SVD.
    """
    M = np.asarray(M, dtype=np.float64)
    flat = M.reshape(-1, 3, 3)
    if len(flat) < POLAR_NEWTON_MIN:
        return polar_svd(M)
    R, S = np.empty(flat.shape), np.empty(flat.shape)
    done = np.empty(len(flat), dtype=bool)
    for start in range(0, len(flat), POLAR_CHUNK):  # chunks that stay in the cache
        part = slice(start, start + POLAR_CHUNK)
        done[part] = polar_newton(columns(flat[part]), columns(R[part]), columns(S[part]))
    rest = np.flatnonzero(~done)
    if rest.size:
        R[rest], S[rest] = polar_svd(flat[rest])
    return R.reshape(M.shape), S.reshape(M.shape)


def polar_svd(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``polar`` through the SVD, for any (..., 3, 3) float64 (see ``polar``'s Notes)."""
    U, sigma, Wt = np.linalg.svd(np.asarray(M, dtype=np.float64))
    d = np.sign(np.linalg.det(U @ Wt))
    d = np.where(d == 0, 1.0, d)
    D = np.ones_like(sigma)
    D[..., -1] = d
    R = (U * D[..., None, :]) @ Wt
    S = (Wt.swapaxes(-1, -2) * (D * sigma)[..., None, :]) @ Wt
    S = 0.5 * (S + S.swapaxes(-1, -2))
    return R, S


def polar_newton(M: np.ndarray, R: np.ndarray, S: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Polar factors of component-major matrices M (3, 3, N) by the scaled Newton iteration.

    X_0 = M, X_{k+1} = (γ_k X_k + X_k^−T / γ_k) / 2 with γ_k = (|X_k^−1|_F / |X_k|_F)^½
    (Higham 1986; γ = 1 once the step is small, for the quadratic end) converges to the
    orthogonal polar factor U Wᵀ of M = U Σ Wᵀ; then R = X and S = sym(Rᵀ M). Written out
    with ``inverse_columns`` over the whole batch at once.

    Parameters
    ----------
    M : (3, 3, N) float64, component-major (``columns``)
    R, S : (3, 3, N) float64 views, written where the result is valid
    iterations : at most this many steps

    Returns
    -------
    (N,) bool: True where R, S hold the result: det(M / s) > 1e-6 with s = |M|_F / √3
    finite and > 0 (a rotation, not near-singular) and XᵀX = I to 1e-12 after the
    iteration. The others are left to ``polar_svd``.
    """
    with np.errstate(all="ignore"):  # extreme or singular matrices are left to the SVD
        scale = np.sqrt(np.einsum("abn,abn->n", M, M) / 3.0)  # polar(c M) = (R, c S)
        X = M / scale
        det = X[0, 0] * (X[1, 1] * X[2, 2] - X[1, 2] * X[2, 1])
        det -= X[0, 1] * (X[1, 0] * X[2, 2] - X[1, 2] * X[2, 0])
        det += X[0, 2] * (X[1, 0] * X[2, 1] - X[1, 1] * X[2, 0])
        valid = np.isfinite(scale) & (scale > 0) & (det > 1e-6)
    X = np.where(valid, X, np.eye(3)[:, :, None])  # the others iterate on I, harmlessly
    norm2 = np.einsum("abn,abn->n", X, X)
    inverse, step = np.empty_like(X), np.empty_like(X)
    scaled = True
    for _ in range(iterations):
        inverse_columns(X, out=inverse)
        inverse_t = inverse.transpose(1, 0, 2)  # X^-T
        if scaled:  # step = (γ X + X^-T / γ) / 2 − X
            gamma = np.sqrt(np.sqrt(np.einsum("abn,abn->n", inverse, inverse) / norm2))
            np.multiply(inverse_t, 0.5 / gamma, out=step)
            step += X * (0.5 * gamma - 1.0)
        else:  # step = (X + X^-T) / 2 − X
            np.subtract(inverse_t, X, out=step)
            step *= 0.5
        X += step
        change = max(step.max(), -step.min())
        if change < 1e-3:
            scaled = False
        else:
            norm2 = np.einsum("abn,abn->n", X, X)
        if change < 1e-15:
            break
    residual = np.abs(product3(X.transpose(1, 0, 2), X) - np.eye(3)[:, :, None]).max(axis=(0, 1))
    done = valid & (residual < 1e-12)
    R[...] = X
    product3(X.transpose(1, 0, 2), M, out=S)  # S = Rᵀ M, symmetric up to rounding
    S[...] = 0.5 * (S + S.transpose(1, 0, 2))
    return done


def canonical_rotation(rows: np.ndarray) -> np.ndarray:
    """Each row (P, k) int rotated cyclically to start at its smallest entry, (P, k) int64.

    Two faces with the same corners in the same cyclic order (any starting corner) give
    the same row; the reversed face gives another row."""
    rows = np.asarray(rows, dtype=np.int64)
    if len(rows) == 0:
        return rows
    k = rows.shape[1]
    start = np.argmin(rows, axis=1)[:, None]
    return np.take_along_axis(rows, (start + np.arange(k)) % k, axis=1)


def face_adjacency(F: np.ndarray) -> np.ndarray:
    """Pairs of faces that share an edge, (E, 2) int64 with f < g: the dual graph.

    The pairs and order of ``trimesh.graph.face_adjacency``: ordered by the shared edge
    (larger vertex, smaller vertex); edges of more than two faces (non-manifold), or of
    one, are left out, and so are a degenerate face's pairs with itself. One sort, and no
    trimesh import (0.5 s at the first call).

    Parameters
    ----------
    F : (F, 3) int
        Triangles; vertex indices below 2³¹ − 1 (trimesh's packed edge keys).

    Returns
    -------
    (E, 2) int64
    """
    F = np.asarray(F, dtype=np.int64)
    if len(F) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    edges = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)  # edge k of face f: row 3 f + k
    low, high = edges.min(axis=1), edges.max(axis=1)
    order = np.argsort(high * (int(F.max()) + 1) + low, kind="stable")
    high, low = high[order], low[order]
    start = np.flatnonzero(
        np.concatenate([[True], (high[1:] != high[:-1]) | (low[1:] != low[:-1]), [True]])
    )
    two = start[:-1][np.diff(start) == 2]  # edges with exactly two faces
    pairs = np.stack([order[two] // 3, order[two + 1] // 3], axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return np.sort(pairs, axis=1)


def shared_edges(F: np.ndarray, adjacency: np.ndarray) -> np.ndarray:
    """The two vertex indices of the edge each adjacent face pair shares, (E, 2) int64."""
    a, b = F[adjacency[:, 0]], F[adjacency[:, 1]]
    common = (a[:, :, None] == b[:, None, :]).any(axis=2)  # (E, 3), two True per row
    if len(a) and not (common.sum(axis=1) == 2).all():
        bad = int(np.flatnonzero(common.sum(axis=1) != 2)[0])
        raise MeshError(
            f"faces {adjacency[bad, 0]} and {adjacency[bad, 1]} do not share exactly one edge"
        )
    return a[common].reshape(-1, 2)


def shared_edge_lengths(V: np.ndarray, F: np.ndarray, adjacency: np.ndarray) -> np.ndarray:
    """Length of the edge shared by each adjacent face pair, (E,) float64 (vertex units)."""
    edges = shared_edges(F, adjacency)
    return np.linalg.norm(V[edges[:, 0]] - V[edges[:, 1]], axis=1)


def vertex_faces(F: np.ndarray, vertex_count: int) -> sp.csr_matrix:
    """Vertex–face incidence, a (V, F) sparse 0/1 matrix: row v marks the faces around v."""
    import scipy.sparse as sp

    F = np.asarray(F, dtype=np.int64)
    rows = F.ravel()
    cols = np.repeat(np.arange(len(F)), 3)
    return sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(vertex_count, len(F)))


def components(F: np.ndarray, vertex_count: int) -> tuple[int, np.ndarray]:
    """Connected components of the mesh over shared vertices.

    Returns
    -------
    count : int
    labels : (V,) int64
        Component of each vertex; an isolated vertex (in no face) is its own component.
    """
    import scipy.sparse as sp

    F = np.asarray(F, dtype=np.int64)
    rows = np.concatenate([F[:, 0], F[:, 1], F[:, 2]])
    cols = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    graph = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(vertex_count,) * 2)
    count, labels = sp.csgraph.connected_components(graph, directed=False)
    return int(count), labels.astype(np.int64)


def edge_lengths(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Lengths of the three edges of each face, (F, 3): |v2−v1|, |v3−v2|, |v1−v3|."""
    V = np.asarray(V, dtype=np.float64)
    P = V[..., F, :]  # (..., F, 3 corners, 3)
    return np.linalg.norm(np.roll(P, -1, axis=-2) - P, axis=-1)


def corner_angles(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Interior angles of each face at its three corners, (F, 3) radians."""
    V = np.asarray(V, dtype=np.float64)
    P = V[..., F, :]
    a = np.roll(P, -1, axis=-2) - P  # to next corner
    b = np.roll(P, 1, axis=-2) - P  # to previous corner
    cos = np.einsum("...k,...k->...", a, b)
    sin = np.linalg.norm(np.cross(a, b), axis=-1)
    return np.arctan2(sin, cos)


def best_rotation(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Rotation R (3, 3) minimizing Σ ||R (a_i − ā) − (b_i − b̄)||² (Kabsch / Besl–McKay).

    Parameters
    ----------
    A, B : (N, 3) float64
        Corresponding points.

    Returns
    -------
    (3, 3) float64, det R = +1 (so that B ≈ R A + t).
    """
    A0 = A - A.mean(axis=0)
    B0 = B - B.mean(axis=0)
    R, _ = polar(B0.T @ A0)  # the rotation factor of the cross-covariance
    return R
