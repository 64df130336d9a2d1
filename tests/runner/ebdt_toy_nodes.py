"""Toy nodes for the runner's tests (numbers and small arrays; no meshes).

Importing this module registers them into the active registry: the tests' conftest
imports it inside ``scoped_registry()`` (so they stay out of ``ebdt nodes`` and the
catalogue), and the subprocess tests name it in ``$EBDT_PLUGINS``.
"""

from __future__ import annotations

import os
from typing import Annotated, Literal

import numpy as np

from ebdt.runner.node import node
from ebdt.runner.notes import note
from ebdt.runner.types import Frame, Frames, InputFile, InputGlob, OutputPath, port_type

Number = port_type("Number", float, "a number")
Text = port_type("Text", str, "a string")
Array = port_type("Array", np.ndarray, "a float64 array")

EVENTS: list[tuple[str, object]] = []
"""What whole toy nodes saw (in-process runs only)."""


@node("toy.constant")
def constant(*, value: Annotated[float, "the value"] = 1.0) -> Number:
    """A constant number."""
    return value


@node("toy.noted")
def noted(*, value: Annotated[float, "the value"] = 1.0) -> Number:
    """A constant that tells the user about itself (twice: kept once)."""
    note(f"the value is {value}")
    note(f"the value  is {value}")
    return value


@node("toy.sequence")
def sequence(
    *,
    count: Annotated[int, "number of frames"] = 5,
    start: Annotated[int, "first frame number"] = 1,
    scale: Annotated[float, "value of frame f is scale * f"] = 1.0,
) -> Frames[Number]:
    """Frames start .. start+count-1 with value scale * f."""
    return Frames({f: scale * f for f in range(start, start + count)})


@node("toy.add")
def add(
    x: Frame[Number],
    offset: Number,
    *,
    fail_at: Annotated[int | None, "raise at this frame"] = None,
    fail_marker: Annotated[str, "if set, raise at fail_at only while this file exists"] = "",
    frame: int,
) -> Number:
    """x + offset, per frame."""
    if frame == fail_at and (not fail_marker or os.path.exists(fail_marker)):
        raise ValueError(f"toy failure at frame {frame}")
    return x + offset


def _setup_scale(offset: Number, *, log: Annotated[str, "file to append the pid to"] = "") -> dict:
    if log:
        with open(log, "a") as handle:
            handle.write(f"{os.getpid()}\n")
    return {"offset": offset}


@node("toy.setup_scale", setup=_setup_scale)
def setup_scale(
    state: dict, x: Frame[Number], *, factor: Annotated[float, "factor"] = 2.0
) -> Number:
    """factor * x + offset, with the offset prepared once per process."""
    return factor * x + state["offset"]


@node("toy.sum")
def total(values: Frames[Number]) -> Number:
    """The sum over all frames (records whether the frames arrived lazily)."""
    EVENTS.append(("sum", (len(values._items), len(values._loaders))))
    return float(sum(values[f] for f in values))


@node("toy.split", outputs={"low": Number, "high": Number})
def split(x: Number, *, at: Annotated[float, "threshold"] = 0.0) -> dict:
    """Two outputs: min(x, at) and max(x, at)."""
    return {"low": min(x, at), "high": max(x, at)}


@node("toy.read")
def read(*, path: Annotated[InputFile, "a text file holding a number"]) -> Number:
    """The number in a text file."""
    with open(path) as handle:
        return float(handle.read())


@node("toy.read_all")
def read_all(*, pattern: Annotated[InputGlob, "text files holding numbers"]) -> Number:
    """The sum of the numbers in the files of a glob."""
    import glob

    return float(sum(float(open(p).read()) for p in sorted(glob.glob(pattern))))


@node("toy.write", sink=True)
def write(x: Number, *, path: Annotated[OutputPath, "file to write"]) -> dict:
    """Write x to a text file."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as handle:
        handle.write(repr(x))
    return {"path": path}


@node("toy.noise")
def noise(x: Frame[Number], *, size: Annotated[int, "matrix size"] = 20) -> Array:
    """A per-frame float computation: solve a random system seeded by the value."""
    rng = np.random.default_rng(int(x * 1000))
    A = rng.standard_normal((size, size)) + size * np.eye(size)
    return np.linalg.solve(A, np.sin(rng.standard_normal((size, 3))))


@node("toy.text")
def text(*, value: Annotated[str, "the text"] = "hello") -> Text:
    """A string."""
    return value


@node("toy.options")
def options(
    x: Number,
    y: Number = 0.0,
    *,
    mode: Annotated[Literal["left", "right"], "a choice"] = "left",
    limit: Annotated[float | None, "optional limit"] = None,
    steps: Annotated[list[int], "a list of ints"] = (1, 2),  # type: ignore[assignment]
    flag: Annotated[bool, "a flag"] = False,
    label: Annotated[str, "a label"] = "",
    needed: Annotated[int, "a required parameter"],
) -> Number:
    """Parameters of every kind (for validation tests)."""
    return x + y + needed


@node("toy.slow")
def slow(
    x: Frame[Number],
    *,
    seconds: Annotated[float, "sleep per frame"] = 0.1,
    pid: Annotated[bool, "return the process id instead of x"] = False,
) -> Number:
    """x after a pause (for interruption and scheduling tests)."""
    import time

    time.sleep(seconds)
    return float(os.getpid()) if pid else x


@node("toy.lazy")
def lazy(
    *, count: Annotated[int, "frames"] = 4, broken: Annotated[int, "frame that fails"] = -1
) -> Frames[Number]:
    """Lazy frames (like a loader reading files on access); one may fail to load."""

    def load(f: int) -> float:
        if f == broken:
            raise OSError(f"cannot read frame {f}")
        return float(f)

    return Frames(loaders={f: (lambda f=f: load(f)) for f in range(count)})


@node("toy.fragile")
def fragile(
    x: Frame[Number],
    *,
    main: Annotated[int, "the main process's id (it never fails)"] = 0,
    how: Annotated[Literal["", "raise", "exit"], "how another process fails"] = "",
    marker: Annotated[str, "if set, fail only while this file exists"] = "",
    seconds: Annotated[float, "time each frame takes (so that every process gets some)"] = 0.0,
    frame: int,
) -> Number:
    """x; in a process other than ``main``, raise or exit abruptly (while ``marker``)."""
    import time

    time.sleep(seconds)
    if how and os.getpid() != main and (not marker or os.path.exists(marker)):
        if how == "exit":
            os._exit(3)
        raise ValueError(f"toy failure at frame {frame} in a forked process")
    return x
