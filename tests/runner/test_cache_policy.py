"""`cache: recompute` and `cache: memory`: a node's manifests are kept, its values
recomputed on demand (``memory``: never written to the folder at all)."""

from __future__ import annotations

import pytest

from ebdt.runner import load_graph, run
from ebdt.runner.cache import Cache

CHAIN = """
nodes:
  seq: {node: toy.sequence, params: {count: 4}}
  offset: {node: toy.constant, params: {value: 0.5}}
  add: {node: toy.add, cache: recompute, inputs: {x: seq, offset: offset}}
  total: {node: toy.sum, inputs: {values: add}}
"""


def computed(result):
    return {n: s.computed for n, s in result.summary.items() if s.computed}


def test_values_are_dropped_and_recomputed_only_when_needed(write_graph, tmp_path):
    path = write_graph("g.yaml", CHAIN)
    cache = tmp_path / "c"
    first = run(path, cache=cache, backend="sequential")
    assert first.value("total") == sum(f + 0.5 for f in range(1, 5))
    with pytest.raises(KeyError, match="not kept"):
        first.value("add")
    assert not [e for e in Cache(cache).entries() if e.node == "toy.add" and e.kind == "value"]
    again = run(path, cache=cache, backend="sequential")
    assert computed(again) == {} and again.value("total") == first.value("total")
    # a change downstream needs add's values: they are recomputed, then dropped again
    more = "  more: {node: toy.add, inputs: {x: add, offset: offset}}\n"
    third = run(write_graph("h.yaml", CHAIN + more), cache=cache, backend="sequential")
    assert computed(third) == {"add": 4, "more": 4}
    assert dict(third.value("more")) == {f: f + 1.0 for f in range(1, 5)}
    assert "recompute" in third.summary["add"].why


def test_keep_all_keeps_the_values(write_graph, tmp_path):
    result = run(write_graph("g.yaml", CHAIN), cache=tmp_path / "c", keep_all=True)
    assert dict(result.value("add")) == {f: f + 0.5 for f in range(1, 5)}


def test_a_sink_that_keeps_no_files_writes_them_again(write_graph, tmp_path):
    graph = """
    nodes:
      c: {node: toy.constant, params: {value: 3}}
      w: {node: toy.write, cache: recompute, params: {path: "${OUT}/v.txt"}, inputs: {x: c}}
    """
    path = write_graph("g.yaml", graph)
    run(load_graph(path, out=tmp_path / "a"), cache=tmp_path / "c")
    assert not [e for e in Cache(tmp_path / "c").entries() if e.kind == "file"]
    second = run(load_graph(path, out=tmp_path / "b"), cache=tmp_path / "c")
    assert (tmp_path / "b" / "v.txt").read_bytes() == (tmp_path / "a" / "v.txt").read_bytes()
    assert second.summary["w"].cached == 1


def test_a_bad_policy_is_a_graph_error(write_graph):
    from ebdt.runner import GraphError

    with pytest.raises(GraphError, match="cache: must be one of persist, recompute, memory"):
        load_graph(write_graph("g.yaml", CHAIN.replace("cache: recompute", "cache: never")))
    graph = load_graph(write_graph("h.yaml", CHAIN), ["add.cache=persist"])
    assert graph.nodes["add"].cache == "persist"


MEMORY = CHAIN.replace("cache: recompute", "cache: memory")


def _spy_writes(monkeypatch) -> list[str]:
    """The nodes of the entries this process writes (a spy on ``Cache._write_entry``)."""
    written: list[str] = []
    original = Cache._write_entry

    def spy(self, key, payload, node, kind):
        written.append(node)
        return original(self, key, payload, node, kind)

    monkeypatch.setattr(Cache, "_write_entry", spy)
    return written


@pytest.mark.parametrize("backend, jobs", [("sequential", 1), ("threading", 2), ("loky", 2)])
def test_memory_values_are_never_written(write_graph, tmp_path, monkeypatch, backend, jobs):
    written = _spy_writes(monkeypatch)
    path = write_graph("g.yaml", MEMORY)
    cache = tmp_path / "c"
    first = run(path, cache=cache, backend=backend, jobs=jobs)
    assert first.value("total") == sum(f + 0.5 for f in range(1, 5))
    assert "toy.add" not in {e.node for e in Cache(cache).entries() if e.kind == "value"}
    if backend != "loky":  # (loky's workers write in their own processes)
        assert [n for n in written if n == "toy.add"] == ["toy.add"] * 4  # manifests only
    # the same results as a persisted run
    persist = CHAIN.replace("cache: recompute", "cache: persist")
    persisted = run(write_graph("p.yaml", persist), cache=None)
    assert persisted.value("total") == first.value("total")


def test_memory_values_are_released_and_recomputed_when_needed(write_graph, tmp_path):
    path = write_graph("g.yaml", MEMORY)
    cache = tmp_path / "c"
    first = run(path, cache=cache, backend="sequential")
    assert not first.store.held  # released once `total`, add's only reader, had run
    with pytest.raises(KeyError, match=r"not kept \(cache: memory\)"):
        first.value("add")
    again = run(path, cache=cache, backend="sequential")
    assert computed(again) == {}  # the manifests keep everything downstream cached
    more = "  more: {node: toy.add, inputs: {x: add, offset: offset}}\n"
    third = run(write_graph("h.yaml", MEMORY + more), cache=cache, backend="threading", jobs=2)
    assert computed(third) == {"add": 4, "more": 4}
    assert dict(third.value("more")) == {f: f + 1.0 for f in range(1, 5)}
    assert "cache: memory" in third.summary["add"].why


def test_a_memory_graph_output_stays_readable(write_graph, tmp_path):
    path = write_graph("g.yaml", MEMORY + "outputs: {added: add}\n")
    result = run(path, cache=tmp_path / "c", backend="sequential")
    assert dict(result.outputs["added"]) == {f: f + 0.5 for f in range(1, 5)}
    assert dict(result.value("add")) == {f: f + 0.5 for f in range(1, 5)}


def test_memory_of_a_whole_node(write_graph, tmp_path, monkeypatch):
    written = _spy_writes(monkeypatch)
    graph = MEMORY.replace("cache: memory", "cache: persist").replace(
        "total: {node: toy.sum,", "total: {node: toy.sum, cache: memory,"
    )
    graph += "  twice: {node: toy.add, inputs: {x: add, offset: total}}\n"
    result = run(write_graph("g.yaml", graph), cache=tmp_path / "c", backend="sequential")
    total = sum(f + 0.5 for f in range(1, 5))
    assert dict(result.value("twice")) == {f: f + 0.5 + total for f in range(1, 5)}
    assert written.count("toy.sum") == 1  # its manifest
    assert not result.store.held
