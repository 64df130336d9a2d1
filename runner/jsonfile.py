"""JSON that ebdt did not just write, read with its nesting depth bounded.

Python's parser recurses once per nested array or object, so a few thousand ``[`` give a
``RecursionError`` (or a crash) instead of an error. ``load_json`` measures the depth
first, with array operations over the bytes (strings, with their escaped quotes, left
out), and refuses a document nested deeper than ``max_depth`` with a ``JSONFileError``
that names its source.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

MAX_DEPTH = 64
"""Default limit of nested arrays and objects."""

_OPEN = np.zeros(256, np.int8)
_OPEN[[ord("["), ord("{")]] = 1
_OPEN[[ord("]"), ord("}")]] = -1


class JSONFileError(ValueError):
    """A JSON document that cannot be read (malformed, or nested too deeply)."""


def load_json(
    data: str | bytes | os.PathLike[str], *, source: str = "", max_depth: int = MAX_DEPTH
) -> Any:
    """The value of a JSON document: the file at a path, or the text or bytes given.

    ``source`` names it in errors (default: the path). ``JSONFileError`` (a ``ValueError``)
    if it is not valid UTF-8 JSON or nests arrays and objects deeper than ``max_depth``;
    ``OSError`` if the file cannot be read."""
    if isinstance(data, os.PathLike):
        source = source or str(data)
        data = Path(data).read_bytes()
    raw = data.encode() if isinstance(data, str) else bytes(data)
    where = source or "JSON text"
    if (depth := depth_over(raw, max_depth)) is not None:
        raise JSONFileError(f"{where}: JSON nested {depth} deep (at most {max_depth})")
    try:
        return json.loads(raw)
    except RecursionError:  # (the depth of text that is not JSON may be misjudged)
        raise JSONFileError(f"{where}: JSON nested too deeply") from None
    except ValueError as error:  # UnicodeDecodeError and JSONDecodeError
        raise JSONFileError(f"{where}: not valid JSON ({error})") from None


def depth_over(raw: bytes, limit: int) -> int | None:
    """The nesting depth of JSON bytes if it is over ``limit``, else None (found at once
    when the bytes hold at most ``limit`` brackets)."""
    if raw.count(b"[") + raw.count(b"{") <= limit:
        return None
    depth = nesting_depth(raw)
    return depth if depth > limit else None


def nesting_depth(raw: bytes) -> int:
    """The deepest nesting of arrays and objects in JSON bytes (0 for a scalar).

    A quote opens or closes a string unless an odd run of backslashes precedes it;
    brackets inside strings do not count."""
    codes = np.frombuffer(raw, np.uint8)
    if not codes.size:
        return 0
    steps = _OPEN[codes]
    if not steps.any():
        return 0
    quotes = np.flatnonzero(codes == ord('"'))
    if quotes.size:
        positions = np.arange(codes.size)
        plain = np.where(codes != ord("\\"), positions, -1)
        last_plain = np.maximum.accumulate(plain)  # last non-backslash at or before i
        before = quotes - 1
        run = np.where(before >= 0, before - last_plain[np.maximum(before, 0)], 0)
        real = quotes[run % 2 == 0]  # the quotes that delimit strings
        toggles = np.zeros(codes.size + 1, np.int64)
        toggles[real] = 1
        inside = np.cumsum(toggles[:-1]) % 2 == 1  # after an odd count of quotes
        steps = np.where(inside, 0, steps)
    return int(np.cumsum(steps, dtype=np.int64).max(initial=0))
