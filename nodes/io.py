"""Mesh and animation files: reading, writing, and the ``io.*`` nodes.

Formats
-------
- meshes: OBJ, PLY, OFF, GLB/glTF, STL through trimesh (``process=False,
  maintain_order=True``: the vertex order of the file is kept, which is what makes
  frame files, examples and references line up vertex by vertex);
- frame sequences: one OBJ/PLY/OFF file per frame, numbered by the last integer in the
  file name (``frame_012.obj`` is frame 12); OBJ frames are read by a vectorized ``v``
  line parser, since connectivity comes from the reference mesh;
- point caches: PC2 (float32, the Maya/Blender/3ds Max format) and NPZ (float64);
- animated GLB: one mesh, one morph target per frame, a STEP or LINEAR ``weights``
  animation, so that it plays in Blender and glTF viewers.

Every writer is atomic: it writes a temporary file in the destination folder and
renames it over the destination (``os.replace``), so an error or Ctrl-C never leaves a
partial output file behind.
"""

from __future__ import annotations

import glob as globlib
import json
import math
import os
import re
import struct
import tempfile
import warnings
import zipfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from functools import partial
from pathlib import Path
from typing import IO, TYPE_CHECKING, Annotated, Any

import numpy as np

from ebdt.nodes.types import Mesh, MeshError, Metrics, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames, InputFile, InputGlob, OutputPath

if TYPE_CHECKING:  # trimesh and pygltflib are imported on use: a fast CLI start
    import pygltflib

MESH_SUFFIXES = (".obj", ".ply", ".off", ".glb", ".gltf", ".stl")
"""File suffixes ``read_mesh`` accepts."""

FRAME_SUFFIXES = (".obj", ".ply", ".off")
"""Suffixes of one-file-per-frame sequences."""

FORMATS = ("obj", "ply", "npz", "pc2", "glb")
"""Output formats of ``write_frames``."""

PC2_MAGIC = b"POINTCACHE2\0"
_PC2_HEADER = struct.Struct("<12siiffi")  # magic, version, points, start, rate, samples


class FrameNameError(ValueError):
    """Frame files cannot be numbered: no integer in a name, or two files, one number."""


PathLike = str | os.PathLike[str]


# --------------------------------------------------------------------------- writing


