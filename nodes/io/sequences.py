"""Animations: frame sequences (one OBJ / PLY / OFF file per frame) and the format dispatch.

A frame file is numbered by the last integer in its name (``frame_012.obj`` is frame 12);
``read_frames`` and ``write_frames`` pick the reader or writer of a point cache (PC2,
NPZ) or an animated GLB by suffix or format.
"""

from __future__ import annotations

import glob as globlib
import os
import re
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path

import numpy as np

from ebdt.nodes.conventions import SceneConventions
from ebdt.nodes.io.caches import read_npz, read_pc2, write_npz, write_pc2
from ebdt.nodes.io.files import (
    FrameNameError,
    PathLike,
    as_frames,
    atomic_write,
    frame_access,
    frame_vertices,
    require_coordinates,
)
from ebdt.nodes.io.glb import read_glb_frames, write_glb
from ebdt.nodes.io.meshes import (
    SAME_EXPORT,
    check_faces,
    read_faces,
    read_vertices,
    write_obj,
    write_ply,
)
from ebdt.nodes.io.obj import PRECISIONS, material_colours
from ebdt.nodes.io.usd import USD_SUFFIXES, read_usd_frames, write_usd
from ebdt.nodes.io.usd_skel import skin_hint
from ebdt.nodes.types import Mesh, MeshError
from ebdt.runner.types import Frames

FRAME_SUFFIXES = (".obj", ".ply", ".off")
"""Suffixes of one-file-per-frame sequences."""

FORMATS = ("obj", "ply", "npz", "pc2", "glb", "usd")
"""Output formats of ``write_frames``."""

_ONE_FILE = {
    "npz": "frames.npz",
    "pc2": "frames.pc2",
    "glb": "animation.glb",
    "usd": "animation.usd",
}
"""The file ``write_frames`` writes a whole animation into, for the one-file formats."""


def frame_file_pattern(format: str) -> str:
    """The glob of the names ``write_frames`` writes in ``format``: ``frame_*.obj``, or the
    one file of a one-file format (``animation.glb``)."""
    return _ONE_FILE.get(format, f"frame_*.{format}")


