"""The ebdt framework: node API, graphs, cache, scheduler and CLI (no mesh knowledge).

In-process use (tests, benchmarks)::

    from ebdt.runner import load_graph, run

    graph = load_graph("graphs/demo.yaml", ["weights.params.beta=2"], out="results")
    result = run(graph, cache=".ebdt-cache", backend="loky", jobs=2)
    result.outputs            # the graph's outputs: by name
    result.value("transfer")  # any node's output (lazy Frames for frame outputs)
    result.summary            # per node: computed, cached, seconds, why
"""

from ebdt.runner.graph import Graph, GraphError, load_graph
from ebdt.runner.scheduler import FrameError, NodeError, RunError, RunResult, run

__all__ = [
    "FrameError",
    "Graph",
    "GraphError",
    "NodeError",
    "RunError",
    "RunResult",
    "load_graph",
    "run",
]