@contextmanager
def atomic_write(path: PathLike) -> Iterator[IO[bytes]]:
    """Open ``path`` for binary writing so that it appears whole or not at all.

    Parameters
    ----------
    path : destination file; its folder is created if missing.

    Yields
    ------
    A binary file object on a temporary file in the same folder; on a clean exit it
    is renamed over ``path`` (``os.replace``, atomic on one file system), on any
    exception (including ``KeyboardInterrupt``) it is deleted.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(temporary)
        raise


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
    V, F = _check_mesh_arrays(V, F, str(path))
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
    V, F = _check_mesh_arrays(V, F, str(path))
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

    data = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(file_type=suffix[1:])
    with atomic_write(path) as handle:
        handle.write(data if isinstance(data, bytes) else data.encode())
    return Path(path)


def write_pc2(
    path: PathLike,
    frames: Mapping[int, np.ndarray] | Sequence[np.ndarray] | np.ndarray,
) -> Path:
    """Write frames as a PC2 point cache (float32).

    Parameters
    ----------
    path : destination file
    frames : frame number -> (V, 3) positions, or a sequence / (N, V, 3) array
        (frames 0..N-1). The numbers must be evenly spaced: PC2 stores only the start
        frame and the interval (``sampleRate``).

    Returns
    -------
    The written path.

    Notes
    -----
    Layout: header ``b"POINTCACHE2\\0"``, int32 version 1, int32 numPoints, float32
    startFrame, float32 sampleRate, int32 numSamples; then numSamples x numPoints x 3
    float32, little endian. Frames are streamed: one frame in memory at a time.
    """
    numbers, get = _frame_access(frames)
    step = numbers[1] - numbers[0] if len(numbers) > 1 else 1
    if np.any(np.diff(numbers) != step) or step <= 0:
        raise ValueError(
            f"cannot write {path}: PC2 needs evenly spaced frame numbers, got {numbers}; "
            "write npz instead"
        )
    count = None
    with atomic_write(path) as handle:
        for number in numbers:
            V = _frame_vertices(get(number), number, count)
            if count is None:
                count = len(V)
                header = (PC2_MAGIC, 1, count, float(numbers[0]), float(step), len(numbers))
                handle.write(_PC2_HEADER.pack(*header))
            handle.write(V.astype("<f4").tobytes())
    return Path(path)


def write_npz(
    path: PathLike,
    frames: Mapping[int, np.ndarray] | Sequence[np.ndarray] | np.ndarray,
    faces: np.ndarray | None = None,
) -> Path:
    """Write frames as an uncompressed NPZ: ``vertices`` (N, V, 3) float64, ``frames`` (N,).

    Parameters
    ----------
    path : destination file
    frames : frame number -> (V, 3) positions, or a sequence / (N, V, 3) array
    faces : (F, 3) int connectivity, stored as ``faces`` when given

    Returns
    -------
    The written path. Uncompressed so that ``read_npz`` can read one frame lazily.
    """
    numbers, get = _frame_access(frames)
    stack = _stack(numbers, get)
    arrays: dict[str, np.ndarray] = {"vertices": stack, "frames": np.asarray(numbers, np.int64)}
    if faces is not None:
        arrays["faces"] = _check_mesh_arrays(stack[0], faces, str(path))[1]
    with atomic_write(path) as handle:
        np.savez(handle, **arrays)
    return Path(path)


def write_glb(
    path: PathLike,
    frames: Mapping[int, np.ndarray] | Sequence[np.ndarray] | np.ndarray,
    faces: np.ndarray,
    *,
    fps: float = 24.0,
    base: np.ndarray | None = None,
    interpolation: str = "STEP",
    name: str = "ebdt",
) -> Path:
    """Write an animated GLB: one mesh, one morph target per frame, a ``weights`` animation.

    Parameters
    ----------
    path : destination ``.glb`` file
    frames : frame number -> (V, 3) positions (or sequence / (N, V, 3) array), N >= 1
    faces : (F, 3) int connectivity
    fps : frames per second; frame k (0-based, in frame-number order) shows morph target
        k from time k / fps, and the animation lasts N / fps seconds (the last key, at
        N / fps, holds the last frame)
    base : (V, 3) base (rest) positions of the mesh; default the first frame
    interpolation : "STEP" (frames shown as they are) or "LINEAR" (blended in between)
    name : mesh and node name

    Returns
    -------
    The written path.

    Notes
    -----
    glTF 2.0: positions and displacements float32 with accessor min/max, indices uint32,
    every buffer view 4-byte aligned. The frame numbers and morph target names
    (``frame_NNN``) are kept in ``mesh.extras`` (``targetNames`` names Blender's shape
    keys).
    """
    import pygltflib

    if interpolation not in ("STEP", "LINEAR"):
        raise ValueError(f"interpolation must be STEP or LINEAR, got {interpolation!r}")
    if not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"fps must be positive, got {fps}")
    numbers, get = _frame_access(frames)
    stack = _stack(numbers, get)
    N, V_count = stack.shape[:2]
    base = stack[0] if base is None else _frame_vertices(base, "base", V_count)
    _, F = _check_mesh_arrays(base, faces, str(path))

    chunks: list[bytes] = []
    views: list[pygltflib.BufferView] = []
    accessors: list[pygltflib.Accessor] = []

    def add(data: np.ndarray, kind: str, component: int, target: int | None, bounds: bool) -> int:
        offset = sum(len(c) for c in chunks)
        raw = np.ascontiguousarray(data).tobytes()
        chunks.append(raw + b"\0" * (-len(raw) % 4))  # keep every view 4-byte aligned
        views.append(
            pygltflib.BufferView(buffer=0, byteOffset=offset, byteLength=len(raw), target=target)
        )
        flat = data.reshape(len(data), -1)
        accessors.append(
            pygltflib.Accessor(
                bufferView=len(views) - 1,
                componentType=component,
                count=len(data),
                type=kind,
                min=flat.min(axis=0).tolist() if bounds else None,
                max=flat.max(axis=0).tolist() if bounds else None,
            )
        )
        return len(accessors) - 1

    base32 = base.astype(np.float32)
    position = add(base32, pygltflib.VEC3, pygltflib.FLOAT, pygltflib.ARRAY_BUFFER, True)
    indices = add(
        F.reshape(-1).astype(np.uint32),
        pygltflib.SCALAR,
        pygltflib.UNSIGNED_INT,
        pygltflib.ELEMENT_ARRAY_BUFFER,
        False,
    )
    targets = [
        pygltflib.Attributes(
            POSITION=add(
                (stack[k] - base).astype(np.float32),
                pygltflib.VEC3,
                pygltflib.FLOAT,
                pygltflib.ARRAY_BUFFER,
                True,
            )
        )
        for k in range(N)
    ]
    # Key k at k/fps shows target k alone; a last key at N/fps holds the last frame.
    times = np.arange(N + 1, dtype=np.float32) / np.float32(fps)
    weights = np.vstack([np.eye(N, dtype=np.float32), np.eye(N, dtype=np.float32)[-1:]])
    time_accessor = add(times, pygltflib.SCALAR, pygltflib.FLOAT, None, True)
    weight_accessor = add(weights.reshape(-1), pygltflib.SCALAR, pygltflib.FLOAT, None, False)

    width = max(3, len(str(max(abs(n) for n in numbers))))
    target_names = [f"frame_{n:0{width}d}" for n in numbers]
    gltf = pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0", generator="ebdt"),
        scene=0,
        scenes=[pygltflib.Scene(nodes=[0])],
        nodes=[pygltflib.Node(mesh=0, name=name)],
        meshes=[
            pygltflib.Mesh(
                name=name,
                primitives=[
                    pygltflib.Primitive(
                        attributes=pygltflib.Attributes(POSITION=position),
                        indices=indices,
                        material=0,
                        mode=pygltflib.TRIANGLES,
                        targets=targets,
                    )
                ],
                weights=[0.0] * N,
                extras={"targetNames": target_names, "frames": [int(n) for n in numbers]},
            )
        ],
        materials=[
            pygltflib.Material(
                name="clay",
                doubleSided=True,
                pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
                    baseColorFactor=[0.72, 0.72, 0.75, 1.0], metallicFactor=0.0, roughnessFactor=0.8
                ),
            )
        ],
        animations=[
            pygltflib.Animation(
                name="frames",
                samplers=[
                    pygltflib.AnimationSampler(
                        input=time_accessor, output=weight_accessor, interpolation=interpolation
                    )
                ],
                channels=[
                    pygltflib.AnimationChannel(
                        sampler=0, target=pygltflib.AnimationChannelTarget(node=0, path="weights")
                    )
                ],
            )
        ],
        accessors=accessors,
        bufferViews=views,
    )
    blob = b"".join(chunks)
    gltf.buffers = [pygltflib.Buffer(byteLength=len(blob))]
    gltf.set_binary_blob(blob)
    with atomic_write(path) as handle:
        for part in gltf.save_to_bytes():
            handle.write(part)
    return Path(path)


def write_frames(
    frames: Mapping[int, np.ndarray] | Sequence[np.ndarray] | np.ndarray,
    faces: np.ndarray,
    folder: PathLike,
    format: str = "obj",
    fps: float = 24.0,
    *,
    base: np.ndarray | None = None,
    interpolation: str = "STEP",
) -> list[Path]:
    """Write an animation sharing one connectivity.

    Parameters
    ----------
    frames : frame number -> (V, 3) positions (a ``Frames``; lazy is fine: obj, ply and
        pc2 stream one frame at a time), or a sequence / (N, V, 3) array (frames 0..N-1)
    faces : (F, 3) int connectivity
    folder : output folder (created if missing)
    format : "obj" / "ply" -> ``folder/frame_NNN.obj|ply`` keeping the frame numbers
        (zero padded to 3 digits or more); "npz" -> ``folder/frames.npz``; "pc2" ->
        ``folder/frames.pc2``; "glb" -> ``folder/animation.glb`` (morph targets)
    fps : frames per second (glb only)
    base : (V, 3) rest positions of the GLB mesh (default: the first frame)
    interpolation : GLB animation interpolation, "STEP" or "LINEAR"

    Returns
    -------
    The written paths, in frame order. Each file is written atomically.
    """
    if format not in FORMATS:
        raise ValueError(f"unknown format {format!r}: one of {', '.join(FORMATS)}")
    folder = Path(folder)
    numbers, get = _frame_access(frames)
    if format == "npz":
        return [write_npz(folder / "frames.npz", frames, faces)]
    if format == "pc2":
        return [write_pc2(folder / "frames.pc2", frames)]
    if format == "glb":
        return [
            write_glb(
                folder / "animation.glb",
                frames,
                faces,
                fps=fps,
                base=base,
                interpolation=interpolation,
            )
        ]
    writer = write_obj if format == "obj" else write_ply
    width = max(3, len(str(max(abs(n) for n in numbers))))
    written = []
    count = None
    for number in numbers:
        V = _frame_vertices(get(number), number, count)
        count = len(V)
        target = folder / f"frame_{number:0{width}d}.{format}"
        written.append(writer(target, V, faces, comment=f"ebdt frame {number}"))
    return written


# --------------------------------------------------------------------------- reading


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
        if raw.shape != vertices.shape or not np.array_equal(raw, vertices):
            raise MeshError(
                f"{path}: trimesh changed the vertex order or count ({len(raw)} 'v' lines, "
                f"{len(vertices)} vertices read); frame files would not line up"
            )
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
                raise MeshError(f"{path} line {line_number}: bad vertex {text!r}") from None
        raise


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


def frame_number(path: PathLike) -> int:
    """The frame number of a file: the last integer in its name (without suffix).

    ``frame_012.obj`` -> 12, ``cat-03.obj`` -> 3 (a dash is not a minus sign).

    Raises
    ------
    FrameNameError : the name holds no integer.
    """
    digits = re.findall(r"\d+", Path(path).stem)
    if not digits:
        raise FrameNameError(
            f"no frame number in file name {str(path)!r} (expected e.g. frame_012.obj)"
        )
    return int(digits[-1])


def frame_numbers(paths: Sequence[PathLike]) -> dict[int, Path]:
    """Frame number -> file, ascending, for one-file-per-frame sequences.

    Raises
    ------
    FrameNameError : a name holds no integer, or two files give the same number.
    """
    numbered: dict[int, Path] = {}
    for path in paths:
        number = frame_number(path)
        if number in numbered:
            raise FrameNameError(
                f"files {str(numbered[number])!r} and {str(path)!r} are both frame {number}"
            )
        numbered[number] = Path(path)
    return dict(sorted(numbered.items()))


def expand_paths(source: PathLike | Sequence[PathLike]) -> list[Path]:
    """The files named by a glob pattern, a single path, or a list of paths.

    Raises
    ------
    FileNotFoundError : the glob matches nothing, or a named file does not exist.
    """
    if isinstance(source, str | os.PathLike):
        text = os.fspath(source)
        if globlib.has_magic(text):
            matches = sorted(globlib.glob(text, recursive=True))
            if not matches:
                raise FileNotFoundError(f"no files match {text!r}")
            return [Path(m) for m in matches]
        source = [text]
    paths = [Path(p) for p in source]
    for path in paths:
        if not path.is_file():
            raise FileNotFoundError(f"frame file not found: {path}")
    if not paths:
        raise FileNotFoundError("no frame files given")
    return paths


class FileSequence:
    """One file per frame; ``load(number)`` reads a frame and checks its vertex count.

    The expected count is that of the first file (lowest frame number), read once per
    process on first use. Picklable, so lazy ``Frames`` built on it cross processes.
    """

    def __init__(self, files: Mapping[int, Path]) -> None:
        self.files = dict(sorted(files.items()))
        self._count: int | None = None

    @property
    def vertex_count(self) -> int:
        """Vertex count of the first frame file."""
        if self._count is None:
            self._count = len(read_vertices(next(iter(self.files.values()))))
        return self._count

    def load(self, number: int) -> np.ndarray:
        """(V, 3) float64 positions of frame ``number``; MeshError names file and frame."""
        path = self.files[number]
        V = read_vertices(path)
        if len(V) != self.vertex_count:
            first_number, first = next(iter(self.files.items()))
            raise MeshError(
                f"{path} (frame {number}) has {len(V)} vertices, but {first} "
                f"(frame {first_number}) has {self.vertex_count}: frames must share "
                "one connectivity"
            )
        return V


def read_frames(source: PathLike | Sequence[PathLike], lazy: bool = True) -> Frames[np.ndarray]:
    """Read an animation: frame files (glob or list), one PC2 file or one NPZ file.

    Parameters
    ----------
    source : glob pattern (``"poses/cat-0*.obj"``), a list of OBJ/PLY/OFF files (one per
        frame, numbered by ``frame_number``), or the path of one ``.pc2`` / ``.npz``
        (/ ``.glb`` written by ``write_glb``) file
    lazy : if true, frames are read when accessed (and not kept)

    Returns
    -------
    Frames of (V, 3) float64 positions.

    Raises
    ------
    FileNotFoundError : nothing matches, or a listed file is missing.
    FrameNameError : a file name holds no frame number, or two files share one.
    MeshError : frames with different vertex counts (names the file and frame; raised
        on access when lazy), or a malformed file.
    """
    paths = expand_paths(source)
    caches = [p for p in paths if p.suffix.lower() in (".pc2", ".npz", ".glb")]
    if caches:
        if len(paths) != 1:
            raise ValueError(f"a point cache ({caches[0]}) must be the only frame source")
        reader = {".pc2": read_pc2, ".npz": read_npz, ".glb": _read_glb_frames}
        return reader[paths[0].suffix.lower()](paths[0], lazy=lazy)
    unknown = [p for p in paths if p.suffix.lower() not in FRAME_SUFFIXES]
    if unknown:
        raise MeshError(f"cannot read frames from {unknown[0]}: not one of {FRAME_SUFFIXES}")
    sequence = FileSequence(frame_numbers(paths))
    loaders = {n: partial(sequence.load, n) for n in sequence.files}
    return _frames(loaders, lazy)


def read_numbered_frames(files: Mapping[int, PathLike], lazy: bool = True) -> Frames[np.ndarray]:
    """Read frames from explicitly numbered OBJ/PLY/OFF files, whatever their names.

    Parameters
    ----------
    files : frame number -> file (``int`` keys, or strings of integers)
    lazy : if true, frames are read when accessed (and not kept)

    Returns
    -------
    Frames of (V, 3) float64 positions under the given numbers.

    Raises
    ------
    FileNotFoundError : no files, or a listed file is missing.
    FrameNameError : a key that is not an integer, or two keys naming one frame.
    MeshError : an unreadable suffix, or frames with different vertex counts (names the
        file and frame; raised on access when lazy).
    """
    numbered: dict[int, Path] = {}
    for key, path in files.items():
        try:
            number = int(key)
        except (TypeError, ValueError):
            raise FrameNameError(f"frame number {key!r} (file {path}) is not an integer") from None
        if number in numbered:
            raise FrameNameError(
                f"files {str(numbered[number])!r} and {str(path)!r} are both frame {number}"
            )
        numbered[number] = Path(path)
    if not numbered:
        raise FileNotFoundError("no frame files given")
    for number, path in numbered.items():
        if not path.is_file():
            raise FileNotFoundError(f"frame file not found: {path} (frame {number})")
        if path.suffix.lower() not in FRAME_SUFFIXES:
            raise MeshError(f"cannot read frame {number} from {path}: not one of {FRAME_SUFFIXES}")
    sequence = FileSequence(numbered)
    loaders = {n: partial(sequence.load, n) for n in sequence.files}
    return _frames(loaders, lazy)


class _BinaryFrames:
    """Frames stored back to back in one file: (V, 3) of ``dtype`` from ``offset`` on."""

    def __init__(self, path: Path, offset: int, dtype: str, count: int) -> None:
        self.path, self.offset, self.dtype, self.count = path, offset, np.dtype(dtype), count

    def load(self, index: int) -> np.ndarray:
        start = self.offset + index * self.count * 3 * self.dtype.itemsize
        values = np.fromfile(self.path, self.dtype, count=self.count * 3, offset=start)
        if len(values) != self.count * 3:
            raise MeshError(f"{self.path} is truncated (frame index {index})")
        return values.reshape(self.count, 3).astype(np.float64)


def read_pc2(path: PathLike, lazy: bool = True) -> Frames[np.ndarray]:
    """Read a PC2 point cache.

    Parameters
    ----------
    path : the ``.pc2`` file
    lazy : read each frame on access

    Returns
    -------
    Frames numbered ``round(startFrame + k * sampleRate)``, values (V, 3) float64
    (exactly the stored float32 values).

    Raises
    ------
    MeshError : not a PC2 file, unknown version, or the file size does not match.
    """
    path = Path(path)
    with path.open("rb") as handle:
        header = handle.read(_PC2_HEADER.size)
    if len(header) < _PC2_HEADER.size or header[:12] != PC2_MAGIC:
        raise MeshError(f"{path} is not a PC2 file (no POINTCACHE2 header)")
    _, version, points, start, rate, samples = _PC2_HEADER.unpack(header)
    if version != 1:
        raise MeshError(f"{path}: PC2 version {version} (only 1 is known)")
    expected = _PC2_HEADER.size + points * samples * 12
    if path.stat().st_size != expected:
        raise MeshError(
            f"{path}: {path.stat().st_size} bytes, expected {expected} for {samples} "
            f"frames of {points} points"
        )
    numbers = [round(start + k * rate) for k in range(samples)]
    if len(set(numbers)) != len(numbers):
        raise FrameNameError(f"{path}: sampleRate {rate} gives repeated frame numbers")
    store = _BinaryFrames(path, _PC2_HEADER.size, "<f4", points)
    return _frames({n: partial(store.load, k) for k, n in enumerate(numbers)}, lazy)


def read_npz(path: PathLike, lazy: bool = True) -> Frames[np.ndarray]:
    """Read an NPZ animation: ``vertices`` (N, V, 3), optional ``frames`` (N,) numbers.

    Parameters
    ----------
    path : the ``.npz`` file (``faces`` in it, if any, is ignored here; see
        ``read_npz_faces``)
    lazy : read each frame on access (uncompressed files; a compressed file is read
        whole)

    Returns
    -------
    Frames numbered by ``frames`` (default 0..N-1), values (V, 3) float64.

    Raises
    ------
    MeshError : no ``vertices``, wrong shapes, or repeated frame numbers.
    """
    path = Path(path)
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as error:
        raise MeshError(f"cannot read {path}: {error}") from error
    with archive:
        if "vertices" not in archive.files:
            raise MeshError(f"{path} has no 'vertices' array (has {archive.files})")
        member = archive.zip.getinfo("vertices.npy")
        header_shape, stored = _npy_layout(path, member)
        numbers = archive["frames"] if "frames" in archive.files else None
        vertices = None if stored is not None else archive["vertices"]
    shape = header_shape if vertices is None else vertices.shape
    if len(shape) != 3 or shape[2] != 3:
        raise MeshError(f"{path}: 'vertices' must be [N,V,3], got {list(shape)}")
    numbers = np.arange(shape[0]) if numbers is None else np.asarray(numbers)
    if numbers.shape != (shape[0],) or len(np.unique(numbers)) != shape[0]:
        raise MeshError(f"{path}: 'frames' must be {shape[0]} distinct numbers")
    if vertices is not None:
        items = {int(n): vertices[k].astype(np.float64) for k, n in enumerate(numbers)}
        return Frames(dict(sorted(items.items())))
    offset, dtype = stored
    store = _BinaryFrames(path, offset, dtype, shape[1])
    return _frames({int(n): partial(store.load, k) for k, n in enumerate(numbers)}, lazy)


def read_npz_faces(path: PathLike) -> np.ndarray | None:
    """The ``faces`` (F, 3) int64 array of an NPZ animation, or None if it has none."""
    with np.load(path, allow_pickle=False) as archive:
        return archive["faces"].astype(np.int64) if "faces" in archive.files else None


def read_glb_animation(path: PathLike) -> tuple[np.ndarray, list[np.ndarray]]:
    """Read the mesh of a GLB written by ``write_glb``: base and morph target positions.

    Parameters
    ----------
    path : the ``.glb`` file

    Returns
    -------
    base : (V, 3) float64 positions of the first mesh primitive
    targets : list of (V, 3) float64, base + each morph target's POSITION displacement
        (float32 arithmetic, as a viewer computes it)
    """
    import pygltflib

    gltf = pygltflib.GLTF2.load_binary(str(path))
    blob = gltf.binary_blob()
    primitive = gltf.meshes[0].primitives[0]
    base = _read_accessor(gltf, blob, primitive.attributes.POSITION).astype(np.float32)
    targets = [
        (base + _read_accessor(gltf, blob, _position(t))).astype(np.float64)
        for t in primitive.targets
    ]
    return base.astype(np.float64), targets


def read_glb_faces(path: PathLike) -> np.ndarray:
    """The (F, 3) int64 triangle indices of the first primitive of a GLB file."""
    import pygltflib

    gltf = pygltflib.GLTF2.load_binary(str(path))
    indices = gltf.meshes[0].primitives[0].indices
    return _read_accessor(gltf, gltf.binary_blob(), indices).reshape(-1, 3).astype(np.int64)


def _read_glb_frames(path: Path, lazy: bool = True) -> Frames[np.ndarray]:
    """A GLB morph animation as frames, numbered by ``mesh.extras["frames"]`` if present."""
    import pygltflib

    _, targets = read_glb_animation(path)
    gltf = pygltflib.GLTF2.load_binary(str(path))
    extras = gltf.meshes[0].extras or {}
    numbers = extras.get("frames", list(range(len(targets))))
    return Frames(dict(zip((int(n) for n in numbers), targets, strict=True)))


def _position(attributes: pygltflib.Attributes | Mapping[str, int]) -> int:
    """The POSITION accessor of a primitive's attributes or morph target (object or dict)."""
    if isinstance(attributes, Mapping):
        return attributes["POSITION"]
    return attributes.POSITION


