"""How the domain types are stored in the cache: as their arrays, names and numbers.

``ebdt.runner.codec`` stores plain values (arrays, numbers, strings, lists, dicts) without
pickling; the types the nodes pass around are registered here by name, so that reading a
cache entry can only ever build one of these.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ebdt.nodes.conventions import SceneConventions
from ebdt.nodes.types import Correspondence, Mesh, Segmentation, Surface
from ebdt.runner import codec

if TYPE_CHECKING:
    import networkx as nx


def _graph_to_plain(graph: nx.Graph) -> dict[str, Any]:
    """A patch adjacency graph as its nodes and its edges with their attributes."""
    return {
        "nodes": [int(n) for n in graph.nodes],
        "edges": [[int(u), int(v), dict(data)] for u, v, data in graph.edges(data=True)],
    }


def _graph_from_plain(plain: dict[str, Any]) -> nx.Graph:
    import networkx as nx

    graph = nx.Graph()
    graph.add_nodes_from(plain["nodes"])
    graph.add_edges_from((u, v, data) for u, v, data in plain["edges"])
    return graph


codec.register(Mesh, name="ebdt.Mesh")
codec.register(Surface, name="ebdt.Surface")
codec.register(SceneConventions, name="ebdt.SceneConventions")
codec.register(Correspondence, name="ebdt.Correspondence")
codec.register(Segmentation, name="ebdt.Segmentation")
# by path: a run that reads no segmentation does not import networkx
codec.register(
    "networkx.classes.graph.Graph", _graph_to_plain, _graph_from_plain, name="networkx.Graph"
)
