"""Separate pieces and loose vertices of a mesh: where each one goes in a solved pose.

A least-squares gradient solve (``ebdt.nodes.transfer.system``) gives every connected
component its shape but not its place: the objective is invariant under a translation of
each component. Real characters have several (eyes, teeth, buttons) and loose vertices
(in no face at all). ``Layout`` places them, once per frame, from the solved surface:

- the **main body** (the component of largest rest area) takes the given centroid (the
  transfer's anchor, or the placement of a reconstruction);
- every other **piece** rides on the larger components it sits closest to (``ride``): its
  rest centroid is written in the local frame (two edges and the unit normal) of each of
  the nearest faces of those components, and each frame the piece's centroid goes where
  these frames carry it, averaged with weights 1 / (distance + ε)². The piece keeps its
  own solved rotation and shape (an eye that turns in its socket keeps turning); only its
  translation comes from the carrier. Pieces riding on pieces are placed level by level;
- every **loose vertex** rides rigidly with its nearest rest face (barycentric position
  plus normal offset: the same local frame), and keeps its index.

The one-time work (nearest faces, local coordinates) is in the constructor; ``place`` is
a few vectorized gathers and sparse products per frame, one step per nesting level.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ebdt.nodes.geometry import face_areas
from ebdt.runner.notes import note

if TYPE_CHECKING:  # imported where used: ``import ebdt`` stays quick
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

CANDIDATES = 16
"""Nearest faces (by centroid) among which the closest face of a point is sought."""

SAMPLES = 64
"""Vertices of a piece (evenly spread over its index range) that pick its anchor faces."""

PLACEMENTS = ("ride", "centroids")
"""How ``Layout.place`` puts the components: ride on the main body, or every component's
centroid at the given centroid (a ``GradientSystem``'s own convention)."""


def _edges_and_normal(
    X: np.ndarray, corners: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """v1, v2 − v1, v3 − v1 and the unit normal of each face ``corners`` (A, 3) in X."""
    P = X[corners]  # (A, 3 corners, 3)
    e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
    n = np.empty_like(e1)  # e1 x e2, written out (np.cross costs more at this size)
    n[:, 0] = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
    n[:, 1] = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
    n[:, 2] = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    n /= np.maximum(np.sqrt((n * n).sum(axis=1)), 1e-300)[:, None]  # a collapsed face: 0
    return P[:, 0], e1, e2, n


def frame_coordinates(V: np.ndarray, corners: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Coordinates (A, 3) of points (A, 3) in the local frames of faces ``corners`` (A, 3).

    A face's local frame: origin v1, axes v2 − v1, v3 − v1 and the unit normal. A rigid
    motion of the face moves a point with fixed coordinates rigidly with it; a stretch of
    the face stretches the in-plane part only.
    """
    origin, e1, e2, n = _edges_and_normal(V, corners)
    basis = np.stack([e1, e2, n], axis=-1)
    return np.linalg.solve(basis, (points - origin)[..., None])[..., 0]


def carry(X: np.ndarray, corners: np.ndarray, coordinates: np.ndarray) -> np.ndarray:
    """Positions (A, 3) in X (V, 3) of the points with ``coordinates`` (A, 3) in the local
    frames of faces ``corners`` (A, 3) (``frame_coordinates``)."""
    origin, e1, e2, n = _edges_and_normal(X, corners)
    a, b, c = coordinates[:, :1], coordinates[:, 1:2], coordinates[:, 2:]
    return origin + a * e1 + b * e2 + c * n


def nearest_faces(
    V: np.ndarray,
    F: np.ndarray,
    points: np.ndarray,
    allowed: np.ndarray | None = None,
    tree: cKDTree | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The face of F closest to each point, and the distance to it.

    Candidates are the faces with the nearest centroids (``CANDIDATES``, or 4x as many
    when some are not ``allowed``); the exact point-triangle distance picks among them
    (trimesh's closest point on a triangle). Where no candidate is allowed, the search is
    repeated over the allowed faces alone.

    Parameters
    ----------
    V : (V, 3) float64; F : (F, 3) int64 (F ≥ 1 faces); points : (P, 3) float64
    allowed : (F,) bool, optional: the faces that may be chosen (at least one)
    tree : a ``scipy.spatial.cKDTree`` of F's centroids, to share between calls

    Returns
    -------
    faces : (P,) int64 indices into F; distances : (P,) float64
    """
    from scipy.spatial import cKDTree
    from trimesh.triangles import closest_point

    if tree is None:
        tree = cKDTree(V[F].mean(axis=1))
    k = min(CANDIDATES if allowed is None else 4 * CANDIDATES, len(F))
    _, candidates = tree.query(points, k=k)
    candidates = np.asarray(candidates, dtype=np.int64).reshape(len(points), k)
    triangles = V[F[candidates.ravel()]]
    repeated = np.repeat(points, k, axis=0)
    distance = np.linalg.norm(closest_point(triangles, repeated) - repeated, axis=1)
    distance = distance.reshape(len(points), k)
    if allowed is not None:
        distance[~allowed[candidates]] = np.inf
    best = np.argmin(distance, axis=1)
    rows = np.arange(len(points))
    faces, distances = candidates[rows, best], distance[rows, best]
    missing = ~np.isfinite(distances)
    if allowed is not None and missing.any():  # none allowed nearby: search those alone
        subset = np.flatnonzero(allowed)
        found, distances[missing] = nearest_faces(V, F[subset], points[missing])
        faces[missing] = subset[found]
    return faces, distances


@dataclass(frozen=True)
class _Level:
    """Pieces placed in one step: their anchors and the sparse maps of one frame."""

    corners: np.ndarray  # (A, 3) anchor faces' vertices
    coordinates: np.ndarray  # (A, 3) the piece's rest centroid in each anchor's frame
    weigh: sp.csr_matrix  # (P, A): normalized weights, anchors -> the piece's goal centroid
    average: sp.csr_matrix  # (P, V): a piece's vertex mean
    spread: sp.csr_matrix  # (V, P): a piece's shift onto its vertices


class Layout:
    """Where the components and loose vertices of one mesh go, given a solved surface.

    Parameters
    ----------
    V_ref : (V, 3) float64
        Rest positions.
    F : (C, 3) int64
        The faces the solve constrains (non-degenerate); the vertices in none of them are
        loose.
    labels : (V,) int64
        Connected component of each vertex over F, 0..K-1; −1 for a loose vertex.
    count : int
        K, the number of components (≥ 1).
    """

    def __init__(self, V_ref: np.ndarray, F: np.ndarray, labels: np.ndarray, count: int) -> None:
        import scipy.sparse as sp

        self.count = count
        self.labels = labels
        self.loose = np.flatnonzero(labels < 0)
        self._surface = np.flatnonzero(labels >= 0)
        face_label = labels[F[:, 0]]
        area = np.bincount(face_label, face_areas(V_ref, F), minlength=count)
        self.order = np.lexsort((np.arange(count), -area))
        """Components by decreasing rest area; ``order[0]`` is the main body."""
        self.main = int(self.order[0])
        self._sizes = np.bincount(labels[self._surface], minlength=count).astype(np.float64)
        self._mean = sp.csr_matrix(
            (1.0 / self._sizes[labels[self._surface]], (labels[self._surface], self._surface)),
            shape=(count, len(labels)),
        )  # (K, V): each component's vertex mean as one sparse product
        self._main_mean = self._mean[self.main].toarray().ravel()  # (V,) dense: faster
        self._owner = np.where(labels >= 0, labels, self.main)  # loose rows: rewritten
        self._levels = self._ride_levels(V_ref, F, face_label) if count > 1 else []
        self._loose_corners = np.empty((0, 3), dtype=np.int64)
        self._loose_coordinates = np.empty((0, 3))
        if self.loose.size:
            faces, _ = nearest_faces(V_ref, F, V_ref[self.loose])
            self._loose_corners = F[faces]
            self._loose_coordinates = frame_coordinates(
                V_ref, self._loose_corners, V_ref[self.loose]
            )

    def centroids(self, X: np.ndarray) -> np.ndarray:
        """Vertex mean of each component, (K, 3), loose vertices left out."""
        return self._mean @ X

    def place(self, X: np.ndarray, goal: np.ndarray, how: str = "ride") -> np.ndarray:
        """Translate the components of X (V, 3) in place, then carry the loose vertices.

        Parameters
        ----------
        X : (V, 3) float64
            Solved positions: each component right up to a translation; the loose
            vertices' rows are overwritten.
        goal : (K, 3) float64
            Centroids: with ``how="ride"`` only the main body's is used (the pieces ride on
            it); with ``"centroids"`` every component takes its own.
        how : {"ride", "centroids"}

        Returns
        -------
        X (the same array).
        """
        if how not in PLACEMENTS:
            raise ValueError(f"unknown placement {how!r}; choose one of {PLACEMENTS}")
        if how == "ride":
            X += goal[self.main] - self._main_mean @ X
            for level in self._levels:
                goals = level.weigh @ carry(X, level.corners, level.coordinates)
                X += level.spread @ (goals - level.average @ X)
        else:
            X += (goal - self.centroids(X))[self._owner]
        if self.loose.size:
            X[self.loose] = carry(X, self._loose_corners, self._loose_coordinates)
        return X

    def _ride_levels(self, V: np.ndarray, F: np.ndarray, face_label: np.ndarray) -> list[_Level]:
        """Anchors of every piece on the larger components, grouped by nesting depth."""
        from scipy.spatial import cKDTree

        rank = np.empty(self.count, dtype=np.int64)
        rank[self.order] = np.arange(self.count)
        depth = np.zeros(self.count, dtype=np.int64)
        anchors: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        tree = cKDTree(V[F].mean(axis=1))  # all faces' centroids, one tree for every piece
        for piece in self.order[1:]:  # setup only: one search per piece
            vertices = np.flatnonzero(self.labels == piece)
            sample = vertices[
                np.linspace(0, len(vertices) - 1, min(SAMPLES, len(vertices)))
                .round()
                .astype(np.int64)
            ]
            carrier = rank[face_label] < rank[piece]
            faces, distance = nearest_faces(V, F, V[sample], carrier, tree)
            corners = F[faces]
            centroid = V[vertices].mean(axis=0)
            radius = np.sqrt(((V[vertices] - centroid) ** 2).sum(axis=1).mean())
            weight = 1.0 / (distance + 0.1 * radius + 1e-12) ** 2
            coordinates = frame_coordinates(V, corners, np.broadcast_to(centroid, corners.shape))
            anchors[int(piece)] = (corners, coordinates, weight / weight.sum())
            depth[piece] = 1 + depth[face_label[faces]].max()
        levels = []
        for d in range(1, int(depth.max()) + 1):
            pieces = np.flatnonzero(depth == d)
            levels.append(self._level(pieces, [anchors[int(p)] for p in pieces]))
        return levels

    def _level(
        self, pieces: np.ndarray, anchors: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    ) -> _Level:
        import scipy.sparse as sp

        n = len(self.labels)
        counts = [len(a[0]) for a in anchors]
        row = np.repeat(np.arange(len(pieces)), counts)
        weigh = sp.csr_matrix(
            (np.concatenate([a[2] for a in anchors]), (row, np.arange(len(row)))),
            shape=(len(pieces), len(row)),
        )
        index = np.full(self.count, -1, dtype=np.int64)
        index[pieces] = np.arange(len(pieces))
        vertex_piece = np.where(self.labels >= 0, index[np.maximum(self.labels, 0)], -1)
        members = np.flatnonzero(vertex_piece >= 0)
        spread = sp.csr_matrix(
            (np.ones(len(members)), (members, vertex_piece[members])), shape=(n, len(pieces))
        )
        average = (sp.diags(1.0 / self._sizes[pieces]) @ spread.T).tocsr()
        return _Level(
            corners=np.concatenate([a[0] for a in anchors]),
            coordinates=np.concatenate([a[1] for a in anchors]),
            weigh=weigh,
            average=average,
            spread=spread,
        )


def note_loose(count: int, name: str) -> None:
    """Tell the user about a target's loose vertices (transfer's setup says it; the run's
    summary, report and ``--summary-json`` show it)."""
    if count:
        note(
            f"the target{f' ({name})' if name else ''} has {count} "
            f"vert{'ex' if count == 1 else 'ices'} in no face: they ride with the surface"
        )
