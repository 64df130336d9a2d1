"""Outputs never clobber inputs, and a run's output set is all or nothing."""

from __future__ import annotations

import pytest

from ebdt.runner import FrameError, GraphError, RunError, load_graph, run
from ebdt.runner.outputs import MANIFEST

GRAPH = """
nodes:
  read: {node: toy.read, params: {path: "%s"}}
  seq: {node: toy.sequence, params: {count: 3}}
  w: {node: toy.write, params: {path: "${OUT}/v.txt"}, inputs: {x: read}}
"""


TWO_WRITERS = """
nodes:
  c: {node: toy.constant, params: {value: 1}}
  a: {node: toy.write, params: {path: "${OUT}/a.txt"}, inputs: {x: c}}
  b: {node: toy.write, params: {path: "${OUT}/b.txt"}, inputs: {x: c}}
"""


@pytest.fixture
def data(tmp_path):
    folder = tmp_path / "data"
    folder.mkdir()
    (folder / "in.txt").write_text("5")
    return folder


def test_an_output_folder_holding_an_input_is_refused_before_work(write_graph, tmp_path, data):
    path = write_graph("g.yaml", GRAPH % (data / "in.txt"))
    for out in (data, tmp_path):  # the input's folder, and a folder containing it
        with pytest.raises(GraphError, match="input file"):
            run(load_graph(path, out=out), cache=tmp_path / "c")
        assert (data / "in.txt").read_text() == "5" and not (out / "v.txt").exists()
    assert not (tmp_path / "c").exists()  # refused before the cache was even made
    beside = run(load_graph(path, out=tmp_path / "results"), cache=tmp_path / "c")
    assert (tmp_path / "results" / "v.txt").read_text() == "5.0"
    assert beside.files["w"] == [str(tmp_path / "results" / "v.txt")]


def test_no_write_follows_a_link_onto_an_input(write_graph, tmp_path, data):
    out = tmp_path / "results"
    out.mkdir()
    (out / "v.txt").symlink_to(data / "in.txt")
    path = write_graph("g.yaml", GRAPH % (data / "in.txt"))
    with pytest.raises(GraphError, match="is an input file"):
        run(load_graph(path, out=out), cache=tmp_path / "c")
    assert (data / "in.txt").read_text() == "5"


def test_a_rerun_replaces_what_an_earlier_run_wrote_and_nothing_else(write_graph, tmp_path):
    graph = TWO_WRITERS
    out = tmp_path / "o"
    run(load_graph(write_graph("g.yaml", graph), out=out), cache=tmp_path / "c")
    (out / "mine.txt").write_text("not ebdt's")
    smaller = write_graph("h.yaml", graph.replace("  b:", "  # b:"))
    run(load_graph(smaller, out=out), cache=tmp_path / "c")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "a.txt", "mine.txt"]


def test_a_run_that_cannot_write_everything_writes_nothing(write_graph, tmp_path):
    graph = TWO_WRITERS
    out = tmp_path / "o"
    (out / "b.txt").mkdir(parents=True)  # a folder in the way of one output
    with pytest.raises(RunError, match="nothing was written"):
        run(load_graph(write_graph("g.yaml", graph), out=out), cache=tmp_path / "c")
    assert sorted(p.name for p in out.iterdir()) == ["b.txt"]
    assert not list(out.glob(".*.tmp"))


def test_a_failed_run_leaves_earlier_results_as_they_were(write_graph, tmp_path):
    good = """
    nodes:
      c: {node: toy.constant, params: {value: 3}}
      w: {node: toy.write, params: {path: "${OUT}/v.txt"}, inputs: {x: c}}
    """
    out = tmp_path / "o"
    run(load_graph(write_graph("g.yaml", good), out=out), cache=tmp_path / "c")
    bad = good.rstrip(" ").replace("value: 3", "value: 4") + (
        "      s: {node: toy.sequence}\n"
        "      x: {node: toy.add, params: {fail_at: 2}, inputs: {x: s, offset: c}}\n"
    )
    with pytest.raises(FrameError):
        run(load_graph(write_graph("h.yaml", bad), out=out), cache=tmp_path / "c")
    assert (out / "v.txt").read_text() == "3.0"


def test_a_scheduler_address_is_checked_before_work(write_graph, tmp_path):
    path = write_graph("g.yaml", "nodes:\n  c: {node: toy.constant}\n")
    with pytest.raises(GraphError, match="needs the dask backend"):
        run(path, cache=None, scheduler="tcp://127.0.0.1:9")
