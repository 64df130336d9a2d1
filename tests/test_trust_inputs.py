"""Input files that lie: bounded work and one named error, whatever a file claims.

Each file is built here byte by byte (through ``bench/trust.py``'s builders, which write
headers with ``struct`` and ``numpy.lib.format`` alone), so the truth is what the bytes
say, not what ebdt's writers produce. Sizes must be checked against the file's real size
before anything is allocated: the readers run under ``tracemalloc`` (numpy reports its
allocations to it) with a bound far below what the headers claim.
"""

from __future__ import annotations

import contextlib
import io as text_io
import re
import tracemalloc
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from ebdt_tools import load_bench

from ebdt.nodes import io
from ebdt.nodes.correspondence.marker_files import MarkerError, read_markers
from ebdt.nodes.io.files import MAX_COORDINATE
from ebdt.nodes.types import MeshError
from ebdt.runner.cli import main

trust = load_bench("trust")

SMALL = 4 * 2**20
"""Bytes a reader may allocate to refuse a file that claims terabytes (4 MiB)."""


@contextlib.contextmanager
def allocating_at_most(limit: int):
    """Fail unless the block's peak traced allocation stays below ``limit`` bytes."""
    tracemalloc.start()
    try:
        yield
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < limit, f"peak allocation {peak} bytes (limit {limit})"


def transfer(path: Path, flag: str) -> tuple[int, str, list[warnings.WarningMessage]]:
    """``ebdt transfer`` in-process with ``path`` as ``flag``, on clean companions written
    beside it (its folder's parent takes the ``out`` folder): exit status, standard
    error, and the warnings raised meanwhile."""
    trust.clean_meshes(path.parent)
    args = trust.transfer(flag)(path.parent, path)
    err = text_io.StringIO()
    with (
        warnings.catch_warnings(record=True) as caught,
        contextlib.redirect_stdout(text_io.StringIO()),
        contextlib.redirect_stderr(err),
    ):
        warnings.simplefilter("always")
        try:
            main([*args, "--backend", "sequential"])
            status = 0
        except SystemExit as exit:
            status = exit.code if isinstance(exit.code, int) else 1
    return status, err.getvalue(), caught


@pytest.fixture
def inputs(tmp_path) -> Path:
    """A folder for input files; ``transfer`` writes its outputs beside it."""
    folder = tmp_path / "inputs"
    folder.mkdir()
    return folder


def error_line(stderr: str) -> str:
    """The line stating the error; no traceback may come with it."""
    assert "Traceback" not in stderr, stderr
    return trust.error_line(stderr)


# --------------------------------------------------------------------------- NPZ


def six_frames() -> np.ndarray:
    """(6, 12, 3): frame k is the icosahedron grown by 10 k %."""
    V = trust.icosahedron()[0]
    return np.stack([V * (1 + 0.1 * k) for k in range(6)])


def test_npz_fractional_frame_numbers_are_named(inputs):
    path = inputs / "anim.npz"
    np.savez(path, vertices=six_frames(), frames=np.array([0.2, 0.7, 2, 3, 4, 5]))
    with pytest.raises(MeshError, match=r"anim\.npz: 'frames': index 0 is 0\.2, but frame"):
        io.read_frames(str(path))
    status, err, _ = transfer(path, "--source")
    assert status == 2 and str(path) in error_line(err) and "index 0 is 0.2" in err
    assert not (inputs.parent / "out").exists()


def test_npz_integer_valued_float_frame_numbers_are_taken(tmp_path):
    path = tmp_path / "anim.npz"
    stack = six_frames()
    np.savez(path, vertices=stack, frames=np.array([0.0, 2.0, 4.0, 6.0, 8.0, 10.0]))
    frames = io.read_frames(str(path), lazy=False)
    assert frames.numbers == [0, 2, 4, 6, 8, 10]
    for k, number in enumerate(frames.numbers):
        assert np.array_equal(frames[number], stack[k])


