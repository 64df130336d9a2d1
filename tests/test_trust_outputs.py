"""Nothing ebdt writes lands on an input, on a file ebdt did not write, or stays behind.

Every test builds its own files (small meshes from ``ebdt.nodes.synthetic``), runs the
real command line (``ebdt run`` / ``ebdt transfer``, in-process or in a fresh process) and
checks the bytes on disk afterwards: the inputs as they were written here, the outputs
read back with plain text parsing.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
from test_cli_transfer import cli as cli_with_output

from ebdt.nodes import io, synthetic
from ebdt.runner import write_gate

# A graph of real nodes: read a mesh (the source's reference), write it into ${OUT}.
COPY_GRAPH = """
nodes:
  load: {node: io.load_mesh, params: {path: "%s"}}
  save: {node: io.write_mesh, params: {path: "${OUT}/copy.obj"}, inputs: {mesh: load}}
"""


def cli(*args: str | Path, cwd: Path) -> tuple[int, str]:
    """``ebdt ARGS`` in-process: (exit status, stderr)."""
    status, _, err = cli_with_output(*args, cwd=cwd)
    return status, err


def vertex_lines(path: Path) -> int:
    """How many ``v`` lines an OBJ file has (read as text, not by ebdt)."""
    return sum(1 for line in path.read_text().splitlines() if line.startswith("v "))


@pytest.fixture(scope="module")
def creature() -> synthetic.Creature:
    return synthetic.creature(frames=3, resolution=1)


@pytest.fixture
def shot(tmp_path, creature) -> dict[str, Any]:
    """A shot folder: ``shot/source/`` (reference + 3 frames), ``shot/target.obj`` and a
    graph ``shot/copy.yaml`` that copies ``source/rest.obj`` into ``${OUT}/copy.obj``."""
    folder = tmp_path / "shot"
    io.write_mesh(folder / "source" / "rest.obj", creature.source_ref)
    io.write_mesh(folder / "target.obj", creature.target)
    for n in creature.source:
        io.write_obj(
            folder / "source" / f"frame_{n:03d}.obj", creature.source[n], creature.source_ref.faces
        )
    (folder / "copy.yaml").write_text(textwrap.dedent(COPY_GRAPH % (folder / "source/rest.obj")))
    assert len(creature.source_ref.vertices) == len(creature.target.vertices)
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    return {
        "root": tmp_path,
        "shot": folder,
        "source": folder / "source",
        "rest": folder / "source" / "rest.obj",
        "target": folder / "target.obj",
        "graph": folder / "copy.yaml",
        "count": len(creature.target.vertices),
        "bytes": {p: p.read_bytes() for p in files},
    }


def transfer(shot: dict, out: Path, *more: str) -> list[str]:
    return [
        "transfer",
        "--source-ref", str(shot["rest"]),
        "--source", str(shot["source"] / "frame_*.obj"),
        "--target", str(shot["target"]),
        "--out", str(out),
        "--backend", "sequential",
        "-q",
        *more,
    ]  # fmt: skip


def inputs_unchanged(shot: dict) -> bool:
    return all(path.read_bytes() == content for path, content in shot["bytes"].items())


def one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in text, text
    return lines[0]


def command(shot: dict, name: str, out: Path, cache: Path) -> list[str]:
    """``ebdt transfer`` of the shot, or ``ebdt run`` of its copy graph."""
    if name == "transfer":
        return transfer(shot, out, "--cache", str(cache))
    return ["run", str(shot["graph"]), "--out", str(out), "--cache", str(cache), "-q"]


@pytest.mark.parametrize("name", ["transfer", "run"])
@pytest.mark.parametrize("option", ["--summary-json", "--report"])
def test_a_summary_or_report_onto_an_input_is_refused_before_work(shot, tmp_path, name, option):
    """``--summary-json`` onto an input file, ``--report`` into an input's folder."""
    out, cache = tmp_path / "out", tmp_path / "cache"
    victim = {"--summary-json": shot["rest"], "--report": shot["source"]}[option]
    status, err = cli(*command(shot, name, out, cache), option, victim, cwd=tmp_path)
    assert status == 2, err
    line = one_line(err)
    assert option in line and str(victim) in line
    assert inputs_unchanged(shot)
    assert sorted(p.name for p in shot["source"].iterdir()) == sorted(
        p.name for p in shot["bytes"] if p.parent == shot["source"]
    )
    assert not out.exists() and not cache.exists()  # refused before any work


