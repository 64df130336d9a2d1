"""What a loaded graph is: its nodes and wires, and the errors that name file and line."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ebdt.runner import node as node_api
from ebdt.runner.errors import GraphError as GraphError  # re-exported
from ebdt.runner.errors import Where as Where
from ebdt.runner.frame_selection import FrameSelection

if TYPE_CHECKING:  # networkx is imported when ``Graph.dag`` is read: a quick start
    import networkx as nx

TOP_KEYS = ("include", "description", "frames", "nodes", "outputs")
NODE_KEYS = ("node", "params", "inputs", "cache")
NODE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")

PathKey = tuple[Any, ...]


@dataclass(frozen=True)
class Wire:
    """The output ``port`` of graph node ``node`` (as written, e.g. ``load.mesh``)."""

    node: str
    port: str

    def __str__(self) -> str:
        return f"{self.node}.{self.port}"


@dataclass
class GraphNode:
    """One node of a validated graph."""

    name: str
    spec: node_api.NodeSpec
    params: dict[str, Any]  # every parameter, defaults filled in, values checked
    inputs: dict[str, Wire]  # wired input ports (optional ports may be absent)
    where: Where
    cache: str = "persist"  # the node's cache policy: its variant's, or the graph's `cache:`

    @property
    def variant(self) -> str:
        """The registered node name this graph node runs."""
        return self.spec.name


def networkx_dag(nodes: dict[str, GraphNode]) -> nx.DiGraph:
    """The ``DiGraph`` of ``nodes``' wiring: ``wire.node -> name``, attribute ``port``."""
    import networkx as nx

    dag = nx.DiGraph()
    dag.add_nodes_from(nodes)
    for name, graph_node in nodes.items():
        for port, wire in graph_node.inputs.items():
            dag.add_edge(wire.node, name, port=port)
    return dag


@dataclass
class Graph:
    """A validated graph: nodes in topological order, ready to run."""

    path: Path
    nodes: dict[str, GraphNode]
    frames: FrameSelection | None
    outputs: dict[str, Wire]
    out: Path
    files: list[Path] = field(default_factory=list)  # the YAML files read (includes first)
    description: str = ""
    values: dict[str, Any] = field(default_factory=dict)
    """In-memory inputs: graph node -> the value it gives (``load_graph(values=...)``)."""
    missing: list[tuple[Where, str]] = field(default_factory=list)
    """Required parameters left unset (only with ``load_graph(..., missing_ok=True)``):
    such a graph can be shown but not run."""

    @property
    def dag(self) -> nx.DiGraph:
        """The wiring as a networkx ``DiGraph`` (``networkx_dag``), built when read: the
        runner itself reads ``nodes`` and their ``inputs``, and networkx is imported only
        by what draws or analyses the graph."""
        return networkx_dag(self.nodes)

    def upstream(self, name: str) -> list[str]:
        """The graph nodes ``name`` depends on, transitively, in topological order."""
        ancestors: set[str] = set()
        stack = [name]
        while stack:
            for wire in self.nodes[stack.pop()].inputs.values():
                if wire.node not in ancestors:
                    ancestors.add(wire.node)
                    stack.append(wire.node)
        return [n for n in self.nodes if n in ancestors]
