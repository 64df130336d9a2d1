"""Mesh files: OBJ (``obj``) and PLY (``ply``) read and written by ebdt, the others through
trimesh.

The vertex order of the file is always kept, which is what makes frame files, examples
and references line up vertex by vertex: OBJ and PLY by ebdt's own readers (which also
keep the file's polygons, and UVs, as a ``Surface``; OBJ its groups and materials too),
the other formats by trimesh with ``process=False, maintain_order=True``. Frames need no
faces: their OBJ vertices are read by the vectorized ``v`` line parser alone, their PLY
vertices from the vertex element alone.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ebdt.nodes.geometry import canonical_rotation
from ebdt.nodes.io.files import PathLike, atomic_write, require_coordinates
from ebdt.nodes.io.gltf_check import check_gltf
from ebdt.nodes.io.obj import read_obj, read_obj_faces, read_obj_vertices, write_obj
from ebdt.nodes.io.ply import read_ply, read_ply_faces, read_ply_vertices, write_ply
from ebdt.nodes.io.usd import USD_SUFFIXES
from ebdt.nodes.types import Mesh, MeshError

__all__ = [
    "MESH_SUFFIXES",
    "check_faces",
    "read_faces",
    "read_mesh",
    "read_obj_faces",
    "read_obj_vertices",
    "read_ply_faces",
    "read_ply_vertices",
    "read_vertices",
    "write_mesh",
    "write_obj",
    "write_ply",
]

MESH_SUFFIXES = (".obj", ".ply", ".off", ".glb", ".gltf", ".stl", *USD_SUFFIXES)
"""File suffixes ``read_mesh`` accepts."""


def write_mesh(path: PathLike, mesh: Mesh) -> Path:
    """Write ``mesh`` to ``path`` in the format of its suffix: .obj and .ply by ebdt,
    .usd / .usda / .usdc as a stage holding the mesh alone (``usd.write_usd``), the others
    by trimesh.

    Parameters
    ----------
    path : destination file
    mesh : the mesh; OBJ, PLY and USD carry its ``surface`` (polygons, UVs; OBJ and USD
        its groups and materials too) if any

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
    triangulation; a PLY by ``ply.read_ply``: its ``surface`` keeps the file's polygons
    (and per-face ``texcoord`` UVs); other formats are triangulated by trimesh (a GLB
    scene is flattened into one mesh, node transforms applied).

    Raises
    ------
    FileNotFoundError : no such file.
    MeshError : unreadable, no triangles, no vertices, or (OBJ, PLY) a bad line, record
        or face; the message names the file (and the line, record or face).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file not found: {path}")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"cannot read {path}: unknown mesh suffix (one of {MESH_SUFFIXES})")
    if prim is not None and path.suffix.lower() not in USD_SUFFIXES:
        raise MeshError(f"{path}: prim {prim!r} given, but only a USD stage has prims")
    mesh = _read_by_suffix(path, prim)
    require_coordinates(mesh.vertices, str(path))  # before any computation overflows
    return mesh


def _read_by_suffix(path: Path, prim: str | None) -> Mesh:
    """``read_mesh`` without its checks: the reader of the file's suffix."""
    suffix = path.suffix.lower()
    if suffix in USD_SUFFIXES:
        from ebdt.nodes.io.usd import read_usd_mesh

        return read_usd_mesh(path, prim)
    if suffix == ".obj":  # ebdt's own reader: polygons, UVs, groups kept
        return read_obj(path)
    if suffix == ".ply":  # ebdt's own reader: polygons of any size, UVs kept
        return read_ply(path)
    if suffix in (".glb", ".gltf"):  # its sizes, before trimesh allocates by them
        check_gltf(path)
    import trimesh  # the other formats (0.5 s of imports an OBJ does not need)

    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"trimesh\.")
            loaded = trimesh.load(path, process=False, maintain_order=True, force="mesh")
    except Exception as error:  # trimesh raises many kinds; name the file
        reason = str(error) or type(error).__name__
        raise MeshError(f"cannot read mesh {path}: {reason}") from error
    vertices = np.asarray(getattr(loaded, "vertices", np.empty((0, 3))))
    faces = np.asarray(getattr(loaded, "faces", np.empty((0, 3))))
    if faces.ndim != 2 or len(faces) == 0:
        what = "an empty mesh" if len(vertices) == 0 else f"{len(vertices)} vertices"
        raise MeshError(f"{path} has no triangles ({what})")
    return Mesh(vertices, faces, str(path))


SAME_EXPORT = (
    "(export every frame from the reference's mesh with the same settings; in Blender: "
    "the same Apply Modifiers, Triangulate and Sort Elements for every frame)"
)
"""What to do when a frame file does not fit its reference, named in the refusal."""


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
            f"frames must have the reference's faces {SAME_EXPORT}"
        )
    mine, theirs = canonical_rotation(faces), canonical_rotation(reference)
    differ = np.flatnonzero((mine != theirs).any(axis=1))
    if differ.size:
        k = int(differ[0])
        raise MeshError(
            f"{path}: face {k} is {faces[k].tolist()}, but {what}'s face {k} is "
            f"{reference[k].tolist()}: frames must have the reference's faces {SAME_EXPORT}"
        )


def read_vertices(path: PathLike) -> np.ndarray:
    """Vertex positions of one frame file, in file order.

    Parameters
    ----------
    path : OBJ (fast ``v`` parser), PLY (the vertex element alone) or OFF file

    Returns
    -------
    (V, 3) float64.
    """
    path = Path(path)
    if path.suffix.lower() == ".obj":
        return read_obj_vertices(path)
    if path.suffix.lower() == ".ply":
        return read_ply_vertices(path)
    return read_mesh(path).vertices


def read_faces(path: PathLike) -> np.ndarray:
    """The triangles of one frame file, polygons fan-triangulated, to check against the
    reference's (``check_faces``).

    Parameters
    ----------
    path : OBJ or PLY (ebdt's face parsers: a file without faces gives none), or OFF

    Returns
    -------
    (F, 3) int64, 0-based vertex indices; (0, 3) for an OBJ or PLY without faces.
    """
    path = Path(path)
    if path.suffix.lower() == ".obj":
        return read_obj_faces(path)
    if path.suffix.lower() == ".ply":
        return read_ply_faces(path)
    return read_mesh(path).faces