@pytest.mark.parametrize("value", [np.nan, np.inf, 2.0**40, -(2.0**31)])
def test_npz_frame_numbers_beyond_integers_are_named(tmp_path, value):
    path = tmp_path / "anim.npz"
    np.savez(path, vertices=six_frames()[:2], frames=np.array([1.0, value]))
    with pytest.raises(MeshError, match=r"anim\.npz: 'frames': index 1 is "):
        io.read_frames(str(path))


CLAIMS = {
    "stored 10^12 frames": ({"vertices": ((10**12, 12, 3), 2)}, zipfile.ZIP_STORED, "vertices"),
    "deflated 10^12 frames": ({"vertices": ((10**12, 12, 3), 2)}, zipfile.ZIP_DEFLATED, "vertices"),
    "10^12 frames of 0 vertices": ({"vertices": ((10**12, 0, 3), 0)}, zipfile.ZIP_STORED, "N, V"),
    "10^12 frame numbers": (
        {"vertices": ((2, 12, 3), 2), "frames": ((10**12,), 0)},
        zipfile.ZIP_STORED,
        "frames",
    ),
}


@pytest.mark.parametrize("case", sorted(CLAIMS))
def test_npz_headers_claiming_terabytes_are_refused_before_allocating(tmp_path, case):
    members, method, named = CLAIMS[case]
    frames = trust.two_frames().tobytes()
    data = {
        name: trust.npy(shape, frames[: held * 12 * 3 * 8] if name == "vertices" else b"")
        for name, (shape, held) in members.items()
    }
    path = trust.npz(tmp_path / "claims.npz", data, method)
    with allocating_at_most(SMALL), pytest.raises(MeshError) as error:
        io.read_frames(str(path))
    message = str(error.value)
    assert message.startswith(f"{path}: ") and named in message and "\n" not in message


def test_an_npy_named_npz_is_not_read_as_an_array(tmp_path):
    path = tmp_path / "bare.npz"
    path.write_bytes(trust.npy((10**12, 12, 3), b""))
    with allocating_at_most(SMALL), pytest.raises(MeshError, match=r"bare\.npz: BadZipFile"):
        io.read_frames(str(path))


def test_npz_faces_claiming_more_than_they_hold_are_refused(tmp_path):
    members = {"vertices": trust.npy((2, 12, 3), trust.two_frames().tobytes())}
    members["faces"] = trust.npy((10**12, 3), b"", "<i8")
    path = trust.npz(tmp_path / "faces.npz", members)
    with allocating_at_most(SMALL), pytest.raises(MeshError, match=r"faces\.npz: 'faces': "):
        io.read_npz_faces(path)


# --------------------------------------------------------------------------- PC2


def test_pc2_claiming_2_31_frames_of_no_points_is_refused_at_once(tmp_path):
    path = trust.pc2(tmp_path / "huge.pc2", 0, 0.0, 1.0, 2**31 - 1, b"")
    assert path.stat().st_size == 32
    with allocating_at_most(SMALL), pytest.raises(MeshError) as error:
        io.read_frames(str(path))
    assert str(error.value) == (
        f"{path}: the PC2 header claims 2147483647 frames of 0 points (both must be at least 1)"
    )


@pytest.mark.parametrize(
    "start, rate, words",
    [
        (float("inf"), 1.0, "startFrame inf and sampleRate 1.0 must be finite"),
        (0.0, float("nan"), "startFrame 0.0 and sampleRate nan must be finite"),
        (3e9, 1.0, "give frame numbers beyond ±2147483647"),
    ],
)
def test_pc2_start_and_rate_that_give_no_frame_numbers_are_named(tmp_path, start, rate, words):
    data = trust.two_frames().astype("<f4").tobytes()
    path = trust.pc2(tmp_path / "anim.pc2", 12, start, rate, 2, data)
    with pytest.raises(MeshError, match=r"anim\.pc2: PC2 ") as error:
        io.read_frames(str(path))
    assert words in str(error.value)


def test_pc2_frames_still_numbered_from_start_and_rate(tmp_path):
    stack = trust.two_frames().astype("<f4")
    path = trust.pc2(tmp_path / "anim.pc2", 12, 10.0, 2.5, 2, stack.tobytes())
    frames = io.read_frames(str(path), lazy=False)
    assert frames.numbers == [10, 12]  # round(12.5) = 12: half to even, as Python rounds
    assert np.array_equal(frames[12], stack[1].astype(np.float64))


