"""Running graphs in-process: memoization, invalidation, failures, backends, streaming."""

from __future__ import annotations

import json
import os
from pathlib import Path

import ebdt_toy_nodes
import numpy as np
import pytest

from ebdt.runner import FrameError, load_graph, run
from ebdt.runner.cache import Cache

CHAIN = """
nodes:
  seq:
    node: toy.sequence
    params: {count: 6}
  offset:
    node: toy.constant
    params: {value: 10}
  other:
    node: toy.constant
    params: {value: 1}
  add:
    node: toy.add
    inputs: {x: seq, offset: offset}
  scale:
    node: toy.setup_scale
    inputs: {x: add, offset: other}
  total:
    node: toy.sum
    inputs: {values: scale}
outputs:
  total: total
  scaled: scale
"""


def computed(result) -> set[str]:
    return {name for name, s in result.summary.items() if s.computed}


def test_values_follow_the_graph(write_graph, tmp_path):
    result = run(write_graph("g.yaml", CHAIN), cache=tmp_path / "c", backend="sequential")
    # scale(f) = 2 * (f + 10) + 1 for f = 1..6
    assert result.outputs["total"] == sum(2 * (f + 10) + 1 for f in range(1, 7))
    assert dict(result.outputs["scaled"]) == {f: 2 * (f + 10) + 1.0 for f in range(1, 7)}
    assert result.value("add")[3] == 13.0


def test_second_identical_run_computes_nothing(write_graph, tmp_path):
    path = write_graph("g.yaml", CHAIN)
    first = run(path, cache=tmp_path / "c", backend="sequential")
    assert computed(first) == set(first.summary)
    second = run(path, cache=tmp_path / "c", backend="sequential")
    assert all(s["computed"] == 0 for s in second.summary_json()["nodes"].values())
    assert second.summary_json()["nodes"]["add"]["cached"] == 6
    assert second.outputs["total"] == first.outputs["total"]
    assert {s.why for s in second.summary.values()} == {"cached"}


def test_one_parameter_recomputes_exactly_its_descendants(write_graph, tmp_path):
    path = write_graph("g.yaml", CHAIN)
    run(path, cache=tmp_path / "c", backend="sequential")
    result = run(
        load_graph(path, ["other.params.value=2"]), cache=tmp_path / "c", backend="sequential"
    )
    assert computed(result) == {"other", "scale", "total"}
    assert result.summary["other"].why == "params changed: value 1.0 -> 2.0"
    assert result.summary["scale"].why == "input offset changed"
    assert result.summary["add"].why == "cached"
    assert result.outputs["total"] == sum(2 * (f + 10) + 2 for f in range(1, 7))


def test_frame_selection_limits_per_frame_nodes(write_graph, tmp_path):
    path = write_graph("g.yaml", "frames: 2:3\n" + CHAIN)
    result = run(path, cache=tmp_path / "c", backend="sequential")
    assert result.value("add").numbers == [2, 3]
    assert result.summary["add"].computed == 2
    wider = run(path, cache=tmp_path / "c", backend="sequential", frames=[1, 2, 3, 4])
    assert (wider.summary["add"].computed, wider.summary["add"].cached) == (2, 2)


def test_whole_consumer_reads_frames_lazily(write_graph, tmp_path):
    ebdt_toy_nodes.EVENTS.clear()
    run(write_graph("g.yaml", CHAIN), cache=tmp_path / "c", backend="sequential")
    # toy.sum saw no frame held in memory, six loaders that read the cache
    assert ebdt_toy_nodes.EVENTS == [("sum", (0, 6))]


def test_corrupted_entry_is_recomputed_not_returned(write_graph, tmp_path):
    path = write_graph("g.yaml", CHAIN)
    first = run(path, cache=tmp_path / "c", backend="sequential")
    cache = Cache(tmp_path / "c")
    victims = [e for e in cache.entries() if e.node == "toy.setup_scale" and e.kind == "value"]
    assert len(victims) == 6
    data = bytearray(victims[0].path.read_bytes())
    data[-5] ^= 0xFF  # flip one payload byte
    victims[0].path.write_bytes(bytes(data))
    victims[1].path.write_bytes(victims[1].path.read_bytes()[:20])  # truncated
    second = run(path, cache=tmp_path / "c", backend="sequential")
    assert second.summary["scale"].computed == 2
    assert second.summary["scale"].cached == 4
    assert dict(second.outputs["scaled"]) == dict(first.outputs["scaled"])