def write_frames(
    frames: Mapping[int, np.ndarray] | Sequence[np.ndarray] | np.ndarray,
    faces: np.ndarray,
    folder: PathLike,
    format: str = "obj",
    fps: float | None = None,
    *,
    base: np.ndarray | None = None,
    interpolation: str = "STEP",
    mesh: Mesh | None = None,
    precision: str = "float64",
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
        ``folder/frames.pc2``; "glb" -> ``folder/animation.glb`` (morph targets); "usd" ->
        ``folder/animation.usd`` (one mesh, points time-sampled per frame, ``write_usd``)
    fps : frames per second (glb and usd); None: the target's (``mesh.conventions``),
        else 24
    base : (V, 3) rest positions of the GLB mesh (default: the first frame)
    interpolation : GLB animation interpolation, "STEP" or "LINEAR"
    mesh : the target (usd: its polygons, UVs and rest vertices; default the triangles
        ``faces`` on ``base``, else on the first frame). Its ``surface``, if any, is what
        obj, ply and glb write the frames on: the target's own polygons, UVs, groups and
        materials (``faces`` must then be ``mesh.faces``, their fan triangulation); obj:
        the target's ``.mtl`` libraries are copied into ``folder`` (``copy_libraries``)
    precision : obj: "float64" (coordinates read back exactly) or "float32" (the shortest
        text of their float32: smaller files, ``obj.vector_lines``)

    Returns
    -------
    The written paths, in frame order. Each file is written atomically.
    """
    if format not in FORMATS:
        raise ValueError(f"unknown format {format!r}: one of {', '.join(FORMATS)}")
    folder = Path(folder)
    numbers, get = frame_access(frames)
    fps = fps or (mesh.conventions.fps if mesh is not None and mesh.conventions else None)
    surface = mesh.surface if mesh is not None else None
    if mesh is not None and surface is not None and not np.array_equal(faces, mesh.faces):
        raise MeshError(f"write_frames: the faces are not those of {mesh.name or 'the mesh'}")
    if format == "npz":
        return [write_npz(folder / _ONE_FILE["npz"], frames, faces)]
    if format == "pc2":
        return [write_pc2(folder / _ONE_FILE["pc2"], frames)]
    if format == "usd":
        rest = Mesh(get(numbers[0]) if base is None else base, faces) if mesh is None else mesh
        return [write_usd(folder / _ONE_FILE["usd"], frames, rest, fps)]
    fps = fps or 24.0
    if format == "glb":
        return [
            write_glb(
                folder / _ONE_FILE["glb"],
                frames,
                faces,
                fps=fps,
                base=base,
                interpolation=interpolation,
                surface=surface,
                colours=_colours(mesh),
            )
        ]
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if format == "obj":
        copy_libraries(mesh, folder)
    writer = partial(write_obj, precision=precision) if format == "obj" else partial(write_ply)
    width = max(3, len(str(max(abs(n) for n in numbers))))
    written = []
    count = None
    for number in numbers:
        V = frame_vertices(get(number), number, count)
        count = len(V)
        target = folder / f"frame_{number:0{width}d}.{format}"
        written.append(writer(target, V, faces, f"ebdt frame {number}", surface=surface))
    return written


def copy_libraries(mesh: Mesh | None, folder: Path) -> list[Path]:
    """Copy the target's material libraries (OBJ ``mtllib``) beside the frames written in
    ``folder``, so that their ``mtllib`` lines, written as the target's, open from there.

    Copied: each library named by a plain file name (Blender's and Maya's exports) that
    exists beside the target file (``mesh.name``), byte for byte (atomically). Its texture
    paths (``map_Kd``) are as the artist wrote them: relative ones resolve from ``folder``.
    A library named by a path is left where it is (an absolute one stays reachable).

    Returns
    -------
    The copied files.
    """
    surface = mesh.surface if mesh is not None else None
    if mesh is None or surface is None or not mesh.name:
        return []
    copied = []
    for library in surface.libraries:
        source = Path(mesh.name).parent / library
        if Path(library).name != library or not source.is_file():
            continue
        with atomic_write(folder / library) as handle:
            handle.write(source.read_bytes())
        copied.append(folder / library)
    return copied


def _colours(mesh: Mesh | None) -> dict[str, tuple[float, ...]]:
    """The base colours of ``mesh``'s materials: the ``Kd`` of its OBJ's ``mtllib``
    libraries beside the file (``Mesh.name``); none for a mesh without libraries."""
    if mesh is None or mesh.surface is None or not mesh.surface.libraries or not mesh.name:
        return {}
    return material_colours(mesh.name, mesh.surface.libraries)


# --------------------------------------------------------------------------- reading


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

    def __init__(self, files: Mapping[int, Path], faces: np.ndarray | None = None) -> None:
        self.files = dict(sorted(files.items()))
        self.faces = faces  # the reference's faces, when frame files must match them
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
        require_coordinates(V, str(path))
        if self.faces is not None:
            check_faces(path, read_faces(path), self.faces, "the reference")
        if len(V) != self.vertex_count:
            first_number, first = next(iter(self.files.items()))
            raise MeshError(
                f"{path} (frame {number}) has {len(V)} vertices, but {first} "
                f"(frame {first_number}) has {self.vertex_count}: frames must share "
                f"one connectivity {SAME_EXPORT}"
            )
        return V


def read_frames(
    source: PathLike | Sequence[PathLike],
    lazy: bool = True,
    faces: np.ndarray | None = None,
    *,
    prim: str | None = None,
    into: SceneConventions | None = None,
) -> Frames[np.ndarray]:
    """Read an animation: frame files (glob or list), one PC2 file or one NPZ file.

    Parameters
    ----------
    source : glob pattern (``"poses/cat-0*.obj"``), a list of OBJ/PLY/OFF files (one per
        frame, numbered by ``frame_number``), or the path of one ``.pc2`` / ``.npz``
        (/ ``.glb`` written by ``write_glb``) file, or one USD stage (``.usd`` / ``.usda``
        / ``.usdc``: the time samples of a mesh's points, ``usd.read_usd_frames``)
    lazy : if true, frames are read when accessed (and not kept)
    faces : (F, 3) int64, optional: the reference's faces, which frame files that carry
        faces must have (``MeshError`` names the file and the first face that differs)
    prim : USD only: the mesh prim's path (None: the stage's only mesh)
    into : USD only: the conventions to bring the frames into (``read_usd_frames``)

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
    stages = [p for p in paths if p.suffix.lower() in USD_SUFFIXES]
    if stages and len(paths) != 1:
        raise ValueError(f"a USD stage ({stages[0]}) must be the only frame source")
    if stages:
        return read_usd_frames(paths[0], prim, lazy=lazy, faces=faces, into=into)
    if prim is not None:
        raise ValueError(f"prim {prim!r} given, but only a USD stage has prims")
    caches = [p for p in paths if p.suffix.lower() in (".pc2", ".npz", ".glb")]
    if caches:
        if len(paths) != 1:
            raise ValueError(f"a point cache ({caches[0]}) must be the only frame source")
        reader = {".pc2": read_pc2, ".npz": read_npz, ".glb": read_glb_frames}
        return reader[paths[0].suffix.lower()](paths[0], lazy=lazy)
    unknown = [p for p in paths if p.suffix.lower() not in FRAME_SUFFIXES]
    if unknown:
        hint = skin_hint(unknown[0])  # a rig's format: the export setting that writes points
        raise MeshError(f"cannot read frames from {unknown[0]}: not one of {FRAME_SUFFIXES}{hint}")
    sequence = FileSequence(frame_numbers(paths), faces)
    loaders = {n: partial(sequence.load, n) for n in sequence.files}
    return as_frames(loaders, lazy)


def read_numbered_frames(
    files: Mapping[int, PathLike], lazy: bool = True, faces: np.ndarray | None = None
) -> Frames[np.ndarray]:
    """Read frames from explicitly numbered OBJ/PLY/OFF files, whatever their names.

    Parameters
    ----------
    files : frame number -> file (``int`` keys, or strings of integers)
    lazy : if true, frames are read when accessed (and not kept)
    faces : (F, 3) int64, optional: the faces frame files must have (see ``read_frames``)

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
    sequence = FileSequence(numbered, faces)
    loaders = {n: partial(sequence.load, n) for n in sequence.files}
    return as_frames(loaders, lazy)
