"""Point caches: PC2 (float32, the Maya / Blender / 3ds Max format) and NPZ (float64).

Both are read lazily, one frame per access (an uncompressed NPZ member is read in place).
"""

from __future__ import annotations

import math
import os
import struct
import tokenize
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ebdt.nodes.io.files import (
    MAX_FRAME_NUMBER,
    FrameNameError,
    PathLike,
    as_frames,
    atomic_write,
    check_mesh_arrays,
    frame_access,
    frame_vertices,
    integer_frame_numbers,
    require_coordinates,
    stack_frames,
)
from ebdt.nodes.types import MeshError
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
        require_coordinates(V, f"{self.path} (frame index {index})")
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
    MeshError : not a PC2 file, unknown version, no points or no frames, a size that
        does not match the file's, or a start frame and rate that give no integer frame
        numbers within ``MAX_FRAME_NUMBER``. The header is checked against the file's size
        before anything is allocated.
    """
    path = Path(path)
    with path.open("rb") as handle:
        header = handle.read(_PC2_HEADER.size)
    if len(header) < _PC2_HEADER.size or header[:12] != PC2_MAGIC:
        raise MeshError(f"{path} is not a PC2 file (no POINTCACHE2 header)")
    _, version, points, start, rate, samples = _PC2_HEADER.unpack(header)
    if version != 1:
        raise MeshError(f"{path}: PC2 version {version} (only 1 is known)")
    if points < 1 or samples < 1:
        raise MeshError(
            f"{path}: the PC2 header claims {samples} frames of {points} points "
            "(both must be at least 1)"
        )
    size = path.stat().st_size
    expected = _PC2_HEADER.size + points * samples * 12
    if size != expected:
        raise MeshError(
            f"{path}: {size} bytes, expected {expected} for {samples} frames of {points} points"
        )
    where = f"{path}: PC2 startFrame {start} and sampleRate {rate}"
    if not (math.isfinite(start) and math.isfinite(rate)):
        raise MeshError(f"{where} must be finite numbers")
    numbers = np.round(start + np.arange(samples) * rate)  # as Python's round: half to even
    if np.abs(numbers).max() > MAX_FRAME_NUMBER:
        raise MeshError(f"{where} give frame numbers beyond ±{MAX_FRAME_NUMBER}")
    if len(np.unique(numbers)) != samples:
        raise FrameNameError(f"{path}: sampleRate {rate} gives repeated frame numbers")
    store = _BinaryFrames(path, _PC2_HEADER.size, "<f4", points)
    loaders = {int(n): partial(store.load, k) for k, n in enumerate(numbers.tolist())}
    return as_frames(loaders, lazy)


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

_MAX_DEFLATE_RATIO = 1032
"""Deflate's largest expansion: uncompressed bytes per compressed byte (RFC 1951 blocks)."""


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
    MeshError : not an NPZ file, no ``vertices``, wrong shapes (N or V zero), frame
        numbers that are not distinct integers (an integer-valued float such as 2.0 is
        taken), or a member whose ``.npy`` header claims more data than the file holds
        (checked against the file's size before anything is allocated).
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if "vertices.npy" not in names:
                arrays = [n.removesuffix(".npy") for n in names]
                raise MeshError(f"{path} has no 'vertices' array (has {arrays})")
            layout = _npy_member(path, archive, "vertices.npy")
            shape = layout.shape
            if len(shape) != 3 or shape[2] != 3 or 0 in shape:
                raise MeshError(
                    f"{path}: 'vertices' must be [N,V,3] with N, V ≥ 1, got {list(shape)}"
                )
            numbers = list(range(shape[0]))
            if "frames.npy" in names:
                values = _read_member(path, archive, "frames.npy")
                numbers = integer_frame_numbers(values, shape[0], f"{path}: 'frames'")
            vertices = None
            if layout.offset is None:  # compressed, or not float: read whole
                vertices = _read_member(path, archive, "vertices.npy")
    except MeshError:
        raise
    except _UNREADABLE as error:  # not an NPZ, or a damaged one
        raise MeshError(f"cannot read {path}: {type(error).__name__}: {error}") from None
    if vertices is not None:
        items = {n: vertices[k].astype(np.float64) for k, n in enumerate(numbers)}
        for n, V in items.items():
            require_coordinates(V, f"{path} (frame {n})")
        return Frames(dict(sorted(items.items())))
    assert layout.offset is not None  # read whole (vertices) or in place (offset)
    store = _BinaryFrames(path, layout.offset, layout.dtype.str, shape[1])
    return as_frames({n: partial(store.load, k) for k, n in enumerate(numbers)}, lazy)


def read_npz_faces(path: PathLike) -> np.ndarray | None:
    """The ``faces`` (F, 3) int64 array of an NPZ animation, or None if it has none.

    Raises
    ------
    MeshError : an unreadable file, or a ``faces`` member claiming more than it holds.
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            if "faces.npy" not in archive.namelist():
                return None
            return _read_member(path, archive, "faces.npy").astype(np.int64)
    except MeshError:
        raise
    except _UNREADABLE as error:
        raise MeshError(f"cannot read {path}: {type(error).__name__}: {error}") from None


@dataclass(frozen=True)
class _Member:
    """An NPZ member's ``.npy`` header: shape, dtype and, if it can be read in place
    (stored uncompressed, C order, floats), the file offset of its data."""

    shape: tuple[int, ...]
    dtype: np.dtype
    offset: int | None


def _npy_member(path: Path, archive: zipfile.ZipFile, name: str) -> _Member:
    """The header of member ``name``, checked against the bytes the member really holds.

    The zip entry must lie within the file (``os.stat``); its ``.npy`` header's shape
    times item size must equal the member's data bytes: its stored size, or for a
    deflated member its uncompressed size, which deflate bounds by ``_MAX_DEFLATE_RATIO``
    times its compressed size. Nothing is read past the header.
    """
    info = archive.getinfo(name)
    where = f"{path}: '{name.removesuffix('.npy')}'"
    with path.open("rb") as handle:
        handle.seek(info.header_offset)
        local = handle.read(30)  # the zip local file header
        if len(local) < 30 or local[:4] != b"PK\x03\x04":
            raise MeshError(f"{where}: no zip entry at offset {info.header_offset}")
        name_length, extra_length = struct.unpack("<HH", local[26:30])
        start = info.header_offset + 30 + name_length + extra_length
        size = os.fstat(handle.fileno()).st_size
        if start + info.compress_size > size:
            raise MeshError(f"{where} runs past the end of the file ({size} bytes)")
        if info.compress_type == zipfile.ZIP_STORED:
            handle.seek(start)
            shape, fortran, dtype = _npy_header(handle, where)
            offset: int | None = handle.tell()
            held = info.compress_size - (handle.tell() - start)
        elif info.compress_type == zipfile.ZIP_DEFLATED:
            if info.file_size > _MAX_DEFLATE_RATIO * info.compress_size + 64:
                raise MeshError(
                    f"{where} claims {info.file_size} bytes from {info.compress_size} "
                    "compressed bytes, more than deflate can expand"
                )
            with archive.open(info) as stream:
                shape, fortran, dtype = _npy_header(stream, where)
                held = info.file_size - stream.tell()
            offset = None
        else:
            raise MeshError(
                f"{where} is compressed with zip method {info.compress_type}: "
                "ebdt reads stored or deflated members (numpy.savez / savez_compressed)"
            )
    claimed = math.prod(shape) * dtype.itemsize
    if claimed != held:
        raise MeshError(
            f"{where}: its header claims shape {list(shape)} of {dtype} ({claimed} bytes), "
            f"but it holds {held} bytes"
        )
    if dtype.hasobject:
        raise MeshError(f"{where} holds Python objects (ebdt reads no pickles)")
    in_place = not fortran and dtype.kind == "f"
    return _Member(tuple(shape), dtype, offset if in_place else None)


def _npy_header(handle: Any, where: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, fortran order, dtype) of the ``.npy`` header at ``handle``'s position."""
    version = np.lib.format.read_magic(handle)
    read_header = {
        (1, 0): np.lib.format.read_array_header_1_0,
        (2, 0): np.lib.format.read_array_header_2_0,
    }.get(version)
    if read_header is None:
        raise MeshError(f"{where}: .npy format version {version} (1.0 and 2.0 are known)")
    return read_header(handle)


def _read_member(path: Path, archive: zipfile.ZipFile, name: str) -> np.ndarray:
    """Member ``name`` as an array, once ``_npy_member`` found its header true to its size."""
    _npy_member(path, archive, name)
    with archive.open(name) as stream:
        return np.lib.format.read_array(stream, allow_pickle=False)


# --------------------------------------------------------------------------- helpers
