"""Point caches: PC2 (float32, the Maya / Blender / 3ds Max format) and NPZ (float64).

Both are read lazily, one frame per access (an uncompressed NPZ member is read in place).
"""

from __future__ import annotations

import struct
import tokenize
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ebdt.nodes.io.files import (
    FrameNameError,
    PathLike,
    as_frames,
    atomic_write,
    check_mesh_arrays,
    frame_access,
    frame_vertices,
    stack_frames,
)
from ebdt.nodes.types import MeshError, require_finite
from ebdt.runner.types import Frames

PC2_MAGIC = b"POINTCACHE2\0"
_PC2_HEADER = struct.Struct("<12siiffi")  # magic, version, points, start, rate, samples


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
    numbers, get = frame_access(frames)
    step = numbers[1] - numbers[0] if len(numbers) > 1 else 1
    if np.any(np.diff(numbers) != step) or step <= 0:
        raise ValueError(
            f"cannot write {path}: PC2 needs evenly spaced frame numbers, got {numbers}; "
            "write npz instead"
        )
    count = None
    with atomic_write(path) as handle:
        for number in numbers:
            V = frame_vertices(get(number), number, count)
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
    numbers, get = frame_access(frames)
    stack = stack_frames(numbers, get)
    # Any: savez's keyword arrays share its namespace with ``allow_pickle: bool``
    arrays: dict[str, Any] = {"vertices": stack, "frames": np.asarray(numbers, np.int64)}
    if faces is not None:
        arrays["faces"] = check_mesh_arrays(stack[0], faces, str(path))[1]
    with atomic_write(path) as handle:
        np.savez(handle, **arrays)
    return Path(path)


class _BinaryFrames:
    """Frames stored back to back in one file: (V, 3) of ``dtype`` from ``offset`` on."""

    def __init__(self, path: Path, offset: int, dtype: str, count: int) -> None:
        self.path, self.offset, self.dtype, self.count = path, offset, np.dtype(dtype), count

    def load(self, index: int) -> np.ndarray:
        start = self.offset + index * self.count * 3 * self.dtype.itemsize
        values = np.fromfile(self.path, self.dtype, count=self.count * 3, offset=start)
        if len(values) != self.count * 3:
            raise MeshError(f"{self.path} is truncated (frame index {index})")
        V = values.reshape(self.count, 3).astype(np.float64)
        require_finite(V, f"{self.path} (frame index {index})")
        return V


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
    return as_frames({n: partial(store.load, k) for k, n in enumerate(numbers)}, lazy)


_UNREADABLE = (
    OSError,
    ValueError,
    EOFError,
    KeyError,
    zipfile.BadZipFile,
    zlib.error,
    struct.error,
    SyntaxError,  # a damaged .npy header: numpy parses it as a Python literal
    tokenize.TokenError,
)
"""What reading a damaged NPZ file raises (numpy, zipfile, zlib)."""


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
        with np.load(path, allow_pickle=False) as archive:
            if "vertices" not in archive.files:
                raise MeshError(f"{path} has no 'vertices' array (has {archive.files})")
            member = archive.zip.getinfo("vertices.npy")
            header_shape, stored = _npy_layout(path, member)
            numbers = archive["frames"] if "frames" in archive.files else None
            vertices = None if stored is not None else archive["vertices"]
    except MeshError:
        raise
    except _UNREADABLE as error:  # not an NPZ, or a damaged one
        raise MeshError(f"cannot read {path}: {type(error).__name__}: {error}") from None
    shape = header_shape if vertices is None else vertices.shape
    if len(shape) != 3 or shape[2] != 3:
        raise MeshError(f"{path}: 'vertices' must be [N,V,3], got {list(shape)}")
    numbers = np.arange(shape[0]) if numbers is None else np.asarray(numbers)
    if numbers.shape != (shape[0],) or len(np.unique(numbers)) != shape[0]:
        raise MeshError(f"{path}: 'frames' must be {shape[0]} distinct numbers")
    if vertices is not None:
        items = {int(n): vertices[k].astype(np.float64) for k, n in enumerate(numbers)}
        for n, V in items.items():
            require_finite(V, f"{path} (frame {n})")
        return Frames(dict(sorted(items.items())))
    assert stored is not None  # read whole (vertices) or in place (stored), one of the two
    offset, dtype = stored
    store = _BinaryFrames(path, offset, dtype, shape[1])
    return as_frames({int(n): partial(store.load, k) for k, n in enumerate(numbers)}, lazy)


def read_npz_faces(path: PathLike) -> np.ndarray | None:
    """The ``faces`` (F, 3) int64 array of an NPZ animation, or None if it has none."""
    with np.load(path, allow_pickle=False) as archive:
        return archive["faces"].astype(np.int64) if "faces" in archive.files else None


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
