"""Mesh files: OBJ (``obj``) and PLY read and written by ebdt, the others through trimesh.

The vertex order of the file is always kept, which is what makes frame files, examples
and references line up vertex by vertex: OBJ by ebdt's own reader (which also keeps the
file's polygons, UVs and groups as a ``Surface``), the other formats by trimesh with
``process=False, maintain_order=True``. Frames need no faces: their OBJ vertices are read
by the vectorized ``v`` line parser alone.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ebdt.nodes.io.files import PathLike, atomic_write, check_mesh_surface
from ebdt.nodes.io.obj import read_obj, read_obj_faces, read_obj_vertices, write_obj
from ebdt.nodes.io.usd import USD_SUFFIXES
from ebdt.nodes.types import Mesh, MeshError, Surface, require_finite

__all__ = [
    "MESH_SUFFIXES",
    "check_faces",
    "read_mesh",
    "read_obj_faces",
    "read_obj_vertices",
    "read_vertices",
    "write_mesh",
    "write_obj",
    "write_ply",
]

MESH_SUFFIXES = (".obj", ".ply", ".off", ".glb", ".gltf", ".stl", *USD_SUFFIXES)
"""File suffixes ``read_mesh`` accepts."""


def write_ply(
    path: PathLike,
    V: np.ndarray,
    F: np.ndarray,
    comment: str = "",
    surface: Surface | None = None,
) -> Path:
    """Write a mesh as binary little-endian PLY with float64 coordinates.

    Parameters
    ----------
    path : destination file
    V : (V, 3) float vertex positions (stored as ``double``, exact)
    F : (F, 3) int, 0-based vertex indices (stored as ``int``)
    comment : optional header comment
    surface : the mesh file's own polygons (``Mesh.surface``): then the faces are its
        polygons (``vertex_indices`` lists of any length) and, when it has UVs, each face
        carries a ``texcoord`` list (u0 v0 u1 v1 ..., float, MeshLab's convention; 0 0
        at a corner without UV); without it, the triangles ``F``

    Returns
    -------
    The written path.
    """
    V, surface = check_mesh_surface(V, F, surface, str(path))
    counts, corners, has_uvs = surface.counts, surface.corners, surface.has_uvs
    lines = ["ply", "format binary_little_endian 1.0"]
    if comment:
        lines.append(f"comment {comment}")
    lines += [
        f"element vertex {len(V)}",
        "property double x",
        "property double y",
        "property double z",
        f"element face {len(counts)}",
        "property list uchar int vertex_indices",
    ]
    if counts.size and counts.max() > 255:
        raise MeshError(f"{path}: a polygon has {counts.max()} corners; PLY lists hold 255")
    # Each face record: uchar n, n int32 (, uchar 2n, 2n float32); bytes laid out at once.
    sizes = 1 + 4 * counts
    if has_uvs:
        lines.append("property list uchar float texcoord")
        uv = np.where((surface.uv_corners >= 0)[:, None], surface.uvs[surface.uv_corners], 0.0)
        sizes = sizes + 1 + 8 * counts
    lines.append("end_header")
    header = ("\n".join(lines) + "\n").encode("ascii")
    if not has_uvs and (counts == 3).all():  # triangles: fixed-size records
        records = np.empty(len(counts), dtype=np.dtype([("n", "u1"), ("v", "<i4", (3,))]))
        records["n"] = 3
        records["v"] = corners.reshape(-1, 3)
        with atomic_write(path) as handle:
            handle.write(header)
            handle.write(V.astype("<f8").tobytes())
            handle.write(records.tobytes())
        return Path(path)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    record = np.zeros(int(sizes.sum()), np.uint8)
    polygon = np.repeat(np.arange(len(counts)), counts)
    k = np.arange(len(corners)) - np.repeat(np.cumsum(counts) - counts, counts)  # corner in polygon
    record[starts] = counts
    at = (starts[polygon] + 1 + 4 * k)[:, None] + np.arange(4)
    record[at] = corners.astype("<i4").view(np.uint8).reshape(-1, 4)
    if has_uvs:
        uv_start = starts + 1 + 4 * counts
        record[uv_start] = 2 * counts
        at = (uv_start[polygon] + 1 + 8 * k)[:, None] + np.arange(8)
        record[at] = uv.astype("<f4").view(np.uint8).reshape(-1, 8)
    with atomic_write(path) as handle:
        handle.write(header)
        handle.write(V.astype("<f8").tobytes())
        handle.write(record.tobytes())
    return Path(path)


def write_mesh(path: PathLike, mesh: Mesh) -> Path:
    """Write ``mesh`` to ``path`` in the format of its suffix (.obj, .ply; others by trimesh).

    Parameters
    ----------
    path : destination file
    mesh : the mesh; OBJ and PLY carry its ``surface`` (polygons, UVs, groups) if any

    Returns
    -------
    The written path.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".obj":
        return write_obj(path, mesh.vertices, mesh.faces, mesh.name, surface=mesh.surface)
    if suffix == ".ply":
        return write_ply(path, mesh.vertices, mesh.faces, mesh.name, surface=mesh.surface)
    if suffix in USD_SUFFIXES:  # a stage with the mesh alone (no time samples)
        from ebdt.nodes.io.usd import write_usd

        return write_usd(path, None, mesh)
    if suffix not in MESH_SUFFIXES:
        raise ValueError(f"cannot write {path}: unknown mesh suffix (one of {MESH_SUFFIXES})")
    import trimesh  # imported on use, like pygltflib: a fast CLI start

    shape = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    if suffix == ".gltf":  # one file: the buffers embedded as data URIs
        data = shape.export(file_type="gltf", embed_buffers=True)
    else:
        data = shape.export(file_type=suffix[1:])
    if isinstance(data, dict):  # a .gltf comes as named files
        data = data["model.gltf"]
    with atomic_write(path) as handle:
        handle.write(data if isinstance(data, bytes) else data.encode())
    return Path(path)


