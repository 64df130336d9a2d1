"""The Python API: graphs built from dicts, in-memory inputs, arrays back."""

from __future__ import annotations

import numpy as np
import pytest

from ebdt.runner import GraphError, load_graph, run
from ebdt.runner.types import Frames

CHAIN = {
    "nodes": {
        "seq": {"node": "toy.sequence", "params": {"count": 3}},
        "offset": {"node": "toy.constant", "params": {"value": 1.0}},
        "add": {"node": "toy.add", "inputs": {"x": "seq", "offset": "offset"}},
        "total": {"node": "toy.sum", "inputs": {"values": "add"}},
    }
}


def test_a_graph_from_a_dict_runs_in_memory():
    result = run(load_graph(CHAIN), cache=None, backend="sequential")
    assert result.value("total") == (1 + 2 + 3) + 3 * 1.0
    assert dict(result.value("add")) == {1: 2.0, 2: 3.0, 3: 4.0}


def test_values_replace_nodes_and_frames_come_back(tmp_path):
    frames = {5: 10.0, 6: 20.0}
    graph = load_graph(CHAIN, values={"seq": frames, "offset": 0.5})
    assert graph.nodes["seq"].variant == "value"
    result = run(graph, cache=tmp_path / "c", backend="sequential")
    assert dict(result.value("add")) == {5: 10.5, 6: 20.5}
    again = run(load_graph(CHAIN, values={"seq": frames, "offset": 0.5}), cache=tmp_path / "c")
    assert not any(s.computed for s in again.summary.values())  # same values: all cached
    other = run(load_graph(CHAIN, values={"seq": [1.0, 2.0], "offset": 0.5}), cache=tmp_path / "c")
    assert dict(other.value("add")) == {0: 1.5, 1: 2.5}
    assert other.summary["add"].computed == 2


def test_array_values_in_and_arrays_out():
    graph = {
        "nodes": {
            "seq": {"node": "toy.sequence"},
            "noise": {"node": "toy.noise", "params": {"size": 4}, "inputs": {"x": "seq"}},
        }
    }
    result = run(load_graph(graph, values={"seq": Frames({0: 0.25, 1: 0.5})}), cache=None)
    out = result.value("noise")
    assert out.numbers == [0, 1] and isinstance(out[0], np.ndarray) and out[0].shape == (4, 3)


def test_a_dict_graph_is_validated_like_a_file():
    bad = {"nodes": {"a": {"node": "toy.constnt"}}}
    with pytest.raises(GraphError, match="did you mean 'toy.constant'"):
        load_graph(bad)
    with pytest.raises(GraphError, match="must be a dict of its outputs"):
        load_graph(
            {
                "nodes": {
                    "s": {"node": "toy.split", "inputs": {"x": "c"}},
                    "c": {"node": "toy.constant"},
                }
            },
            values={"s": 1.0},
        )


def test_a_graph_with_unset_parameters_shows_but_does_not_run():
    graph = {
        "nodes": {"o": {"node": "toy.options", "inputs": {"x": "c"}}, "c": {"node": "toy.constant"}}
    }
    shown = load_graph(graph, missing_ok=True)
    assert [m for _, m in shown.missing] and "needed" in shown.missing[0][1]
    with pytest.raises(GraphError, match="needs parameter 'needed'"):
        run(shown, cache=None)
