"""Data-only serialization of node values: JSON plus raw arrays, never pickles.

A cache folder is data, never code: reading an entry must not run anything that the
entry's bytes choose. So values are written as

- a JSON document describing the value's structure (``encode``), in which every numeric
  array is replaced by a reference ``{"array": i}``;
- the arrays themselves, each as ``.npy`` bytes (dtype, shape, data), read back as views
  of the entry's bytes after parsing their header with numpy's own (literal-only) parser:
  object arrays are refused, nothing is unpickled.

Plain values need nothing: None, booleans, numbers, strings, lists, tuples, dicts
(any hashable JSON-able keys, e.g. frame numbers), numpy arrays and scalars, and
``Frames``. Other types are *registered* with ``register``: a name and two functions that
turn the value into plain values and back (``Mesh`` becomes its arrays and name). Only
registered names can be decoded, so an entry can never make the reader construct an
arbitrary class. ``check_encodable`` tells at node registration whether an output type
can be stored at all.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import struct
from collections.abc import Callable
from typing import Annotated, Any, get_args, get_origin

import numpy as np
import numpy.lib.format as npy

from ebdt.runner.jsonfile import depth_over, load_json
from ebdt.runner.types import Frames

MAX_DEPTH = 200
"""How deeply a value's document may nest (a value nests 2 to 4 levels per list or dict)."""


class CodecError(TypeError):
    """A value (or a type) that the data-only format cannot hold, or bytes it cannot read."""


@dataclasses.dataclass(frozen=True)
class _Codec:
    name: str
    type: type | str  # the class, or its import path ("package.module.QualName")
    to_plain: Callable[[Any], Any]
    from_plain: Callable[[Any], Any]


_BY_NAME: dict[str, _Codec] = {}
_BY_TYPE: dict[type, _Codec] = {}
_BY_PATH: dict[str, _Codec] = {}  # classes named by import path, their library not imported

PLAIN_TYPES: tuple[type, ...] = (
    type(None),
    bool,
    int,
    float,
    str,
    list,
    tuple,
    dict,
    np.ndarray,
    np.generic,
    Frames,
)
"""Runtime types stored without a registered codec."""


def register(
    cls: type | str,
    to_plain: Callable[[Any], Any] | None = None,
    from_plain: Callable[[Any], Any] | None = None,
    *,
    name: str | None = None,
) -> None:
    """Let values of ``cls`` be stored: ``to_plain(value)`` gives plain values (dicts,
    lists, arrays, numbers, strings, or other registered types) and ``from_plain`` builds
    the value back. For a dataclass both default to its fields (``cls(**fields)``).

    ``cls`` may be the class's import path, ``"package.module.QualName"`` (its
    ``__module__`` and ``__qualname__``): registering then does not import its library,
    and values are matched by the path of their class (and of its bases)."""
    if isinstance(cls, str):
        if to_plain is None or from_plain is None:
            raise CodecError(f"{cls}: give to_plain and from_plain for a class named by path")
        _BY_PATH[cls] = _BY_NAME[name or cls] = _Codec(name or cls, cls, to_plain, from_plain)
        return
    if to_plain is None or from_plain is None:
        if not dataclasses.is_dataclass(cls):
            raise CodecError(f"{cls.__qualname__}: give to_plain and from_plain (not a dataclass)")
        names = [f.name for f in dataclasses.fields(cls) if f.init]
        to_plain = to_plain or (lambda value: {n: getattr(value, n) for n in names})
        from_plain = from_plain or (lambda plain: cls(**plain))
    codec = _Codec(name or f"{cls.__module__}.{cls.__qualname__}", cls, to_plain, from_plain)
    _BY_NAME[codec.name] = codec
    _BY_TYPE[cls] = codec


def check_encodable(annotation: Any) -> str | None:
    """Why values of a port type cannot be stored (None when they can, or may: ``Any``)."""
    runtime = _runtime_type(annotation)
    if runtime is Any or runtime is object:  # says nothing: checked when stored
        return None
    if runtime in (Frames, list, tuple, dict):  # containers: what they hold must be storable
        inner = [a for a in get_args(_strip(annotation)) if a is not Ellipsis]
        return next((r for r in map(check_encodable, inner) if r is not None), None)
    if runtime is None or isinstance(runtime, type) and issubclass(runtime, PLAIN_TYPES):
        return None
    if isinstance(runtime, type) and _codec_of(runtime) is not None:
        return None
    name = getattr(runtime, "__qualname__", repr(runtime))
    return f"values of type {name} have no data-only codec (ebdt.runner.codec.register)"