def read_mesh(path: PathLike, prim: str | None = None) -> Mesh:
    """Read a triangle mesh (OBJ, PLY, OFF, GLB/glTF, STL, USD), keeping the vertex order.

    Parameters
    ----------
    path : the file
    prim : USD only: the mesh prim's path (see ``usd.read_usd_mesh``; None: the only mesh)

    Returns
    -------
    Mesh with ``name`` = the path. An OBJ is read by ``obj.read_obj``: its ``surface``
    keeps the file's polygons, UVs, groups and materials, ``faces`` are their fan
    triangulation; other formats are triangulated by trimesh (a GLB scene is flattened
    into one mesh, node transforms applied).

    Raises
    ------
    FileNotFoundError : no such file.
    MeshError : unreadable, no triangles, no vertices, or (OBJ) a bad line; the message
        names the file (and the line).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file not found: {path}")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"cannot read {path}: unknown mesh suffix (one of {MESH_SUFFIXES})")
    if path.suffix.lower() in USD_SUFFIXES:
        from ebdt.nodes.io.usd import read_usd_mesh

        return read_usd_mesh(path, prim)
    if prim is not None:
        raise MeshError(f"{path}: prim {prim!r} given, but only a USD stage has prims")
    if path.suffix.lower() == ".obj":  # ebdt's own reader: polygons, UVs, groups kept
        return read_obj(path)
    import trimesh  # the other formats (0.5 s of imports an OBJ does not need)

    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"trimesh\.")
            loaded = trimesh.load(path, process=False, maintain_order=True, force="mesh")
    except Exception as error:  # trimesh raises many kinds; name the file
        raise MeshError(f"cannot read mesh {path}: {error}") from error
    vertices = np.asarray(getattr(loaded, "vertices", np.empty((0, 3))))
    faces = np.asarray(getattr(loaded, "faces", np.empty((0, 3))))
    if faces.ndim != 2 or len(faces) == 0:
        what = "an empty mesh" if len(vertices) == 0 else f"{len(vertices)} vertices"
        raise MeshError(f"{path} has no triangles ({what})")
    require_finite(vertices, str(path))
    return Mesh(vertices, faces, str(path))


def check_faces(path: PathLike, faces: np.ndarray, reference: np.ndarray, what: str) -> None:
    """``MeshError`` naming ``path`` and the first face that differs from ``reference``'s
    (a file with no faces carries no connectivity to check).

    Triangles are compared as oriented triangles whatever vertex they start from, so a
    polygon split as (0 1 2)(0 2 3) matches the same polygon split as (0 1 2)(2 3 0).
    """
    if len(faces) == 0:
        return
    if faces.shape != reference.shape:
        raise MeshError(
            f"{path} has {len(faces)} triangles, but {what} has {len(reference)}: "
            "frames must have the reference's faces"
        )
    mine, theirs = _rotated_to_smallest(faces), _rotated_to_smallest(reference)
    differ = np.flatnonzero((mine != theirs).any(axis=1))
    if differ.size:
        k = int(differ[0])
        raise MeshError(
            f"{path}: face {k} is {faces[k].tolist()}, but {what}'s face {k} is "
            f"{reference[k].tolist()}: frames must have the reference's faces"
        )


def _rotated_to_smallest(F: np.ndarray) -> np.ndarray:
    """Each triangle (F, 3) cycled so that its smallest index comes first (same orientation)."""
    shift = np.argmin(F, axis=1)
    columns = (shift[:, None] + np.arange(3)) % 3
    return np.take_along_axis(F, columns, axis=1)


def read_vertices(path: PathLike) -> np.ndarray:
    """Vertex positions of one frame file, in file order.

    Parameters
    ----------
    path : OBJ (fast ``v`` parser), PLY or OFF file

    Returns
    -------
    (V, 3) float64.
    """
    path = Path(path)
    if path.suffix.lower() == ".obj":
        return read_obj_vertices(path)
    return read_mesh(path).vertices