def _read_accessor(gltf: pygltflib.GLTF2, blob: bytes, index: int) -> np.ndarray:
    import pygltflib

    accessor = gltf.accessors[index]
    view = gltf.bufferViews[accessor.bufferView]
    dtype = {
        pygltflib.FLOAT: "<f4",
        pygltflib.UNSIGNED_INT: "<u4",
        pygltflib.UNSIGNED_SHORT: "<u2",
        pygltflib.UNSIGNED_BYTE: "u1",
    }[accessor.componentType]
    width = {pygltflib.SCALAR: 1, pygltflib.VEC2: 2, pygltflib.VEC3: 3, pygltflib.VEC4: 4}[
        accessor.type
    ]
    itemsize = np.dtype(dtype).itemsize
    stride = view.byteStride or width * itemsize
    start = (view.byteOffset or 0) + (accessor.byteOffset or 0)
    raw = np.frombuffer(
        blob, np.uint8, count=(accessor.count - 1) * stride + width * itemsize, offset=start
    )
    rows = np.lib.stride_tricks.as_strided(
        raw, shape=(accessor.count, width * itemsize), strides=(stride, 1)
    )
    values = np.ascontiguousarray(rows).view(dtype)
    return values.reshape(accessor.count) if width == 1 else values.reshape(accessor.count, width)


