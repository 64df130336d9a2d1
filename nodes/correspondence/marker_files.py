"""Marker files: (source vertex, target vertex) pairs that guide the fit (Sumner & Popović §5).

Plain text (``source target`` per line) or YAML / JSON lists; every index is checked
against the meshes so that markers written for another mesh are caught with ``file:line``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml

from ebdt.nodes.types import Mesh, excerpt
from ebdt.runner.errors import InputError
from ebdt.runner.jsonfile import depth_over

MIN_MARKERS = 3
"""Fewest marker pairs accepted: fewer cannot fix a rotation of the source."""

MAX_NESTING = 16
"""Deepest nesting of lists and mappings a YAML / JSON marker file may have (its own is 3)."""
MAX_MARKER_BYTES = 64 * 2**20
"""Largest marker file read (64 MiB: a pair per line for millions of vertices)."""


class MarkerError(InputError):
    """A marker file is malformed or does not fit the meshes; the message names file:line."""


def read_markers(
    path: str | Path,
    source_vertex_count: int | None = None,
    target_vertex_count: int | None = None,
    index_base: int = 0,
) -> np.ndarray:
    """Read marker pairs (source vertex, target vertex) from a file.

    Formats (chosen by suffix):

    - plain text (any suffix but the ones below): one ``source target`` pair per line,
      separated by blanks or a comma; ``#`` starts a comment; blank lines are skipped;
    - ``.yaml`` / ``.yml`` / ``.json``: a list of ``[source, target]`` pairs or of
      ``{source: s, target: t}`` mappings, optionally under a top-level ``markers:`` key.

    Parameters
    ----------
    path : str or Path
        The marker file.
    source_vertex_count, target_vertex_count : int, optional
        Vertex counts of the meshes the markers index; when given, every index is checked
        against them (markers written for another mesh are caught here).
    index_base : int
        0 if the file's indices are 0-based, 1 if 1-based (OBJ style).

    Returns
    -------
    (M, 2) int64
        0-based (source vertex, target vertex) rows, in file order.

    Raises
    ------
    MarkerError
        Naming ``file:line``: unparsable line, index out of range, a source or target
        vertex used twice, or fewer than 3 markers.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_MARKER_BYTES:
            raise MarkerError(
                f"{path}: {size} bytes, more than a marker file's {MAX_MARKER_BYTES} "
                "(is it the right file?)"
            )
        data = path.read_bytes()
    except OSError as error:
        raise MarkerError(f"{path}: cannot read marker file ({error.strerror})") from None
    text = _decoded(data, path)
    if path.suffix.lower() in (".yaml", ".yml", ".json"):
        rows = _parse_structured(text, path)
    else:
        rows = _parse_text(text, path)
    return _check_markers(rows, path, source_vertex_count, target_vertex_count, index_base)


def write_markers(
    path: str | Path, pairs: np.ndarray, names: Sequence[str] = (), origin: str = "ebdt"
) -> Path:
    """Write marker pairs as a plain-text marker file, the format ``read_markers`` reads.

    Parameters
    ----------
    path : destination file
    pairs : (M, 2) int, 0-based (source vertex, target vertex) rows
    names : optional name of each marker, written as a ``#`` comment on its line
    origin : what wrote the file, named in its first comment line

    Returns
    -------
    The written path.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    lines = [f"# source_vertex target_vertex (0-based), written by {origin}"]
    for index, (s, t) in enumerate(pairs.tolist()):
        name = " ".join(str(names[index]).split()) if index < len(names) else ""
        lines.append(f"{s} {t}  # {name}" if name else f"{s} {t}")
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path


_INTEGER = re.compile(r"[+-]?\d+")


def _decoded(data: bytes, path: Path) -> str:
    """A marker file's UTF-8 text; ``MarkerError`` names the line of the first byte that
    is not UTF-8 (a binary file given as markers)."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        raise MarkerError(
            f"{path}:{line}: not a text file (byte 0x{data[error.start]:02x} at offset "
            f"{error.start} is not UTF-8)"
        ) from None


def _parse_text(text: str, path: Path) -> list[tuple[int, int, int]]:
    """(source, target, line) per marker line of a plain-text marker file."""
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        content = line.split("#", 1)[0].strip()
        if not content:
            continue
        fields = [f for f in re.split(r"[\s,]+", content) if f]
        if len(fields) != 2 or not all(_INTEGER.fullmatch(f) for f in fields):
            raise MarkerError(
                f"{path}:{number}: expected 'source_vertex target_vertex' (two integers), "
                f"got {excerpt(content)}"
            )
        rows.append((int(fields[0]), int(fields[1]), number))
    return rows


