"""PLY (Stanford polygon files), read and written by ebdt itself: polygons of any size, UVs.

``read_ply`` reads what an artist's tool (or ``write_ply``) wrote: the three formats
(``binary_little_endian``, ``binary_big_endian``, ``ascii``), a header checked line by
line, the ``vertex`` element's ``x y z`` of any numeric type (its other properties, in any
order, skipped), the ``face`` element's ``vertex_indices`` (or ``vertex_index``) lists of
any count and index types and any lengths >= 3, and an optional per-face ``texcoord`` list
(``u0 v0 u1 v1 ...``, MeshLab's convention), as a ``Surface`` on the ``Mesh`` whose
triangles are the fan triangulation of the polygons, as ``obj.read_obj`` gives them.
Other elements (edges, materials) are sized and skipped, wherever they are.

Everything is read as arrays, without a Python loop over records. A binary element of
fixed-size records is one ``np.frombuffer``; so is one whose lists all have the first
record's lengths (a triangle or quad mesh). Otherwise the record starts are a chain
through the bytes, ``p[k+1] = p[k] + size(record at p[k])``: the bytes where a record
could start are found at once (``_possible``: its counts fit the data; a face's has 3 or
more corners, a first vertex index in range and none or 2 texcoord values per corner,
which few bytes but the true starts pass), and the chain from the element's first byte is
followed through them by pointer doubling (``_chain``), window by window, as ``write_ply``
lays the records out by a cumulative sum of their sizes. ASCII records are lines, parsed
block by block with ``np.fromstring`` and held in their declared types.

``write_ply`` writes binary little-endian PLY with ``double`` coordinates (exact), the
layout of all records built at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ebdt.nodes.io.files import PathLike, atomic_write, check_mesh_surface
from ebdt.nodes.io.numbers import first_bad_word, parse_floats
from ebdt.nodes.types import Mesh, MeshError, Surface, excerpt, require_finite

__all__ = ["read_ply", "read_ply_faces", "read_ply_vertices", "write_ply"]

# --------------------------------------------------------------------------- header

_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
"""PLY type names -> numpy type codes (without byte order)."""

_ORDERS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}
"""PLY formats -> numpy byte order."""

_FACE_INDICES = ("vertex_indices", "vertex_index")
"""Names of the face element's list of vertex indices, the first found is read."""


@dataclass(frozen=True)
class _Property:
    """One ``property`` line: ``type`` the numpy code of a scalar or of a list's items,
    ``count`` the code of a list's count (None: a scalar), ``line`` its line number."""

    name: str
    type: str
    count: str | None
    line: int


@dataclass(frozen=True)
class _Element:
    """One ``element`` line and its properties, in file order."""

    name: str
    count: int
    line: int
    properties: list[_Property] = field(default_factory=list)

    def find(self, *names: str) -> _Property | None:
        """The first property with one of ``names``, or None."""
        for name in names:
            for prop in self.properties:
                if prop.name == name:
                    return prop
        return None


@dataclass(frozen=True)
class _Header:
    """A PLY header: the format, the elements in file order, ``size`` the bytes up to and
    including the ``end_header`` line's newline, ``lines`` its number of lines."""

    path: Path
    format: str
    elements: list[_Element]
    size: int
    lines: int

    def element(self, name: str) -> _Element | None:
        return next((e for e in self.elements if e.name == name), None)

    @property
    def order(self) -> str:
        return _ORDERS[self.format]


def _header_error(path: Path, number: int, message: str, text: str | bytes) -> MeshError:
    return MeshError(f"{path} line {number}: {message} {excerpt(text)}")


def _read_header(path: Path, data: bytes) -> _Header:
    """The header of the PLY file ``data`` (its bytes), checked line by line.

    Raises
    ------
    MeshError : not a PLY file, no ``end_header`` line, or a bad header line (the message
        names the file, the line number and quotes the line).
    """
    first = data[: data.find(b"\n")] if b"\n" in data else data
    if first.rstrip(b"\r") != b"ply":
        raise _header_error(path, 1, "not a PLY file: the first line must be 'ply', got", first)
    at = data.find(b"\nend_header")
    while at >= 0:  # 'end_header' as a whole line, ending the file or with \n or \r\n
        after = at + len(b"\nend_header")
        if after == len(data) or data[after : after + 1] == b"\n":
            break
        if data[after : after + 2] == b"\r\n":
            after += 1
            break
        at = data.find(b"\nend_header", at + 1)
    if at < 0:
        raise MeshError(f"{path}: no 'end_header' line: a truncated or damaged PLY header")
    size = min(after + 1, len(data))
    raw = data[:size].split(b"\n")
    if raw and raw[-1] == b"":
        raw.pop()
    elements: list[_Element] = []
    format = ""
    for number, line in enumerate(raw, start=1):
        line = line.rstrip(b"\r")
        try:
            text = line.decode("ascii")
        except UnicodeDecodeError:
            raise _header_error(path, number, "a header line that is not ASCII:", line) from None
        words = text.split()
        if number == 1:
            continue  # 'ply', checked above
        if number == 2:
            if len(words) != 3 or words[0] != "format" or words[1] not in _ORDERS:
                expected = f"expected 'format {'|'.join(_ORDERS)} 1.0', got"
                raise _header_error(path, number, expected, text)
            if words[2] != "1.0":
                raise _header_error(path, number, "unknown PLY version:", text)
            format = words[1]
            continue
        keyword = words[0] if words else ""
        if keyword in ("comment", "obj_info"):
            continue
        if keyword == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise _header_error(path, number, "expected 'element NAME COUNT', got", text)
            if any(e.name == words[1] for e in elements):
                raise _header_error(path, number, f"a second element {words[1]!r}:", text)
            elements.append(_Element(words[1], int(words[2]), number))
        elif keyword == "property":
            if not elements:
                raise _header_error(path, number, "a property before any element:", text)
            elements[-1].properties.append(_parse_property(path, number, text, words))
            names = [p.name for p in elements[-1].properties]
            if names.count(names[-1]) > 1:
                raise _header_error(path, number, f"a second property {names[-1]!r}:", text)
        elif keyword == "end_header" and len(words) == 1:
            pass  # the last line: where the header search above stopped
        else:
            raise _header_error(path, number, "not a PLY header line:", text)
    if not format:
        raise _header_error(path, 2, "no 'format' line, got", raw[1] if len(raw) > 1 else b"")
    return _Header(path, format, elements, size, len(raw))


