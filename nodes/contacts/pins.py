"""Explicit pins: target vertices that stay where they are over a span of frames.

A pin file holds one pin per line, ``#`` starting a comment::

    # vertex  [frames]
    412               # the whole shot
    87   0:11         # frames 0 to 11, inclusive
    88   0:11 30:41   # two spans

The vertex is an index of the TARGET mesh (0-based); each span is ``FIRST:LAST``
(inclusive, as ``--frames``), or one frame number. The same text, one pin a string, is
the ``pins`` parameter of ``contacts.auto`` (``["412", "87 0:11"]``).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from ebdt.nodes.types import excerpt

_SPAN = re.compile(r"(-?\d+)(?::(-?\d+))?")


class PinError(ValueError):
    """A pin (file line or parameter item) is malformed; the message names where."""


@dataclass(frozen=True)
class Pin:
    """Target vertex ``vertex`` stays still over frames ``first..last`` (inclusive);
    ``None`` for both: over every frame."""

    vertex: int
    first: int | None = None
    last: int | None = None
    where: str = field(default="", compare=False)  # the file and line, for errors

    def frames(self, numbers: Iterable[int]) -> list[int]:
        """The frames of ``numbers`` this pin holds."""
        if self.first is None or self.last is None:
            return list(numbers)
        return [n for n in numbers if self.first <= n <= self.last]


def parse_pin(text: str, where: str) -> list[Pin]:
    """The pins of one line (``VERTEX [SPAN ...]``, comment allowed); [] for a blank line.

    ``where`` names the line in errors ("pins.txt:3"); ``PinError`` otherwise.
    """
    fields = text.split("#", 1)[0].split()
    if not fields:
        return []
    if not re.fullmatch(r"\d+", fields[0]):
        raise PinError(
            f"{where}: expected a target vertex index (0, 1, ...), got {excerpt(fields[0])}"
        )
    vertex = int(fields[0])
    if len(fields) == 1:
        return [Pin(vertex, where=where)]
    pins = []
    for span in fields[1:]:
        match = _SPAN.fullmatch(span)
        if match is None:
            raise PinError(
                f"{where}: expected frames FIRST:LAST (inclusive) or a frame, got {excerpt(span)}"
            )
        first = int(match.group(1))
        last = int(match.group(2)) if match.group(2) is not None else first
        if last < first:
            raise PinError(f"{where}: frames {span} end before they start")
        pins.append(Pin(vertex, first, last, where))
    return pins


def read_pins(path: str | Path) -> list[Pin]:
    """The pins of a pin file (module text); ``PinError`` naming the file and line."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as error:
        raise PinError(f"{path}: cannot read the pin file ({error.strerror or error})") from None
    except UnicodeDecodeError as error:
        line = path.read_bytes()[: error.start].count(b"\n") + 1
        raise PinError(f"{path}:{line}: not text (a pin file is UTF-8 text)") from None
    pins: list[Pin] = []
    for number, content in enumerate(text.splitlines(), start=1):
        pins.extend(parse_pin(content, f"{path}:{number}"))
    return pins


def parse_pins(items: Iterable[str], where: str = "contacts pins") -> list[Pin]:
    """The pins of the ``pins`` parameter, one ``"VERTEX [SPAN ...]"`` string each."""
    pins: list[Pin] = []
    for index, item in enumerate(items):
        pins.extend(parse_pin(str(item), f"{where}[{index}]"))
    return pins


def check_pins(pins: Iterable[Pin], vertex_count: int) -> None:
    """``PinError`` naming (file and line) the first pin whose vertex the target lacks."""
    for pin in pins:
        if pin.vertex >= vertex_count:
            raise PinError(
                f"{pin.where or 'pin'}: vertex {pin.vertex} is not a target vertex "
                f"(the target has 0..{vertex_count - 1})"
            )


def write_pins(path: str | Path, pins: Iterable[Pin], origin: str = "") -> Path:
    """Write ``pins`` as a pin file (``read_pins`` reads it back); returns the path."""
    lines = [f"# ebdt pins{f' from {origin}' if origin else ''}: target vertex [first:last]"]
    for pin in pins:
        span = "" if pin.first is None else f" {pin.first}:{pin.last}"
        lines.append(f"{pin.vertex}{span}")
    path = Path(path)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
