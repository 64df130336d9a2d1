"""The ``ebdt`` command line: exit statuses, listings, invalidation across processes."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from ebdt_runner_helpers import run_ebdt, toy_environment

from ebdt.runner import run
from ebdt.runner.cache import Cache

CHAIN = """
nodes:
  seq:
    node: toy.sequence
    params: {count: 5}
  offset:
    node: toy.constant
  add:
    node: toy.add
    inputs: {x: seq, offset: offset}
  total:
    node: toy.sum
    inputs: {values: add}
outputs:
  total: total
"""


def summary_of(path: Path) -> dict[str, tuple[int, int]]:
    nodes = json.loads(path.read_text())["nodes"]
    return {name: (v["computed"], v["cached"]) for name, v in nodes.items()}


def test_exit_statuses_and_no_tracebacks(write_graph, tmp_path):
    good = write_graph("g.yaml", CHAIN)
    bad = write_graph("bad.yaml", CHAIN.replace("toy.constant", "toy.konstant"))
    result = run_ebdt("validate", bad, cwd=tmp_path)
    assert result.returncode == 2
    assert result.stderr.startswith(f"{bad}:6: unknown node 'toy.konstant'")
    assert "Traceback" not in result.stderr
    result = run_ebdt(
        "run", good, "--set", "add.params.fail_at=2", "-q", "--backend", "sequential", cwd=tmp_path
    )
    assert result.returncode == 1
    assert "error: node add (toy.add) failed at frame 2" in result.stderr
    assert "Traceback" not in result.stderr
    result = run_ebdt("run", good, "--jobs", "0", cwd=tmp_path)
    assert result.returncode == 2 and "positive integer" in result.stderr
    result = run_ebdt("run", good, "--frames", "5:1", cwd=tmp_path)
    assert result.returncode == 2 and result.stderr.startswith("--frames 5:1: frames:")
    result = run_ebdt(cwd=tmp_path)
    assert result.returncode == 2
    result = run_ebdt("run", good, "-q", "--backend", "sequential", cwd=tmp_path)
    assert result.returncode == 0 and result.stdout == "total: 20.0\n"
    assert result.stderr == ""


def test_editing_an_imported_helper_invalidates_its_users(write_graph, tmp_path):
    plug = tmp_path / "plugins" / "toyplug"
    plug.mkdir(parents=True)
    (plug / "__init__.py").write_text("")
    (plug / "helper.py").write_text("def factor():\n    return 2.0\n")
    (plug / "scaling.py").write_text(
        textwrap.dedent(
            """
            from ebdt_toy_nodes import Number

            from ebdt.runner.node import node
            from ebdt.runner.types import Frame
            from toyplug import helper


            @node("plug.double")
            def double(x: Frame[Number]) -> Number:
                return helper.factor() * x
            """
        )
    )
    (plug / "plain.py").write_text(
        "from ebdt_toy_nodes import Number\nfrom ebdt.runner.node import node\n\n\n"
        "@node('plug.plain')\ndef plain() -> Number:\n    return 1.0\n"
    )
    graph = write_graph(
        "g.yaml",
        """
        nodes:
          seq: {node: toy.sequence, params: {count: 6}}
          double: {node: plug.double, inputs: {x: seq}}
          total: {node: toy.sum, inputs: {values: double}}
          plain: {node: plug.plain}
        outputs: {total: total}
        """,
    )
    env = toy_environment(tmp_path / "plugins", plugins="ebdt_toy_nodes,toyplug")
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    summary = tmp_path / "summary.json"
    args = ("run", graph, "--summary-json", summary, "--backend", "sequential", "--explain")

    first = run_ebdt(*args, cwd=tmp_path, env=env)
    assert first.returncode == 0, first.stderr
    assert first.stdout == "total: 42.0\n"

    (plug / "helper.py").write_text("def factor():\n    return 3.0\n")
    second = run_ebdt(*args, cwd=tmp_path, env=env)
    assert second.returncode == 0, second.stderr
    assert second.stdout == "total: 63.0\n"
    assert summary_of(summary) == {
        "seq": (0, 1),
        "double": (6, 0),
        "total": (1, 0),
        "plain": (0, 1),
    }
    assert "code of toyplug.helper.factor changed" in second.stderr

    # A change that leaves the results alike: the node reruns, its consumers do not.
    (plug / "helper.py").write_text("def factor():\n    return 6.0 / 2\n")
    third = run_ebdt(*args, cwd=tmp_path, env=env)
    assert third.returncode == 0, third.stderr
    assert summary_of(summary)["double"] == (6, 0)
    assert summary_of(summary)["total"] == (0, 1)


def start(command: list[str], cwd: Path) -> subprocess.Popen:
    """Start an ebdt command with the toy nodes, its output captured as text."""
    return subprocess.Popen(
        command,
        cwd=cwd,
        env=toy_environment(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_two_runs_sharing_a_cache_folder(write_graph, tmp_path):
    graph = write_graph("g.yaml", CHAIN)
    command = [sys.executable, "-m", "ebdt.runner.cli", "run", str(graph), "-q", "-j", "2"]
    processes = [start(command, tmp_path) for _ in range(2)]
    outputs = [p.communicate(timeout=120) for p in processes]
    assert [p.returncode for p in processes] == [0, 0], outputs
    assert [o for o, _ in outputs] == ["total: 20.0\n"] * 2
    assert not list((tmp_path / ".ebdt-cache").glob("*/*.tmp"))
    again = run_ebdt("run", graph, "--summary-json", "s.json", "-q", cwd=tmp_path)
    assert again.returncode == 0
    assert all(computed == 0 for computed, _ in summary_of(tmp_path / "s.json").values())


@pytest.mark.parametrize("backend, jobs", [("sequential", "1"), ("fork", "2")])
def test_interrupt_keeps_finished_frames_and_no_partial_files(write_graph, tmp_path, backend, jobs):
    graph = write_graph(
        "g.yaml",
        """
        nodes:
          seq: {node: toy.sequence, params: {count: 20}}
          slow: {node: toy.slow, params: {seconds: 0.1}, inputs: {x: seq}}
        """,
    )
    command = [
        sys.executable,
        "-m",
        "ebdt.runner.cli",
        "run",
        str(graph),
        "-q",
        "--backend",
        backend,
        "--jobs",
        jobs,
    ]
    process = start(command, tmp_path)
    cache = Cache(tmp_path / ".ebdt-cache")
    deadline = time.time() + 60
    while time.time() < deadline:
        if sum(e.node == "toy.slow" and e.kind == "result" for e in cache.entries()) >= 3:
            break
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not list(cache.folder.glob("*/*.tmp"))
    for entry in cache.entries():
        cache.load(entry.key)  # every entry left is complete and verified
    resumed = run(graph, cache=cache.folder, backend="sequential").summary["slow"]
    assert resumed.cached >= 3 and resumed.computed + resumed.cached == 20


def test_nodes_lists_ports_params_defaults_and_docs(cli):
    status, out, _ = cli("nodes", "toy")
    assert status == 0
    assert "toy.add  (v1, per-frame)" in out
    assert "x: Frames[Number]  (one frame per call)" in out
    assert "fail_at: int or null = default None  -- raise at this frame" in out
    assert "toy.options  (v1, whole)" in out
    assert "needed: int = required  -- a required parameter" in out
    assert "toy.write  (v1, whole, sink)" in out
    status, out, _ = cli("nodes", "toy.setup_scale")
    assert status == 0 and "setup" in out and "log: str" in out and "toy.add" not in out
    status, _, err = cli("nodes", "toy.ad")
    assert status == 2 and "did you mean 'toy.add'" in err


def test_show_prints_the_dag_and_draws_it(write_graph, cli, tmp_path):
    graph = write_graph("g.yaml", CHAIN)
    status, out, err = cli(
        "show", graph, "--png", tmp_path / "dag.png", "--set", "offset.params.value=4"
    )
    assert status == 0, err
    assert "add  [toy.add, per-frame]" in out
    assert "x <- seq.out  (Frames[Number])" in out
    assert "value = 4.0" in out
    assert (tmp_path / "dag.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_demo_end_to_end(tmp_path):
    """The one end-to-end run of real nodes: `ebdt demo`, twice."""
    env = toy_environment(plugins="")
    args = ("demo", "--out", "results", "-q", "--backend", "sequential")
    first = run_ebdt(*args, cwd=tmp_path, env=env)
    assert first.returncode == 0, first.stderr
    assert "demo results in" in first.stdout
    written = [p for p in (tmp_path / "results").rglob("*") if p.is_file()]
    assert written, first.stdout
    second = run(
        "demo", cache=tmp_path / ".ebdt-cache", out=tmp_path / "results", backend="sequential"
    )
    recomputed = {n: s.why for n, s in second.summary.items() if s.computed}
    assert not recomputed, recomputed
