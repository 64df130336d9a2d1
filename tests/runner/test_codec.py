"""The data-only codec: values round-trip exactly, and reading never runs code."""

from __future__ import annotations

import dataclasses
import pickle
import sys

import numpy as np
import pytest

from ebdt.runner import codec
from ebdt.runner.types import Frames


@dataclasses.dataclass(frozen=True)
class Point:
    xyz: np.ndarray
    label: str = ""


codec.register(Point, name="test.Point")


def same(a, b):
    if isinstance(a, np.ndarray):
        return (
            isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and (a.tobytes() == b.tobytes())
        )
    if isinstance(a, Frames):
        return isinstance(b, Frames) and a.numbers == b.numbers and all(same(a[n], b[n]) for n in a)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(map(same, a, b))
    if isinstance(a, Point):
        return isinstance(b, Point) and same(a.xyz, b.xyz) and a.label == b.label
    if isinstance(a, float) and np.isnan(a):
        return isinstance(b, float) and np.isnan(b)
    return type(a) is type(b) and a == b


@pytest.mark.parametrize(
    "value",
    [
        None,
        True,
        3,
        -2.5,
        float("inf"),
        float("nan"),
        "text",
        [1, "a", None],
        (1, 2.0),
        {"a": 1, 7: [2, 3], (1, 2): "tuple key"},
        np.arange(12, dtype=np.int32).reshape(3, 4),
        np.zeros((0, 3)),
        np.array([1.5, np.nan, -np.inf]),
        np.array(["ab", "c"]),
        Frames({2: np.ones(3), 5: np.full(3, 2.0)}),
        Point(np.eye(3), "p"),
        {"points": [Point(np.ones(2))], "frames": Frames({0: {"m": 1.0}})},
    ],
)
def test_values_round_trip(value):
    assert same(value, codec.loads(codec.dumps(value)))


def test_numpy_scalars_become_numbers():
    assert codec.loads(codec.dumps({"a": np.float64(2.5), "b": np.int64(3)})) == {"a": 2.5, "b": 3}


def test_unknown_types_and_object_arrays_are_refused():
    with pytest.raises(codec.CodecError, match="no data-only codec"):
        codec.dumps(object())
    with pytest.raises(codec.CodecError, match="objects"):
        codec.dumps(np.array([{"a": 1}], dtype=object))
    assert codec.check_encodable(np.ndarray) is None and codec.check_encodable(Point) is None
    assert "no data-only codec" in codec.check_encodable(set)


UNPICKLED: list[tuple] = []


def _audit(event, args):
    if event == "pickle.find_class":
        UNPICKLED.append(args)


sys.addaudithook(_audit)


def test_reading_never_unpickles():
    value = {"a": np.arange(3.0), "p": Point(np.ones(3)), "f": Frames({1: np.ones(2)})}
    data = codec.dumps(value)
    UNPICKLED.clear()
    assert same(value, codec.loads(data))
    assert UNPICKLED == []
    pickle.loads(pickle.dumps(Point(np.ones(1))))  # the hook does see unpickling
    assert UNPICKLED


def test_foreign_bytes_are_refused_not_run():
    for data in (b"", b"garbage", pickle.dumps({"a": 1}), codec.dumps([1])[:-1] + b"\xff" * 20):
        with pytest.raises(codec.CodecError):
            codec.loads(data)
    forged = codec.dumps({"x": 1}).replace(b'"dict"', b'"type"', 1)
    with pytest.raises(codec.CodecError):
        codec.loads(forged)


class Opaque:
    """A type with no codec."""


def test_a_node_whose_output_cannot_be_stored_is_refused_at_registration():
    from ebdt.runner.node import NodeDefinitionError, node, scoped_registry

    with scoped_registry(), pytest.raises(NodeDefinitionError, match="cannot be cached"):

        @node("toy.opaque")
        def opaque() -> Opaque:
            return Opaque()

    with scoped_registry(), pytest.raises(NodeDefinitionError, match="cannot be cached"):

        @node("toy.opaques")
        def opaques() -> list[Opaque]:
            return [Opaque()]


def test_array_bytes_are_numpys_npy_and_load_as_aligned_writable_views(tmp_path):
    """The chunked writer gives numpy's own .npy bytes (so content keys do not change),
    and a cache read gives arrays that are aligned, writable views, Fortran order kept."""
    import io

    import numpy.lib.format as npy

    from ebdt.runner import codec
    from ebdt.runner.store import Cache

    values = [
        np.arange(12.0).reshape(3, 4),
        np.asfortranarray(np.arange(6, dtype=np.int32).reshape(2, 3)),
        np.zeros((0, 3)),
        np.array([b"ab", b"c"]),
    ]
    for value in values:
        buffer = io.BytesIO()
        npy.write_array(buffer, np.ascontiguousarray(value), allow_pickle=False)
        assert buffer.getvalue() in codec.dumps(value)
    cache = Cache(tmp_path / "c")
    cache.create()
    key = cache.put({"a": values[0], "b": values[1], "rest": values[2:]})
    loaded = cache.load(key)
    assert loaded["a"].flags.aligned and loaded["a"].flags.writeable
    loaded["a"][0, 0] = 7.0  # writable, and a view of nothing shared
    for got, want in zip([loaded["a"], loaded["b"], *loaded["rest"]], values, strict=True):
        assert got.dtype == want.dtype and got.shape == want.shape
    np.testing.assert_array_equal(loaded["b"], values[1])
    assert cache.load(key)["a"][0, 0] == 0.0


class Pathed:
    """A class registered by its import path (as ``nodes/codecs.py`` does networkx.Graph)."""

    def __init__(self, items: list[int]) -> None:
        self.items = items


class PathedChild(Pathed):
    pass


def test_a_class_registered_by_path_round_trips_and_its_subclasses_too():
    path = f"{Pathed.__module__}.{Pathed.__qualname__}"
    codec.register(path, lambda v: {"items": v.items}, lambda p: Pathed(p["items"]), name="t.P")
    for value in (Pathed([1, 2]), PathedChild([3])):
        back = codec.loads(codec.dumps(value))
        assert type(back) is Pathed and back.items == value.items
    assert codec.check_encodable(PathedChild) is None
    with pytest.raises(codec.CodecError, match="give to_plain and from_plain"):
        codec.register("some.module.Class")