def _strip(annotation: Any) -> Any:
    """An annotation without its ``Annotated`` metadata."""
    while get_origin(annotation) is Annotated:
        annotation = get_args(annotation)[0]
    return annotation


def _runtime_type(annotation: Any) -> Any:
    """The class values of an annotation have (None when it says nothing: Any, unions)."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _runtime_type(get_args(annotation)[0])
    if origin is not None:
        return origin if isinstance(origin, type) else None
    return annotation if isinstance(annotation, type) else None


# --------------------------------------------------------------------------------------
# Encoding


def dumps(value: Any) -> bytes:
    """The bytes of ``value``: a length-prefixed JSON document, then each array's .npy."""
    return b"".join(dump_chunks(value))


def dump_chunks(value: Any) -> list[bytes | memoryview]:
    """The bytes of ``dumps(value)`` as a list of chunks, the arrays' data as views of
    the arrays themselves (no copy: a store writes and hashes them as they are)."""
    arrays: list[np.ndarray] = []
    try:
        document = json.dumps(_encode(value, arrays), separators=(",", ":"), allow_nan=True)
    except RecursionError:
        raise CodecError(f"a value nested more than {MAX_DEPTH} levels deep") from None
    encoded = document.encode()
    if (depth := depth_over(encoded, MAX_DEPTH)) is not None:
        raise CodecError(f"a value nested {depth} levels deep (at most {MAX_DEPTH})")
    chunks: list[bytes | memoryview] = [struct.pack("<Q", len(encoded)), encoded]
    for array in arrays:
        header, data = _npy_chunks(np.ascontiguousarray(array))
        chunks += [struct.pack("<Q", len(header) + data.nbytes), header, data]
    return chunks


def _npy_chunks(array: np.ndarray) -> tuple[bytes, memoryview]:
    """The .npy header of a C-contiguous array (as ``numpy.lib.format.write_array``
    writes it) and a byte view of its data."""
    buffer = io.BytesIO()
    fields = npy.header_data_from_array_1_0(array)
    try:  # numpy's public writers: version 1.0 when the header fits, as write_array does
        npy.write_array_header_1_0(buffer, fields)
    except ValueError:
        buffer = io.BytesIO()
        npy.write_array_header_2_0(buffer, fields)
    try:
        data = memoryview(array.reshape(-1).view(np.uint8))  # type: ignore[arg-type]
    except (TypeError, ValueError):  # a dtype without a byte view (zero-sized items)
        data = memoryview(array.tobytes())
    return buffer.getvalue(), data


def _encode(value: Any, arrays: list[np.ndarray]) -> Any:
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (
            {"float": repr(float(value))}  # np.float64(nan) -> 'nan' on numpy 2 too
            if isinstance(value, float) and not np.isfinite(value)
            else value
        )
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            raise CodecError("arrays of Python objects cannot be stored")
        arrays.append(value)
        return {"array": len(arrays) - 1}
    if isinstance(value, np.generic):
        return _encode(value.item(), arrays)
    if isinstance(value, Frames):
        return {"frames": [[n, _encode(value[n], arrays)] for n in value.numbers]}
    if isinstance(value, (list, tuple)):
        return {"list" if isinstance(value, list) else "tuple": [_encode(v, arrays) for v in value]}
    if isinstance(value, dict):
        return {"dict": [[_encode(k, arrays), _encode(v, arrays)] for k, v in value.items()]}
    codec = _codec_of(type(value))
    if codec is None:
        raise CodecError(
            f"a value of type {type(value).__qualname__} has no data-only codec "
            "(register one with ebdt.runner.codec.register)"
        )
    return {"type": codec.name, "value": _encode(codec.to_plain(value), arrays)}


def _codec_of(cls: type) -> _Codec | None:
    for klass in cls.__mro__:
        if klass in _BY_TYPE:
            return _BY_TYPE[klass]
        by_path = _BY_PATH.get(f"{klass.__module__}.{klass.__qualname__}") if _BY_PATH else None
        if by_path is not None:
            return by_path
    return None


# --------------------------------------------------------------------------------------
# Decoding


