"""Bad input never costs a traceback, a half-written output, or a wrongly trusted entry.

Random corruptions (hypothesis) of every kind of input `ebdt transfer` reads (OBJ, PLY,
marker, PC2 and NPZ files, a YAML graph) and of cache entries. Every case must end with
exit 0 and valid output, or with exit 1 or 2 and an error message, without a traceback;
a failed run leaves the output folder as it was; a damaged cache entry is recomputed, so
results stay those of a clean run, and nothing is unpickled.
"""

from __future__ import annotations

import contextlib
import io as text_io
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from ebdt.nodes import io  # noqa: E402
from ebdt.nodes.types import Mesh  # noqa: E402
from ebdt.runner.cli import main  # noqa: E402

FRAMES = 3
SETTINGS = settings(
    max_examples=int(os.environ.get("EBDT_FUZZ_EXAMPLES", "25")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=False,
)


def sphere(subdivisions: int = 2) -> Mesh:
    """An icosphere: a small closed triangle mesh."""
    import trimesh

    shape = trimesh.creation.icosphere(subdivisions=subdivisions)
    return Mesh(np.asarray(shape.vertices, float), np.asarray(shape.faces, np.int64))


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """Good inputs: a sphere, three deformed frames, a stretched target, markers."""
    folder = tmp_path_factory.mktemp("clean")
    source = sphere()
    V = source.vertices
    io.write_obj(folder / "source.obj", V, source.faces)
    frames = {n: V * [1 + 0.1 * n, 1, 1 - 0.05 * n] for n in range(FRAMES)}
    for n, frame in frames.items():
        io.write_obj(folder / "frames" / f"frame_{n:03d}.obj", frame, source.faces)
    io.write_ply(folder / "target.ply", V * [1.5, 1, 1], source.faces)
    io.write_pc2(folder / "frames.pc2", np.stack([frames[n] for n in range(FRAMES)]))
    np.savez(folder / "frames.npz", vertices=np.stack([frames[n] for n in range(FRAMES)]))
    (folder / "markers.txt").write_text("".join(f"{v} {v}\n" for v in range(0, len(V), 20)))
    return folder


def cli(*args: str, cwd: Path) -> tuple[int, str, str]:
    out, err = text_io.StringIO(), text_io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), contextlib.chdir(cwd):
        try:
            main([str(a) for a in args])
            status = 0
        except SystemExit as exit:
            status = exit.code if isinstance(exit.code, int) else 1
    return status, out.getvalue(), err.getvalue()


def run_quietly(*args: str | Path, out: Path, cache: Path, cwd: Path) -> tuple[int, str, str]:
    """``ebdt ARGS --out OUT --cache CACHE -q --backend sequential`` in-process."""
    options = ["--out", out, "--cache", cache, "-q", "--backend", "sequential"]
    return cli(*args, *options, cwd=cwd)


def corrupt(data: bytes, draw) -> bytes:
    """One random corruption of a file's bytes."""
    kind = draw(st.sampled_from(["truncate", "flip", "insert", "number", "lines", "empty"]))
    if kind == "empty" or not data:
        return b""
    if kind == "truncate":
        return data[: draw(st.integers(0, len(data) - 1))]
    if kind == "flip":
        buffer = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            buffer[draw(st.integers(0, len(buffer) - 1))] = draw(st.integers(0, 255))
        return bytes(buffer)
    if kind == "insert":
        at = draw(st.integers(0, len(data)))
        return data[:at] + draw(st.binary(min_size=1, max_size=40)) + data[at:]
    lines = data.split(b"\n")
    index = draw(st.integers(0, len(lines) - 1))
    if kind == "number":
        words = lines[index].split(b" ")
        word = draw(st.integers(0, len(words) - 1))
        words[word] = draw(st.sampled_from([b"nan", b"inf", b"-1", b"1e308", b"999999", b"x"]))
        lines[index] = b" ".join(words)
    else:
        action = draw(st.sampled_from(["drop", "duplicate"]))
        lines[index : index + 1] = [] if action == "drop" else [lines[index]] * 2
    return b"\n".join(lines)


def check_outcome(status: int, err: str, out: Path, before: dict[str, bytes]) -> None:
    assert status in (0, 1, 2), err
    assert "Traceback" not in err, err
    if status == 0:
        for frame in sorted(out.glob("frame_*.obj")):
            assert np.isfinite(io.read_obj_vertices(frame)).all()
        return
    assert err.strip(), "an error must say what went wrong"
    after = {p.name: p.read_bytes() for p in out.iterdir()} if out.is_dir() else {}
    assert after == before, "a failed run changed the output folder"


