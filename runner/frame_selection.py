"""Frame selections (``frames:``, ``--frames``, ``run(frames=...)``): ranges, never lists
of every frame, so that ``0:10000000000`` costs what ``0:10`` costs."""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator, Sequence
from typing import Any, overload

MAX_FRAME = 10**18 - 1
"""Largest frame number (in magnitude) a selection takes: 18 digits."""

_NUMBER = re.compile(r"\s*[-+]?[0-9]{1,18}\s*")
_EXPECTED = (
    "expected 'start:stop' (inclusive, start <= stop), 'start:stop:step', a number or a "
    "list of numbers (integers of at most 18 digits)"
)


class FrameSelection(Sequence[int]):
    """Selected frame numbers, ascending and distinct: one arithmetic progression (a
    ``range``, however long) or a few numbers given one by one.

    ``n in selection`` costs O(1); ``select(available)`` keeps the available frames that
    are selected. A selection equals another one with the same frames, or the list of
    them (as ``parse_frames`` returned before).
    """

    __slots__ = ("_frames", "_members")

    def __init__(self, frames: range | Iterable[int]) -> None:
        if isinstance(frames, range):
            if frames.step < 0:
                frames = frames[::-1]
            numbers: range | tuple[int, ...] = frames
        else:
            numbers = _progression(tuple(sorted(set(frames))))
        self._frames = numbers
        self._members = None if isinstance(numbers, range) else frozenset(numbers)
        if numbers and max(abs(numbers[0]), abs(numbers[-1])) > MAX_FRAME:
            raise ValueError(f"frames: numbers must have at most 18 digits, got {self}")

    @property
    def frames(self) -> range | tuple[int, ...]:
        """The frames: a ``range`` (an evenly spaced selection) or a sorted tuple."""
        return self._frames

    def __contains__(self, number: object) -> bool:
        if not isinstance(number, int) or isinstance(number, bool):
            return False  # (a float would make `in range` count through it)
        return number in (self._frames if self._members is None else self._members)

    def __len__(self) -> int:
        return len(self._frames)

    @overload
    def __getitem__(self, index: int) -> int: ...
    @overload
    def __getitem__(self, index: slice) -> Sequence[int]: ...
    def __getitem__(self, index: int | slice) -> int | Sequence[int]:
        return self._frames[index]

    def __iter__(self) -> Iterator[int]:
        return iter(self._frames)

    def select(self, available: Iterable[int]) -> list[int]:
        """The ``available`` frame numbers this selection holds, sorted."""
        return sorted(n for n in set(available) if n in self)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, FrameSelection):
            return self._frames == other._frames
        if isinstance(other, list):
            return len(other) == len(self) and all(a == b for a, b in zip(self, other, strict=True))
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self._frames)

    def __str__(self) -> str:
        """``1..48``, ``0..30 every 3``, ``1, 5, 9`` or ``none``."""
        frames = self._frames
        if not frames:
            return "none"
        if isinstance(frames, range) and len(frames) > 2:
            every = f" every {frames.step}" if frames.step > 1 else ""
            return f"{frames[0]}..{frames[-1]}{every}"
        return ", ".join(map(str, frames))

    def __repr__(self) -> str:
        return f"FrameSelection({self})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (FrameSelection, (self._frames,))


def _progression(numbers: tuple[int, ...]) -> range | tuple[int, ...]:
    """Sorted distinct ``numbers`` as a ``range`` when they are evenly spaced."""
    if len(numbers) < 2:
        return range(numbers[0], numbers[0] + 1) if numbers else range(0)
    spaced = range(numbers[0], numbers[-1] + 1, numbers[1] - numbers[0])
    return spaced if len(spaced) == len(numbers) and tuple(spaced) == numbers else numbers


def parse_frames(value: Any) -> FrameSelection:
    """A frame selection: ``"1:48"`` (inclusive), ``"1:48:2"``, ``7``, ``"1,5,9"``,
    ``[1, 5, 9]`` or text of a YAML list ``"[1, 5, 9]"``; a ``range`` or a selection is
    taken as it is. Frame numbers are integers (no ``2.0``, ``1_000`` or ``1e3``) of at
    most 18 digits. Raises ``ValueError`` naming what was given.
    """
    if isinstance(value, FrameSelection):
        return value
    if isinstance(value, range) and value:
        return FrameSelection(value)
    if isinstance(value, str) and value.strip().startswith("["):
        from ebdt.runner.yaml12 import YamlError, parse_value

        try:
            value = parse_value(value)
        except YamlError as error:
            raise ValueError(f"frames: {error.message}") from None
    if _is_int(value):
        value = [value]
    if isinstance(value, (list, tuple)) and all(_is_int(v) for v in value):
        return FrameSelection(value)
    if isinstance(value, str):
        selection = _parse_text(value)
        if selection is not None:
            return selection
    shown = repr(value)
    shown = shown if len(shown) <= 60 else shown[:57] + "..."
    raise ValueError(f"frames: {_EXPECTED}, got {shown}")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _parse_text(text: str) -> FrameSelection | None:
    """``"a:b[:s]"``, ``"a,b,c"`` or ``"a"`` as a selection, or None when malformed."""
    if "," in text:
        fields = text.split(",")
        return FrameSelection(map(int, fields)) if all(map(_NUMBER.fullmatch, fields)) else None
    fields = text.split(":")
    if len(fields) > 3 or not all(map(_NUMBER.fullmatch, fields)):
        return None
    numbers = [int(f) for f in fields]
    if len(numbers) == 1:
        return FrameSelection(numbers)
    start, stop, step = numbers[0], numbers[1], numbers[2] if len(numbers) == 3 else 1
    if step <= 0 or stop < start:
        return None
    return FrameSelection(range(start, stop + 1, step))
