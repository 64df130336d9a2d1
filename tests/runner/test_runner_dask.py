"""The dask backend on a real LocalCluster (two worker processes)."""

from __future__ import annotations

import os

import numpy as np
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
    result = run(path, cache=tmp_path / "c", backend="dask", jobs=2, adaptive=False)
    for node in ("noise", "scale"):
        expected, got = reference.value(node), result.value(node)
        assert expected.numbers == got.numbers == list(range(1, 9))
        for frame in expected:
            assert np.asarray(expected[frame]).tobytes() == np.asarray(got[frame]).tobytes()
    pids = log.read_text().split()
    assert str(os.getpid()) in pids  # the sequential reference ran in-process
    workers = [p for p in pids if p != str(os.getpid())]
    assert 1 <= len(workers) <= 2 and len(workers) == len(set(workers))
    # Another cluster, reached by its address, finds everything in the shared folder.
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        again = run(
            write_graph(
                "h.yaml",
                GRAPH.format(log=log) + "  more:\n    node: toy.noise\n"
                "    params: {size: 5}\n    inputs: {x: seq}\n",
            ),
            cache=tmp_path / "c",
            backend="dask",
            scheduler=cluster.scheduler_address,
            adaptive=False,
        )
    assert {n for n, s in again.summary.items() if s.computed} == {"more"}
    assert again.summary["more"].computed == 8
