"""Worker processes: batches of frames, setup states built (or loaded) once per process,
the main process sharing the frames with the workers, and node modules imported lazily."""

from __future__ import annotations

import os
import subprocess
import sys

from ebdt.runner import node as node_api
from ebdt.runner import resources, run
from ebdt.runner.batches import (
    Batch,
    InlineRef,
    WorkerPool,
    run_batch,
)

SCALE = """
nodes:
  seq: {{node: toy.sequence, params: {{count: {count}}}}}
  other: {{node: toy.constant}}
  scale:
    node: toy.setup_scale
    params: {{log: {log}}}
    inputs: {{x: seq, offset: other}}
"""


def _batches(count: int, size: int, log: str) -> list[Batch]:
    """Batches of toy.setup_scale over frames 1..count (values inline, no cache)."""
    spec = node_api.get("toy.setup_scale")
    frames = list(range(1, count + 1))
    return [
        Batch(
            node="scale",
            variant=spec.name,
            spec=spec,
            setup_key="toy-setup-key",
            params={"log": log, "factor": 2.0},
            setup_inputs={"offset": InlineRef("offset", 10.0)},
            broadcast={},
            frames=[(f, f"result-{f}", {"x": InlineRef(f"x{f}", float(f))}) for f in chunk],
            folder=None,
        )
        for chunk in (frames[i : i + size] for i in range(0, count, size))
    ]


def test_setup_runs_once_per_worker_not_per_batch(write_graph, tmp_path):
    log = tmp_path / "pids.txt"
    path = write_graph("g.yaml", SCALE.format(count=48, log=log))
    result = run(path, cache=tmp_path / "c", backend="loky", jobs=2, adaptive=False)
    assert result.summary["scale"].computed == 48  # in 8 batches at least (4 per worker)
    pids = log.read_text().split()
    assert 1 <= len(pids) <= 2 and len(pids) == len(set(pids))
    assert str(os.getpid()) not in pids
    assert dict(result.value("scale")) == {f: 2.0 * f + 1 for f in range(1, 49)}  # offset 1


def test_main_process_and_workers_compute_every_frame_once(tmp_path):
    log = str(tmp_path / "pids.txt")
    resources.clear()
    pool = WorkerPool(2)
    try:
        batches = _batches(40, 1, log)
        outcomes = [o for got in pool.share(batches, main=True, run=run_batch) for o in got]
    finally:
        pool.release()
        resources.clear()
    assert sorted(o.frame for o in outcomes) == list(range(1, 41))  # each exactly once
    assert all(o.values["out"] == 2.0 * o.frame + 10 for o in outcomes)
    assert os.getpid() in {o.pid for o in outcomes}  # the main process took batches too


def test_adaptive_runs_share_the_frames_when_workers_pay_off(write_graph):
    text = """
    nodes:
      seq: {{node: toy.sequence, params: {{count: {count}}}}}
      slow: {{node: toy.slow, params: {{seconds: {seconds}, pid: true}}, inputs: {{x: seq}}}}
    """
    fast = run(
        write_graph("f.yaml", text.format(count=8, seconds=0.0)), cache=None, jobs=2, backend="loky"
    )
    assert set(fast.value("slow").values()) == {float(os.getpid())}  # all in-process
    slow = run(
        write_graph("s.yaml", text.format(count=16, seconds=0.3)),
        cache=None,
        jobs=2,
        backend="loky",
    )
    pids = list(slow.value("slow").values())
    assert pids[0] == float(os.getpid())  # the timed first frame
    assert set(pids[1:]) - {float(os.getpid())}  # 15 x 0.3 s: a worker took some


def test_a_lookup_imports_only_the_module_that_defines_the_node():
    code = (
        "import sys\n"
        "from ebdt.runner import node\n"
        "node.get('correspondence.identity')\n"
        "print(sorted(m for m in ('ebdt.nodes.correspondence.fit', 'ebdt.nodes.render',"
        " 'ebdt.nodes.blend', 'scipy.spatial') if m in sys.modules))\n"
        "print(len(node.registry()) > 20, 'correspondence.markers' in node.registry())\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert done.stdout.split("\n")[:2] == ["[]", "True True"]
