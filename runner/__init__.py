"""The ebdt framework: node API, graphs, cache, scheduler and CLI (no mesh knowledge).

In-process use (tests, benchmarks)::

    from ebdt.runner import load_graph, run

    graph = load_graph("graphs/demo.yaml", ["weights.params.beta=2"], out="results")
    result = run(graph, cache=".ebdt-cache", backend="loky", jobs=2)
    result.outputs            # the graph's outputs: by name
    result.value("transfer")  # any node's output (lazy Frames for frame outputs)
    result.summary            # per node: computed, cached, seconds, why
"""

from typing import TYPE_CHECKING, Any

from ebdt.runner.errors import FrameError, GraphError, InputError, NodeError, RunError

if TYPE_CHECKING:
    from ebdt.runner.graph import Graph, load_graph
    from ebdt.runner.results import RunResult
    from ebdt.runner.scheduler import run

_LAZY = {
    "Graph": "ebdt.runner.graph",
    "load_graph": "ebdt.runner.graph",
    "RunResult": "ebdt.runner.results",
    "run": "ebdt.runner.scheduler",
}


def __getattr__(name: str) -> Any:
    """The heavier names load on first use, so ``ebdt --help`` starts quickly."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ebdt.runner' has no attribute {name!r}")


__all__ = [
    "FrameError",
    "Graph",
    "GraphError",
    "InputError",
    "NodeError",
    "RunError",
    "RunResult",
    "load_graph",
    "run",
]
