"""Domain types that flow between ebdt's nodes.

Array-valued types are plain numpy arrays at run time (``Annotated`` with a ``PortName``),
so every algorithm can be called with arrays alone; the names exist for port checking and
docs, and a type checker sees the array (or dict) itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any, TypeAlias

import networkx as nx
import numpy as np

from ebdt.runner.types import PortName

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


class MeshError(ValueError):
    """A mesh (or vertex array) is malformed: shapes, indices or values."""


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
class Mesh:
    """A triangle mesh.

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64, 0-based indices into ``vertices``
    name : where it came from (file name), for error messages
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = ""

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
        object.__setattr__(self, "vertices", V)
        object.__setattr__(self, "faces", F)

    def with_vertices(self, vertices: np.ndarray) -> Mesh:
        """The same connectivity with other vertex positions ([V,3])."""
        if np.shape(vertices) != self.vertices.shape:
            raise MeshError(
                f"expected {self.vertices.shape} vertices for {self.name or 'mesh'}, "
                f"got {np.shape(vertices)}"
            )
        return Mesh(vertices, self.faces, self.name)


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
