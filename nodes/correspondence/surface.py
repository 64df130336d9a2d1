"""Closest compatible points on a target surface (the E_C term of Sumner & Popović 2004, §5).

A point's closest *compatible* point is the closest point on a target triangle whose
normal makes an angle below 90° with the point's normal.
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.geometry import (
    face_areas,
    face_normals,
    vertex_faces,
)
from ebdt.nodes.types import Mesh

CANDIDATES = 12
"""Target triangles (nearest centroids) examined per closest-point query."""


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
        from scipy.spatial import cKDTree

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
