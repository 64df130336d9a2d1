"""A sweep survives a failing point: it is a row with its error, the others are kept.

The points run in worker processes (``--backend loky -j 2``), where a failure comes back
to the sweep as a pickled exception: the runner's errors must survive that round trip.
"""

from __future__ import annotations

import csv
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

from ebdt.runner.errors import FrameError, GraphError, NodeError, RunError, Where
from ebdt.runner.results import NodeSummary

sys.path.insert(0, str(Path(__file__).resolve().parent / "runner"))
from ebdt_runner_helpers import run_ebdt, toy_environment  # noqa: E402

# A metrics node, as a plugin module the sweep's worker processes import too.
SCORE_NODES = '''
from ebdt.runner.node import node
from ebdt.runner.types import port_type
from ebdt_toy_nodes import Number

Metrics = port_type("Metrics", dict, "named figures")


@node("trusttoy.score")
def score(x: Number) -> Metrics:
    """The number as a figure."""
    return {"total": x}
'''

# Frames 1..3 plus an offset; `add` raises at frame `fail_at`; the score is their sum.
GRAPH = """
nodes:
  seq: {node: toy.sequence, params: {count: 3}}
  offset: {node: toy.constant, params: {value: 10}}
  add: {node: toy.add, params: {fail_at: null}, inputs: {x: seq, offset: offset}}
  total: {node: toy.sum, inputs: {values: add}}
  score: {node: trusttoy.score, inputs: {x: total}}
"""


def ebdt(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """``ebdt ARGS`` in a fresh process that knows the toy nodes and ``cwd/trusttoy.py``."""
    return run_ebdt(*args, cwd=cwd, env=toy_environment(cwd, plugins="ebdt_toy_nodes,trusttoy"))


def test_the_runners_errors_survive_a_pickle_round_trip():
    summary = {"add": NodeSummary("add", "toy.add", True)}
    summary["add"].computed = 2
    errors = [
        RunError("it broke", node="add", details="Traceback ..."),
        NodeError("whole node broke", node="total"),
        FrameError("frame 2 broke", node="add", frame=2, details="tb"),
        GraphError("g.yaml", 3, "no such node", more=[(Where("--set x=1"), "bad value")]),
        GraphError("--out /x", None, "is the folder of the input file /x/in.txt"),
    ]
    errors[0].summary = summary
    for error in errors:
        back = pickle.loads(pickle.dumps(error))
        assert type(back) is type(error)
        assert str(back) == str(error) and back.args == error.args
        assert vars(back) == vars(error)
    assert pickle.loads(pickle.dumps(errors[2])).frame == 2
    assert pickle.loads(pickle.dumps(errors[0])).summary["add"].computed == 2


def test_a_failing_point_is_a_row_with_its_error_and_the_others_are_kept(tmp_path):
    (tmp_path / "trusttoy.py").write_text(textwrap.dedent(SCORE_NODES))
    (tmp_path / "g.yaml").write_text(textwrap.dedent(GRAPH))
    grid = ["--grid", "add.params.fail_at=2,0,3,9"]  # the first and the third point fail
    args = ["sweep", "g.yaml", *grid, "--out", "s", "--cache", "c", "--backend", "loky"]
    result = ebdt(*args, "-j", "2", cwd=tmp_path)
    assert result.returncode == 1, result.stderr
    assert "BrokenProcessPool" not in result.stderr and "Traceback" not in result.stderr
    assert "2 of 4 points failed" in result.stderr
    with open(tmp_path / "s" / "sweep.csv", newline="") as handle:
        table = list(csv.DictReader(handle))
    assert [row["add.params.fail_at"] for row in table] == ["2", "0", "3", "9"]
    # the points that ran: (1 + 10) + (2 + 10) + (3 + 10), computed here
    assert [row["score.total"] for row in table] == ["", "36.0", "", "36.0"]
    assert "frame 2" in table[0]["error"] and "frame 3" in table[2]["error"]
    assert table[1]["error"] == "" and table[3]["error"] == ""
    page = (tmp_path / "s" / "report" / "index.html").read_text()
    assert "toy failure at frame 2" in page and "toy failure at frame 3" in page
    # a rerun (the good points from the cache) gives the same table
    again = ebdt(*args, "-j", "2", cwd=tmp_path)
    assert again.returncode == 1, again.stderr
    with open(tmp_path / "s" / "sweep.csv", newline="") as handle:
        rerun = list(csv.DictReader(handle))
    assert [(r["score.total"], bool(r["error"])) for r in rerun] == [
        (r["score.total"], bool(r["error"])) for r in table
    ]


def test_a_sweep_folder_that_holds_an_input_is_refused_before_work(tmp_path):
    (tmp_path / "trusttoy.py").write_text(textwrap.dedent(SCORE_NODES))
    data = tmp_path / "data"
    data.mkdir()
    (data / "in.txt").write_text("5")
    graph = f"nodes:\n  r: {{node: toy.read, params: {{path: '{data / 'in.txt'}'}}}}\n"
    (tmp_path / "g.yaml").write_text(graph)
    grid = ["--grid", "r.node=toy.read"]
    result = ebdt("sweep", "g.yaml", *grid, "--out", str(data), "--cache", "c", cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert str(data / "in.txt") in result.stderr and "Traceback" not in result.stderr
    assert sorted(p.name for p in data.iterdir()) == ["in.txt"]
    assert not (tmp_path / "c").exists()