def snapshot(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in out.iterdir()} if out.is_dir() else {}


INPUTS = {
    "source.obj": ["--source-ref", "{d}/source.obj"],
    "frames/frame_001.obj": ["--source", "{d}/frames/frame_*.obj"],
    "target.ply": ["--target", "{d}/target.ply"],
    "frames.pc2": ["--source", "{d}/frames.pc2"],
    "frames.npz": ["--source", "{d}/frames.npz"],
    "markers.txt": ["--markers", "{d}/markers.txt"],
}


def transfer_args(folder: Path, corrupted: str) -> list[str]:
    options = {
        "--source-ref": f"{folder}/source.obj",
        "--source": f"{folder}/frames/frame_*.obj",
        "--target": f"{folder}/target.ply",
    }
    flag, value = INPUTS[corrupted]
    options[flag] = value.format(d=folder)
    return [arg for pair in options.items() for arg in pair]


@SETTINGS
@given(data=st.data(), name=st.sampled_from(sorted(INPUTS)))
def test_corrupted_inputs(clean, tmp_path_factory, data, name):
    folder = tmp_path_factory.mktemp("case")
    shutil.copytree(clean, folder, dirs_exist_ok=True)
    path = folder / name
    path.write_bytes(corrupt(path.read_bytes(), data.draw))
    out = tmp_path_factory.mktemp("out")  # beside the inputs' folder, never in it
    (out / "earlier.txt").write_text("a result of an earlier run")
    before = snapshot(out)
    args = transfer_args(folder, name)
    status, _, err = run_quietly("transfer", *args, out=out, cache=folder / "c", cwd=folder)
    check_outcome(status, err, out, before)


GRAPH = """\
include: dt.yaml
nodes:
  load_source_ref: {node: io.load_mesh, params: {path: source.obj}}
  load_source: {node: io.load_frames, params: {pattern: "frames/frame_*.obj"}}
  load_target: {node: io.load_mesh, params: {path: target.ply}}
  write: {params: {folder: "${OUT}/frames"}}
"""


@SETTINGS
@given(data=st.data())
def test_corrupted_graph_files(clean, tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("graph")
    shutil.copytree(clean, folder, dirs_exist_ok=True)
    (folder / "g.yaml").write_bytes(corrupt(GRAPH.encode(), data.draw))
    out = tmp_path_factory.mktemp("out") / "results"
    status, _, err = run_quietly("run", "g.yaml", out=out, cache=out.parent / "c", cwd=folder)
    check_outcome(status, err, out, {})


@pytest.fixture(scope="module")
def reference_run(clean, tmp_path_factory):
    """A clean run's frames and its cache, to damage."""
    folder = tmp_path_factory.mktemp("reference")
    args = transfer_args(clean, "source.obj")
    status, _, err = run_quietly(
        "transfer", *args, out=folder / "out", cache=folder / "c", cwd=folder
    )
    assert status == 0, err
    frames = {p.name: p.read_bytes() for p in (folder / "out").glob("frame_*.obj")}
    return args, folder / "c", frames


UNPICKLED: list[object] = []
sys.addaudithook(
    lambda event, args: UNPICKLED.append(args) if event == "pickle.find_class" else None
)


@SETTINGS
@given(data=st.data())
def test_damaged_cache_entries_are_never_trusted(reference_run, tmp_path_factory, data):
    args, cache, expected = reference_run
    folder = tmp_path_factory.mktemp("damaged")
    copy = folder / "c"
    shutil.copytree(cache, copy)
    entries = sorted(copy.glob("*/*.entry"))
    for _ in range(data.draw(st.integers(1, 4))):
        victim = data.draw(st.sampled_from(entries))
        how = data.draw(st.sampled_from(["corrupt", "swap", "pickle"]))
        if how == "corrupt":
            victim.write_bytes(corrupt(victim.read_bytes(), data.draw))
        elif how == "swap":
            other = data.draw(st.sampled_from(entries))
            a, b = victim.read_bytes(), other.read_bytes()
            victim.write_bytes(b)
            other.write_bytes(a)
        else:  # a payload that would run code if it were unpickled, under a valid header
            import pickle

            header, _, _ = victim.read_bytes().partition(b"\n")
            victim.write_bytes(header + b"\n" + pickle.dumps(print))
    UNPICKLED.clear()
    status, _, err = run_quietly("transfer", *args, out=folder / "out", cache=copy, cwd=folder)
    assert status == 0 and "Traceback" not in err, err
    assert {p.name: p.read_bytes() for p in (folder / "out").glob("frame_*.obj")} == expected
    assert UNPICKLED == []