def _npy_layout(
    path: Path, member: zipfile.ZipInfo
) -> tuple[tuple[int, ...], tuple[int, str] | None]:
    """Shape of an NPZ member and, if stored uncompressed in C order, (data offset, dtype)."""
    with path.open("rb") as handle:
        handle.seek(member.header_offset)
        local = handle.read(30)  # the zip local file header
        name_length, extra_length = struct.unpack("<HH", local[26:30])
        handle.seek(member.header_offset + 30 + name_length + extra_length)
        if member.compress_type != zipfile.ZIP_STORED:
            return (), None
        version = np.lib.format.read_magic(handle)
        read_header = {
            (1, 0): np.lib.format.read_array_header_1_0,
            (2, 0): np.lib.format.read_array_header_2_0,
        }.get(version)
        if read_header is None:
            return (), None
        shape, fortran, dtype = read_header(handle)
        if fortran or dtype.hasobject or dtype.kind != "f":
            return shape, None
        return shape, (handle.tell(), dtype.str)


# --------------------------------------------------------------------------- helpers


def _frames(loaders: Mapping[int, Callable[[], np.ndarray]], lazy: bool) -> Frames[np.ndarray]:
    ordered = dict(sorted(loaders.items()))
    if lazy:
        return Frames(loaders=ordered)
    return Frames({n: load() for n, load in ordered.items()})


