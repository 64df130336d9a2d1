"""A glTF / GLB file's sizes checked against the bytes it really has, before any reader
allocates by them.

A reader (trimesh, pygltflib, ``glb.read_glb_frames``) trusts a document's numbers:
an accessor's ``count`` or a buffer view's ``byteOffset`` sizes what it allocates or
slices. ``check_gltf`` compares every buffer with its real data (the GLB's BIN chunk, a
data URI's decoded length, an external file's ``os.stat`` size), every buffer view with
its buffer and every accessor with its view, and names the first that does not fit.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import struct
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from urllib.parse import unquote

from ebdt.nodes.types import MeshError

_GLB_HEADER = struct.Struct("<4sII")  # magic, version, total length
_CHUNK_HEADER = struct.Struct("<II")  # length, type
_JSON_CHUNK, _BIN_CHUNK = 0x4E4F534A, 0x004E4942

COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
"""Bytes of each glTF ``componentType`` (byte, ubyte, short, ushort, uint, float)."""

TYPE_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
"""Components of each glTF accessor ``type``."""


def check_gltf(path: str | os.PathLike[str]) -> None:
    """Check that a ``.glb`` / ``.gltf`` file's buffers, buffer views and accessors fit
    the data it has.

    Parameters
    ----------
    path : the file (GLB: header, JSON chunk, optional BIN chunk; glTF: the JSON)

    Raises
    ------
    MeshError : one line naming the file and the first part that does not fit: a GLB
        header or chunk longer than the file, a JSON chunk that is not JSON, a buffer
        whose ``byteLength`` exceeds its data, a buffer view past its buffer's end, an
        accessor past its view's end (``byteOffset + (count - 1) * stride + element``),
        or a field that is not a non-negative integer.
    """
    path = Path(path)
    document, binary = _document(path)
    buffers = _list(path, document, "buffers")
    sizes = [_buffer_size(path, k, buffer, binary) for k, buffer in enumerate(buffers)]
    views = _list(path, document, "bufferViews")
    for k, view in enumerate(views):
        _check_view(path, k, view, sizes)
    for k, accessor in enumerate(_list(path, document, "accessors")):
        _check_accessor(path, k, accessor, views, sum(sizes))


def _document(path: Path) -> tuple[Mapping[str, Any], int | None]:
    """The JSON document of a glTF or GLB file, and the size of the GLB's BIN chunk (None:
    none). Of a GLB only the header, the chunk headers and the JSON chunk are read."""
    if path.suffix.lower() != ".glb":
        return _parse_json(path, path.read_bytes()), None
    with path.open("rb") as handle:
        size = os.fstat(handle.fileno()).st_size
        header = handle.read(_GLB_HEADER.size)
        if len(header) < _GLB_HEADER.size:
            raise MeshError(f"{path}: {size} bytes, too short for a GLB header")
        magic, _, length = _GLB_HEADER.unpack(header)
        if magic != b"glTF":
            raise MeshError(f"{path} is not a GLB file (no glTF magic)")
        if length > size:
            raise MeshError(f"{path}: the GLB header claims {length} bytes, the file has {size}")
        chunks: list[tuple[int, int, int]] = []  # (type, offset, length)
        offset = _GLB_HEADER.size
        while len(chunks) < 2 and offset + _CHUNK_HEADER.size <= length:  # JSON, then BIN
            handle.seek(offset)
            chunk, kind = _CHUNK_HEADER.unpack(handle.read(_CHUNK_HEADER.size))
            start = offset + _CHUNK_HEADER.size
            if start + chunk > length:
                raise MeshError(
                    f"{path}: GLB chunk {len(chunks)} claims {chunk} bytes at offset {start}, "
                    f"past the end of the file ({length} bytes)"
                )
            chunks.append((kind, start, chunk))
            offset = start + chunk
        if not chunks or chunks[0][0] != _JSON_CHUNK:
            raise MeshError(f"{path}: a GLB file's first chunk must be JSON")
        handle.seek(chunks[0][1])
        text = handle.read(chunks[0][2])
    binary = chunks[1][2] if len(chunks) > 1 and chunks[1][0] == _BIN_CHUNK else None
    return _parse_json(path, text), binary


def _parse_json(path: Path, text: bytes) -> Mapping[str, Any]:
    """The glTF JSON document; ``MeshError`` if it is not a JSON object."""
    try:
        document = json.loads(text)
    except (ValueError, RecursionError) as error:  # UnicodeDecodeError is a ValueError
        reason = "nested too deeply" if isinstance(error, RecursionError) else str(error)
        raise MeshError(f"{path}: its glTF JSON is not valid ({reason})") from None
    if not isinstance(document, dict):
        raise MeshError(f"{path}: its glTF JSON is not an object")
    return document


def _list(path: Path, document: Mapping[str, Any], key: str) -> list[Mapping[str, Any]]:
    """``document[key]``, a list of objects (empty if absent)."""
    items = document.get(key, [])
    if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
        raise MeshError(f"{path}: glTF {key} must be a list of objects")
    return items


def _integer(entry: Mapping[str, Any], key: str, where: str, default: int | None = None) -> int:
    """``entry[key]`` as a non-negative int (``default`` if absent and one is given)."""
    value = entry.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise MeshError(f"{where}: {key} is {value!r}, not a non-negative integer")
    return value


def _buffer_size(path: Path, index: int, buffer: Mapping[str, Any], binary: int | None) -> int:
    """The bytes buffer ``index`` really has, no fewer than its ``byteLength`` claims."""
    where = f"{path}: buffer {index}"
    claimed = _integer(buffer, "byteLength", where)
    uri = buffer.get("uri")
    if uri is None:
        if index != 0 or binary is None:
            raise MeshError(f"{where} has no uri and is not the GLB's binary chunk")
        real = binary
    elif not isinstance(uri, str):
        raise MeshError(f"{where}: uri is {uri!r}, not a string")
    elif uri.startswith("data:"):
        try:
            real = len(base64.b64decode(uri.partition(",")[2], validate=True))
        except (binascii.Error, ValueError):
            raise MeshError(f"{where}: its data URI is not base64") from None
    else:
        external = path.parent / unquote(uri)
        try:
            real = external.stat().st_size
        except OSError:
            raise MeshError(f"{where}: its file {external} cannot be read") from None
    if claimed > real:
        raise MeshError(f"{where} claims byteLength {claimed}, but holds {real} bytes")
    return claimed


def _check_view(path: Path, index: int, view: Mapping[str, Any], sizes: list[int]) -> None:
    """``MeshError`` unless buffer view ``index`` lies within its buffer."""
    where = f"{path}: bufferView {index}"
    buffer = _integer(view, "buffer", where)
    if buffer >= len(sizes):
        raise MeshError(f"{where} names buffer {buffer}, but the file has {len(sizes)}")
    offset, length = _integer(view, "byteOffset", where, 0), _integer(view, "byteLength", where)
    if "byteStride" in view:
        _integer(view, "byteStride", where)
    if offset + length > sizes[buffer]:
        raise MeshError(
            f"{where} (byteOffset {offset}, byteLength {length}) runs past the end of "
            f"buffer {buffer} ({sizes[buffer]} bytes)"
        )


def _check_accessor(
    path: Path, index: int, accessor: Mapping[str, Any], views: list[Mapping[str, Any]], total: int
) -> None:
    """``MeshError`` unless accessor ``index`` (and its sparse part) lies within its views;
    one without a view (zeros) may not be larger than all the buffers together."""
    where = f"{path}: accessor {index}"
    count = _integer(accessor, "count", where)
    if count < 1:
        raise MeshError(f"{where}: count is 0 (glTF accessors hold at least one element)")
    element = _element_bytes(accessor, where)
    if "bufferView" in accessor:
        _fits(where, accessor, views, count, element)
    elif count * element > total:
        raise MeshError(
            f"{where}: {count} elements of {element} bytes without a bufferView, more than "
            f"the file's {total} bytes of buffers"
        )
    sparse = accessor.get("sparse")
    if sparse is not None:
        if not isinstance(sparse, dict) or not all(
            isinstance(sparse.get(k), dict) for k in ("indices", "values")
        ):
            raise MeshError(f"{where}: sparse must hold indices and values objects")
        entries = _integer(sparse, "count", f"{where} sparse")
        if entries > count:
            raise MeshError(f"{where}: sparse count {entries} exceeds its count {count}")
        indices = sparse["indices"]
        _fits(f"{where} sparse indices", indices, views, entries, _component_bytes(indices, where))
        _fits(f"{where} sparse values", sparse["values"], views, entries, element)


def _component_bytes(entry: Mapping[str, Any], where: str) -> int:
    component = entry.get("componentType")
    if component not in COMPONENT_BYTES or isinstance(component, bool):
        raise MeshError(f"{where}: componentType {component!r} is not a glTF component type")
    return COMPONENT_BYTES[component]


def _element_bytes(accessor: Mapping[str, Any], where: str) -> int:
    """Bytes of one element of an accessor: components times component bytes."""
    kind = accessor.get("type")
    if kind not in TYPE_WIDTH:
        raise MeshError(f"{where}: type {kind!r} is not a glTF accessor type")
    return TYPE_WIDTH[kind] * _component_bytes(accessor, where)


def _fits(
    where: str, entry: Mapping[str, Any], views: list[Mapping[str, Any]], count: int, element: int
) -> None:
    """``MeshError`` unless ``count`` elements of ``element`` bytes from ``entry``'s
    ``byteOffset`` (at its view's stride) lie within its buffer view."""
    index = _integer(entry, "bufferView", where)
    if index >= len(views):
        raise MeshError(f"{where} names bufferView {index}, but the file has {len(views)}")
    view = views[index]
    stride = view.get("byteStride") or element
    needed = _integer(entry, "byteOffset", where, 0) + (count - 1) * stride + element
    if count and needed > view["byteLength"]:  # views are checked first: byteLength is an int
        raise MeshError(
            f"{where}: {count} elements need {needed} bytes of bufferView {index}, which "
            f"has {view['byteLength']}"
        )
