"""The ``fork`` backend: frames on processes forked once a node's setup is built."""

from __future__ import annotations

import json
import os

import pytest

from ebdt.runner import forks, run
from ebdt.runner.errors import FrameError, RunError

pytestmark = pytest.mark.skipif(not forks.AVAILABLE, reason="no os.fork on this platform")

GRAPH = """
nodes:
  seq: {node: toy.sequence, params: {count: 12}}
  offset: {node: toy.constant, params: {value: 0.5}}
  scaled: {node: toy.setup_scale, params: {log: "LOG"}, inputs: {x: seq, offset: offset}}
  who: {node: toy.slow, params: {seconds: 0.01, pid: true}, inputs: {x: seq}}
"""


@pytest.fixture(autouse=True)
def always_fork(monkeypatch):
    monkeypatch.setattr(forks, "MIN_SECONDS", 0.0)  # fork even for the toy nodes' frames


def test_frames_are_shared_with_forked_processes_that_inherit_the_setup(write_graph, tmp_path):
    log = tmp_path / "setup.log"
    path = write_graph("g.yaml", GRAPH.replace("LOG", str(log)))
    forked = run(path, cache=tmp_path / "c", backend="fork", jobs=2, progress=False)
    alone = run(path, cache=None, backend="sequential", progress=False)
    assert dict(forked.value("scaled")) == dict(alone.value("scaled"))  # the same bits
    # the setup ran once per run, in each run's main process: the children inherited it
    assert log.read_text().split() == [str(os.getpid())] * 2
    pids = set(forked.value("who").values())
    assert float(os.getpid()) in pids and len(pids) == 2  # frames from two processes
    again = run(path, cache=tmp_path / "c", backend="fork", jobs=2, progress=False)
    assert sum(s.computed for s in again.summary.values()) == 0


FRAGILE = """
nodes:
  seq: {{node: toy.sequence, params: {{count: 12}}}}
  f:
    node: toy.fragile
    params: {{main: {main}, how: {how}, marker: "{marker}", seconds: 0.01}}
    inputs: {{x: seq}}
"""


@pytest.mark.parametrize(
    "how, error, message",
    [
        ("raise", FrameError, r"at frame \d+: ValueError: toy failure .* in a forked process"),
        ("exit", RunError, "a forked worker process exited with status 3 before computing frames"),
    ],
)
def test_a_child_that_fails_or_dies_is_reported_and_a_rerun_resumes(
    write_graph, tmp_path, how, error, message
):
    marker = tmp_path / "fail"
    marker.touch()
    graph = FRAGILE.format(main=os.getpid(), how=how, marker=marker)
    path = write_graph("g.yaml", graph)
    cache = tmp_path / "c"
    with pytest.raises(error, match=message):
        run(path, cache=cache, backend="fork", jobs=2, progress=False)
    marker.unlink()
    resumed = run(path, cache=cache, backend="fork", jobs=2, progress=False)
    assert resumed.summary["f"].cached > 0  # the frames finished before are kept
    assert dict(resumed.value("f")) == {f: float(f) for f in range(1, 13)}


def test_without_a_cache_folder_the_frames_run_on_threads(write_graph, tmp_path):
    path = write_graph("g.yaml", GRAPH.replace("LOG", str(tmp_path / "setup.log")))
    result = run(path, cache=None, backend="fork", jobs=2, progress=False)
    assert set(result.value("who").values()) == {float(os.getpid())}


def test_hundreds_of_frames_on_three_processes_arrive_whole(write_graph, tmp_path):
    """Hundreds of outcomes through the pipes, more than a pipe buffer holds."""
    graph = """
    nodes:
      seq: {node: toy.sequence, params: {count: 600}}
      offset: {node: toy.constant, params: {value: 0.25}}
      add: {node: toy.add, inputs: {x: seq, offset: offset}}
    """
    result = run(write_graph("g.yaml", graph), cache=tmp_path / "c", backend="fork", jobs=3)
    assert dict(result.value("add")) == {f: f + 0.25 for f in range(1, 601)}
    assert result.summary["add"].computed == 600


def test_every_batch_is_claimed_by_exactly_one_process(tmp_path):
    queue = forks._Queue(3000)
    pids = []
    for n in range(2):
        pid = os.fork()
        if pid == 0:  # a child: claim until none is left, then write what it claimed
            try:
                claimed = []
                while (index := queue.claim()) is not None:
                    claimed.append(index)
                (tmp_path / f"{n}.json").write_text(json.dumps(claimed))
            finally:
                os._exit(0)
        pids.append(pid)
    mine = []
    while (index := queue.claim()) is not None:
        mine.append(index)
    for pid in pids:
        os.waitpid(pid, 0)
    queue.close()
    theirs = [json.loads((tmp_path / f"{n}.json").read_text()) for n in range(2)]
    every = mine + theirs[0] + theirs[1]
    assert sorted(every) == list(range(3000))  # each once, none lost
    assert all(c == sorted(c) for c in (mine, *theirs))  # claimed in order


def test_batches_last_a_few_milliseconds_and_forking_waits_for_enough_work(monkeypatch):
    monkeypatch.setattr(forks, "MIN_SECONDS", 0.05)
    assert forks.batch_frames(0.001, 10, 2) == 0  # 10 ms of frames left: not worth it
    assert forks.batch_frames(1.0, 10, 1) == 0  # one process
    assert forks.batch_frames(0.02, 100, 2) == 1  # slow frames: one at a time
    assert forks.batch_frames(0.003, 1000, 2) == 2  # faster ones: BATCH_SECONDS or more each
    assert forks.batch_frames(0.0005, 100, 2) == 6  # and still eight batches a process