def test_summary_json_through_a_link_onto_an_input_is_refused(shot, tmp_path):
    link = tmp_path / "summary.json"
    link.symlink_to(shot["rest"])
    args = transfer(shot, tmp_path / "out", "--cache", str(tmp_path / "c"), "--summary-json", link)
    status, err = cli(*args, cwd=tmp_path)
    assert status == 2 and str(shot["rest"]) in one_line(err)
    assert inputs_unchanged(shot)


def test_a_foreign_file_in_out_is_never_replaced_unless_overwrite(shot, tmp_path):
    out, cache = tmp_path / "out", tmp_path / "cache"
    out.mkdir()
    mine = out / "frame_002.obj"
    mine.write_text("mine")
    mine.chmod(stat.S_IRUSR)  # read-only, as the user left it
    status, err = cli(*transfer(shot, out, "--cache", str(cache)), cwd=tmp_path)
    assert status == 2, err
    line = one_line(err)
    assert str(mine) in line and "--overwrite" in line
    assert mine.read_text() == "mine"
    assert sorted(p.name for p in out.iterdir()) == ["frame_002.obj"]  # nothing written
    assert not cache.exists()  # refused before any work: the sink says it writes frame_*.obj
    other = out / "notes.obj"  # a name the frames sink never writes is no obstacle
    other.write_text("notes")
    status, err = cli(*transfer(shot, out, "--cache", str(cache), "--overwrite"), cwd=tmp_path)
    assert status == 0, err
    for n in range(3):
        assert vertex_lines(out / f"frame_{n:03d}.obj") == shot["count"]
    assert other.read_text() == "notes"
    # now ebdt's own file (listed in its manifest): a rerun replaces it without asking
    status, err = cli(*transfer(shot, out, "--cache", str(cache)), cwd=tmp_path)
    assert status == 0, err


def test_a_foreign_file_named_by_the_graph_is_refused_before_work(shot, tmp_path):
    out, cache = tmp_path / "out", tmp_path / "cache"
    out.mkdir()
    (out / "copy.obj").write_text("mine")
    args = ["run", str(shot["graph"]), "--out", str(out), "--cache", str(cache), "-q"]
    status, err = cli(*args, cwd=tmp_path)
    assert status == 2 and str(out / "copy.obj") in one_line(err)
    assert (out / "copy.obj").read_text() == "mine" and not cache.exists()
    status, err = cli(*args, "--overwrite", cwd=tmp_path)
    assert status == 0, err
    assert vertex_lines(out / "copy.obj") == shot["count"]


def test_out_may_lie_in_a_folder_that_holds_inputs(shot):
    """Issue 18 item 7: ``source/out`` beside ``source/rest.obj`` is fine."""
    out = shot["source"] / "out"
    args = ["run", str(shot["graph"]), "--out", str(out), "--no-cache", "-q"]
    status, err = cli(*args, cwd=shot["root"])
    assert status == 0, err
    assert vertex_lines(out / "copy.obj") == shot["count"]
    status, err = cli(*transfer(shot, out / "frames", "--no-cache"), cwd=shot["root"])
    assert status == 0, err
    assert vertex_lines(out / "frames" / "frame_001.obj") == shot["count"]
    assert inputs_unchanged(shot)