def _parse_property(path: Path, number: int, text: str, words: list[str]) -> _Property:
    """The property of a ``property TYPE NAME`` or ``property list COUNT TYPE NAME`` line."""
    if len(words) == 3 and words[1] in _TYPES:
        return _Property(words[2], _TYPES[words[1]], None, number)
    if len(words) == 5 and words[1] == "list" and words[2] in _TYPES and words[3] in _TYPES:
        if _TYPES[words[2]][0] == "f":
            raise _header_error(path, number, "a list count must be an integer type:", text)
        return _Property(words[4], _TYPES[words[3]], _TYPES[words[2]], number)
    expected = (
        "expected 'property TYPE NAME' or 'property list COUNT TYPE NAME' (types char uchar "
        "short ushort int uint float double, or int8 .. float64), got"
    )
    raise _header_error(path, number, expected, text)


# --------------------------------------------------------------------------- tables


@dataclass
class _Table:
    """What was read of one element: ``scalars[name]`` (n,) values, ``lists[name]`` =
    (counts (n,) int64, values (counts.sum(),)), in the property's declared type."""

    count: int
    scalars: dict[str, np.ndarray] = field(default_factory=dict)
    lists: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


def _record_error(path: Path, element: _Element, record: int, problem: str) -> MeshError:
    """``MeshError`` naming the file, the record (``face 12``) and its ``problem``."""
    what = element.name if element.name in ("vertex", "face") else f"element {element.name!r}"
    return MeshError(f"{path}: {what} {record} {problem}")


# --------------------------------------------------------------------------- binary