def test_failing_frame_names_node_frame_and_files_then_resumes(write_graph, tmp_path):
    marker = tmp_path / "fail-now"
    marker.write_text("")
    (tmp_path / "in.txt").write_text("10")
    path = write_graph(
        "g.yaml",
        f"""
        nodes:
          seq:
            node: toy.sequence
            params: {{count: 6}}
          offset:
            node: toy.read
            params: {{path: in.txt}}
          add:
            node: toy.add
            params: {{fail_at: 4, fail_marker: {marker}}}
            inputs: {{x: seq, offset: offset}}
        """,
    )
    with pytest.raises(FrameError) as caught:
        run(path, cache=tmp_path / "c", backend="sequential")
    message = str(caught.value)
    assert caught.value.node == "add" and caught.value.frame == 4
    assert "node add (toy.add) failed at frame 4: ValueError: toy failure at frame 4" in message
    assert str(tmp_path / "in.txt") in message
    assert "ebdt_toy_nodes.py" in message  # where it was raised
    assert caught.value.summary["add"].computed == 3  # frames 1-3 finished
    marker.unlink()
    result = run(path, cache=tmp_path / "c", backend="sequential")
    assert (result.summary["add"].computed, result.summary["add"].cached) == (3, 3)


def test_loky_equals_sequential_bit_for_bit(write_graph, tmp_path):
    text = """
    nodes:
      seq:
        node: toy.sequence
        params: {count: 12, scale: 0.37}
      noise:
        node: toy.noise
        params: {size: 40}
        inputs: {x: seq}
    """
    path = write_graph("g.yaml", text)
    sequential = run(path, cache=tmp_path / "a", backend="sequential").value("noise")
    loky = run(path, cache=tmp_path / "b", backend="loky", jobs=2, adaptive=False).value("noise")
    threads = run(path, cache=None, backend="threading", jobs=2).value("noise")
    assert sequential.numbers == loky.numbers == threads.numbers == list(range(1, 13))
    for frame in sequential:
        assert sequential[frame].tobytes() == loky[frame].tobytes()
        assert sequential[frame].tobytes() == threads[frame].tobytes()
        assert sequential[frame].dtype == np.float64


def test_setup_runs_once_per_process(write_graph, tmp_path):
    log = tmp_path / "pids.txt"
    text = f"""
    nodes:
      seq:
        node: toy.sequence
        params: {{count: 24}}
      other:
        node: toy.constant
      scale:
        node: toy.setup_scale
        params: {{log: {log}}}
        inputs: {{x: seq, offset: other}}
    """
    result = run(
        write_graph("g.yaml", text), cache=tmp_path / "c", backend="loky", jobs=2, adaptive=False
    )
    assert result.summary["scale"].computed == 24
    pids = log.read_text().split()
    assert 1 <= len(pids) <= 2
    assert len(pids) == len(set(pids))  # never twice in the same process
    assert str(os.getpid()) not in pids  # ran in the workers


def test_input_file_bytes_enter_the_key(write_graph, tmp_path):
    data = tmp_path / "in.txt"
    data.write_text("1")
    for index in range(3):
        (tmp_path / f"part{index}.txt").write_text(str(index))
    path = write_graph(
        "g.yaml",
        """
        nodes:
          one: {node: toy.read, params: {path: in.txt}}
          all: {node: toy.read_all, params: {pattern: "part*.txt"}}
        """,
    )
    cache = tmp_path / "c"
    assert run(path, cache=cache, backend="sequential").value("one") == 1.0
    data.write_text("2")
    result = run(path, cache=cache, backend="sequential")
    assert result.value("one") == 2.0
    assert computed(result) == {"one"}
    assert result.summary["one"].why == "files of path changed: in.txt"
    (tmp_path / "part3.txt").write_text("3")
    result = run(path, cache=cache, backend="sequential")
    assert computed(result) == {"all"} and result.value("all") == 6.0


