"""Validating a composed graph document before any work: nodes, parameters, wiring,
aliases, in-memory values, outputs, frames and cycles; every problem by file and line."""

from __future__ import annotations

import contextlib
import graphlib
import heapq
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ebdt.runner import node as node_api
from ebdt.runner import plugins
from ebdt.runner.graph_model import (
    NODE_KEYS,
    NODE_NAME,
    TOP_KEYS,
    Graph,
    GraphError,
    GraphNode,
    PathKey,
    Where,
    Wire,
)
from ebdt.runner.graph_params import (
    coerce,
    describe,
    did_you_mean,
    expand_values,
    parse_frames,
    resolve_paths,
    show_value,
)
from ebdt.runner.graph_yaml import Doc
from ebdt.runner.types import (
    compatible,
    type_name,
)


class _Problems:
    def __init__(self, doc: Doc, file: Path, missing_ok: bool = False) -> None:
        self.doc, self.file, self.items = doc, file, []  # type: ignore[var-annotated]
        self.missing_ok = missing_ok
        self.missing: list[tuple[Where, str]] = []  # required parameters left unset

    def where(self, *key: Any) -> Where:
        for length in range(len(key), 0, -1):
            found = self.doc.where.get(key[:length])
            if found is not None:
                return found
        return Where(str(self.file), None, self.file.parent)

    def add(self, key: PathKey, message: str) -> None:
        self.items.append((self.where(*key), message))


@dataclass
class _Parts:
    """The nodes of a graph document as far as validation has got."""

    raw: dict[Any, Any]  # the document's nodes: mapping as written
    nodes: dict[str, GraphNode] = field(default_factory=dict)
    inputs: dict[str, dict[str, Any]] = field(default_factory=dict)  # port -> source text
    aliases: dict[str, tuple[str, str]] = field(default_factory=dict)  # name -> (node, port)

    def wire(self, source: Any, key: PathKey, problems: _Problems, what: str) -> Wire | None:
        """The output a source text names (an alias followed), or None (reported)."""
        return _resolve_wire(source, key, self.nodes, self.raw, problems, what, self.aliases)


def validate(
    doc: Doc,
    file: Path,
    out: Path,
    missing_ok: bool = False,
    values: Mapping[str, Any] | None = None,
) -> Graph:
    """The ``Graph`` of a composed document; one ``GraphError`` listing every problem."""
    problems = _Problems(doc, file, missing_ok)
    values = dict(values or {})
    data = doc.data
    for key in data:
        if key not in TOP_KEYS:
            problems.add((key,), f"unknown key {key!r}{did_you_mean(str(key), TOP_KEYS)}")
    raw_nodes = data.get("nodes") or {}
    if not isinstance(raw_nodes, dict):
        problems.add(("nodes",), "nodes: must be a mapping of node names")
        raw_nodes = {}
    parts = _read_nodes(raw_nodes, values, problems, out)
    upstream = _wire(parts, problems)
    outputs = _read_outputs(data.get("outputs"), parts, problems)
    frames = None
    if data.get("frames") is not None:
        try:
            frames = parse_frames(data["frames"])
        except ValueError as error:
            problems.add(("frames",), str(error))
    order = [] if problems.items else _order(list(parts.nodes), upstream, problems)
    if problems.items:  # (cycles are looked for once everything else is valid)
        raise GraphError.collect(problems.items)
    return Graph(
        path=file,
        nodes={n: parts.nodes[n] for n in order},
        frames=frames,
        outputs=outputs,
        out=out,
        description=str(data.get("description") or ""),
        missing=problems.missing,
        values={n: values[n] for n in order if n in values},
    )