def _frame_access(
    frames: Mapping[int, np.ndarray] | Sequence[np.ndarray] | np.ndarray,
) -> tuple[list[int], Callable[[int], np.ndarray]]:
    """(ascending frame numbers, number -> (V, 3)) of a mapping, sequence or (N, V, 3)."""
    if isinstance(frames, Mapping):
        numbers = sorted(int(n) for n in frames)
        get = frames.__getitem__
    else:
        sequence = list(frames) if not isinstance(frames, np.ndarray) else frames
        numbers = list(range(len(sequence)))
        get = sequence.__getitem__
    if not numbers:
        raise ValueError("no frames to write")
    return numbers, get


def _frame_vertices(V: Any, number: int | str, count: int | None) -> np.ndarray:
    """``V`` as (V, 3) float64, checked (finite, shape, vertex count); errors name the frame."""
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshError(f"frame {number}: vertices must be [V,3], got {list(V.shape)}")
    if count is not None and len(V) != count:
        raise MeshError(f"frame {number} has {len(V)} vertices, expected {count}")
    if not np.isfinite(V).all():
        bad = int(np.flatnonzero(~np.isfinite(V).all(axis=1))[0])
        raise MeshError(f"frame {number}: vertex {bad} is not finite")
    return V


def _stack(numbers: list[int], get: Callable[[int], np.ndarray]) -> np.ndarray:
    """(N, V, 3) float64 of all frames, checked frame by frame."""
    first = _frame_vertices(get(numbers[0]), numbers[0], None)
    stack = np.empty((len(numbers), *first.shape))
    stack[0] = first
    for k, number in enumerate(numbers[1:], start=1):
        stack[k] = _frame_vertices(get(number), number, len(first))
    return stack