def loads(data: bytes | bytearray | memoryview) -> Any:
    """The value ``dumps`` wrote; ``CodecError`` for bytes it did not write.

    Arrays are views of ``data`` where they can be (no copy): writable when ``data`` is
    (a ``bytearray``), else read-only; an array whose data is not aligned in ``data`` is
    copied."""
    view = memoryview(data).cast("B")
    try:
        (length,) = struct.unpack_from("<Q", view, 0)
        document = load_json(bytes(view[8 : 8 + length]), source="a value", max_depth=MAX_DEPTH)
        offset, arrays = 8 + length, []
        while offset < len(view):
            (size,) = struct.unpack_from("<Q", view, offset)
            if offset + 8 + size > len(view):
                raise ValueError("an array runs past the end of the entry")
            arrays.append(_read_npy(view, offset + 8, size))
            offset += 8 + size
        return _decode(document, arrays)
    except CodecError:
        raise
    except (ValueError, KeyError, IndexError, TypeError, struct.error) as error:
        raise CodecError(f"not a data-only value: {type(error).__name__}: {error}") from None


def data_offset(prefix: bytes) -> int | None:
    """Where the first array's data starts in bytes that ``dumps`` wrote, from their
    first bytes (None: no array, or ``prefix`` too short to tell). A reader aligns its
    buffer on it, so that the arrays need no copy."""
    try:
        (length,) = struct.unpack_from("<Q", prefix, 0)
        return _npy_data_start(memoryview(prefix), 8 + length + 8)  # after the document
    except (struct.error, IndexError, ValueError):  # and the first array's size
        return None


def _npy_data_start(view: memoryview, start: int) -> int:
    """Where the data of the .npy bytes at ``view[start:]`` starts (after magic, version
    and header); ``ValueError`` for bytes that are not .npy."""
    if bytes(view[start : start + 6]) != npy.MAGIC_PREFIX:
        raise ValueError("not .npy bytes")
    major = view[start + 6]
    if major == 1:
        return start + 10 + struct.unpack_from("<H", view, start + 8)[0]
    if major in (2, 3):
        return start + 12 + struct.unpack_from("<I", view, start + 8)[0]
    raise ValueError(f"unknown .npy version {major}")


def _read_npy(view: memoryview, start: int, size: int) -> np.ndarray:
    """The array of the .npy bytes ``view[start : start + size]``, as a view of them."""
    if size < 10:
        raise ValueError("not .npy bytes")
    data_start = _npy_data_start(view, start)
    if data_start > start + size:
        raise ValueError("a .npy header runs past its array")
    header = io.BytesIO(bytes(view[start:data_start]))
    version = npy.read_magic(header)
    if version == (1, 0):
        shape, fortran_order, dtype = npy.read_array_header_1_0(header)
    elif version == (2, 0):
        shape, fortran_order, dtype = npy.read_array_header_2_0(header)
    else:
        raise ValueError(f"unsupported .npy version {version}")
    if dtype.hasobject:
        raise ValueError("object arrays are not data")
    count = math.prod(shape)
    if count * dtype.itemsize != start + size - data_start:
        raise ValueError("a .npy array's size does not match its header")
    if count == 0 or dtype.itemsize == 0:
        return np.empty(shape, dtype, order="F" if fortran_order else "C")
    array = np.frombuffer(view, dtype, count, offset=data_start)
    if not array.flags.aligned:
        array = array.copy()
    return array.reshape(shape[::-1]).transpose() if fortran_order else array.reshape(shape)


def _decode(node: Any, arrays: list[np.ndarray]) -> Any:
    if node is None or isinstance(node, (bool, int, float, str)):
        return node
    if not isinstance(node, dict) or len(node) not in (1, 2):
        raise CodecError(f"unexpected element {str(node)[:60]!r}")
    if "array" in node:
        return arrays[node["array"]]
    if "float" in node:
        return float(node["float"])
    if "list" in node:
        return [_decode(v, arrays) for v in node["list"]]
    if "tuple" in node:
        return tuple(_decode(v, arrays) for v in node["tuple"])
    if "dict" in node:
        return {_key(_decode(k, arrays)): _decode(v, arrays) for k, v in node["dict"]}
    if "frames" in node:
        return Frames({int(n): _decode(v, arrays) for n, v in node["frames"]})
    if "type" in node:
        codec = _BY_NAME.get(node["type"])
        if codec is None:
            raise CodecError(f"no codec is registered for {node['type']!r}")
        return codec.from_plain(_decode(node["value"], arrays))
    raise CodecError(f"unexpected element {str(node)[:60]!r}")


def _key(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value
