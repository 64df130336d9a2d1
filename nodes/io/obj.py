"""Wavefront OBJ, read and written by ebdt itself: the file's own polygons, UVs and groups.

``read_obj`` keeps what an artist's tool wrote: the ``v`` lines in file order (exactly),
polygons of any size (``f`` in the forms ``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``, negative
indices), the ``vt`` lines verbatim, the normal indexing of the corners, ``g`` / ``o``
groups, ``usemtl`` materials and ``mtllib`` libraries, as a ``Surface`` on the ``Mesh``;
the mesh's triangles are the fan triangulation of the polygons. Lines are classified and
parsed as arrays (no Python loop over faces); only the few other lines (groups,
materials, comments) are read one by one.

``write_obj`` puts new positions back on that surface: ``v`` lines with the shortest
round-trip representation (``repr``, formatted as arrays), the same ``vt`` and ``f``
lines, ``vn`` lines recomputed from the polygons, ``g`` / ``usemtl`` where they change.
The text that does not change from frame to frame (faces, UVs, groups) is formatted once
per connectivity and reused.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xxhash

from ebdt.nodes.io.files import PathLike, atomic_write, check_mesh_surface
from ebdt.nodes.io.numbers import first_bad_word, parse_floats
from ebdt.nodes.types import Mesh, MeshError, Surface, excerpt
from ebdt.runner.cache import array_digest

# --------------------------------------------------------------------------- lines

_WHITESPACE = np.zeros(256, bool)
_WHITESPACE[[0x20, 0x09, 0x0A, 0x0B, 0x0C, 0x0D]] = True

_BLANK, _V, _VT, _VN, _F, _OTHER = range(6)
"""Line kinds."""


@dataclass
class _Lines:
    """The lines of an OBJ file as arrays: line ``k`` is ``buffer[starts[k]:ends[k]]``
    (indentation skipped, no newline), ``numbers[k]`` its 1-based line number."""

    path: Path
    data: bytes
    buffer: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    numbers: np.ndarray
    kinds: np.ndarray

    @classmethod
    def read(cls, path: PathLike, what: str = "mesh") -> _Lines:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{what} file not found: {path}")
        data = path.read_bytes()
        buffer = np.frombuffer(data + b"\n\n\n\n", np.uint8)  # padded: look-ahead is safe
        ends = np.flatnonzero(buffer[: len(data) + 1] == 0x0A)
        starts = np.concatenate([[0], ends[:-1] + 1])
        numbers = np.arange(1, len(ends) + 1)
        # Indentation skipped: one pass per column of it, over the indented lines only.
        k = np.flatnonzero(_WHITESPACE[buffer[starts]] & (starts < ends))
        while k.size:
            starts[k] += 1
            k = k[_WHITESPACE[buffer[starts[k]]] & (starts[k] < ends[k])]
        first, second, third = buffer[starts], buffer[starts + 1], buffer[starts + 2]
        kinds = np.full(len(starts), _OTHER, np.int8)
        kinds[(starts >= ends) | _WHITESPACE[first]] = _BLANK
        is_v = first == ord("v")
        kinds[is_v & _WHITESPACE[second]] = _V
        kinds[is_v & (second == ord("t")) & _WHITESPACE[third]] = _VT
        kinds[is_v & (second == ord("n")) & _WHITESPACE[third]] = _VN
        kinds[(first == ord("f")) & _WHITESPACE[second]] = _F
        kinds[(starts < ends) & (first == ord("#"))] = _BLANK
        return cls(path, data, buffer, starts, ends, numbers, kinds)

    def text(self, k: int) -> bytes:
        """Line ``k`` (an index into the arrays)."""
        return self.data[self.starts[k] : self.ends[k]].rstrip(b"\r")

    def error(self, k: int, message: str) -> MeshError:
        """``MeshError`` naming the file, the line number of line ``k`` and its text."""
        quoted = excerpt(self.text(k))
        return MeshError(f"{self.path} line {self.numbers[k]}: {message} {quoted}")

    def select(self, mask: np.ndarray, skip: int) -> tuple[np.ndarray, np.ndarray]:
        """(indices of the lines of ``mask``, their bytes from ``skip`` bytes after their
        start up to and including their newline, concatenated) as a uint8 array."""
        index = np.flatnonzero(mask)
        marks = np.zeros(len(self.buffer) + 1, np.int8)
        marks[self.starts[index] + skip] += 1  # starts are distinct, ends are distinct
        marks[self.ends[index] + 1] -= 1  # the newline stays: it separates the lines
        keep = np.cumsum(marks[:-1], dtype=np.int8).astype(bool)
        return index, self.buffer[keep]


def _float_rows(lines: _Lines, kind: int, width: int, minimum: int, what: str) -> np.ndarray:
    """(n, width) float64 values of the lines of ``kind`` (``v``: x y z, ``vt``: u v), the
    values after the first ``width`` ignored (``w``, colours), missing ones (down to
    ``minimum``) zero. ``MeshError`` names the line with too few numbers or a bad one."""
    skip = 1 if kind == _V else 2
    index, chosen = lines.select(lines.kinds == kind, skip)
    if len(index) == 0:
        return np.empty((0, width))
    flat = parse_floats(chosen.tobytes())  # correctly rounded, exact; None: a bad word
    # Numbers per line, as arrays: the words (a byte after whitespace) before each newline.
    whitespace = _WHITESPACE[chosen]
    words = np.flatnonzero(~whitespace & np.concatenate([[True], whitespace[:-1]]))
    ends = np.flatnonzero(chosen == 0x0A)
    counts = np.diff(np.concatenate([[0], np.searchsorted(words, ends)]))
    if (counts < minimum).any():
        k = int(np.argmax(counts < minimum))
        raise lines.error(index[k], f"a {what} needs {minimum} or more numbers, got")
    if flat is None or flat.size != counts.sum():  # error path: a word that is no number
        texts = chosen.tobytes().split(b"\n")
        for k, text in zip(index, texts, strict=False):
            if first_bad_word(text) is not None:
                raise lines.error(k, f"bad {what}")
        raise MeshError(f"{lines.path}: {what} lines that are not numbers")
    if (counts == width).all():
        return flat.reshape(-1, width)
    columns = np.arange(width)
    taken = np.minimum((np.cumsum(counts) - counts)[:, None] + columns, flat.size - 1)
    return np.where(columns < counts[:, None], flat[taken], 0.0)


def read_obj_vertices(path: PathLike) -> np.ndarray:
    """The ``v`` lines of an OBJ file, in file order, parsed as one array.

    Parameters
    ----------
    path : the OBJ file

    Returns
    -------
    (V, 3) float64 positions (a 4th ``w`` or colour values after x y z are ignored).

    Raises
    ------
    FileNotFoundError : no such file.
    MeshError : a ``v`` line that is not numbers, or with fewer than 3 values (the
        message names the file and line).
    """
    lines = _Lines.read(path, "frame")
    return _float_rows(lines, _V, 3, 3, "vertex")


# --------------------------------------------------------------------------- faces

_CHUNK = 1 << 23
"""Bytes of face lines parsed at a time (bounds the parser's temporary arrays)."""

_POWERS = 10 ** np.arange(19, dtype=np.int64)


def _face_fields(lines: _Lines) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``f`` lines parsed as arrays.

    Returns
    -------
    index : (P,) int64, the line (index into ``lines``) of each polygon
    counts : (P,) int64, corners of each polygon
    fields : (C, 3) int64, the vertex, texture and normal index of each corner as
        written (1-based or negative), 0 where the corner has none
    """
    index, content = lines.select(lines.kinds == _F, 1)
    if len(index) == 0:
        return index, np.empty(0, np.int64), np.empty((0, 3), np.int64)
    line_ends = np.flatnonzero(content == 0x0A)
    counts, fields = [], []
    first = 0
    while first < len(index):  # chunks of whole lines: a few, not one per face
        start = line_ends[first - 1] + 1 if first else 0
        last = int(np.searchsorted(line_ends, start + _CHUNK))
        last = min(max(last, first + 1), len(index))
        chunk = content[start : line_ends[last - 1] + 1]
        try:
            chunk_counts, chunk_fields = _parse_faces(chunk)
        except _FaceError as bad:
            k = first + int(np.searchsorted(line_ends[first:last] - start, bad.position))
            raise lines.error(index[k], bad.reason) from None
        counts.append(chunk_counts)
        fields.append(chunk_fields)
        first = last
    return index, np.concatenate(counts), np.concatenate(fields)


class _FaceError(Exception):
    def __init__(self, position: int, reason: str) -> None:
        self.position, self.reason = position, reason


def _parse_faces(chunk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(counts (P,), fields (C, 3)) of whole face lines (their text after ``f``, each
    ending with a newline); ``_FaceError`` at the byte of the first error."""
    whitespace = _WHITESPACE[chunk]
    slash = chunk == ord("/")
    digit = (chunk - np.uint8(ord("0"))) < 10
    sign = (chunk == ord("-")) | (chunk == ord("+"))
    before = np.concatenate([[True], whitespace[:-1]])  # the byte before is whitespace
    separated = np.concatenate([[True], (whitespace | slash)[:-1]])
    followed = np.concatenate([digit[1:], [False]])  # the byte after is a digit
    checks = (
        (~(whitespace | slash | digit | sign), "bad face (not an index)"),
        (sign & ~(separated & followed), "bad face (misplaced sign)"),
        (slash & before, "bad face (a corner without a vertex index)"),
    )
    for bad, reason in checks:
        if bad.any():
            raise _FaceError(int(np.argmax(bad)), reason)
    token = ~whitespace & before
    corner_of = np.cumsum(token, dtype=np.int32) - 1  # corner of each byte
    slashes_of = np.cumsum(slash, dtype=np.int32)
    corner_starts = np.flatnonzero(token)
    C = len(corner_starts)
    slashes = np.bincount(corner_of[slash], minlength=C)
    if (slashes > 2).any():
        position = int(corner_starts[np.argmax(slashes > 2)])
        raise _FaceError(position, "bad face (more than v/vt/vn)")
    # Each run of digits is one index: its value, its corner and its field (slashes before).
    previous_digit = np.concatenate([[False], digit[:-1]])
    next_digit = np.concatenate([digit[1:], [False]])
    run_starts = np.flatnonzero(digit & ~previous_digit)
    run_ends = np.flatnonzero(digit & ~next_digit)
    lengths = run_ends - run_starts + 1
    if (lengths > 18).any():
        raise _FaceError(int(run_starts[np.argmax(lengths > 18)]), "bad face (index too large)")
    positions = np.flatnonzero(digit)
    exponent = np.repeat(run_ends, lengths) - positions
    values = (chunk[positions] - np.uint8(ord("0"))).astype(np.int64) * _POWERS[exponent]
    values = np.add.reduceat(values, np.concatenate([[0], np.cumsum(lengths)[:-1]]))
    values[chunk[run_starts - 1] == ord("-")] *= -1
    if (values == 0).any():
        raise _FaceError(int(run_starts[np.argmax(values == 0)]), "bad face (index 0)")
    corner = corner_of[run_starts]
    field = slashes_of[run_starts] - slashes_of[corner_starts[corner]]
    fields = np.zeros((C, 3), np.int64)
    fields[corner, field] = values
    if (fields[:, 0] == 0).any():
        position = int(corner_starts[np.argmax(fields[:, 0] == 0)])
        raise _FaceError(position, "bad face (a corner without a vertex index)")
    line_ends = np.flatnonzero(chunk == 0x0A)
    counts = np.diff(np.concatenate([[0], np.searchsorted(corner_starts, line_ends)]))
    if (counts < 3).any():
        raise _FaceError(int(line_ends[np.argmax(counts < 3)]), "a face needs 3 vertices, got")
    return counts.astype(np.int64), fields


def _resolve(
    lines: _Lines,
    index: np.ndarray,
    counts: np.ndarray,
    written: np.ndarray,
    kind: int,
    what: str,
) -> np.ndarray:
    """0-based indices of the ``written`` indices (C,) of the corners of polygons on lines
    ``index``: negative ones count back from the ``kind`` lines before their line; -1
    where none was written. ``MeshError`` names the line of an index out of range."""
    seen = np.cumsum(lines.kinds == kind)  # lines of ``kind`` up to each line
    total = int(seen[-1]) if len(seen) else 0
    before = np.repeat(seen[index], counts)
    resolved = np.where(written > 0, written - 1, before + written)
    resolved[written == 0] = -1
    bad = (written != 0) & ((resolved < 0) | (resolved >= total))
    if bad.any():
        c = int(np.argmax(bad))
        polygon = int(np.searchsorted(np.cumsum(counts), c, side="right"))
        raise lines.error(
            index[polygon], f"{what} index {written[c]} is outside 1..{total} (or -1..-{total})"
        )
    return resolved


def read_obj_faces(path: PathLike) -> np.ndarray:
    """The ``f`` lines of an OBJ file as triangles, polygons fan-triangulated.

    Returns
    -------
    (F, 3) int64, 0-based vertex indices (``v/vt/vn`` forms and negative indices read);
    empty when the file has no faces. ``MeshError`` names the line of a bad face.
    """
    lines = _Lines.read(path)
    index, counts, fields = _face_fields(lines)
    corners = _resolve(lines, index, counts, fields[:, 0], _V, "vertex")
    return Surface(counts, corners).triangles()


# --------------------------------------------------------------------------- reading


def _states(
    lines: _Lines, index: np.ndarray, changes: list[tuple[int, str]]
) -> tuple[tuple[str, ...], np.ndarray]:
    """(names, (P,) index of the name in force on each polygon line ``index``, -1 none)
    of the state ``changes`` (line index, name; "" for none) in file order."""
    if not any(name for _, name in changes):
        return (), np.empty(0, np.int64)
    names = tuple(dict.fromkeys(name for _, name in changes if name))
    number = {name: k for k, name in enumerate(names)}
    at = np.array([k for k, _ in changes])
    values = np.array([number.get(name, -1) for _, name in changes])
    which = np.searchsorted(at, index, side="right") - 1
    return names, np.where(which >= 0, values[np.maximum(which, 0)], -1)


def read_obj(path: PathLike) -> Mesh:
    """Read an OBJ file as a mesh carrying the file's own polygons (``Surface``).

    Parameters
    ----------
    path : the OBJ file

    Returns
    -------
    Mesh: ``vertices`` (V, 3) float64, the ``v`` lines in file order, exactly;
    ``faces`` (F, 3) int64, the fan triangulation of the polygons; ``surface`` the
    polygons, UVs (and the ``vt`` lines verbatim), the corners' normal indices, the
    ``g`` / ``o`` groups (an ``o`` is read as a group; a file of ``o`` lines only is
    written back with ``o`` lines), ``usemtl`` materials and
    ``mtllib`` libraries; ``name`` the path. ``s`` (smoothing groups) is ignored: normals
    are recomputed from the normal indexing on writing.

    Raises
    ------
    FileNotFoundError : no such file.
    MeshError : a bad ``v`` / ``vt`` / ``f`` line, an index out of range, a face with
        fewer than 3 corners (each names the file and line), or no faces at all.
    """
    lines = _Lines.read(path)
    vertices = _float_rows(lines, _V, 3, 3, "vertex")
    finite = np.isfinite(vertices).all(axis=1)
    if not finite.all():  # name the v line (read_obj_vertices' frames: require_finite)
        bad = int(np.argmin(finite))
        what = "NaN" if np.isnan(vertices[bad]).any() else "infinite"
        raise lines.error(np.flatnonzero(lines.kinds == _V)[bad], f"vertex {bad} is {what}:")
    index, counts, fields = _face_fields(lines)
    if len(index) == 0:
        what = "an empty mesh" if len(vertices) == 0 else f"{len(vertices)} vertices"
        raise MeshError(f"{lines.path} has no triangles ({what})")
    uvs = _float_rows(lines, _VT, 2, 1, "texture coordinate")
    uv_lines = np.flatnonzero(lines.kinds == _VT)
    uv_text = b"".join(lines.text(k) + b"\n" for k in uv_lines.tolist()).decode(errors="replace")
    corners = _resolve(lines, index, counts, fields[:, 0], _V, "vertex")
    uv_corners = _resolve(lines, index, counts, fields[:, 1], _VT, "texture")
    normal_corners = _resolve(lines, index, counts, fields[:, 2], _VN, "normal")
    groups: list[tuple[int, str]] = []
    group_heads: set[bytes] = set()
    materials: list[tuple[int, str]] = []
    libraries: list[str] = []
    for k in np.flatnonzero(lines.kinds == _OTHER).tolist():  # groups, materials: few lines
        head, _, rest = lines.text(k).partition(b" ")
        name = rest.strip().decode(errors="replace")
        head = head.split(b"\t")[0]
        if head in (b"g", b"o"):
            groups.append((int(k), name))
            group_heads.add(head)
        elif head == b"usemtl":
            materials.append((int(k), name))
        elif head == b"mtllib" and name:
            libraries.append(name)
    group_names, polygon_groups = _states(lines, index, groups)
    material_names, polygon_materials = _states(lines, index, materials)
    surface = Surface(
        counts=counts,
        corners=corners,
        uvs=uvs,
        uv_corners=uv_corners if (uv_corners >= 0).any() else np.empty(0, np.int64),
        normal_corners=normal_corners if (normal_corners >= 0).any() else np.empty(0, np.int64),
        normal_count=int((lines.kinds == _VN).sum()),
        groups=group_names,
        polygon_groups=polygon_groups,
        group_keyword="o" if group_heads == {b"o"} else "g",
        materials=material_names,
        polygon_materials=polygon_materials,
        libraries=tuple(libraries),
        uv_text=uv_text,
    )
    return Mesh.from_surface(vertices, surface, str(lines.path))


# --------------------------------------------------------------------------- numbers as text


def int_text(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each non-negative integer of ``values`` (N,) in decimal: (chars (N, W) uint8,
    keep (N, W) bool: which of row k's characters belong to it, ``chars[k][keep[k]]``),
    W the digits of the largest value."""
    v = np.ascontiguousarray(values, dtype=np.int64).ravel()
    width = len(str(int(v.max()))) if v.size else 1
    chars = np.empty((len(v), width), np.uint8)
    rest = v.copy()
    for j in range(width - 1, -1, -1):
        rest, digit = np.divmod(rest, 10)
        chars[:, j] = ord("0") + digit
    length = np.ones(len(v), np.int64)
    for j in range(1, width):
        length += v >= 10**j
    keep = np.arange(width) >= width - length[:, None]
    return chars, keep


def _constant(
    text: str, rows: int, where: np.ndarray | bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """A block of columns with the same characters ``text`` on each of ``rows`` rows,
    kept on the rows ``where`` is true ((rows,) bool, or one bool for all)."""
    chars = np.broadcast_to(np.frombuffer(text.encode(), np.uint8), (rows, len(text)))
    keep = np.broadcast_to(np.reshape(where, (-1, 1)), (rows, len(text)))
    return chars, keep


def _join_rows(*blocks: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Blocks of columns (chars, keep), each (N, w), side by side: (the kept bytes, row
    after row, as a uint8 array; the number of bytes of each row)."""
    chars = np.concatenate([c for c, _ in blocks], axis=1)
    keep = np.concatenate([k for _, k in blocks], axis=1)
    return chars[keep], keep.sum(axis=1)


def vector_lines(head: str, values: np.ndarray) -> bytes:
    """``head x y z`` lines, one per row of ``values`` (N, k) finite float64, each value as
    its shortest round-trip decimal (exact: reading the text back gives the same float64,
    -0.0 included), e.g. ``vector_lines("v", V)``.

    The numbers are formatted by orjson's compiled shortest-decimal writer (Ryu) in one
    call; its ``[[x,y,z],[...]]`` text becomes lines by two byte replacements.
    """
    import orjson

    values = np.ascontiguousarray(values, dtype=np.float64)
    if len(values) == 0:
        return b""
    text = orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY)[2:-2]
    lead = head.encode() + b" "
    return lead + text.replace(b"],[", b"\n" + lead).replace(b",", b" ") + b"\n"


# --------------------------------------------------------------------------- writing


@dataclass(frozen=True, eq=False)
class _Layout:
    """What an OBJ file of a connectivity holds besides its vertex positions, as text
    formatted once (``f``, ``vt``, ``g``, ``usemtl``, ``mtllib`` lines) and the arrays
    that recompute its ``vn`` lines per frame."""

    surface: Surface
    head: bytes  # mtllib lines
    uv_text: bytes  # vt lines
    face_text: bytes  # f lines, with g / usemtl lines where they change
    normals: _NormalIndexing | None  # what recomputes the vn lines, if the file has any

    @classmethod
    def of(cls, surface: Surface) -> _Layout:
        head = b"".join(f"mtllib {name}\n".encode() for name in surface.libraries)
        if surface.uv_text:
            uv_text = surface.uv_text.encode()
        else:
            uv_text = vector_lines("vt", surface.uvs) if len(surface.uvs) else b""
        normals = _NormalIndexing.of(surface) if surface.normal_count else None
        return cls(surface, head, uv_text, _face_text(surface), normals)


def _face_text(surface: Surface) -> bytes:
    """The ``f`` lines of ``surface``: per corner ``v``, ``v/vt``, ``v//vn`` or
    ``v/vt/vn`` (1-based), with ``g`` / ``usemtl`` lines before the polygons where the
    group or material changes."""
    C = len(surface.corners)
    if C == 0:
        return b""
    first = np.zeros(C, bool)
    first[surface.starts] = True
    last = np.zeros(C, bool)
    last[np.cumsum(surface.counts) - 1] = True
    uv = surface.uv_corners if surface.uv_corners.size else np.full(C, -1)
    normal = surface.normal_corners if surface.normal_corners.size else np.full(C, -1)
    has_uv, has_normal = uv >= 0, normal >= 0
    blocks = [
        _constant("f", C, first),
        _constant(" ", C),
        int_text(surface.corners + 1),
    ]
    if has_uv.any() or has_normal.any():
        uv_chars, uv_keep = int_text(np.maximum(uv, 0) + 1)
        normal_chars, normal_keep = int_text(np.maximum(normal, 0) + 1)
        blocks += [
            _constant("/", C, has_uv | has_normal),
            (uv_chars, uv_keep & has_uv[:, None]),
            _constant("/", C, has_normal),
            (normal_chars, normal_keep & has_normal[:, None]),
        ]
    blocks.append(_constant("\n", C, last))
    text, sizes = _join_rows(*blocks)
    starts = np.concatenate([[0], np.cumsum(sizes)])[surface.starts]  # byte of each polygon
    changes = _state_lines(surface)
    if not changes:
        return text.tobytes()
    pieces, at = [], 0
    for polygon, line in changes:  # a few: where the group or the material changes
        pieces += [text[at : starts[polygon]].tobytes(), line]
        at = int(starts[polygon])
    pieces.append(text[at:].tobytes())
    return b"".join(pieces)


def _state_lines(surface: Surface) -> list[tuple[int, bytes]]:
    """(polygon, the ``g`` (or ``o``) / ``usemtl`` lines to write before it), where they
    change."""
    lines: dict[int, bytes] = {}
    for head, names, values in (
        (surface.group_keyword, surface.groups, surface.polygon_groups),
        ("usemtl", surface.materials, surface.polygon_materials),
    ):
        if values.size == 0:
            continue
        previous = np.concatenate([[-1], values[:-1]])
        for polygon in np.flatnonzero(values != previous):
            name = names[values[polygon]] if values[polygon] >= 0 else ""
            text = f"{head} {name}".rstrip() + "\n"
            lines[int(polygon)] = lines.get(int(polygon), b"") + text.encode()
    return sorted(lines.items())


_LAYOUTS: OrderedDict[bytes, _Layout] = OrderedDict()
_KEEP_LAYOUTS = 8


def _layout(surface: Surface) -> _Layout:
    """The layout of ``surface``, formatted once and kept (by content, not identity: an
    array changed in place gives a new layout) for the next frames."""
    digest = xxhash.xxh3_128()
    for array in (
        surface.counts,
        surface.corners,
        surface.uvs,
        surface.uv_corners,
        surface.normal_corners,
        surface.polygon_groups,
        surface.polygon_materials,
    ):
        digest.update(array_digest(array).encode())  # dtype, shape and bytes (no copy)
    names = (surface.groups, surface.group_keyword, surface.materials, surface.libraries)
    digest.update(repr((names, surface.normal_count)).encode())
    digest.update(surface.uv_text.encode())  # megabytes: not through repr, every frame
    key = digest.digest()
    layout = _LAYOUTS.get(key)
    if layout is None:
        layout = _LAYOUTS[key] = _Layout.of(surface)
        while len(_LAYOUTS) > _KEEP_LAYOUTS:
            _LAYOUTS.popitem(last=False)
    _LAYOUTS.move_to_end(key)
    return layout


def corner_normals(V: np.ndarray, surface: Surface) -> np.ndarray:
    """The normals of ``surface``'s normal indexing on positions ``V`` (V, 3).

    Normal n is the normalized sum, over the corners whose normal index is n, of the
    area-weighted normal of the corner's polygon (the sum of its fan triangles' cross
    products): a vertex whose corners share one index gets the smooth, area-weighted
    normal; a polygon whose corners share one gets its flat normal; split indices give
    hard edges.

    Returns
    -------
    (normal_count, 3) float64 unit vectors (zero for a normal no corner uses, or whose
    polygons have no area).
    """
    return _NormalIndexing.of(surface).normals(V)


@dataclass(frozen=True, eq=False)
class _NormalIndexing:
    """What ``corner_normals`` needs of a surface besides the positions: computed once
    per connectivity (``_Layout``), the per-frame part is then the cross products and
    the sums."""

    triangles: np.ndarray  # (T, 3) the fan triangulation
    polygon: np.ndarray  # (T,) polygon of each triangle
    corner_polygon: np.ndarray  # (U,) polygon of each corner that has a normal index
    index: np.ndarray  # (U,) that corner's normal index
    polygons: int
    count: int  # normal indices

    @classmethod
    def of(cls, surface: Surface) -> _NormalIndexing:
        used = surface.normal_corners >= 0
        P = len(surface.counts)
        return cls(
            surface.triangles(),
            surface.triangle_polygons(),
            np.repeat(np.arange(P), surface.counts)[used],
            surface.normal_corners[used],
            P,
            surface.normal_count,
        )

    def normals(self, V: np.ndarray) -> np.ndarray:
        """(count, 3) float64 unit normals on positions V (V, 3) (``corner_normals``)."""
        a, b, c = (V[self.triangles[:, k]] for k in range(3))
        crosses = np.cross(b - a, c - a)
        area = np.stack(
            [np.bincount(self.polygon, crosses[:, k], self.polygons) for k in range(3)], axis=1
        )
        sums = np.stack(
            [np.bincount(self.index, area[self.corner_polygon, k], self.count) for k in range(3)],
            axis=1,
        )
        length = np.linalg.norm(sums, axis=1, keepdims=True)
        return np.divide(sums, length, out=np.zeros_like(sums), where=length > 0)


def write_obj(
    path: PathLike,
    V: np.ndarray,
    F: np.ndarray,
    comment: str = "",
    surface: Surface | None = None,
) -> Path:
    """Write a mesh as OBJ, coordinates as their shortest round-trip text (``repr``).

    Parameters
    ----------
    path : destination file
    V : (V, 3) float vertex positions; reading the file back gives exactly these floats
    F : (F, 3) int, 0-based vertex indices of the triangles (the fan triangulation of
        ``surface``'s polygons when it is given)
    comment : optional first-line comment
    surface : the file's own polygons (``Mesh.surface``): then the file holds its
        polygons, the ``vt`` lines (``uv_text`` verbatim, else formatted), ``vn`` lines
        recomputed from the normal indexing (``corner_normals``), ``mtllib``, ``g`` and
        ``usemtl`` lines, and the same ``f`` lines as the file it was read from (positive
        indices, single spaces); without it, ``v`` and ``f a b c`` lines

    Returns
    -------
    The written path.

    Notes
    -----
    Everything but the ``v`` (and ``vn``) lines is formatted once per connectivity and
    reused for the next frames.
    """
    V, surface = check_mesh_surface(V, F, surface, str(path))
    layout = _layout(surface)
    parts = [f"# {comment}\n".encode() if comment else b"", layout.head, vector_lines("v", V)]
    parts.append(layout.uv_text)
    if layout.normals is not None:
        normals = layout.normals.normals(V)
        normals[np.abs(normals) < 1e-12] = 0.0  # no text for rounding noise
        parts.append(vector_lines("vn", normals))
    parts.append(layout.face_text)
    with atomic_write(path) as handle:
        handle.write(b"".join(parts))
    return Path(path)