def _read_nodes(
    raw_nodes: dict[Any, Any], values: Mapping[str, Any], problems: _Problems, out: Path
) -> _Parts:
    """Step 1: each node's variant and parameters, its raw wiring, aliases and values."""
    parts = _Parts(raw_nodes)
    aliases: dict[str, str] = {}
    for name, entry in raw_nodes.items():
        here = ("nodes", name)
        if not isinstance(name, str) or not NODE_NAME.match(name):
            problems.add(here, f"bad node name {name!r}: letters, digits, _ and - only")
        elif name in values:
            parts.nodes[name] = _value_node(name, entry, values[name], problems)
            parts.inputs[name] = {}
        elif isinstance(entry, str) and entry:
            aliases[name] = entry  # `name: other.port` stands for that output
        elif not isinstance(entry, dict):
            problems.add(
                here,
                f"node {name!r} must be a mapping with node:, params:, inputs:, "
                "or another node's output (an alias: `name: node.port`)",
            )
        else:
            _read_node(name, entry, parts, problems, out)
    parts.aliases = _resolve_aliases(aliases, parts.nodes, raw_nodes, problems)
    for name in values.keys() - raw_nodes.keys():  # a new node holding a value
        parts.nodes[name] = _value_node(name, None, values[name], problems)
        parts.inputs[name] = {}
    return parts


def _read_node(
    name: str, entry: dict[Any, Any], parts: _Parts, problems: _Problems, out: Path
) -> None:
    """One ``name: {node:, params:, inputs:}`` entry into ``parts`` (problems reported)."""
    here = ("nodes", name)
    for key in entry:
        if key not in NODE_KEYS:
            hint = did_you_mean(str(key), NODE_KEYS)
            problems.add(here + (key,), f"{name}: unknown key {key!r}{hint}")
    variant = entry.get("node")
    if not isinstance(variant, str) or not variant:
        problems.add(here, f"node {name!r} needs node: <registered name>")
        return
    try:
        spec = plugins.get(variant)
    except node_api.UnknownNodeError as error:
        problems.add(here + ("node",), str(error))
        return
    params = _check_params(name, spec, entry.get("params"), problems, out)
    inputs = entry.get("inputs") or {}
    if not isinstance(inputs, dict):
        problems.add(here + ("inputs",), f"{name}: inputs: must be a mapping port: source")
        inputs = {}
    parts.inputs[name] = inputs
    cache = entry.get("cache", spec.cache)
    if cache not in node_api.CACHE_POLICIES:
        choices = ", ".join(node_api.CACHE_POLICIES)
        problems.add(here + ("cache",), f"{name}: cache: must be one of {choices}, got {cache!r}")
        cache = spec.cache
    parts.nodes[name] = GraphNode(name, spec, params, {}, problems.where(*here), cache)


Upstream = dict[str, dict[str, str]]
"""The wiring: graph node -> {a node one of its inputs is wired to: that input's port}."""


def _wire(parts: _Parts, problems: _Problems) -> Upstream:
    """Step 2: every port known, wired, pointing at an existing output of the right type."""
    upstream: Upstream = {name: {} for name in parts.nodes}
    for name, graph_node in parts.nodes.items():
        spec = graph_node.spec
        for port, source in parts.inputs[name].items():
            key = ("nodes", name, "inputs", port)
            if port not in spec.inputs:
                if key not in problems.doc.inherited:
                    hint = did_you_mean(str(port), spec.inputs)
                    ports = ", ".join(spec.inputs) or "none"
                    message = f"{name}: {spec.name} has no input {port!r}{hint} (inputs: {ports})"
                    problems.add(key, message)
                continue
            wire = parts.wire(source, key, problems, f"{name}.{port}")
            if wire is None:
                continue
            produced = parts.nodes[wire.node].spec.outputs[wire.port].type
            expected = spec.inputs[port].type
            if not compatible(produced, expected):
                problems.add(
                    key,
                    f"{name}.{port} expects {type_name(expected)} but {wire} is "
                    f"{type_name(produced)}",
                )
                continue
            graph_node.inputs[port] = wire
            upstream[name][wire.node] = port
        optional = _optional_ports(spec)
        for port in spec.inputs:
            if port not in parts.inputs[name] and port not in optional:
                problems.add(
                    ("nodes", name, "inputs"),
                    f"{name}: input {port!r} ({spec.inputs[port].type_name}) of {spec.name} "
                    "is not wired",
                )
    return upstream


