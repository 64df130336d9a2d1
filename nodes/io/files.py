"""Writing files atomically, and the frame-access helpers every format shares.

Every writer of ``ebdt.nodes.io`` goes through ``atomic_write``: it writes a temporary
file in the destination folder and renames it over the destination (``os.replace``), so
an error or Ctrl-C never leaves a partial output file behind.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import IO, Any

import numpy as np

from ebdt.nodes.types import Mesh, MeshError, Surface, require_finite
from ebdt.runner.types import Frames


class FrameNameError(ValueError):
    """Frame files cannot be numbered: no integer in a name, or two files, one number."""


PathLike = str | os.PathLike[str]

MAX_FRAME_NUMBER = 2**31 - 1
"""Largest frame number (in magnitude) a point cache may give: PC2 counts its frames in an
int32, and a larger number is a damaged header, not an animation."""

MAX_COORDINATE = 1e30
"""Largest vertex coordinate (in magnitude) read from a file. The computation multiplies
coordinates up to their sixth power (squared areas, 3x3 determinants of edge vectors,
their squares in the normal equations); below 1e30 that stays far from float64's 1.8e308,
above it numpy overflows to inf and NaN."""


def require_coordinates(V: np.ndarray, where: str) -> None:
    """``MeshError`` naming ``where`` (a file) and the first vertex of ``V`` (V, 3) that is
    NaN, infinite, or has a coordinate beyond ``MAX_COORDINATE`` in magnitude."""
    require_finite(V, where)
    large = np.abs(V) > MAX_COORDINATE
    if large.any():
        bad = int(np.flatnonzero(large.any(axis=1))[0])
        raise MeshError(
            f"{where}: vertex {bad} is {V[bad].tolist()}: coordinates beyond "
            f"{MAX_COORDINATE:g} are too large for the computation (rescale the mesh)"
        )


def integer_frame_numbers(values: Any, count: int, where: str) -> list[int]:
    """``count`` distinct frame numbers as ints, from a file's array of them.

    Parameters
    ----------
    values : (count,) numbers (an integer-valued float such as 2.0 is an integer)
    count : how many frames the file holds
    where : the file and array, for the message (``"anim.npz: 'frames'"``)

    Raises
    ------
    MeshError : another shape, a value that is no integer or beyond ``MAX_FRAME_NUMBER``
        (names its index and value), or repeated numbers.
    """
    values = np.asarray(values)
    if values.shape != (count,):
        raise MeshError(f"{where} must be {count} distinct numbers, got shape {list(values.shape)}")
    if values.dtype.kind not in "iuf":
        raise MeshError(f"{where} must be integers, got {values.dtype}")
    with np.errstate(invalid="ignore"):
        whole = np.isfinite(values) & (np.round(values) == values)
        bad = ~whole | (np.abs(values) > MAX_FRAME_NUMBER)
    if bad.any():
        k = int(np.argmax(bad))
        raise MeshError(
            f"{where}: index {k} is {values[k].item()!r}, but frame numbers must be "
            f"integers within ±{MAX_FRAME_NUMBER}"
        )
    numbers = [int(n) for n in values.tolist()]
    if len(set(numbers)) != count:
        raise MeshError(f"{where} must be {count} distinct numbers")
    return numbers


# --------------------------------------------------------------------------- writing


@contextmanager
def atomic_path(path: PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside ``path`` (same folder, ending in ``suffix``) for a writer
    that needs a file name (a USD layer: ``suffix=path.suffix``, which picks its format);
    on a clean exit it is renamed over ``path`` (``os.replace``, atomic on one file
    system), on any exception (including ``KeyboardInterrupt``) deleted. The folder is
    created if missing. The default ``.tmp`` keeps a file left by a killed process out of
    ``*.obj`` globs and folder listings of frame files."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield Path(temporary)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(temporary)
        raise


@contextmanager
def atomic_write(path: PathLike) -> Iterator[IO[bytes]]:
    """Open ``path`` for binary writing so that it appears whole or not at all.

    Parameters
    ----------
    path : destination file; its folder is created if missing.

    Yields
    ------
    A binary file object on a temporary file in the same folder (``atomic_path``): on a
    clean exit it is renamed over ``path``, on any exception it is deleted.
    """
    with atomic_path(path) as temporary, open(temporary, "wb") as handle:
        yield handle


def as_frames(loaders: Mapping[int, Callable[[], np.ndarray]], lazy: bool) -> Frames[np.ndarray]:
    ordered = dict(sorted(loaders.items()))
    if lazy:
        return Frames(loaders=ordered)
    return Frames({n: load() for n, load in ordered.items()})


def frame_access(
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


def frame_vertices(V: Any, number: int | str, count: int | None) -> np.ndarray:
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


def stack_frames(numbers: list[int], get: Callable[[int], np.ndarray]) -> np.ndarray:
    """(N, V, 3) float64 of all frames, checked frame by frame."""
    first = frame_vertices(get(numbers[0]), numbers[0], None)
    stack = np.empty((len(numbers), *first.shape))
    stack[0] = first
    for k, number in enumerate(numbers[1:], start=1):
        stack[k] = frame_vertices(get(number), number, len(first))
    return stack


def check_mesh_arrays(V: np.ndarray, F: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray]:
    mesh = Mesh(V, F, where)  # validates shapes, indices and finiteness
    return mesh.vertices, mesh.faces


def triangle_surface(F: np.ndarray) -> Surface:
    """The ``Surface`` of a triangle mesh (F, 3) int: one polygon per triangle."""
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    return Surface(np.full(len(F), 3, np.int64), F.ravel())


def check_mesh_surface(
    V: np.ndarray, F: np.ndarray, surface: Surface | None, where: str
) -> tuple[np.ndarray, Surface]:
    """The arguments every mesh writer takes (``write_obj``, ``write_ply``), checked once.

    Parameters
    ----------
    V : (V, 3) vertex positions
    F : (F, 3) int, 0-based triangles; with ``surface``, its fan triangulation
    surface : the file's own polygons (``Mesh.surface``), or None
    where : the destination, for messages

    Returns
    -------
    (V (V, 3) float64, the polygons to write: ``surface``, else the triangles ``F``).

    Raises
    ------
    MeshError : V not (V, 3) finite, F outside V, or F not ``surface``'s triangulation
        (the message names ``where``).
    """
    mesh = Mesh(V, F, where, surface)
    return mesh.vertices, surface if surface is not None else triangle_surface(mesh.faces)