# --------------------------------------------------------------------------- GLB

GLB_LIES = {
    "byteOffset 10^15": ({"byteOffset": 10**15}, {}, r"bufferView 0 \(byteOffset 10{15}, "),
    "byteLength 10^12": ({"byteLength": 10**12}, {}, r"bufferView 0 \(byteOffset 0, byteLength"),
    "count 10^12": ({}, {"count": 10**12}, r"accessor 0: 1000000000000 elements need"),
    "accessor byteOffset": ({}, {"byteOffset": 32}, r"accessor 0: 3 elements need 68 bytes"),
    "byteOffset -1": ({"byteOffset": -1}, {}, r"bufferView 0: byteOffset is -1, not a non-neg"),
    "componentType": ({}, {"componentType": 1}, r"accessor 0: componentType 1 is not"),
}


@pytest.mark.parametrize("case", sorted(GLB_LIES))
def test_glb_views_and_accessors_past_their_data_are_named(tmp_path, case):
    view, accessor, pattern = GLB_LIES[case]
    path = trust.triangle_glb(tmp_path / "lies.glb", view=view, accessor=accessor)
    for read in (io.read_mesh, io.read_frames):  # trimesh's reader, then ebdt's own
        with allocating_at_most(SMALL), pytest.raises(MeshError) as error:
            read(str(path))
        assert str(error.value).startswith(f"{path}: ")
        assert re.search(pattern, str(error.value)), str(error.value)


def test_the_truthful_triangle_glb_reads(tmp_path):
    path = trust.triangle_glb(tmp_path / "true.glb")
    triangle = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    assert np.array_equal(io.read_mesh(path).vertices, triangle)
    frames = io.read_frames(str(path), lazy=False)
    assert frames.numbers == [0] and np.array_equal(frames[0], 2 * triangle)


def test_glb_buffer_longer_than_its_chunk_and_deep_json_are_named(tmp_path):
    path = trust.triangle_glb(tmp_path / "short.glb")
    data = bytearray(path.read_bytes())
    path.write_bytes(bytes(data[:-8]))  # the BIN chunk's end cut: the header now lies
    with pytest.raises(MeshError, match=r"short\.glb: the GLB header claims \d+ bytes"):
        io.read_mesh(path)
    nested = trust.nested_glb(tmp_path / "nested.glb")
    with pytest.raises(MeshError, match=r"nested\.glb: its glTF JSON is not valid \(nested"):
        io.read_frames(str(nested))


def test_glb_fractional_frame_numbers_are_named(tmp_path):
    path = io.write_glb(tmp_path / "anim.glb", trust.two_frames(), trust.icosahedron()[1])
    import pygltflib

    gltf = pygltflib.GLTF2.load_binary(str(path))
    gltf.meshes[0].extras["frames"] = [0.5, 1]
    gltf.save_binary(str(path))
    with pytest.raises(MeshError, match=r"anim\.glb: mesh extras\.frames: index 0 is 0\.5"):
        io.read_frames(str(path))


def test_glb_target_with_a_huge_byte_offset_is_one_named_line(inputs):
    path = trust.triangle_glb(inputs / "offset.glb", view={"byteOffset": 10**15})
    status, err, _ = transfer(path, "--target")
    line = error_line(err)
    assert status == 1 and str(path) in line and "runs past the end of buffer 0" in line


def test_a_gltf_buffer_on_a_device_file_is_refused_unread(tmp_path):
    path = trust.triangle_glb(tmp_path / "zero.gltf", buffer={"uri": "/dev/zero"})
    with allocating_at_most(SMALL), pytest.raises(MeshError) as error:
        io.read_mesh(path)
    assert str(error.value) == f"{path}: buffer 0 claims byteLength 84, but holds 0 bytes"


# --------------------------------------------------------------------------- markers


def test_binary_markers_file_is_named_with_its_line(tmp_path):
    path = tmp_path / "markers.txt"
    path.write_bytes(b"0 0\n1 1\n" + bytes(range(128, 256)))
    with pytest.raises(MarkerError) as error:
        read_markers(path)
    assert str(error.value) == f"{path}:3: not a text file (byte 0x80 at offset 8 is not UTF-8)"


