"""What a run gives back: its errors, the per-node summary, and values by key."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import partial
from typing import Any, TypeAlias

from ebdt.runner import outputs as sink_files
from ebdt.runner.cache import (
    Cache,
    CacheMissError,
    MemoryStore,
    sub_key,
)
from ebdt.runner.errors import RunError
from ebdt.runner.graph import Graph
from ebdt.runner.types import Frames

Store: TypeAlias = Cache | MemoryStore


@dataclass
class NodeSummary:
    """What one graph node did in a run."""

    name: str
    variant: str
    per_frame: bool
    computed: int = 0
    cached: int = 0
    seconds: float = 0.0
    why: str = ""
    setup_seconds: float = 0.0
    """A per-frame node's one-time setup: the longest any process spent on it (included
    in ``seconds``; with workers, their setups overlap the main process's frames)."""
    notes: list[str] = field(default_factory=list)
    """What the node told the user (``ebdt.runner.notes.note``), a line each."""


@dataclass
class RunResult:
    """The outcome of ``run``: graph outputs by name, per-node summary, any node's value."""

    graph: Graph
    summary: dict[str, NodeSummary]
    outputs: dict[str, Any]
    store: Store
    _values: dict[tuple[str, str], Value] = field(repr=False, default_factory=dict)
    dropped: set[str] = field(default_factory=set)
    """Keys of values not kept (``cache: recompute`` or ``memory`` nodes, unless still
    held in memory): ``value`` cannot read them."""
    files: dict[str, list[str]] = field(default_factory=dict)
    """Sink node -> the files it wrote (their destinations), once the run has written them."""
    transient: set[str] = field(default_factory=set)
    """Keys of the values the graph's policies do not keep (dropped, unless ``keep_all``)."""
    kept: set[str] = field(default_factory=set)
    """Keys of the values ``cache: persist`` nodes keep."""

    def value(self, node: str, port: str | None = None) -> Any:
        """The output ``port`` (default: the only one) of graph node ``node``."""
        ports = [p for (n, p) in self._values if n == node]
        if not ports:
            raise KeyError(f"no node {node!r} in this run")
        if port is None:
            if len(ports) != 1:
                raise KeyError(f"{node} has several outputs {ports}: name one")
            port = ports[0]
        held = self._values[(node, port)]
        graph_node = self.graph.nodes.get(node)
        in_memory = getattr(self.store, "held", {})
        if any(k not in in_memory for k in self.dropped & _keys(held)):
            policy = graph_node.cache if graph_node is not None else "recompute"
            raise KeyError(
                f"{node}'s values are not kept (cache: {policy}): run with keep_all=True, "
                "or without a cache folder, to read them"
            )
        value = held.get(self.store)
        if graph_node is not None and graph_node.spec.sink:
            return sink_files.localize(
                value, sink_files.output_params(graph_node.spec.params, graph_node.params)
            )
        return value

    def summary_json(self) -> dict[str, Any]:
        """``{"nodes": {name: {"computed": int, "cached": int, "seconds": float}}}``, and
        ``"notes"`` (a list of ``"node: text"``) when a node left any."""
        summary: dict[str, Any] = {
            "nodes": {
                s.name: {"computed": s.computed, "cached": s.cached, "seconds": round(s.seconds, 6)}
                for s in self.summary.values()
            }
        }
        if notes := all_notes(self.summary):
            summary["notes"] = notes
        return summary


def all_notes(summary: Mapping[str, NodeSummary]) -> list[str]:
    """Every node's notes, as ``"node: text"``, in the order the nodes ran."""
    return [f"{s.name}: {text}" for s in summary.values() for text in s.notes]


# --------------------------------------------------------------------------------------
# Values flowing between nodes (by key; loaded on demand)


@dataclass(frozen=True)
class SingleValue:
    key: str

    def get(self, store: Store) -> Any:
        return _load(store, self.key)

    def digest(self) -> str:
        return self.key


@dataclass(frozen=True)
class FramesValue:
    keys: Mapping[int, str]

    def get(self, store: Store) -> Frames[Any]:
        return Frames(loaders={f: partial(_load, store, k) for f, k in self.keys.items()})

    def digest(self) -> str:
        return sub_key("frames", sorted(self.keys.items()))


Value = SingleValue | FramesValue


def _load(store: Store, key: str) -> Any:
    try:
        return store.load(key)
    except CacheMissError:
        raise RunError(
            f"cache entry {key} vanished or is corrupted during the run (cleared by another "
            "process?); run again",
            node="?",
        ) from None


def _keys(value: Value) -> set[str]:
    return set(value.keys.values()) if isinstance(value, FramesValue) else {value.key}
