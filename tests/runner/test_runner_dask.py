"""The dask backend on a real LocalCluster (two worker processes)."""

from __future__ import annotations

import os

import pytest

from ebdt.runner import run

distributed = pytest.importorskip("distributed")

GRAPH = """
nodes:
  seq:
    node: toy.sequence
    params: {{count: 8, scale: 0.5}}
  other:
    node: toy.constant
  noise:
    node: toy.noise
    inputs: {{x: seq}}
  scale:
    node: toy.setup_scale
    params: {{log: {log}}}
    inputs: {{x: seq, offset: other}}
"""


def test_dask_equals_sequential_and_reuses_the_cache(write_graph, tmp_path):
    log = tmp_path / "pids.txt"
    path = write_graph("g.yaml", GRAPH.format(log=log))
    reference = run(path, cache=None, backend="sequential")
    result = run(path, cache=tmp_path / "c", backend="dask", jobs=2)
    for node in ("noise", "scale"):
        expected, got = reference.value(node), result.value(node)
        assert expected.numbers == got.numbers
        for frame in expected:
            assert (
                expected[frame].tobytes() == got[frame].tobytes()
                if node == "noise"
                else (expected[frame] == got[frame])
            )
    pids = log.read_text().split()
    assert str(os.getpid()) in pids  # the sequential reference ran in-process
    workers = [p for p in pids if p != str(os.getpid())]
    assert 1 <= len(workers) <= 2 and len(workers) == len(set(workers))
    again = run(path, cache=tmp_path / "c", backend="dask", jobs=2)
    assert all(s.computed == 0 for s in again.summary.values())
