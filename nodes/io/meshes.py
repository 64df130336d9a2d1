"""Mesh files: OBJ and PLY written by hand, everything read through trimesh.

Meshes are read with ``process=False, maintain_order=True``: the vertex order of the file
is kept, which is what makes frame files, examples and references line up vertex by
vertex. OBJ vertices are read by a vectorized ``v`` line parser (frames need no faces).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ebdt.nodes.io.files import (
    PathLike,
    atomic_write,
    check_mesh_arrays,
)
from ebdt.nodes.types import Mesh, MeshError, excerpt, require_finite

MESH_SUFFIXES = (".obj", ".ply", ".off", ".glb", ".gltf", ".stl")
"""File suffixes ``read_mesh`` accepts."""


def write_obj(path: PathLike, V: np.ndarray, F: np.ndarray, comment: str = "") -> Path:
    """Write a triangle mesh as OBJ, coordinates with round-trip (shortest repr) precision.

    Parameters
    ----------
    path : destination file
    V : (V, 3) float vertex positions
    F : (F, 3) int, 0-based vertex indices
    comment : optional first-line comment

    Returns
    -------
    The written path.
    """
    V, F = check_mesh_arrays(V, F, str(path))
    header = f"# {comment}\n" if comment else ""
    # %r of a Python float is its shortest round-trip representation: exact float64 I/O.
    vertex_lines = ("v %r %r %r\n" * len(V)) % tuple(V.ravel().tolist())
    face_lines = ("f %d %d %d\n" * len(F)) % tuple((F + 1).ravel().tolist())
    with atomic_write(path) as handle:
        handle.write((header + vertex_lines + face_lines).encode("ascii"))
    return Path(path)


def write_ply(path: PathLike, V: np.ndarray, F: np.ndarray, comment: str = "") -> Path:
    """Write a triangle mesh as binary little-endian PLY with float64 coordinates.

    Parameters
    ----------
    path : destination file
    V : (V, 3) float vertex positions (stored as ``double``, exact)
    F : (F, 3) int, 0-based vertex indices (stored as ``int``)
    comment : optional header comment

    Returns
    -------
    The written path.
    """
    V, F = check_mesh_arrays(V, F, str(path))
    lines = ["ply", "format binary_little_endian 1.0"]
    if comment:
        lines.append(f"comment {comment}")
    lines += [
        f"element vertex {len(V)}",
        "property double x",
        "property double y",
        "property double z",
        f"element face {len(F)}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    records = np.empty(len(F), dtype=np.dtype([("n", "u1"), ("v", "<i4", (3,))]))
    records["n"] = 3
    records["v"] = F
    with atomic_write(path) as handle:
        handle.write(("\n".join(lines) + "\n").encode("ascii"))
        handle.write(V.astype("<f8").tobytes())
        handle.write(records.tobytes())
    return Path(path)


def write_mesh(path: PathLike, mesh: Mesh) -> Path:
    """Write ``mesh`` to ``path`` in the format of its suffix (.obj, .ply; others by trimesh).

    Parameters
    ----------
    path : destination file
    mesh : the mesh

    Returns
    -------
    The written path.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".obj":
        return write_obj(path, mesh.vertices, mesh.faces, comment=mesh.name)
    if suffix == ".ply":
        return write_ply(path, mesh.vertices, mesh.faces, comment=mesh.name)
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