def _read_outputs(raw: Any, parts: _Parts, problems: _Problems) -> dict[str, Wire]:
    """Step 3: the graph's named outputs."""
    outputs: dict[str, Wire] = {}
    raw = raw or {}
    if isinstance(raw, list):
        raw = {str(item): item for item in raw}
    if not isinstance(raw, dict):
        problems.add(("outputs",), "outputs: must be a mapping name: node[.port]")
        raw = {}
    for out_name, source in raw.items():
        wire = parts.wire(source, ("outputs", out_name), problems, f"output {out_name}")
        if wire is not None:
            outputs[str(out_name)] = wire
    return outputs


def _order(names: list[str], upstream: Upstream, problems: _Problems) -> list[str]:
    """Step 4: the nodes in topological order, ties in the order of ``names`` (the
    document's); a cycle is reported at the input that closes it (and ``[]`` returned)."""
    sorter = graphlib.TopologicalSorter(upstream)
    try:
        sorter.prepare()
    except graphlib.CycleError as error:
        cycle = error.args[1]  # [a, b, ..., a]: each node feeds the next
        port = upstream[cycle[-1]][cycle[-2]]
        problems.add(("nodes", cycle[-1], "inputs", port), f"cycle: {' -> '.join(cycle)}")
        return []
    index = {name: i for i, name in enumerate(names)}
    ready: list[int] = []
    order = []
    while sorter.is_active():
        for name in sorter.get_ready():
            heapq.heappush(ready, index[name])
        name = names[heapq.heappop(ready)]
        order.append(name)
        sorter.done(name)
    return order


VALUE_NODE = "value"
"""The variant name shown for a graph node whose value was given in memory."""


def _value_node(name: str, entry: Any, value: Any, problems: _Problems) -> GraphNode:
    """A graph node that gives an in-memory value, typed like the node it replaces."""
    outputs: dict[str, node_api.Port] = {"out": node_api.Port("out", Any)}
    if isinstance(entry, dict) and isinstance(entry.get("node"), str):
        with contextlib.suppress(node_api.UnknownNodeError):
            outputs = dict(plugins.get(entry["node"]).outputs)
    if len(outputs) > 1 and not (isinstance(value, Mapping) and set(value) == set(outputs)):
        problems.add(
            ("nodes", name),
            f"{name}: the value given for it must be a dict of its outputs {sorted(outputs)}",
        )
    spec = node_api.NodeSpec(
        name=VALUE_NODE, version=1, function=_given, inputs={}, outputs=outputs, params={}
    )
    return GraphNode(name, spec, {}, {}, problems.where("nodes", name))


def _given() -> None:
    """Stands for a value given in memory (never called)."""


def _resolve_aliases(
    aliases: Mapping[str, str],
    nodes: Mapping[str, GraphNode],
    raw_nodes: Mapping[str, Any],
    problems: _Problems,
) -> dict[str, tuple[str, str]]:
    """``{alias: (node, port or "")}``: each alias followed to a real node (chains allowed)."""
    resolved: dict[str, tuple[str, str]] = {}
    for alias in aliases:
        seen = [alias]
        other, _, port = aliases[alias].partition(".")
        while other in aliases and other not in seen:
            seen.append(other)
            next_node, _, next_port = aliases[other].partition(".")
            if next_port and port:
                problems.add(("nodes", alias), f"alias {alias}: {other} names one output already")
                break
            other, port = next_node, next_port or port
        else:
            if other in seen:
                problems.add(("nodes", alias), f"alias cycle: {' -> '.join(seen + [other])}")
            elif other not in nodes:
                if other not in raw_nodes:  # (an invalid node is reported already)
                    hint = did_you_mean(other, nodes)
                    problems.add(("nodes", alias), f"alias {alias}: no node {other!r}{hint}")
            else:
                resolved[alias] = (other, port)
    return resolved