def test_out_that_is_holds_or_writes_onto_an_input_is_refused(shot, tmp_path):
    link = tmp_path / "link"
    link.symlink_to(shot["source"])  # the input's folder, under another name
    links_out = tmp_path / "o"
    links_out.mkdir()
    (links_out / "copy.obj").symlink_to(shot["rest"])  # the file it writes is an input
    for out, why in (
        (shot["source"], "is the folder of"),
        (link, "is the folder of"),
        (shot["shot"], "contains"),
        (links_out, "an input file"),
    ):
        args = ["run", str(shot["graph"]), "--out", str(out), "--no-cache", "-q"]
        status, err = cli(*args, cwd=tmp_path)
        assert status == 2, (out, err)
        line = one_line(err)
        assert why in line and str(shot["rest"]) in line, line
    assert inputs_unchanged(shot)
    assert not (shot["source"] / "copy.obj").exists()


KILLED_COPY = """
import os, signal, sys
from ebdt.runner import store

def killed(self, key, destination):  # SIGKILL halfway through the copy-out
    destination.write(b"half a file")
    destination.flush()
    os.kill(os.getpid(), signal.SIGKILL)

store.Cache.read_file = killed
from ebdt.runner.cli import main
main(sys.argv[1:])
"""


def test_temporaries_of_a_killed_copy_out_are_removed_on_the_next_run(shot, tmp_path):
    out, cache = tmp_path / "out", tmp_path / "cache"
    args = ["run", str(shot["graph"]), "--out", str(out), "--cache", str(cache), "-q"]
    killed = subprocess.run(
        [sys.executable, "-c", KILLED_COPY, *args], cwd=tmp_path, capture_output=True, timeout=300
    )
    assert killed.returncode == -9, killed.stderr
    left = [p.name for p in out.iterdir()]
    assert len(left) == 1 and left[0].startswith(".copy.obj-") and left[0].endswith(".tmp")
    # files that are not ebdt's temporaries, or are those of a process still running
    others = [".mine-12345678.tmp", "notes.tmp", f".copy.obj-{os.getppid()}-abcdefgh.tmp"]
    for name in others:
        (out / name).write_text("keep")
    status, err = cli(*args, cwd=tmp_path)
    assert status == 0, err
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([".ebdt-outputs.json", "copy.obj", *others])
    assert vertex_lines(out / "copy.obj") == shot["count"]
    assert all((out / name).read_text() == "keep" for name in others)


def test_a_cache_folder_that_holds_an_input_is_refused_before_work(shot, tmp_path):
    """``--cache`` goes through the same gate: it may not be nor contain an input's folder,
    even when it carries a cache marker (an input copied into a cache folder)."""
    out = tmp_path / "out"
    status, err = cli(*transfer(shot, out, "--cache", str(shot["source"])), cwd=tmp_path)
    assert status == 2 and "--cache" in one_line(err) and "is the folder of the input" in err
    marked = shot["shot"]  # holds the inputs; marked as a cache by hand
    (marked / "ebdt-cache.json").write_text('{"format": "ebdt-cache"}')
    status, err = cli(*transfer(shot, out, "--cache", str(marked)), cwd=tmp_path)
    assert status == 2 and "--cache" in one_line(err) and "input file" in err
    assert inputs_unchanged(shot) and not out.exists()
    assert sorted(p.name for p in shot["source"].iterdir()) == sorted(
        p.name for p in shot["bytes"] if p.parent == shot["source"]
    )


def test_outputs_get_the_users_umask(shot, tmp_path):
    """Frames, the manifest and the summary are readable as the umask says (mkstemp alone
    made them 0600)."""
    out, cache = tmp_path / "out", tmp_path / "cache"
    summary = tmp_path / "summary.json"
    old = os.umask(0o022)
    try:
        args = transfer(shot, out, "--cache", str(cache), "--summary-json", str(summary))
        status, err = cli(*args, cwd=tmp_path)
    finally:
        os.umask(old)
    assert status == 0, err
    written = [*out.glob("frame_*.obj"), out / ".ebdt-outputs.json", summary]
    assert len(written) == 5
    for path in written:  # the umask the module saw at import is this session's: 0o022
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~write_gate._UMASK, path
