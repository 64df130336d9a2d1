"""Files that lie about their sizes (hypothesis): PC2 and NPZ headers, GLB buffer views
and accessors, marker files of any bytes.

Every draw must end in frames that read back as the bytes say, or in one ``MeshError``
(``FrameNameError``, ``MarkerError``) naming the file, and never allocate more than a few
MiB whatever the header claims (``tracemalloc``: numpy reports its allocations to it).
"""

from __future__ import annotations

import math
import os
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from ebdt_tools import load_bench  # noqa: E402
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from ebdt.nodes import io  # noqa: E402
from ebdt.nodes.correspondence.marker_files import MarkerError, read_markers  # noqa: E402
from ebdt.nodes.io.files import FrameNameError  # noqa: E402
from ebdt.nodes.types import MeshError  # noqa: E402

trust = load_bench("trust")
SETTINGS = settings(
    max_examples=int(os.environ.get("EBDT_FUZZ_EXAMPLES", "25")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
LIMIT = 8 * 2**20
"""Bytes a read may allocate (8 MiB; every file here holds under 2 KiB of data)."""

# sizes a header may claim: small and true, or huge lies
CLAIMS = st.one_of(
    st.integers(-3, 40), st.sampled_from([2**31 - 1, -(2**31), 10**12, 2**62, 2**63 - 1])
)


@pytest.fixture(scope="module", autouse=True)
def warm(tmp_path_factory):
    """Each reader run once on a true file: what it imports is not counted as allocated."""
    folder = tmp_path_factory.mktemp("warm")
    path = trust.triangle_glb(folder / "a.glb")
    io.read_mesh(path), io.read_frames(str(path))
    np.savez(folder / "a.npz", vertices=trust.two_frames())
    io.read_frames(str(folder / "a.npz"))
    (folder / "m.yaml").write_text("[[0, 0], [1, 1], [2, 2]]")
    read_markers(folder / "m.yaml")


def read_all(path: Path, reader=io.read_frames) -> object:
    """``reader(path)`` and, for frames, every frame, under the allocation limit; the
    result, or the error (which must name the file)."""
    tracemalloc.start()
    try:
        result = reader(str(path))
        if hasattr(result, "numbers"):
            for number in result.numbers:
                result[number]
        outcome: object = result
        event("read")
    except (MeshError, FrameNameError, MarkerError) as error:
        assert str(path) in str(error), str(error)
        assert "\n" not in str(error), str(error)
        outcome = error
        event("refused")
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < LIMIT, f"{path.name}: peak allocation {peak} bytes"
    return outcome


@SETTINGS
@given(
    points=CLAIMS,
    samples=CLAIMS,
    start=st.integers(-100, 100).map(float) | st.floats(width=32),
    rate=st.sampled_from([1.0, 2.0, 0.5]) | st.floats(width=32),
    data=st.just(-1) | st.integers(0, 600),  # -1: the bytes the header claims, if few
)
def test_pc2_headers_that_lie(tmp_path_factory, points, samples, start, rate, data):
    if not (-(2**31) <= points < 2**31 and -(2**31) <= samples < 2**31):
        points, samples = points % 2**31, samples % 2**31  # the header's fields are int32
    if data == -1:
        data = points * samples * 12 if 0 <= points * samples * 12 <= 600 else 0
    path = trust.pc2(tmp_path_factory.mktemp("pc2") / "a.pc2", points, start, rate, samples, b"")
    with path.open("ab") as handle:
        handle.write(np.linspace(-1, 1, data // 4, dtype="<f4").tobytes())
    outcome = read_all(path)
    if not isinstance(outcome, Exception):  # the header told the truth
        assert data // 4 * 4 == points * samples * 12 and len(outcome.numbers) == samples


@SETTINGS
@given(
    shape=st.lists(CLAIMS.filter(lambda n: n >= 0), min_size=0, max_size=4)
    | st.tuples(st.integers(0, 5), st.integers(0, 5), st.just(3)).map(list),
    held=st.just(-1) | st.integers(0, 1500),  # -1: the bytes the header claims, if few
    dtype=st.sampled_from(["<f8", "<f4", "<i8", "|u1", ">f8"]),
    method=st.sampled_from([zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED]),
    frames=st.none()
    | st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=4)
    | st.lists(st.integers(-(2**40), 2**40), min_size=0, max_size=4),
)
def test_npz_members_that_lie(tmp_path_factory, shape, held, dtype, method, frames):
    if held == -1:
        held = math.prod(shape) * np.dtype(dtype).itemsize if math.prod(shape) <= 100 else 0
    members = {"vertices": trust.npy(tuple(shape), b"\1" * held, dtype)}
    if frames is not None:
        members["frames"] = trust.npy((len(frames),), np.array(frames).tobytes(), "<f8")
        if frames and all(isinstance(f, int) for f in frames):
            members["frames"] = trust.npy((len(frames),), np.array(frames, "<i8").tobytes(), "<i8")
    path = trust.npz(tmp_path_factory.mktemp("npz") / "a.npz", members, method)
    outcome = read_all(path)
    if not isinstance(outcome, Exception):
        count = math.prod(shape) * np.dtype(dtype).itemsize
        assert len(shape) == 3 and shape[2] == 3 and count == held
        assert len(outcome.numbers) == shape[0]
        if frames is not None:
            assert sorted(outcome.numbers) == sorted(int(f) for f in frames)
            assert all(float(f).is_integer() for f in frames)


VIEW_FIELDS = st.fixed_dictionaries(
    {},
    optional={
        "byteOffset": CLAIMS,
        "byteLength": CLAIMS,
        "byteStride": st.sampled_from([4, 12, 16, 10**9]),
        "buffer": st.integers(0, 2),
    },
)
ACCESSOR_FIELDS = st.fixed_dictionaries(
    {},
    optional={
        "count": CLAIMS,
        "byteOffset": CLAIMS,
        "componentType": st.sampled_from([5120, 5123, 5125, 5126, 0, True]),
        "type": st.sampled_from(["SCALAR", "VEC3", "MAT4", "VEC9"]),
        "bufferView": st.integers(-1, 4),
    },
)


@SETTINGS
@given(view=VIEW_FIELDS, accessor=ACCESSOR_FIELDS, reader=st.sampled_from(["mesh", "frames"]))
def test_glb_views_and_accessors_that_lie(tmp_path_factory, view, accessor, reader):
    path = trust.triangle_glb(tmp_path_factory.mktemp("glb") / "a.glb", view, accessor)
    outcome = read_all(path, io.read_mesh if reader == "mesh" else io.read_frames)
    if not isinstance(outcome, Exception):  # then the POSITION accessor fits its data
        offset, length = view.get("byteOffset", 0), view.get("byteLength", 36)
        assert view.get("buffer", 0) == 0 and 0 <= offset and offset + length <= 84
        element = {"SCALAR": 1, "VEC3": 3, "MAT4": 16}[accessor.get("type", "VEC3")] * {
            5120: 1,
            5123: 2,
            5125: 4,
            5126: 4,
        }[accessor.get("componentType", 5126)]
        count, stride = accessor.get("count", 3), view.get("byteStride") or element
        assert count >= 1 and accessor.get("bufferView", 0) in (0, 1, 2)
        if accessor.get("bufferView", 0) == 0:
            assert accessor.get("byteOffset", 0) + (count - 1) * stride + element <= length


@SETTINGS
@given(
    pairs=st.integers(0, 6),
    tail=st.binary(max_size=300),
    suffix=st.sampled_from([".txt", ".json", ".yaml"]),
)
def test_markers_of_any_bytes(tmp_path_factory, pairs, tail, suffix):
    path = tmp_path_factory.mktemp("markers") / f"m{suffix}"
    lines = [f"[{k}, {k}]" if suffix != ".txt" else f"{k} {k}" for k in range(pairs)]
    text = f"[{', '.join(lines)}]" if suffix != ".txt" else "\n".join(lines)
    path.write_bytes(text.encode() + tail)
    outcome = read_all(path, read_markers)
    if not isinstance(outcome, Exception):
        assert outcome.tolist()[:pairs] == [[k, k] for k in range(pairs)] and pairs >= 3
