"""Geometry core: per-triangle frames, deformation gradients, polar decomposition, adjacency.

Notation (SPEC §3, seed §4): for triangle f with vertices v1, v2, v3 let
n = (v2 − v1) × (v3 − v1), v4 = v1 + n / sqrt(|n|) and V_f = [v2 − v1, v3 − v1, v4 − v1]
(columns). The deformation gradient of f from mesh A to mesh B is
Q_f = V_f(B) V_f(A)^−1 (seed Eq. 1).

Everything here is batched over faces (no Python loops over faces or vertices) and takes
plain arrays: ``V`` (V, 3) float64 vertex positions, ``F`` (F, 3) int64 vertex indices.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ebdt.nodes.types import MeshError

DEGENERATE_AREA = 1e-14
"""Relative area (face area / bbox diagonal²) under which a triangle counts as degenerate."""


class DegenerateFaceError(MeshError):
    """A triangle has (near) zero area, so its frame V_f cannot be inverted."""

    def __init__(self, faces: np.ndarray, where: str = "") -> None:
        faces = np.asarray(faces)
        shown = ", ".join(str(int(f)) for f in faces[:10])
        more = f" and {len(faces) - 10} more" if len(faces) > 10 else ""
        at = f" in {where}" if where else ""
        super().__init__(f"degenerate triangle(s){at}: face {shown}{more} (zero area)")
        self.faces = faces


def _edges(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two edge vectors v2 − v1, v3 − v1 of every face, each (F, 3)."""
    v1 = V[..., F[:, 0], :]
    return V[..., F[:, 1], :] - v1, V[..., F[:, 2], :] - v1


def frames(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Per-triangle frame matrices V_f = [v2 − v1, v3 − v1, v4 − v1] (seed §4).

    Parameters
    ----------
    V : (V, 3) float64
        Vertex positions (also accepts a leading batch axis, (..., V, 3)).
    F : (F, 3) int64
        Triangles.

    Returns
    -------
    (F, 3, 3) float64 (or (..., F, 3, 3))
        Column k of ``frames[f]`` is edge k of face f; the third column is
        n / sqrt(|n|), n = (v2 − v1) × (v3 − v1), the same unit as the vertices.
        Degenerate triangles give a singular frame (zero third column); see
        ``degenerate_faces``.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    O = np.empty(V.shape[:-2] + (len(F), 3, 3))
    v1 = V[..., F[:, 0], :]
    np.subtract(V[..., F[:, 1], :], v1, out=O[..., 0])  # columns: O[..., k] is edge k
    np.subtract(V[..., F[:, 2], :], v1, out=O[..., 1])
    _cross(O[..., 0], O[..., 1], out=O[..., 2])  # n = (v2 − v1) × (v3 − v1)
    length = np.sqrt(np.sqrt(np.einsum("...i,...i->...", O[..., 2], O[..., 2])))  # sqrt|n|
    np.divide(O[..., 2], length[..., None], out=O[..., 2], where=length[..., None] > 0)
    return O  # third column v4 − v1 = n / sqrt(|n|), seed §4


def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays into ``out`` (faster than np.cross)."""
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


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
    return np.linalg.inv(frames(V, F))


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
    require_nondegenerate(V_ref, F, "reference")
    O_ref, O_def = frames(V_ref, F), frames(V_def, F)
    # Q = O_def O_ref^-1  <=>  O_ref^T Q^T = O_def^T   (seed Eq. 1)
    return np.linalg.solve(O_ref.transpose(0, 2, 1), O_def.transpose(0, 2, 1)).transpose(0, 2, 1)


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
    so R S = U Σ Wᵀ = M exactly.
    """
    U, sigma, Wt = np.linalg.svd(np.asarray(M, dtype=np.float64))
    d = np.sign(np.linalg.det(U @ Wt))
    d = np.where(d == 0, 1.0, d)
    D = np.ones_like(sigma)
    D[..., -1] = d
    R = (U * D[..., None, :]) @ Wt
    S = (Wt.swapaxes(-1, -2) * (D * sigma)[..., None, :]) @ Wt
    S = 0.5 * (S + S.swapaxes(-1, -2))
    return R, S


def face_adjacency(F: np.ndarray) -> np.ndarray:
    """Pairs of faces that share an edge, (E, 2) int64, each pair once (f < g).

    Edges shared by more than two faces (non-manifold) are ignored, as in trimesh.
    """
    F = np.asarray(F, dtype=np.int64)
    if len(F) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    import trimesh  # imported on use: keeps the CLI start fast

    adjacency = np.asarray(trimesh.graph.face_adjacency(faces=F), dtype=np.int64).reshape(-1, 2)
    return np.sort(adjacency, axis=1)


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