def read_mesh(path: PathLike) -> Mesh:
    """Read a triangle mesh (OBJ, PLY, OFF, GLB/glTF, STL), keeping the file's vertex order.

    Parameters
    ----------
    path : the file

    Returns
    -------
    Mesh with ``name`` = the path. Polygons are triangulated (by trimesh); a GLB scene
    is flattened into one mesh (node transforms applied).

    Raises
    ------
    FileNotFoundError : no such file.
    MeshError : unreadable, no triangles, no vertices, or (OBJ) the vertex order of the
        file could not be kept; the message names the file.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file not found: {path}")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"cannot read {path}: unknown mesh suffix (one of {MESH_SUFFIXES})")
    try:
        with warnings.catch_warnings():  # trimesh's texture code warns on 'f 1//1' (no uv)
            warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"trimesh\.")
            loaded = trimesh.load(path, process=False, maintain_order=True, force="mesh")
    except Exception as error:  # trimesh raises many kinds; name the file
        raise MeshError(f"cannot read mesh {path}: {error}") from error
    vertices = np.asarray(getattr(loaded, "vertices", np.empty((0, 3))))
    faces = np.asarray(getattr(loaded, "faces", np.empty((0, 3))))
    if faces.ndim != 2 or len(faces) == 0:
        what = "an empty mesh" if len(vertices) == 0 else f"{len(vertices)} vertices"
        raise MeshError(f"{path} has no triangles ({what})")
    if path.suffix.lower() == ".obj":
        raw = read_obj_vertices(path)
        require_finite(raw, str(path))  # NaN never equals itself: name it as such
        if raw.shape != vertices.shape or not np.array_equal(raw, vertices):
            raise MeshError(
                f"{path}: trimesh changed the vertex order or count ({len(raw)} 'v' lines, "
                f"{len(vertices)} vertices read); frame files would not line up"
            )
    require_finite(vertices, str(path))
    return Mesh(vertices, faces, str(path))


def read_obj_vertices(path: PathLike) -> np.ndarray:
    """The ``v`` lines of an OBJ file, in file order, by a vectorized parser.

    Parameters
    ----------
    path : the OBJ file

    Returns
    -------
    (V, 3) float64 positions (a 4th ``w`` or colour values after x y z are ignored).

    Raises
    ------
    FileNotFoundError : no such file.
    MeshError : a ``v`` line that is not numbers, or with fewer than 3 values (the
        message names the file and line).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"frame file not found: {path}")
    data = path.read_bytes() + b"\n"
    buffer = np.frombuffer(data, np.uint8)
    ends = np.flatnonzero(buffer == 0x0A)  # each line is [start, end)
    starts = np.concatenate([[0], ends[:-1] + 1])
    long_enough = ends - starts >= 2
    line_numbers = np.flatnonzero(long_enough) + 1
    starts, ends = starts[long_enough], ends[long_enough]
    second = buffer[starts + 1]
    is_vertex = (buffer[starts] == ord("v")) & ((second == 0x20) | (second == 0x09))
    starts, ends, line_numbers = starts[is_vertex], ends[is_vertex], line_numbers[is_vertex]
    if len(starts) == 0:
        return np.empty((0, 3))
    marks = np.zeros(len(buffer) + 1, np.int8)
    marks[starts] += 1  # starts are distinct, ends are distinct: += is exact
    marks[ends + 1] -= 1  # the newline itself stays, it separates tokens
    keep = np.cumsum(marks[:-1], dtype=np.int8).astype(bool)
    tokens = np.array(buffer[keep].tobytes().split())
    heads = np.flatnonzero(tokens == b"v")
    counts = np.diff(np.append(heads, len(tokens))) - 1
    if len(heads) != len(starts) or (counts < 3).any():
        bad = int(np.flatnonzero(counts < 3)[0]) if (counts < 3).any() else 0
        raise MeshError(f"{path} line {line_numbers[bad]}: a vertex needs 3 coordinates")
    try:
        return tokens[heads[:, None] + np.arange(1, 4)].astype(np.float64)
    except ValueError:
        for line_number, start, end in zip(line_numbers, starts, ends, strict=True):
            try:  # error path only: find the line to name it
                [float(x) for x in data[start:end].split()[1:4]]
            except ValueError:
                text = data[start:end].decode(errors="replace")
                raise MeshError(f"{path} line {line_number}: bad vertex {excerpt(text)}") from None
        raise


def read_obj_faces(path: PathLike) -> np.ndarray:
    """The ``f`` lines of an OBJ file as triangles, polygons fan-triangulated.

    Returns
    -------
    (F, 3) int64, 0-based vertex indices (``v/vt/vn`` forms and negative indices read);
    empty when the file has no faces. ``MeshError`` names the line of a bad face.
    """
    path = Path(path)
    triangles: list[tuple[int, int, int]] = []
    vertices = 0
    with open(path, "rb") as handle:
        for line_number, line in enumerate(handle, 1):
            words = line.split()
            if not words:
                continue
            if words[0] == b"v":
                vertices += 1
            elif words[0] == b"f":
                try:
                    corners = [int(w.split(b"/")[0]) for w in words[1:]]
                except ValueError:
                    raise MeshError(f"{path} line {line_number}: bad face") from None
                if len(corners) < 3:
                    raise MeshError(f"{path} line {line_number}: a face needs 3 vertices")
                corners = [c - 1 if c > 0 else vertices + c for c in corners]
                triangles += [
                    (corners[0], corners[k], corners[k + 1]) for k in range(1, len(corners) - 1)
                ]
    return np.array(triangles, dtype=np.int64).reshape(-1, 3)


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