def test_deeply_nested_json_markers_are_one_error(tmp_path):
    path = tmp_path / "markers.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(MarkerError, match=r"markers\.json:1: not valid YAML/JSON \(.*nesting"):
        read_markers(path)


def test_a_marker_file_larger_than_any_is_refused_unread(tmp_path):
    path = trust.sparse_file(tmp_path / "markers.txt", 2**30)
    with allocating_at_most(SMALL), pytest.raises(MarkerError, match=r"markers\.txt: 1073741824"):
        read_markers(path)


# --------------------------------------------------------------------------- coordinates


def far_obj(path: Path, vertex: int, value: float) -> Path:
    """The companion target with one coordinate of ``vertex`` set to ``value``."""
    V, F = trust.icosahedron()
    V = V.copy()
    V[vertex, 1] = value
    return trust.write_obj(path, V, F)


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".off"])
def test_a_target_near_1e300_is_named_before_any_overflow(tmp_path, suffix):
    V, F = trust.icosahedron()
    V = V.copy()
    V[5, 1] = 1e300
    path = tmp_path / f"far{suffix}"
    if suffix == ".obj":
        trust.write_obj(path, V, F)
    elif suffix == ".ply":
        io.write_ply(path, V, F)
    else:
        lines = ["OFF", f"{len(V)} {len(F)} 0"] + [f"{x!r} {y!r} {z!r}" for x, y, z in V.tolist()]
        path.write_text("\n".join(lines + [f"3 {a} {b} {c}" for a, b, c in F.tolist()]) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy overflow warning fails the test
        with pytest.raises(MeshError) as error:
            io.read_mesh(path)
    assert str(error.value).startswith(f"{path}: vertex 5 is [")
    assert "too large for the computation" in str(error.value)


def test_a_1e300_target_through_transfer_is_one_line_without_warnings(inputs):
    path = far_obj(inputs / "far.obj", 5, 1e300)
    status, err, caught = transfer(path, "--target")
    line = error_line(err)
    assert status == 1 and str(path) in line and "vertex 5 is" in line
    assert "too large for the computation" in line
    assert [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)] == []


def test_source_frames_near_1e300_are_named(tmp_path):
    stack = trust.two_frames()
    stack[1, 7, 0] = -1e300
    path = tmp_path / "far.npz"
    np.savez(path, vertices=stack)
    frames = io.read_frames(str(path))
    with pytest.raises(MeshError, match=r"far\.npz \(frame index 1\): vertex 7 is \[-1e\+300"):
        frames[1]


def test_coordinates_just_under_the_limit_transfer_without_warnings(inputs):
    V, F = trust.icosahedron()
    V = V * [1.5, 1, 1]
    target = trust.write_obj(inputs / "large.obj", V * (0.9 * MAX_COORDINATE / np.abs(V).max()), F)
    status, err, caught = transfer(target, "--target")
    assert status == 0, err
    assert [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)] == []
    result = io.read_frames(str(inputs.parent / "out" / "frame_*.obj"), lazy=False)
    assert all(np.isfinite(result[n]).all() for n in result.numbers)


# --------------------------------------------------------------------------- the bench


def test_bench_measures_the_pc2_claim_in_a_fresh_process():
    case = next(c for c in trust.CASES if c.name.startswith("pc2 claims 2^31-1 frames of 0"))
    ballast = np.ones(256 * 2**20 // 8)  # a big parent: the child's peak must not count it
    # the time limit is loose here: the suite shares its cores (bench/trust.py's is 2 s)
    outcome, verdict, line = trust.run_case(case, limit_mb=200, limit_s=20)
    del ballast
    assert verdict == "held", (verdict, outcome)
    assert outcome.status == 2 and "2147483647 frames of 0 points" in line
    assert 10 < outcome.peak_mb < 200  # a real interpreter's resident memory was measured
    assert 0 < outcome.cpu_seconds <= outcome.seconds * 2  # a child's own CPU time (<= 2 cores)
