"""Domain types that flow between ebdt's nodes.

Array-valued types are plain numpy arrays at run time (``Annotated`` with a ``PortName``),
so every algorithm can be called with arrays alone; the names exist for port checking and
docs, and a type checker sees the array (or dict) itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated, Any, TypeAlias

import numpy as np

from ebdt.nodes.conventions import SceneConventions
from ebdt.runner.errors import InputError
from ebdt.runner.types import PortName

if TYPE_CHECKING:
    import networkx as nx

Vertices: TypeAlias = Annotated[np.ndarray, PortName("Vertices", "vertex positions, [V,3] float64")]
Gradients: TypeAlias = Annotated[
    np.ndarray, PortName("Gradients", "per-face 3x3 matrices, [F,3,3] float64")
]
Features: TypeAlias = Annotated[
    np.ndarray, PortName("Features", "per-patch pose features, [P,D] float64")
]
Weights: TypeAlias = Annotated[
    np.ndarray, PortName("Weights", "per-patch weights of the key frames, [P,K]")
]
Metrics: TypeAlias = Annotated[
    dict[str, Any], PortName("Metrics", "named figures: {name: number | list | dict}")
]


EXCERPT = 24
"""Characters of a bad line that an error message quotes at most."""


def excerpt(text: str | bytes, limit: int = EXCERPT) -> str:
    """A short, escaped quotation of a bad input line for an error message: at most
    ``limit`` characters of it, control characters escaped (``repr``), "..." if cut."""
    if isinstance(text, bytes):
        text = text.decode("utf-8", errors="replace")
    short = text[:limit]
    return repr(short) + ("..." if len(text) > limit else "")


class MeshError(InputError):
    """A mesh (or vertex array) is malformed: shapes, indices or values (an input's
    refusal: the run prints its message alone)."""


def require_finite(V: np.ndarray, where: str = "") -> None:
    """``MeshError`` naming the first vertex of ``V`` (V, 3) that is NaN or infinite, and
    ``where`` it came from (a file name)."""
    finite = np.isfinite(V)
    if finite.all():
        return
    bad = int(np.flatnonzero(~finite.all(axis=1))[0])
    what = "NaN" if np.isnan(V[bad]).any() else "infinite"
    at = f"{where}: " if where else ""
    raise MeshError(f"{at}vertex {bad} is {what} ({V[bad].tolist()})")


@dataclass(frozen=True, eq=False)
class Surface:
    """The polygons of a mesh file as an artist's tool wrote them, carried to the outputs.

    The computation runs on ``Mesh.faces``, the fan triangulation of these polygons (polygon
    ``p`` with corners ``c0 c1 .. cn`` gives triangles ``(c0 ck ck+1)``, in polygon order);
    writers put the new positions back on these polygons, UVs, groups and materials.

    Attributes
    ----------
    counts : (P,) int64, corners of each polygon (>= 3)
    corners : (C,) int64, vertex of each corner, polygon after polygon (C = counts.sum())
    uvs : (T, 2) float64 texture coordinates (T = 0: none)
    uv_corners : (C,) int64 index into ``uvs`` of each corner, -1 where a corner has none
        (all -1, or empty, when the file has no UVs)
    normal_corners : (C,) int64 index of each corner's normal in the file, -1 where none;
        the normals themselves are recomputed per frame (``normal_count`` of them)
    normal_count : how many normals the file had (``vn`` lines)
    groups : group (or object) names; ``polygon_groups`` (P,) int64 index into them, -1 none
    group_keyword : the OBJ keyword of the group lines, "g", or "o" for a file that names
        objects only (as Blender writes them)
    materials : material names; ``polygon_materials`` (P,) int64 index into them, -1 none
    libraries : material library files the mesh file names (OBJ ``mtllib``)
    smoothing : smoothing group values as the file wrote them (OBJ ``s 1``, ``s off``);
        ``polygon_smoothing`` (P,) int64 index into them, -1 none
    uv_text : the UV lines exactly as the file wrote them (OBJ ``vt`` lines, one per UV),
        so that an OBJ comes back with the same ``vt`` lines; empty when not from an OBJ
    """

    counts: np.ndarray
    corners: np.ndarray
    uvs: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    uv_corners: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    normal_corners: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    normal_count: int = 0
    groups: tuple[str, ...] = ()
    polygon_groups: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    group_keyword: str = "g"
    materials: tuple[str, ...] = ()
    polygon_materials: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    libraries: tuple[str, ...] = ()
    uv_text: str = ""
    smoothing: tuple[str, ...] = ()
    polygon_smoothing: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))

    def __post_init__(self) -> None:
        ints = ("counts", "corners", "uv_corners", "normal_corners")
        for name in (*ints, "polygon_groups", "polygon_materials", "polygon_smoothing"):
            object.__setattr__(
                self, name, np.ascontiguousarray(getattr(self, name), dtype=np.int64).ravel()
            )
        uvs = np.ascontiguousarray(self.uvs, dtype=np.float64).reshape(-1, 2)
        object.__setattr__(self, "uvs", uvs)
        object.__setattr__(self, "groups", tuple(self.groups))
        object.__setattr__(self, "materials", tuple(self.materials))
        object.__setattr__(self, "libraries", tuple(self.libraries))
        object.__setattr__(self, "smoothing", tuple(self.smoothing))
        if self.group_keyword not in ("g", "o"):
            raise MeshError(f"group_keyword must be 'g' or 'o', got {self.group_keyword!r}")
        P, C = len(self.counts), len(self.corners)
        if P and self.counts.min() < 3:
            bad = int(np.flatnonzero(self.counts < 3)[0])
            raise MeshError(f"polygon {bad} has {self.counts[bad]} corners: at least 3")
        if int(self.counts.sum()) != C:
            raise MeshError(f"polygons have {int(self.counts.sum())} corners, {C} given")
        for name, size, bound in (
            ("uv_corners", C, len(uvs)),
            ("normal_corners", C, self.normal_count),
            ("polygon_groups", P, len(self.groups)),
            ("polygon_materials", P, len(self.materials)),
            ("polygon_smoothing", P, len(self.smoothing)),
        ):
            values = getattr(self, name)
            if values.size == 0:
                continue
            if values.size != size:
                raise MeshError(f"{name} has {values.size} entries, expected {size}")
            if values.min() < -1 or values.max() >= bound:
                raise MeshError(f"{name} indexes outside -1..{bound - 1}")

    @property
    def has_uvs(self) -> bool:
        """Whether some corner has a UV."""
        return bool(self.uv_corners.size) and bool((self.uv_corners >= 0).any())

    @property
    def starts(self) -> np.ndarray:
        """(P,) int64 index in ``corners`` of each polygon's first corner."""
        return np.concatenate([[0], np.cumsum(self.counts)[:-1]]).astype(np.int64)

    def triangle_corners(self) -> np.ndarray:
        """(F, 3) int64 corner indices (into ``corners``) of the fan triangulation: polygon
        ``p`` gives ``counts[p] - 2`` triangles, in polygon order (at once when every
        polygon has the same corners: a triangle or quad mesh)."""
        if len(self.counts) and (self.counts == self.counts[0]).all():
            n, P = int(self.counts[0]), len(self.counts)
            fans = np.empty((P, n - 2, 3), np.int64)
            first = n * np.arange(P, dtype=np.int64)[:, None]
            fans[:, :, 0] = first
            fans[:, :, 1] = first + np.arange(1, n - 1)
            fans[:, :, 2] = first + np.arange(2, n)
            return fans.reshape(-1, 3)
        fans = self.counts - 2
        polygon = np.repeat(np.arange(len(self.counts)), fans)
        k = np.arange(len(polygon)) - np.repeat(np.cumsum(fans) - fans, fans)  # 0..n-3
        first = self.starts[polygon]
        return np.stack([first, first + k + 1, first + k + 2], axis=1)

    def triangles(self) -> np.ndarray:
        """(F, 3) int64 vertex indices of the fan triangulation (see ``triangle_corners``)."""
        return self.corners[self.triangle_corners()]

    def triangle_polygons(self) -> np.ndarray:
        """(F,) int64 polygon of each triangle of the fan triangulation."""
        return np.repeat(np.arange(len(self.counts)), self.counts - 2)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh.

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64, 0-based indices into ``vertices``
    name : where it came from (file name), for error messages
    surface : the file's own polygons, UVs, groups and materials (``Surface``), whose fan
        triangulation ``faces`` is; None for a triangle mesh made in code
    conventions : the frame the vertices are in (up axis, units, frame rate;
        ``ebdt.nodes.conventions``); None: not said (Y-up metres)
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = ""
    surface: Surface | None = None
    conventions: SceneConventions | None = None

    def __post_init__(self) -> None:
        V = np.ascontiguousarray(self.vertices, dtype=np.float64)
        F = np.ascontiguousarray(self.faces, dtype=np.int64)
        where = f" in {self.name}" if self.name else ""
        if V.ndim != 2 or V.shape[1] != 3:
            raise MeshError(f"vertices must be [V,3]{where}, got {V.shape}")
        if F.ndim != 2 or F.shape[1] != 3:
            raise MeshError(f"faces must be [F,3] triangles{where}, got {F.shape}")
        require_finite(V, self.name)
        if F.size and (F.min() < 0 or F.max() >= len(V)):
            bad = int(np.flatnonzero((F < 0).any(axis=1) | (F >= len(V)).any(axis=1))[0])
            raise MeshError(f"face {bad} indexes a vertex outside 0..{len(V) - 1}{where}")
        surface = self.surface
        if surface is not None:
            if surface.corners.size and surface.corners.max() >= len(V):
                raise MeshError(f"a polygon indexes a vertex outside 0..{len(V) - 1}{where}")
            if not np.array_equal(surface.triangles(), F):
                raise MeshError(f"faces are not the fan triangulation of the polygons{where}")
        object.__setattr__(self, "vertices", V)
        object.__setattr__(self, "faces", F)

    def with_vertices(self, vertices: np.ndarray) -> Mesh:
        """The same connectivity with other vertex positions ([V,3])."""
        if np.shape(vertices) != self.vertices.shape:
            raise MeshError(
                f"expected {self.vertices.shape} vertices for {self.name or 'mesh'}, "
                f"got {np.shape(vertices)}"
            )
        return Mesh(vertices, self.faces, self.name, self.surface, self.conventions)

    @classmethod
    def from_surface(cls, vertices: np.ndarray, surface: Surface, name: str = "") -> Mesh:
        """The mesh of ``surface``'s polygons on ``vertices`` ([V,3]), faces = their fan
        triangulation."""
        return cls(vertices, surface.triangles(), name, surface)


@dataclass(frozen=True, eq=False)
class Correspondence:
    """Triangle pairs between a source and a target mesh.

    Attributes
    ----------
    pairs : (K, 2) int64, rows (source face, target face)
    method : the node that produced it (e.g. "correspondence.markers")
    info : what else the producer reports (residuals, timings)
    """

    pairs: np.ndarray
    method: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        P = np.ascontiguousarray(self.pairs, dtype=np.int64)
        if P.ndim != 2 or P.shape[1] != 2:
            raise ValueError(f"correspondence pairs must be [K,2], got {P.shape}")
        object.__setattr__(self, "pairs", P)


@dataclass(frozen=True, eq=False)
class Segmentation:
    """Near-rigid patches of a mesh.

    Attributes
    ----------
    labels : (F,) int64, patch of each face, 0..P-1
    adjacency : networkx.Graph on 0..P-1; edge attribute ``length`` = shared boundary
        length (same units as the vertices)
    info : what else the producer reports (threshold used, ...)
    """

    labels: np.ndarray
    adjacency: nx.Graph
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "labels", np.ascontiguousarray(self.labels, dtype=np.int64))

    @property
    def count(self) -> int:
        """Number of patches P."""
        return int(self.labels.max()) + 1 if self.labels.size else 0