def _parse_structured(text: str, path: Path) -> list[tuple[int, int, int]]:
    """(source, target, line) per marker of a YAML / JSON marker file."""
    deep = depth_over(text.encode(), MAX_NESTING)  # before libyaml: the lowest PyYAML's
    if deep is not None:  # crashes (a segmentation fault) on flow nesting 10^5 deep
        raise MarkerError(
            f"{path}:1: not valid YAML/JSON (nested {deep} levels: the maximum nesting depth "
            f"of a marker file is {MAX_NESTING})"
        )
    try:  # libyaml: fast (PyYAML's own is slow)
        root = yaml.compose(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except RecursionError:
        raise MarkerError(f"{path}: nested too deeply for a list of markers") from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        if isinstance(error, yaml.reader.ReaderError):  # a character YAML does not allow
            line = text.count("\n", 0, error.position) + 1
            code = error.character
            error = f"character U+{code:04X}" if isinstance(code, int) else f"byte {code!r}"
            error += " is not allowed"
        where = f"{path}:{line}" if line is not None else str(path)
        problem = " ".join(str(getattr(error, "problem", None) or error).split())
        raise MarkerError(f"{where}: not valid YAML/JSON ({problem})") from None
    if root is None:
        return []
    if isinstance(root, yaml.MappingNode):
        entries = {k.value: v for k, v in root.value if isinstance(k, yaml.ScalarNode)}
        if "markers" not in entries:
            raise MarkerError(f"{path}:{root.start_mark.line + 1}: expected a list of markers")
        root = entries["markers"]
    if not isinstance(root, yaml.SequenceNode):
        raise MarkerError(f"{path}:{root.start_mark.line + 1}: expected a list of markers")
    rows = []
    for item in root.value:
        line = item.start_mark.line + 1
        if isinstance(item, yaml.SequenceNode) and len(item.value) == 2:
            pair = item.value
        elif isinstance(item, yaml.MappingNode):
            entries = {k.value: v for k, v in item.value if isinstance(k, yaml.ScalarNode)}
            if set(entries) != {"source", "target"}:
                raise MarkerError(
                    f"{path}:{line}: a marker mapping needs exactly 'source' and 'target', "
                    f"got {sorted(entries)}"
                )
            pair = [entries["source"], entries["target"]]
        else:
            raise MarkerError(
                f"{path}:{line}: expected [source, target] or {{source: s, target: t}}"
            )
        values = [v.value if isinstance(v, yaml.ScalarNode) else None for v in pair]
        integers = [v for v in values if isinstance(v, str) and _INTEGER.fullmatch(v.strip())]
        if len(integers) != len(values):
            raise MarkerError(
                f"{path}:{line}: marker vertices must be integers, got {excerpt(str(values))}"
            )
        rows.append((int(integers[0]), int(integers[1]), line))
    return rows


def _check_markers(
    rows: list[tuple[int, int, int]],
    path: Path,
    source_vertex_count: int | None,
    target_vertex_count: int | None,
    index_base: int,
) -> np.ndarray:
    """Validate parsed markers (range, duplicates, count); (M, 2) int64 0-based."""
    first_use: dict[tuple[str, int], int] = {}
    for source, target, line in rows:
        for side, index, count in (
            ("source", source, source_vertex_count),
            ("target", target, target_vertex_count),
        ):
            zero_based = index - index_base
            if zero_based < 0 or (count is not None and zero_based >= count):
                limit = f"{index_base}..{count - 1 + index_base}" if count is not None else ""
                mesh = (
                    f"the {side} mesh has {count} vertices, {index_base}-based indices: "
                    f"valid {limit}; markers for another mesh?"
                    if count is not None
                    else f"indices are {index_base}-based"
                )
                raise MarkerError(f"{path}:{line}: {side} vertex {index} out of range ({mesh})")
            if (side, index) in first_use:
                raise MarkerError(
                    f"{path}:{line}: {side} vertex {index} is already a marker "
                    f"on line {first_use[side, index]}"
                )
            first_use[side, index] = line
    if len(rows) < MIN_MARKERS:
        raise MarkerError(
            f"{path}: {len(rows)} marker(s), need at least {MIN_MARKERS} to place the source"
        )
    return np.array([(s, t) for s, t, _ in rows], dtype=np.int64).reshape(-1, 2) - index_base


def require_markers(markers: np.ndarray, source: Mesh, target: Mesh) -> np.ndarray:
    """Check an in-memory (M, 2) marker array against the meshes; return it as int64."""
    markers = np.asarray(markers)
    if markers.ndim != 2 or markers.shape[1] != 2 or len(markers) < MIN_MARKERS:
        raise MarkerError(
            f"markers must be an (M, 2) array with M ≥ {MIN_MARKERS}, got {markers.shape}"
        )
    markers = markers.astype(np.int64)
    for column, mesh in ((0, source), (1, target)):
        side = ("source", "target")[column]
        bad = np.flatnonzero((markers[:, column] < 0) | (markers[:, column] >= len(mesh.vertices)))
        if bad.size:
            raise MarkerError(
                f"marker {bad[0]}: {side} vertex {markers[bad[0], column]} out of range "
                f"({mesh.name or side} has {len(mesh.vertices)} vertices)"
            )
        values, counts = np.unique(markers[:, column], return_counts=True)
        if (counts > 1).any():
            raise MarkerError(f"{side} vertex {values[counts > 1][0]} is used by two markers")
    return markers