def _check_mesh_arrays(V: np.ndarray, F: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray]:
    mesh = Mesh(V, F, where)  # validates shapes, indices and finiteness
    return mesh.vertices, mesh.faces


def _json_value(value: Any) -> Any:
    """JSON form of numpy scalars and arrays (for ``json.dumps(default=...)``)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): v for k, v in value.items()}
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


def write_metrics(path: PathLike, metrics: Mapping[str, Any]) -> Path:
    """Write a metrics dict as indented JSON (numpy values converted).

    Parameters
    ----------
    path : destination ``.json`` file
    metrics : {name: number | list | dict | ndarray}

    Returns
    -------
    The written path.
    """
    text = json.dumps(dict(metrics), indent=2, default=_json_value, allow_nan=True)
    with atomic_write(path) as handle:
        handle.write((text + "\n").encode())
    return Path(path)


# --------------------------------------------------------------------------- nodes


@node("io.load_mesh", version=1)
def load_mesh(*, path: Annotated[InputFile, "mesh file: OBJ, PLY, OFF, GLB, STL"]) -> Mesh:
    """Read a triangle mesh, keeping the file's vertex order."""
    return read_mesh(path)


@node("io.load_frames", version=1)
def load_frames(
    *,
    pattern: Annotated[
        InputGlob | None,
        "frame files (glob or list; number = last integer in the name), or a .pc2/.npz",
    ] = None,
    files: Annotated[
        dict[int, InputFile] | None, "frame number -> file, any file names (instead of pattern)"
    ] = None,
) -> Frames[Vertices]:
    """Read an animation lazily: one OBJ/PLY/OFF file per frame, or one PC2/NPZ point cache.

    Give exactly one of ``pattern`` (files numbered by their names) and ``files``
    (explicit frame numbers, e.g. ``{12: "pose.obj"}``; the files' bytes enter the cache
    key like the pattern's).
    """
    if (pattern is None) == (files is None):
        raise ValueError("io.load_frames: give either pattern or files (frame -> path)")
    if files is not None:
        return read_numbered_frames(files, lazy=True)
    return read_frames(pattern, lazy=True)


