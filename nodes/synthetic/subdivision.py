"""Subdivision as linear operators, so that one topology serves both characters.

Each step returns a sparse matrix S (new vertices = S @ old vertices) and the new faces;
both characters' cages go through the same S.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp


def _edges(polygons: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (E, 2) of closed polygons (P, k) and each side's edge id."""
    k = polygons.shape[1]
    half = np.stack([polygons, np.roll(polygons, -1, axis=1)], axis=-1).reshape(-1, 2)
    unique, inverse = np.unique(np.sort(half, axis=1), axis=0, return_inverse=True)
    return unique, inverse.reshape(-1, k)


def catmull_clark(quads: np.ndarray, n_vertices: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """One Catmull-Clark step of a closed quad mesh, as a linear operator.

    Parameters
    ----------
    quads : (Q, 4) int, closed 2-manifold, consistently oriented
    n_vertices : number of vertices V

    Returns
    -------
    S : (V + E + Q, V) sparse; new vertices = S @ old vertices (vertex points, then edge
        points, then face points), rows sum to 1
    quads : (4Q, 4) int64, the refined quads, same orientation
    """
    import scipy.sparse as sp

    Q = len(quads)
    edges, side = _edges(quads)
    E = len(edges)
    rows = np.repeat(np.arange(Q), 4)
    face_pts = sp.csr_matrix((np.full(4 * Q, 0.25), (rows, quads.ravel())), shape=(Q, n_vertices))
    edge_faces = sp.csr_matrix((np.ones(4 * Q), (side.ravel(), rows)), shape=(E, Q))
    ends = sp.csr_matrix(
        (np.ones(2 * E), (np.repeat(np.arange(E), 2), edges.ravel())), shape=(E, n_vertices)
    )
    edge_pts = 0.25 * ends + 0.25 * (edge_faces @ face_pts)
    vertex_faces = sp.csr_matrix((np.ones(4 * Q), (quads.ravel(), rows)), shape=(n_vertices, Q))
    vertex_edges = sp.csr_matrix(
        (np.ones(2 * E), (edges.ravel(), np.repeat(np.arange(E), 2))), shape=(n_vertices, E)
    )
    valence = np.asarray(vertex_edges.sum(axis=1)).ravel()
    inv = sp.diags(1.0 / valence)
    # v' = (F + 2R + (n - 3) v) / n with F, R the means of adjacent face points / edge midpoints
    vertex_pts = (
        inv @ inv @ (vertex_faces @ face_pts)
        + inv @ inv @ (vertex_edges @ ends)  # 2R/n = 2/n * (1/n) * sum of midpoints
        + sp.diags((valence - 3) / valence)
    )
    S = sp.vstack([vertex_pts, edge_pts, face_pts]).tocsr()
    e = n_vertices + side  # (Q, 4) edge point of side i (vertex i -> i+1)
    f = n_vertices + E + np.arange(Q)
    a = quads
    new = np.concatenate(
        [np.column_stack([a[:, i], e[:, i], f, e[:, (i - 1) % 4]]) for i in range(4)]
    )
    return S, new.astype(np.int64)


def midpoint(faces: np.ndarray, n_vertices: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """One midpoint (1-to-4) subdivision step of a triangle mesh, as a linear operator.

    Parameters
    ----------
    faces : (F, 3) int
    n_vertices : number of vertices V

    Returns
    -------
    M : (V + E, V) sparse; new vertices = M @ old vertices (old ones, then edge midpoints)
    faces : (4F, 3) int64
    """
    import scipy.sparse as sp

    edges, side = _edges(faces)
    E = len(edges)
    mid = sp.csr_matrix(
        (np.full(2 * E, 0.5), (np.repeat(np.arange(E), 2), edges.ravel())), shape=(E, n_vertices)
    )
    M = sp.vstack([sp.identity(n_vertices, format="csr"), mid]).tocsr()
    m = n_vertices + side  # midpoint of side (v_i, v_i+1)
    a, b, c = faces.T
    new = np.concatenate(
        [
            np.column_stack([a, m[:, 0], m[:, 2]]),
            np.column_stack([b, m[:, 1], m[:, 0]]),
            np.column_stack([c, m[:, 2], m[:, 1]]),
            m,
        ]
    )
    return M, new.astype(np.int64)


def triangulate(quads: np.ndarray, *positions: np.ndarray) -> np.ndarray:
    """Split each quad along its shorter diagonal (summed over the given vertex sets).

    Parameters
    ----------
    quads : (Q, 4) int
    positions : one or more (V, 3) vertex arrays sharing the quads

    Returns
    -------
    (2Q, 3) int64 triangles, same orientation as the quads
    """
    ac = sum(np.linalg.norm(P[quads[:, 0]] - P[quads[:, 2]], axis=1) for P in positions)
    bd = sum(np.linalg.norm(P[quads[:, 1]] - P[quads[:, 3]], axis=1) for P in positions)
    split_ac = np.asarray(ac <= bd)  # (Q,) bool (``sum`` hides the array type)
    a, b, c, d = quads.T
    first = np.where(split_ac[:, None], np.column_stack([a, b, c]), np.column_stack([a, b, d]))
    second = np.where(split_ac[:, None], np.column_stack([a, c, d]), np.column_stack([b, c, d]))
    return np.vstack([first, second]).astype(np.int64)


def quad_centers(quads: np.ndarray, n_vertices: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """Split each quad into 4 triangles around a new vertex at its center, as an operator.

    Parameters
    ----------
    quads : (Q, 4) int, consistently oriented
    n_vertices : number of vertices V

    Returns
    -------
    C : (V + Q, V) sparse; new vertices = C @ old vertices (old ones, then quad centers,
        the mean of the 4 corners), rows sum to 1
    faces : (4Q, 3) int64 triangles, same orientation as the quads (twice the triangles
        of ``triangulate``, with no diagonal to choose)
    """
    import scipy.sparse as sp

    Q = len(quads)
    centers = sp.csr_matrix(
        (np.full(4 * Q, 0.25), (np.repeat(np.arange(Q), 4), quads.ravel())), shape=(Q, n_vertices)
    )
    C = sp.vstack([sp.identity(n_vertices, format="csr"), centers]).tocsr()
    c = n_vertices + np.arange(Q)
    faces = np.concatenate(
        [np.column_stack([quads[:, i], quads[:, (i + 1) % 4], c]) for i in range(4)]
    )
    return C, faces.astype(np.int64)