def _values(data: bytes, positions: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """The values of ``dtype`` starting at the byte ``positions`` (any, unaligned) of
    ``data``; every position must leave room for one value."""
    size = dtype.itemsize
    if len(positions) == 0 or len(data) < size:
        return np.empty(0, dtype)
    every: np.ndarray = np.ndarray((len(data) - size + 1,), dtype, data, 0, (1,))  # a view
    return every[positions]


@dataclass(frozen=True)
class _Rules:
    """What every record of the face element holds: a list ``corners`` of 3 or more
    vertex indices, the first in 0 .. ``vertices`` - 1, and (when named) a list
    ``texcoord`` of no value or 2 per corner. Checked while the records are found, so
    that almost no byte passes for the start of a face (``_possible``)."""

    corners: str
    texcoord: str | None
    vertices: int


@dataclass
class _Walk:
    """Records starting at ``starts``: per property its byte offsets (n,) (a list's: of
    its first item) and, for a list, its counts (n,) int64 (0 where not valid); ``ends``
    (n,) the byte after each record; ``valid`` (n,) whether the record fits in the data
    with counts >= 0."""

    offsets: dict[str, np.ndarray]
    counts: dict[str, np.ndarray]
    ends: np.ndarray
    valid: np.ndarray


def _walk(data: bytes, starts: np.ndarray, element: _Element, order: str) -> _Walk:
    """The layout of records of ``element`` starting at the bytes ``starts`` (n,) int64."""
    N = len(data)
    cur = np.asarray(starts, np.int64)
    valid = np.ones(len(cur), bool)
    offsets, counts = {}, {}
    for prop in element.properties:
        if prop.count is None:
            offsets[prop.name] = cur
            cur = cur + np.dtype(prop.type).itemsize
            continue
        count_type = np.dtype(order + prop.count)
        valid &= cur + count_type.itemsize <= N
        count = _values(data, np.where(valid, cur, 0), count_type).astype(np.int64)
        valid &= count >= 0
        count = np.where(valid, count, 0)
        offsets[prop.name] = cur + count_type.itemsize
        counts[prop.name] = count
        cur = cur + count_type.itemsize + count * np.dtype(prop.type).itemsize
    return _Walk(offsets, counts, cur, valid & (cur <= N))


def _possible(
    data: bytes, at: int, window: int, element: _Element, order: str, rules: _Rules | None
) -> tuple[np.ndarray, np.ndarray]:
    """(starts (D,), ends (D,)) int64: the bytes ``at .. at + window - 1`` where a record
    of ``element`` could start (it fits in the data, its counts are >= 0, it holds the
    ``rules``), and the byte after each such record.

    The candidates are dropped list by list: the first list's count (and first item) is
    compared at every byte through views of the data, the later lists are read at the few
    starts left.
    """
    N = len(data)
    lists = [k for k, p in enumerate(element.properties) if p.count is not None]
    lead = sum(np.dtype(p.type).itemsize for p in element.properties[: lists[0]])
    starts = np.empty(0, np.int64)
    cur = np.empty(0, np.int64)
    corners: np.ndarray | None = None  # corner counts, once the corner list is read
    for k, prop in enumerate(element.properties[lists[0] :], start=lists[0]):
        item = np.dtype(order + prop.type)
        if prop.count is None:
            cur = cur + item.itemsize
            continue
        count_type = np.dtype(order + prop.count)
        is_corners = rules is not None and prop.name == rules.corners
        need = count_type.itemsize + (item.itemsize if is_corners else 0)
        if k == lists[0]:  # every byte of the window: views, no copy
            base = at + lead
            size = min(max(window, 0), N - base - need + 1)
            if size <= 0:
                return np.empty(0, np.int64), np.empty(0, np.int64)
            count: np.ndarray = np.ndarray((size,), count_type, data, base, (1,))
            first = count
            if is_corners:
                first = np.ndarray((size,), item, data, base + count_type.itemsize, (1,))
            starts, cur = at + np.arange(size), base + np.arange(size)
        else:
            room = np.flatnonzero(cur + need <= N)
            starts, cur = starts[room], cur[room]
            corners = corners[room] if corners is not None else None
            count = _values(data, cur, count_type)
            first = _values(data, cur + count_type.itemsize, item) if is_corners else count
        ok = count >= 0
        if is_corners and rules is not None:
            ok &= (count >= 3) & (first >= 0) & (first < rules.vertices)
        elif rules is not None and prop.name == rules.texcoord and corners is not None:
            ok &= (count == 0) | (count == 2 * corners)
        keep = np.flatnonzero(ok)
        starts, cur = starts[keep], cur[keep]
        corners = corners[keep] if corners is not None else None
        read = count[keep].astype(np.int64)
        if is_corners:
            corners = read
        cur = cur + count_type.itemsize + read * item.itemsize
    keep = np.flatnonzero(cur <= N)
    return starts[keep], cur[keep]


def _problem(data: bytes, start: int, element: _Element, order: str, rules: _Rules | None) -> str:
    """Why no record of ``element`` can start at byte ``start``: the one record's
    properties read in order (no loop over records)."""
    N, cur, corners = len(data), start, -1  # -1: the corner list not read yet
    past = f"(of {element.count}) runs past the end of the file (truncated, or a wrong count)"
    for prop in element.properties:
        item = np.dtype(order + prop.type)
        if prop.count is None:
            cur += item.itemsize
            continue
        count_type = np.dtype(order + prop.count)
        if cur + count_type.itemsize > N:
            return past
        count = int(_values(data, np.array([cur]), count_type)[0])
        cur += count_type.itemsize
        if count < 0:
            return f"(of {element.count}) has a negative count ({count}) in list {prop.name!r}"
        if rules is not None and prop.name == rules.corners:
            if count < 3:
                return f"has {count} corners (a polygon needs 3 or more)"
            if cur + count * item.itemsize <= N:
                written = _values(data, cur + item.itemsize * np.arange(count), item)
                outside = (written < 0) | (written >= rules.vertices)
                if outside.any():
                    vertex = int(written[np.argmax(outside)])
                    return f"names vertex {vertex}, outside 0..{rules.vertices - 1}"
            corners = count
        elif rules is not None and prop.name == rules.texcoord and corners >= 0:
            if count in (0, 2 * corners):
                cur += count * item.itemsize
                continue
            return f"has {count} texcoord values for {corners} corners (2 per corner, or none)"
        cur += count * item.itemsize
    return past


_WINDOW = 1 << 21
"""Bytes of a variable-size element whose possible record starts are found at a time
(bounds the temporary arrays to some tens of megabytes)."""


def _chain(nxt: np.ndarray, limit: int) -> np.ndarray:
    """The chain ``p0 = 0, p[k+1] = nxt[p[k]]`` while ``p[k] < W = len(nxt)``, at most
    ``limit`` nodes, by pointer doubling (no Python loop over the chain).

    Parameters
    ----------
    nxt : (W,) int64, for each node the next one (> it; >= W ends the chain)
    limit : most nodes wanted

    Returns
    -------
    (K,) int64 nodes, increasing; K < limit when the chain left 0 .. W-1.

    Notes
    -----
    Round r holds ``jump = nxt^(2^r)`` on the nodes ``domain`` = the image of
    ``nxt^(2^r - 1)``, which holds every chain node from index 2^r - 1 on: the chain
    grows by 2 x 2^r nodes per round (``chain[i + 2^r] = jump[chain[i]]``), and the
    domain shrinks as the chains from all nodes merge. When the domain after the chain's
    last node is itself consecutive under ``nxt`` (the chains have merged), the rest of
    the chain is read from it at once.
    """
    W = len(nxt)
    end = W  # absorbing: every node >= W
    step_one = np.append(np.minimum(nxt, end), end)  # (W + 1,)
    jump = step_one
    where = np.arange(W + 1)  # node -> index in the domain (valid on the domain)
    chain = np.zeros(1, np.int64)
    step = 1
    while True:
        for _ in range(2):
            chain = np.concatenate([chain, jump[where[chain[-step:]]]])
            if chain[-1] >= end or len(chain) >= limit:
                return chain[: min(limit, int(np.searchsorted(chain, end)))]
        mask = np.zeros(W + 1, bool)
        mask[jump] = True
        domain = np.flatnonzero(mask)
        jump = jump[where[jump[where[domain]]]]  # nxt^(2^(r+1)) on the new domain
        where[domain] = np.arange(len(domain))
        step *= 2
        # The chains merged? Then the domain from the chain's last node is the chain.
        tail = domain[where[chain[-1]] :]
        linked = step_one[tail[:-1]] == tail[1:]
        run = int(np.argmin(linked)) if not linked.all() else len(linked)
        if run:
            chain = np.concatenate([chain, tail[1 : run + 1]])
            if chain[-1] >= end or len(chain) >= limit:
                return chain[: min(limit, int(np.searchsorted(chain, end)))]


@dataclass
class _Records:
    """Where the records of an element are: from byte ``start`` to byte ``end``; all of
    ``size`` bytes with the first record's list lengths (``starts`` None), or each at its
    own byte ``starts`` (n,) int64."""

    start: int
    end: int
    size: int
    starts: np.ndarray | None


class _RecordError(Exception):
    """No record ``record`` (index in its element) can be read, and why."""

    def __init__(self, record: int, problem: str) -> None:
        self.record, self.problem = record, problem


def _records(
    data: bytes, start: int, element: _Element, order: str, rules: _Rules | None = None
) -> _Records:
    """The records of ``element``, its data starting at byte ``start``.

    Fixed-size records, or lists of the first record's lengths in every record, are
    found at once; otherwise the chain of record starts through the possible ones
    (``_possible``: of the face element, those that hold the ``rules``) is followed
    (``_chain``), one window of ``_WINDOW`` bytes at a time. ``_RecordError`` names the
    first record that cannot be read.
    """
    N, n = len(data), element.count
    least = sum(np.dtype(p.count or p.type).itemsize for p in element.properties)
    if n and start + n * least > N:  # even with empty lists, the records cannot fit
        record = (N - start) // least if least else 0
        raise _RecordError(record, _problem(b"", 0, element, order, None))
    if n == 0 or all(p.count is None for p in element.properties):
        return _Records(start, start + n * least, least, None)
    first = _walk(data, np.array([start]), element, order)
    if not first.valid[0]:
        raise _RecordError(0, _problem(data, start, element, order, rules))
    size = int(first.ends[0]) - start
    if start + n * size <= N:  # every record with the first one's lengths?
        starts = start + size * np.arange(n, dtype=np.int64)
        alike = True
        for prop in element.properties:
            if prop.count is not None:
                count_type = np.dtype(order + prop.count)
                offset = int(first.offsets[prop.name][0]) - start - count_type.itemsize
                counts = _values(data, starts + offset, count_type)
                if (counts != first.counts[prop.name][0]).any():
                    alike = False
                    break
        if alike:
            return _Records(start, start + n * size, size, None)
    pieces, found, at = [], 0, start
    while found < n:  # windows of the data: a few, not one per record
        window = min(N, at + _WINDOW) - at
        starts, ends = _possible(data, at, window, element, order, rules)
        if len(starts) == 0 or starts[0] != at:
            raise _RecordError(found, _problem(data, at, element, order, rules))
        where = np.full(window + 1, len(starts), np.int64)  # byte -> possible start
        where[starts - at] = np.arange(len(starts))
        nxt = where[np.minimum(ends - at, window)]  # not possible: ends the chain
        chain = _chain(nxt, n - found)
        pieces.append(starts[chain])
        found += len(chain)
        at = int(ends[chain[-1]])
        if found < n and at < starts[0] + window:  # the next record is not possible
            raise _RecordError(found, _problem(data, at, element, order, rules))
    return _Records(start, at, 0, np.concatenate(pieces))


def _binary_table(
    data: bytes, records: _Records, element: _Element, order: str, wanted: set[str]
) -> _Table:
    """The ``wanted`` properties of the ``records`` of ``element``."""
    n = element.count
    table = _Table(n)
    chosen = [p for p in element.properties if p.name in wanted]
    if n == 0:
        for prop in chosen:
            empty = np.empty(0, order + prop.type)
            if prop.count is None:
                table.scalars[prop.name] = empty
            else:
                table.lists[prop.name] = (np.empty(0, np.int64), empty)
        return table
    if not chosen:
        return table
    if records.starts is None:  # one layout for all records: a structured view of them
        first = _walk(data, np.array([records.start]), element, order)
        formats: list[str | tuple[str, tuple[int]]] = []
        for prop in chosen:
            if prop.count is None:
                formats.append(order + prop.type)
            else:
                formats.append((order + prop.type, (int(first.counts[prop.name][0]),)))
        layout = np.dtype(
            {
                "names": [f"p{k}" for k in range(len(chosen))],
                "formats": formats,
                "offsets": [int(first.offsets[p.name][0]) - records.start for p in chosen],
                "itemsize": records.size,
            }
        )
        rows = np.frombuffer(data, layout, n, records.start)
        for k, prop in enumerate(chosen):
            values = rows[f"p{k}"]
            if prop.count is None:
                table.scalars[prop.name] = values
            else:
                counts = np.full(n, int(first.counts[prop.name][0]), np.int64)
                table.lists[prop.name] = (counts, values.reshape(-1))
        return table
    walk = _walk(data, records.starts, element, order)
    for prop in chosen:
        dtype = np.dtype(order + prop.type)
        if prop.count is None:
            table.scalars[prop.name] = _values(data, walk.offsets[prop.name], dtype)
            continue
        counts = walk.counts[prop.name]
        item = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        at = np.repeat(walk.offsets[prop.name], counts) + dtype.itemsize * item
        table.lists[prop.name] = (counts, _values(data, at, dtype))
    return table


def _face_rules(header: _Header, element: _Element) -> _Rules | None:
    """The rules of the face element's records (None for other elements, or a face
    element without an integer list of vertex indices)."""
    if element.name != "face":
        return None
    corners = element.find(*_FACE_INDICES)
    if corners is None or corners.count is None or corners.type[0] == "f":
        return None
    texcoord = element.find("texcoord")
    vertex = header.element("vertex")
    return _Rules(
        corners.name,
        texcoord.name if texcoord is not None and texcoord.count is not None else None,
        vertex.count if vertex is not None else 0,
    )


def _binary_tables(
    header: _Header, data: bytes, wanted: dict[str, set[str]], whole: bool
) -> dict[str, _Table]:
    """The ``wanted`` properties of the wanted elements (name -> property names); the
    elements after the last wanted one are sized too if ``whole`` (and then no byte may
    follow the last element)."""
    tables: dict[str, _Table] = {}
    at = header.size
    last = max((k for k, e in enumerate(header.elements) if e.name in wanted), default=-1)
    for k, element in enumerate(header.elements):
        if k > last and not whole:
            break
        try:
            records = _records(data, at, element, header.order, _face_rules(header, element))
        except _RecordError as bad:
            raise _record_error(header.path, element, bad.record, bad.problem) from None
        if element.name in wanted:
            tables[element.name] = _binary_table(
                data, records, element, header.order, wanted[element.name]
            )
        at = records.end
    if whole and at != len(data):
        name = header.elements[-1].name if header.elements else "header"
        raise MeshError(
            f"{header.path}: {len(data) - at} bytes after the last element ({name!r}): "
            "the header's counts do not describe the data"
        )
    return tables


# --------------------------------------------------------------------------- ascii

_WHITESPACE = np.zeros(256, bool)
_WHITESPACE[[0x20, 0x09, 0x0A, 0x0B, 0x0C, 0x0D]] = True


@dataclass
class _Text:
    """The data lines of an ASCII PLY that hold numbers (blank lines left out): line ``k``
    is ``body[starts[k]:ends[k]]``, ``numbers[k]`` its line number in the file,
    ``tokens[k]`` how many words it has."""

    path: Path
    body: bytes
    starts: np.ndarray
    ends: np.ndarray
    numbers: np.ndarray
    tokens: np.ndarray

    @classmethod
    def read(cls, header: _Header, data: bytes) -> _Text:
        body = data[header.size :]
        buffer = np.frombuffer(body + b"\n", np.uint8)
        ends = np.flatnonzero(buffer == 0x0A)
        if len(body) and body.endswith(b"\n"):
            ends = ends[:-1]  # the appended newline closes no line
        starts = np.concatenate([[0], ends[:-1] + 1]) if len(ends) else np.empty(0, np.int64)
        whitespace = _WHITESPACE[buffer]
        word = np.flatnonzero(~whitespace & np.concatenate([[True], whitespace[:-1]]))
        line_of_word = np.searchsorted(ends, word)
        tokens = np.bincount(line_of_word, minlength=len(ends))[: len(ends)]
        numbers = header.lines + 1 + np.arange(len(ends))
        keep = tokens > 0  # blank lines hold no record
        return cls(header.path, body, starts[keep], ends[keep], numbers[keep], tokens[keep])

    def error(self, k: int, message: str) -> MeshError:
        text = self.body[self.starts[k] : self.ends[k]].rstrip(b"\r")
        return MeshError(f"{self.path} line {self.numbers[k]}: {message} {excerpt(text)}")

    def numbers_of(self, first: int, last: int) -> np.ndarray:
        """(tokens of lines first..last-1,) float64: their words parsed at once."""
        if first == last:
            return np.empty(0)
        text = self.body[self.starts[first] : self.ends[last - 1]]
        values = parse_floats(text)  # correctly rounded; None: a word that is no number
        total = int(self.tokens[first:last].sum())
        if values is None or len(values) != total:
            bad = first_bad_word(text)
            if bad is None:
                raise MeshError(
                    f"{self.path}: lines {self.numbers[first]}-"
                    f"{self.numbers[last - 1]} are not all numbers"
                )
            line = int(np.searchsorted(np.cumsum(self.tokens[first:last]), bad, "right"))
            raise self.error(first + min(line, last - first - 1), "not a number in")
        return values


def _ascii_table(text: _Text, first: int, element: _Element, wanted: set[str]) -> _Table:
    """The ``wanted`` properties of ``element``, whose records are the lines
    ``first .. first + count - 1`` of ``text`` (one record per line), in their declared
    types (the decimal text of a ``float`` rounded to float32, as a binary file holds it;
    an integer's checked to be one, within its type's range)."""
    n = element.count
    table = _Table(n)
    values = text.numbers_of(first, first + n)
    tokens = text.tokens[first : first + n]
    line_start = np.cumsum(tokens) - tokens
    line_end = line_start + tokens
    cur = line_start.copy()
    for prop in element.properties:  # a loop over properties; every line at once
        short = cur >= line_end
        if short.any():
            k = int(np.argmax(short))
            raise text.error(first + k, f"{element.name} {k} has too few numbers:")
        if prop.count is None:
            if prop.name in wanted:
                table.scalars[prop.name] = values[cur]
            cur = cur + 1
            continue
        count = values[cur]
        bad = (count != np.floor(count)) | (count < 0) | (count > line_end - cur - 1)
        if bad.any():
            k = int(np.argmax(bad))
            raise text.error(first + k, f"{element.name} {k}: bad count of list {prop.name!r} in")
        counts = count.astype(np.int64)
        if prop.name in wanted:
            item = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
            table.lists[prop.name] = (counts, values[np.repeat(cur + 1, counts) + item])
        cur = cur + 1 + counts
    extra = cur != line_end
    if extra.any():
        k = int(np.argmax(extra))
        raise text.error(first + k, f"{element.name} {k} has more numbers than properties:")
    for prop in element.properties:  # the values as the declared type holds them
        if prop.name not in wanted:
            continue
        if prop.count is None:
            column, rows = table.scalars[prop.name], np.arange(n)
        else:
            counts, column = table.lists[prop.name]
            rows = np.repeat(np.arange(n), counts)
        if prop.type[0] == "f":
            column = column.astype(prop.type)  # a float property holds a float32
        else:
            bad = column != np.floor(column)
            if bad.any():
                k = int(rows[np.argmax(bad)])
                raise text.error(first + k, f"{element.name} {k}: {prop.name} is not an integer in")
            limits = np.iinfo(prop.type)
            bad = (column < limits.min) | (column > limits.max)
            if bad.any():
                k = int(rows[np.argmax(bad)])
                raise text.error(
                    first + k, f"{element.name} {k}: {prop.name} is outside {prop.type} in"
                )
            column = column.astype(prop.type)
        if prop.count is None:
            table.scalars[prop.name] = column
        else:
            table.lists[prop.name] = (counts, column)
    return table


def _ascii_tables(
    header: _Header, data: bytes, wanted: dict[str, set[str]], whole: bool
) -> dict[str, _Table]:
    """The ascii counterpart of ``_binary_tables``: element after element, one record a
    line (blank lines skipped); no line may follow the last element if ``whole``."""
    text = _Text.read(header, data)
    tables: dict[str, _Table] = {}
    line = 0
    last = max((k for k, e in enumerate(header.elements) if e.name in wanted), default=-1)
    for k, element in enumerate(header.elements):
        if k > last and not whole:
            break
        if line + element.count > len(text.starts):
            what = element.name if element.name in ("vertex", "face") else "record"
            raise MeshError(
                f"{header.path}: the file ends at {what} {len(text.starts) - line} of "
                f"element {element.name!r} ({element.count} in the header): truncated"
            )
        if element.name in wanted:
            tables[element.name] = _ascii_table(text, line, element, wanted[element.name])
        line += element.count
    if whole and line < len(text.starts):
        raise text.error(line, "a line after the last element:")
    return tables


# --------------------------------------------------------------------------- reading


@dataclass
class _Ply:
    """A PLY file read as far as wanted: its header and its elements' tables."""

    header: _Header
    tables: dict[str, _Table]

    @classmethod
    def read(cls, path: PathLike, wanted: dict[str, set[str]], whole: bool) -> _Ply:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"mesh file not found: {path}")
        data = path.read_bytes()
        header = _read_header(path, data)
        present = {name: names for name, names in wanted.items() if header.element(name)}
        reader = _ascii_tables if header.format == "ascii" else _binary_tables
        return cls(header, reader(header, data, present, whole))

    def vertices(self) -> np.ndarray:
        """(V, 3) float64 ``x y z`` of the vertex element."""
        element = self.header.element("vertex")
        if element is None:
            raise MeshError(f"{self.header.path}: no vertex element")
        table = self.tables["vertex"]
        columns = []
        for name in "xyz":
            prop = element.find(name)
            if prop is None or prop.count is not None:
                what = "no property" if prop is None else "a list, not a number, for"
                raise MeshError(
                    f"{self.header.path} line {element.line}: element vertex has {what} {name!r}"
                )
            columns.append(table.scalars[name])
        V = np.empty((element.count, 3))
        for k, column in enumerate(columns):
            V[:, k] = column
        return V

    def polygons(self, vertex_count: int, with_uvs: bool = True) -> Surface | None:
        """The face element's polygons (with UVs when it has a ``texcoord`` list and
        ``with_uvs``), their vertex indices checked against ``vertex_count``; None without
        a face element."""
        path, element = self.header.path, self.header.element("face")
        if element is None:
            return None
        prop = element.find(*_FACE_INDICES)
        if prop is None or prop.count is None or prop.type[0] == "f":
            raise MeshError(
                f"{path} line {element.line}: element face has no list of integer "
                "vertex_indices (or vertex_index)"
            )
        table = self.tables["face"]
        counts, written = table.lists[prop.name]
        short = counts < 3
        if short.any():
            k = int(np.argmax(short))
            raise MeshError(f"{path}: face {k} has {counts[k]} corners (a polygon needs 3 or more)")
        corners = written.astype(np.int64)
        outside = (corners < 0) | (corners >= vertex_count)
        if outside.any():
            c = int(np.argmax(outside))
            k = int(np.searchsorted(np.cumsum(counts), c, side="right"))
            raise MeshError(
                f"{path}: face {k} names vertex {corners[c]}, outside 0..{vertex_count - 1}"
            )
        uv = element.find("texcoord")
        if uv is None or uv.count is None or not with_uvs:
            return Surface(counts, corners)
        uv_counts, values = table.lists["texcoord"]
        bad = (uv_counts != 0) & (uv_counts != 2 * counts)
        if bad.any():
            k = int(np.argmax(bad))
            raise MeshError(
                f"{path}: face {k} has {uv_counts[k]} texcoord values for {counts[k]} corners "
                "(2 per corner, or none)"
            )
        if not uv_counts.any():
            return Surface(counts, corners)
        has = np.repeat(uv_counts > 0, counts)  # corners with a UV
        uvs, uv_corners = _shared_uvs(values.reshape(-1, 2))
        full = np.full(len(corners), -1, np.int64)
        full[has] = uv_corners
        return Surface(counts, corners, uvs=uvs, uv_corners=full)