def test_sink_files_come_back_from_the_cache(write_graph, tmp_path):
    """A sink is cached by what it depends on: a deleted output file, or another output
    folder, is written again from the cache without running the sink."""
    path = write_graph(
        "g.yaml",
        """
        nodes:
          c: {node: toy.constant, params: {value: 3}}
          w: {node: toy.write, params: {path: "${OUT}/v.txt"}, inputs: {x: c}}
        """,
    )
    graph = load_graph(path, out=tmp_path / "o")
    first = run(graph, cache=tmp_path / "c", backend="sequential")
    written = tmp_path / "o" / "v.txt"
    assert written.read_text() == "3.0"
    assert first.files == {"w": [str(written)]}
    assert computed(run(graph, cache=tmp_path / "c", backend="sequential")) == set()
    written.unlink()
    result = run(graph, cache=tmp_path / "c", backend="sequential")
    assert computed(result) == set() and written.read_text() == "3.0"
    elsewhere = run(load_graph(path, out=tmp_path / "p"), cache=tmp_path / "c")
    assert computed(elsewhere) == set()
    assert (tmp_path / "p" / "v.txt").read_bytes() == written.read_bytes()
    assert elsewhere.value("w") == {"path": str(tmp_path / "p" / "v.txt")}


def test_a_failed_run_writes_no_output(write_graph, tmp_path):
    """Outputs are copied out only once every node has succeeded."""
    path = write_graph(
        "g.yaml",
        """
        nodes:
          c: {node: toy.constant, params: {value: 3}}
          w: {node: toy.write, params: {path: "${OUT}/v.txt"}, inputs: {x: c}}
          s: {node: toy.sequence}
          bad: {node: toy.add, params: {fail_at: 2}, inputs: {x: s, offset: c}}
        """,
    )
    with pytest.raises(FrameError):
        run(load_graph(path, out=tmp_path / "o"), cache=tmp_path / "c", backend="sequential")
    assert not (tmp_path / "o" / "v.txt").exists()


def test_no_write_keeps_outputs_in_the_cache(write_graph, tmp_path):
    path = write_graph(
        "g.yaml",
        """
        nodes:
          c: {node: toy.constant, params: {value: 3}}
          w: {node: toy.write, params: {path: "${OUT}/v.txt"}, inputs: {x: c}}
        """,
    )
    result = run(load_graph(path, out=tmp_path / "o"), cache=None, write=False)
    assert result.files == {} and not (tmp_path / "o").exists()