@node("io.write_frames", version=1, sink=True, outputs={"files": list[str]})
def write_frames_node(
    frames: Frames[Vertices],
    mesh: Mesh,
    *,
    folder: Annotated[OutputPath, "output folder"],
    format: Annotated[str, "obj | ply (one file per frame), npz, pc2, glb (morph targets)"] = "obj",
    fps: Annotated[float, "frames per second of the glb animation"] = 24.0,
) -> dict[str, list[str]]:
    """Write an animation with the connectivity of ``mesh`` (GLB base: ``mesh``'s vertices)."""
    numbers = list(frames)
    if numbers and np.shape(frames[numbers[0]]) != mesh.vertices.shape:
        raise MeshError(
            f"frame {numbers[0]} has {np.shape(frames[numbers[0]])} vertices, "
            f"but the mesh {mesh.name or ''} has {mesh.vertices.shape}"
        )
    written = write_frames(frames, mesh.faces, folder, format, fps, base=mesh.vertices)
    return {"files": [str(p) for p in written]}


@node("io.write_mesh", version=1, sink=True, outputs={"files": list[str]})
def write_mesh_node(
    mesh: Mesh, *, path: Annotated[OutputPath, "output mesh file (.obj, .ply, .off, .glb)"]
) -> dict[str, list[str]]:
    """Write one mesh in the format of the file's suffix."""
    return {"files": [str(write_mesh(path, mesh))]}


@node("io.write_metrics", version=1, sink=True, outputs={"files": list[str]})
def write_metrics_node(
    metrics: Metrics, *, path: Annotated[OutputPath, "output JSON file"]
) -> dict[str, list[str]]:
    """Write metrics as JSON."""
    return {"files": [str(write_metrics(path, metrics))]}