def _shared_uvs(uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The per-corner UVs of a PLY shared as an OBJ shares them (``vt`` lines indexed by
    the corners).

    Parameters
    ----------
    uv : (C, 2) float32 or float64, the UV of each corner

    Returns
    -------
    uvs : (T, 2) float64 the distinct rows of ``uv`` (by their bits), in order of first use
    index : (C,) int64 the row of ``uvs`` of each corner
    """
    if len(uv) == 0:
        return np.empty((0, 2)), np.empty(0, np.int64)
    uv = np.ascontiguousarray(uv)
    if uv.dtype.itemsize <= 4:  # a float32 pair is one 64-bit key
        keys = uv.astype(np.float32).view(np.uint64).ravel()
        order = np.argsort(keys, kind="stable")  # stable: a value's first use leads its run
        ordered: np.ndarray = keys[order]
        new = np.concatenate([[True], ordered[1:] != ordered[:-1]])
    else:
        bits = uv.view(np.int64)
        order = np.lexsort((bits[:, 1], bits[:, 0]))
        ordered = bits[order]
        new = np.concatenate([[True], (ordered[1:] != ordered[:-1]).any(axis=1)])
    first_use = np.zeros(len(uv), bool)
    first_use[order[new]] = True
    rank = np.cumsum(first_use) - 1  # at a first use: the value's place in order of use
    index = np.empty(len(uv), np.int64)
    index[order] = rank[order[new]][np.cumsum(new) - 1]
    return uv[first_use].astype(np.float64), index


_MESH = {"vertex": {"x", "y", "z"}, "face": {*_FACE_INDICES, "texcoord"}}


def read_ply(path: PathLike) -> Mesh:
    """Read a PLY file as a mesh carrying the file's own polygons (``Surface``).

    Parameters
    ----------
    path : the PLY file: ascii, binary little- or big-endian

    Returns
    -------
    Mesh: ``vertices`` (V, 3) float64, the vertex element's ``x y z`` in file order
    (exactly: converted from the file's type); ``faces`` (F, 3) int64, the fan
    triangulation of the polygons; ``surface`` the polygons (``counts``, ``corners``)
    and, when the faces carry ``texcoord`` lists, their UVs: ``uvs`` (T, 2) float64 the
    distinct (u, v) values in order of first use, ``uv_corners`` (C,) the index of each
    corner's, -1 for the corners of a face whose list is empty (a triangle-only file
    gets a surface too, as ``read_obj`` gives one); ``name`` the path.

    Raises
    ------
    FileNotFoundError : no such file.
    MeshError : a bad header line (names its line number), data that does not fit the
        header (names the element and record), a face with fewer than 3 corners or a
        vertex index out of range (names the face), a non-finite vertex, or no faces at
        all; every message names the file.
    """
    ply = _Ply.read(path, _MESH, whole=True)
    vertices = ply.vertices()
    require_finite(vertices, str(path))
    surface = ply.polygons(len(vertices))
    if surface is None or len(surface.counts) == 0:
        what = "an empty mesh" if len(vertices) == 0 else f"{len(vertices)} vertices"
        raise MeshError(f"{path} has no triangles ({what})")
    return Mesh(vertices, surface.triangles(), str(path), surface)


def read_ply_vertices(path: PathLike) -> np.ndarray:
    """The vertex positions of a PLY file, in file order (a frame: faces not read).

    Parameters
    ----------
    path : the PLY file

    Returns
    -------
    (V, 3) float64 ``x y z`` of the vertex element (other vertex properties ignored).

    Raises
    ------
    FileNotFoundError : no such file.
    MeshError : a bad header, no vertex element, or vertex data (and that of the
        elements before it) that does not fit the header. The elements after the vertex
        element are not read.
    """
    return _Ply.read(path, {"vertex": {"x", "y", "z"}}, whole=False).vertices()


def read_ply_faces(path: PathLike) -> np.ndarray:
    """The faces of a PLY file as triangles, polygons fan-triangulated.

    Returns
    -------
    (F, 3) int64, 0-based vertex indices; empty when the file has no face element.
    ``MeshError`` as ``read_ply`` (positions are not read, so not checked).
    """
    ply = _Ply.read(path, {"face": {*_FACE_INDICES}}, whole=True)
    vertex = ply.header.element("vertex")
    surface = ply.polygons(vertex.count if vertex is not None else 0, with_uvs=False)
    if surface is None:
        return np.empty((0, 3), np.int64)
    return surface.triangles()


# --------------------------------------------------------------------------- writing


def write_ply(
    path: PathLike,
    V: np.ndarray,
    F: np.ndarray,
    comment: str = "",
    surface: Surface | None = None,
) -> Path:
    """Write a mesh as binary little-endian PLY with float64 coordinates.

    Parameters
    ----------
    path : destination file
    V : (V, 3) float vertex positions (stored as ``double``, exact)
    F : (F, 3) int, 0-based vertex indices (stored as ``int``)
    comment : optional header comment
    surface : the mesh file's own polygons (``Mesh.surface``): then the faces are its
        polygons (``vertex_indices`` lists of any length) and, when it has UVs, each face
        carries a ``texcoord`` list (u0 v0 u1 v1 ..., float32, MeshLab's convention; 0 0
        at a corner without UV); without it, the triangles ``F``

    Returns
    -------
    The written path.
    """
    V, surface = check_mesh_surface(V, F, surface, str(path))
    counts, corners, has_uvs = surface.counts, surface.corners, surface.has_uvs
    lines = ["ply", "format binary_little_endian 1.0"]
    if comment:
        lines.append(f"comment {comment}")
    lines += [
        f"element vertex {len(V)}",
        "property double x",
        "property double y",
        "property double z",
        f"element face {len(counts)}",
        "property list uchar int vertex_indices",
    ]
    if counts.size and counts.max() > 255:
        raise MeshError(f"{path}: a polygon has {counts.max()} corners; PLY lists hold 255")
    # Each face record: uchar n, n int32 (, uchar 2n, 2n float32); bytes laid out at once.
    sizes = 1 + 4 * counts
    if has_uvs:
        lines.append("property list uchar float texcoord")
        uv = np.where((surface.uv_corners >= 0)[:, None], surface.uvs[surface.uv_corners], 0.0)
        sizes = sizes + 1 + 8 * counts
    lines.append("end_header")
    header = ("\n".join(lines) + "\n").encode("ascii")
    if not has_uvs and (counts == 3).all():  # triangles: fixed-size records
        records = np.empty(len(counts), dtype=np.dtype([("n", "u1"), ("v", "<i4", (3,))]))
        records["n"] = 3
        records["v"] = corners.reshape(-1, 3)
        with atomic_write(path) as handle:
            handle.write(header)
            handle.write(V.astype("<f8").tobytes())
            handle.write(records.tobytes())
        return Path(path)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    record = np.zeros(int(sizes.sum()), np.uint8)
    polygon = np.repeat(np.arange(len(counts)), counts)
    k = np.arange(len(corners)) - np.repeat(np.cumsum(counts) - counts, counts)  # corner in polygon
    record[starts] = counts
    at = (starts[polygon] + 1 + 4 * k)[:, None] + np.arange(4)
    record[at] = corners.astype("<i4").view(np.uint8).reshape(-1, 4)
    if has_uvs:
        uv_start = starts + 1 + 4 * counts
        record[uv_start] = 2 * counts
        at = (uv_start[polygon] + 1 + 8 * k)[:, None] + np.arange(8)
        record[at] = uv.astype("<f4").view(np.uint8).reshape(-1, 8)
    with atomic_write(path) as handle:
        handle.write(header)
        handle.write(V.astype("<f8").tobytes())
        handle.write(record.tobytes())
    return Path(path)