def test_no_cache_keeps_results_in_memory(write_graph, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = run(write_graph("g.yaml", CHAIN), cache=None, backend="loky", jobs=2, adaptive=False)
    assert result.outputs["total"] == sum(2 * (f + 10) + 1 for f in range(1, 7))
    assert not (tmp_path / ".ebdt-cache").exists()


def test_multi_output_ports_are_separate_values(write_graph, tmp_path):
    path = write_graph(
        "g.yaml",
        """
        nodes:
          c: {node: toy.constant, params: {value: 3}}
          s: {node: toy.split, params: {at: 5}, inputs: {x: c}}
          low: {node: toy.split, inputs: {x: s.low}}
        outputs: {high: s.high, low: low.high}
        """,
    )
    result = run(path, cache=tmp_path / "c", backend="sequential")
    assert result.outputs == {"high": 5.0, "low": 3.0}


def test_summary_json_and_explain_via_cli(write_graph, cli, tmp_path):
    path = write_graph("g.yaml", CHAIN)
    summary = tmp_path / "s.json"
    common = ("--cache", tmp_path / "c", "--backend", "sequential", "--summary-json", summary)
    status, out, err = cli("run", path, *common)
    assert status == 0, err
    assert "total: 168.0" in out
    assert "node" in err and "computed" in err  # the summary table
    record = json.loads(summary.read_text())
    assert set(record) == {"nodes"}
    assert record["nodes"]["add"] == {
        "computed": 6,
        "cached": 0,
        "seconds": record["nodes"]["add"]["seconds"],
    }
    assert all(set(v) == {"computed", "cached", "seconds"} for v in record["nodes"].values())
    status, _, err = cli("run", path, *common, "--explain", "--set", "seq.params.count=7")
    assert status == 0
    lines = {line.split()[0]: line for line in err.splitlines() if line.strip()}
    assert "params changed: count 6 -> 7" in lines["seq"]
    assert "input x changed (6 of 7 frames cached)" in lines["add"]
    assert lines["offset"].endswith("cached")
    record = json.loads(summary.read_text())
    assert record["nodes"]["add"]["computed"] == 1 and record["nodes"]["add"]["cached"] == 6


def test_explain_reports_a_cleared_entry(write_graph, tmp_path):
    path = write_graph("g.yaml", CHAIN)
    run(path, cache=tmp_path / "c", backend="sequential")
    cache = Cache(tmp_path / "c")
    for entry in cache.entries():
        if entry.node == "toy.sum":
            entry.path.unlink()
    result = run(path, cache=tmp_path / "c", backend="sequential")
    assert computed(result) == {"total"}
    assert result.summary["total"].why == "no entry"


def test_cache_info_clear_prune(write_graph, cli, tmp_path):
    path = write_graph("g.yaml", CHAIN)
    cache_dir = tmp_path / "c"
    run(path, cache=cache_dir, backend="sequential")
    status, out, _ = cli("cache", "info", "--cache", cache_dir)
    assert status == 0 and "toy.add" in out and "entries" in out
    info = Cache(cache_dir).info()
    assert info["nodes"]["toy.add"]["entries"] == 12  # 6 results + their 6 values
    status, out, _ = cli("cache", "info", "--json", "--cache", cache_dir)
    assert status == 0 and json.loads(out) == info
    # A second run with another parameter; then keep only what the last run used.
    run(load_graph(path, ["other.params.value=5"]), cache=cache_dir, backend="sequential")
    before = Cache(cache_dir).info()["entries"]
    status, out, _ = cli("cache", "prune", "--keep-runs", "1", "--cache", cache_dir)
    assert status == 0
    after = Cache(cache_dir).info()["entries"]
    assert after < before
    result = run(load_graph(path, ["other.params.value=5"]), cache=cache_dir, backend="sequential")
    assert computed(result) == set()
    # Entries unused for a day go with --older-than 1.
    old = 1_000_000_000
    for entry in Cache(cache_dir).entries():
        os.utime(entry.path, (old, old))
    status, out, _ = cli("cache", "prune", "--older-than", "1", "--cache", cache_dir)
    assert status == 0 and Cache(cache_dir).info()["entries"] == 0
    run(path, cache=cache_dir, backend="sequential")
    status, out, _ = cli("cache", "clear", "--cache", cache_dir)
    assert status == 0 and Cache(cache_dir).info()["entries"] == 0
    assert not any(Path(cache_dir).glob("*/*.tmp"))


def test_nodes_defined_in_a_script_run_on_loky(tmp_path):
    """A bench script can define nodes in __main__ and run them on worker processes."""
    import subprocess
    import sys
    import textwrap

    script = tmp_path / "bench.py"
    script.write_text(
        textwrap.dedent(
            """
            import os
            from typing import Annotated
            from ebdt.runner import run
            from ebdt.runner.node import node
            from ebdt.runner.types import Frame, Frames

            @node("script.frames")
            def frames(*, count: Annotated[int, "frames"] = 6) -> Frames[int]:
                return Frames({f: f for f in range(count)})

            @node("script.pid")
            def pid(x: Frame[int]) -> int:
                return os.getpid()

            if __name__ == "__main__":
                open("g.yaml", "w").write(
                    "nodes:\\n  f: {node: script.frames}\\n"
                    "  p: {node: script.pid, inputs: {x: f}}\\n"
                )
                result = run("g.yaml", cache=None, backend="loky", jobs=2, adaptive=False)
                pids = set(result.value("p").values())
                print(os.getpid() not in pids and len(pids) >= 1)
            """
        )
    )
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "True"


def test_lazy_whole_output_failing_names_the_frame(write_graph, tmp_path):
    from ebdt.runner import NodeError

    path = write_graph("g.yaml", "nodes:\n  l: {node: toy.lazy, params: {broken: 2}}\n")
    with pytest.raises(NodeError) as caught:
        run(path, cache=tmp_path / "c", backend="sequential")
    assert str(caught.value).startswith(
        "node l (toy.lazy) failed producing frame 2 of its output 'out': OSError: cannot read"
    )
    result = run(load_graph(path, ["l.params.broken=-1"]), cache=tmp_path / "c")
    assert dict(result.value("l")) == {0: 0.0, 1: 1.0, 2: 2.0, 3: 3.0}