def _resolve_wire(
    source: Any,
    key: PathKey,
    nodes: dict[str, GraphNode],
    raw_nodes: Mapping[str, Any],
    problems: _Problems,
    what: str,
    aliases: Mapping[str, tuple[str, str]],
) -> Wire | None:
    if not isinstance(source, str) or not source:
        problems.add(key, f"{what}: expected node or node.port, got {source!r}")
        return None
    other, _, port = source.partition(".")
    if other in aliases:
        target, target_port = aliases[other]
        if target_port and port:
            problems.add(key, f"{what}: {other} stands for {target}.{target_port}: name no port")
            return None
        other, port = target, target_port or port
    elif other in raw_nodes and isinstance(raw_nodes[other], str):
        return None  # a broken alias: reported already
    if other not in nodes:
        if other in raw_nodes:  # exists but is invalid itself: already reported
            return None
        problems.add(key, f"{what}: no node {other!r} in the graph{did_you_mean(other, nodes)}")
        return None
    outputs = nodes[other].spec.outputs
    if not port:
        if len(outputs) != 1:
            names = ", ".join(outputs)
            problems.add(
                key,
                f"{what}: {other} ({nodes[other].spec.name}) has several outputs ({names}): "
                f"name one, e.g. {other}.{next(iter(outputs))}",
            )
            return None
        port = next(iter(outputs))
    if port not in outputs:
        hint = did_you_mean(port, outputs)
        names = ", ".join(outputs)
        problems.add(key, f"{what}: {other} has no output {port!r}{hint} (outputs: {names})")
        return None
    return Wire(other, port)


def _optional_ports(spec: node_api.NodeSpec) -> set[str]:
    """Input ports that may stay unwired (their function parameter has a default)."""
    return {name for name, port in spec.inputs.items() if port.optional}


def _check_params(
    name: str, spec: node_api.NodeSpec, raw: Any, problems: _Problems, out: Path
) -> dict[str, Any]:
    here = ("nodes", name, "params")
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        problems.add(here, f"{name}: params: must be a mapping name: value")
        raw = {}
    values: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in spec.params:
            if here + (key,) in problems.doc.inherited:
                continue
            hint = did_you_mean(str(key), spec.params)
            known = ", ".join(spec.params) or "none"
            problems.add(
                here + (key,),
                f"{name}: {spec.name} has no parameter {key!r}{hint} (parameters: {known})",
            )
            continue
        param = spec.params[key]
        where = problems.where(*here, key)
        value = expand_values(value, out)
        try:
            try:
                value = coerce(value, param.type)
            except TypeError:
                if where.text is None or isinstance(value, str):
                    raise
                value = coerce(expand_values(where.text, out), param.type)  # e.g. a str "1:30"
        except TypeError:
            problems.add(
                here + (key,),
                f"{name}: parameter {key!r} of {spec.name} must be {describe(param.type)}, "
                f"got {show_value(value)}",
            )
            continue
        values[key] = resolve_paths(value, param.type, where.folder or Path.cwd(), out)
    for key, param in spec.params.items():
        if key in values:
            continue
        if param.required:
            if key not in raw:
                message = (
                    f"{name}: {spec.name} needs parameter {key!r} ({describe(param.type)}: "
                    f"{param.doc}); set it in the graph or with --set {name}.params.{key}=..."
                )
                if problems.missing_ok:
                    problems.missing.append((problems.where(*here), message))
                else:
                    problems.add(here, message)
            continue
        default = param.default
        if isinstance(default, str):
            default = resolve_paths(expand_values(default, out), param.type, Path.cwd(), out)
        values[key] = default
    return {k: values[k] for k in spec.params if k in values}
