"""YAML graphs: loading, includes, ``--set`` overrides and validation before any work.

A graph file::

    description: what it is for   # optional, shown by `ebdt show`
    include: base.yaml            # optional (or a list); relative to this file; this
                                  # file's keys deep-merge over the included graph
    frames: "1:48"                # optional frame selection: "start:stop[:step]"
                                  # (inclusive), a number, or a list of numbers; per-frame
                                  # nodes run on these frames only (whole nodes see what
                                  # their inputs hold)
    nodes:
      transfer:
        node: transfer.sumner     # registered name (``ebdt nodes``)
        params: {anchor: centroid}
        inputs: {source_ref: load_src_ref, source: load_src.out, target: target.mesh}
    outputs:                      # optional: node outputs to report by name
      result: reconstruct

``port: other`` wires the single output of ``other`` (naming the port is required when it
has several), ``port: other.port`` a named output.

String parameters expand ``${OUT}`` (the run's output folder), any environment
variable that is set, and the variables whose defaults applications declare
(``ebdt.variables`` entry points, e.g. the mesh app's ``${EBDT_DATA}``). Relative
``InputFile`` / ``InputGlob`` parameters resolve against the folder of the YAML file that
set them (the current directory for ``--set``); relative ``OutputPath`` parameters resolve
against the output folder.

When a node's variant changes (``node:`` in an including file, or ``--set x.node=...``),
the parameters and inputs it inherited that the new variant does not declare are dropped
instead of being reported as unknown; the including file's own keys are always checked.

Every problem is a ``GraphError`` naming the file and line (or the ``--set`` argument).
"""

from __future__ import annotations

import contextlib
import difflib
import inspect
import os
import re
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import networkx as nx
import yaml

from ebdt.runner import extensions, plugins
from ebdt.runner import node as node_api
from ebdt.runner.types import (
    InputFile,
    InputGlob,
    OutputPath,
    compatible,
    path_kind,
    type_name,
)

TOP_KEYS = ("include", "description", "frames", "nodes", "outputs")
NODE_KEYS = ("node", "params", "inputs")
NODE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")

PathKey = tuple[Any, ...]


@dataclass(frozen=True)
class Where:
    """Where a value came from: a file and line, or a ``--set`` argument (no line)."""

    file: str
    line: int | None = None
    folder: Path | None = None  # base folder for relative paths set there
    text: str | None = None  # a parameter value as written, if YAML read it as non-text

    def __str__(self) -> str:
        return f"{self.file}:{self.line}" if self.line is not None else self.file


class GraphError(Exception):
    """A graph cannot be loaded or is invalid; printed as ``FILE:LINE: message``.

    Attributes
    ----------
    file, line, message : the first problem (``line`` is None for ``--set`` errors)
    problems : list of ``(Where, message)``, every problem found
    """

    def __init__(
        self, file: str | Path, line: int | None, message: str, *, more: Sequence[Any] = ()
    ) -> None:
        self.file, self.line, self.message = str(file), line, message
        self.problems: list[tuple[Where, str]] = [(Where(str(file), line), message), *more]
        super().__init__(str(self))

    @classmethod
    def at(cls, where: Where, message: str) -> GraphError:
        """The error of one problem at ``where``."""
        return cls(where.file, where.line, message)

    @classmethod
    def collect(cls, problems: list[tuple[Where, str]]) -> GraphError:
        """One error reporting several problems (the first one gives file, line, message)."""
        (first, message), rest = problems[0], problems[1:]
        return cls(first.file, first.line, message, more=rest)

    def __str__(self) -> str:
        return "\n".join(f"{where}: {message}" for where, message in self.problems)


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

    @property
    def variant(self) -> str:
        """The registered node name this graph node runs."""
        return self.spec.name


@dataclass
class Graph:
    """A validated graph: nodes in topological order, ready to run."""

    path: Path
    nodes: dict[str, GraphNode]
    frames: list[int] | None
    outputs: dict[str, Wire]
    dag: nx.DiGraph
    out: Path
    files: list[Path] = field(default_factory=list)  # the YAML files read (includes first)
    description: str = ""
    values: dict[str, Any] = field(default_factory=dict)
    """In-memory inputs: graph node -> the value it gives (``load_graph(values=...)``)."""
    missing: list[tuple[Where, str]] = field(default_factory=list)
    """Required parameters left unset (only with ``load_graph(..., missing_ok=True)``):
    such a graph can be shown but not run."""

    def upstream(self, name: str) -> list[str]:
        """The graph nodes ``name`` depends on, transitively, in topological order."""
        ancestors = nx.ancestors(self.dag, name)
        return [n for n in self.nodes if n in ancestors]


# --------------------------------------------------------------------------------------
# Reading YAML with line numbers


@dataclass
class _Doc:
    """A parsed document (plain Python data) and where each key path came from."""

    data: dict[str, Any]
    where: dict[PathKey, Where]
    inherited: set[PathKey] = field(default_factory=set)  # dropped if the variant lacks them


def _read_yaml(path: Path) -> _Doc:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise GraphError(path, None, f"cannot read graph: {error.strerror or error}") from None
    loader = yaml.SafeLoader(text)
    try:
        root = loader.get_single_node()
        where: dict[PathKey, Where] = {}
        data = _construct(loader, root, (), where, path) if root is not None else {}
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = error.problem or error.context or "syntax error"
        raise GraphError(path, line, f"YAML syntax error: {problem}") from None
    except yaml.YAMLError as error:
        raise GraphError(path, None, f"YAML syntax error: {error}") from None
    finally:
        loader.dispose()
    if not isinstance(data, dict):
        raise GraphError(path, 1, "a graph file must be a mapping (nodes:, include:, ...)")
    where.setdefault((), Where(str(path), 1, path.parent))
    return _Doc(data, where)


def _construct(
    loader: yaml.SafeLoader, node: yaml.Node, key: PathKey, where: dict[PathKey, Where], path: Path
) -> Any:
    if isinstance(node, yaml.MappingNode):
        result: dict[Any, Any] = {}
        names_only = _names_at(key)
        for key_node, value_node in node.value:
            if names_only and isinstance(key_node, yaml.ScalarNode):
                name = key_node.value  # a name, even if YAML would read `off` as False
            else:
                name = loader.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            if isinstance(name, (dict, list)):
                raise GraphError(path, line, "mapping keys must be plain names")
            if name in result:
                raise GraphError(path, line, f"duplicate key {name!r}")
            text = None
            if isinstance(value_node, yaml.ScalarNode) and value_node.style is None:
                text = value_node.value  # plain: `1:30` is base-60 90 and `no` False in YAML
            where[key + (name,)] = Where(str(path), line, path.parent, text)
            result[name] = _construct(loader, value_node, key + (name,), where, path)
        return result
    if isinstance(node, yaml.SequenceNode):
        items = []
        for index, item in enumerate(node.value):
            where[key + (index,)] = Where(str(path), item.start_mark.line + 1, path.parent)
            items.append(_construct(loader, item, key + (index,), where, path))
        return items
    if (
        isinstance(node, yaml.ScalarNode)
        and _is_reference(key)
        and node.tag != "tag:yaml.org,2002:null"
    ):
        return node.value
    return loader.construct_object(node, deep=True)


def _names_at(key: PathKey) -> bool:
    """Whether the keys of the mapping at ``key`` are names (never booleans or numbers)."""
    if key in ((), ("nodes",), ("outputs",)):
        return True
    if len(key) == 2 and key[0] == "nodes":
        return True
    return len(key) == 3 and key[0] == "nodes" and key[2] in ("params", "inputs")


def _is_reference(key: PathKey) -> bool:
    """Whether the scalar at ``key`` is a name or a node reference (kept as written)."""
    if key == ("frames",):  # "1:48" unquoted would be YAML 1.1 base-60 (108)
        return True
    if len(key) == 2 and key[0] == "outputs":
        return True
    if key[:1] == ("include",):
        return True
    if len(key) == 3 and key[0] == "nodes" and key[2] == "node":
        return True
    return len(key) == 4 and key[0] == "nodes" and key[2] == "inputs"


def _read_with_includes(path: Path, chain: tuple[Path, ...] = ()) -> tuple[_Doc, list[Path]]:
    path = path.resolve()
    doc = _read_yaml(path)
    include = doc.data.pop("include", None)
    if include is None:
        return doc, [path]
    where = doc.where.get(("include",), Where(str(path), 1))
    targets = include if isinstance(include, list) else [include]
    merged: _Doc | None = None
    files: list[Path] = []
    for target in targets:
        if not isinstance(target, str) or not target:
            raise GraphError.at(where, "include: must be a file name or a list of file names")
        target_path = (path.parent / os.path.expandvars(target)).resolve()
        if target_path in chain + (path,):
            cycle = " -> ".join(p.name for p in chain + (path, target_path))
            raise GraphError.at(where, f"include cycle: {cycle}")
        if not target_path.is_file():
            raise GraphError.at(where, f"bad include: no file {target_path}")
        base, base_files = _read_with_includes(target_path, chain + (path,))
        merged = base if merged is None else _merge(merged, base)
        files += [f for f in base_files if f not in files]
    assert merged is not None
    doc.where = {k: v for k, v in doc.where.items() if k[:1] != ("include",)}
    return _merge(merged, doc), files + [path]


def _merge(base: _Doc, over: _Doc) -> _Doc:
    """Deep-merge ``over`` onto ``base`` (mappings by key, anything else replaced)."""
    where = dict(base.where)
    inherited = set(base.inherited)

    def drop(prefix: PathKey) -> None:
        for key in [k for k in where if k[: len(prefix)] == prefix]:
            del where[key]
        inherited.difference_update({k for k in inherited if k[: len(prefix)] == prefix})

    def copy(prefix: PathKey) -> None:
        where.update({k: v for k, v in over.where.items() if k[: len(prefix)] == prefix})

    def merge(a: dict[Any, Any], b: dict[Any, Any], prefix: PathKey) -> dict[Any, Any]:
        result = dict(a)
        for key, value in b.items():
            here = prefix + (key,)
            if prefix == ("nodes",) and value is None:  # `name: null` removes a node
                result.pop(key, None)
                drop(here)
                continue
            if isinstance(value, dict) and isinstance(result.get(key), dict):
                where[here] = over.where.get(here, where.get(here))  # type: ignore[assignment]
                result[key] = merge(result[key], value, here)
            else:
                drop(here)
                result[key] = value
                copy(here)
            if len(here) == 3 and here[0] == "nodes" and key == "node":
                old = a.get("node")
                if old is not None and old != value:
                    _mark_inherited(result, prefix, b, inherited)
        return result

    data = merge(base.data, over.data, ())
    return _Doc(data, where, inherited)


def _mark_inherited(
    node: dict[str, Any], prefix: PathKey, own: dict[str, Any], inherited: set[PathKey]
) -> None:
    for section in ("params", "inputs"):
        mine = own.get(section) if isinstance(own.get(section), dict) else {}
        values = node.get(section)
        if isinstance(values, dict):
            inherited.update(prefix + (section, k) for k in values if k not in mine)


# --------------------------------------------------------------------------------------
# --set overrides


def _apply_override(doc: _Doc, text: str) -> None:
    where = Where(f"--set {text}", None, Path.cwd(), text.partition("=")[2].strip())
    if "=" not in text:
        raise GraphError.at(where, "expected NODE.KEY=VALUE, e.g. weights.params.beta=2")
    dotted, raw = text.split("=", 1)
    parts = dotted.strip().split(".")
    if parts == ["frames"]:
        text = raw.strip()
        doc.data["frames"] = _yaml_scalar(text, where) if text.startswith("[") else text
        doc.where[("frames",)] = where
        return
    if parts[0] == "outputs" and len(parts) == 2 and parts[1]:
        outputs = doc.data.setdefault("outputs", {})
        if not isinstance(outputs, dict):
            raise GraphError.at(where, "the graph's outputs: is not a mapping")
        outputs[parts[1]] = raw.strip()
        doc.where[("outputs", parts[1])] = where
        return
    nodes = doc.data.setdefault("nodes", {})
    if not isinstance(nodes, dict):
        raise GraphError.at(where, "the graph's nodes: is not a mapping")
    if len(parts) < 2 or not all(parts):
        raise GraphError.at(
            where, "expected NODE.node=NAME, NODE.params.NAME=VALUE or NODE.inputs.PORT=SOURCE"
        )
    name, section, rest = parts[0], parts[1], parts[2:]
    if name not in nodes and not (section == "node" and not rest):
        raise GraphError.at(where, f"no node {name!r} in the graph{_did_you_mean(name, nodes)}")
    entry = nodes.setdefault(name, {})
    if isinstance(entry, str) and section == "node" and not rest:
        entry = nodes[name] = {}  # an alias becomes a node of its own
    if not isinstance(entry, dict):
        raise GraphError.at(where, f"node {name!r} is not a mapping in the graph")
    if section == "node" and not rest:
        old = entry.get("node")
        entry["node"] = raw.strip()
        doc.where[("nodes", name, "node")] = where
        doc.where.setdefault(("nodes", name), where)
        if old is not None and old != entry["node"]:
            _mark_inherited(entry, ("nodes", name), {}, doc.inherited)
        return
    if section not in ("params", "inputs"):
        choices = ", ".join(NODE_KEYS)
        raise GraphError.at(where, f"unknown key {section!r} (expected one of {choices})")
    if len(rest) != 1:
        raise GraphError.at(where, f"expected {name}.{section}.NAME=VALUE")
    values = entry.setdefault(section, {})
    if not isinstance(values, dict):
        raise GraphError.at(where, f"{name}.{section} is not a mapping in the graph")
    value = _yaml_scalar(raw, where) if section == "params" else raw.strip()
    values[rest[0]] = value
    key = ("nodes", name, section, rest[0])
    doc.where = {k: v for k, v in doc.where.items() if k[: len(key)] != key}
    doc.where[key] = where
    doc.where.setdefault(("nodes", name, section), where)
    doc.inherited.discard(key)


def _yaml_scalar(raw: str, where: Where) -> Any:
    try:
        return yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as error:
        raise GraphError.at(where, f"cannot parse value: {error}") from None


# --------------------------------------------------------------------------------------
# Validation


def load_graph(
    path: str | os.PathLike[str] | Mapping[str, Any],
    overrides: Iterable[str] = (),
    *,
    out: str | os.PathLike[str] | None = None,
    missing_ok: bool = False,
    values: Mapping[str, Any] | None = None,
) -> Graph:
    """Read, merge, override and validate a graph; raises ``GraphError`` on any problem.

    Parameters
    ----------
    path : a YAML file, the name of a packaged graph (``demo`` -> graphs/demo.yaml), or
        the graph itself as a dict (as its YAML would read; ``include:`` names a packaged
        graph or a file relative to the current directory)
    overrides : ``--set`` strings, applied in order before validation
    out : the run's output folder (``${OUT}``; base of relative OutputPath parameters);
        default the current directory
    missing_ok : list required parameters left unset in ``Graph.missing`` instead of
        raising (to show or inspect a packaged graph without its input files)
    values : in-memory inputs: ``{node name: value}`` makes that node give ``value``
        instead of computing it (keeping its output type, so the wiring is still
        checked); a node with several outputs takes ``{port: value}``. ``Frames`` ports
        take a ``Frames``, a ``{frame: value}`` dict or a list (frames 0, 1, ...).
    """
    if isinstance(path, Mapping):
        file = Path.cwd() / "<dict>"
        doc, files = _from_dict(path, file)
    else:
        file = resolve_graph_path(path)
        doc, files = _read_with_includes(file)
    for text in overrides:
        _apply_override(doc, text)
    out_folder = Path(out if out is not None else ".").resolve()
    graph = _validate(doc, file, out_folder, missing_ok, dict(values or {}))
    graph.files = files
    return graph


def resolve_graph_path(path: str | os.PathLike[str]) -> Path:
    """A graph argument as a file: an existing path, else a packaged graph name."""
    candidate = Path(path)
    if candidate.is_file():
        return candidate.resolve()
    name = candidate.name if candidate.suffix in (".yaml", ".yml") else candidate.name + ".yaml"
    if candidate.parent == Path("."):
        packaged = packaged_graphs().get(name)
        if packaged is not None:
            return packaged
    known = ", ".join(p.removesuffix(".yaml") for p in packaged_graphs())
    raise GraphError(path, None, f"no such graph file (packaged graphs: {known})")


def packaged_graphs() -> dict[str, Path]:
    """The YAML graphs the installed applications ship (``ebdt.graphs`` entry points), by
    file name (the first application's wins on a clash)."""
    found: dict[str, Path] = {}
    for folder in extensions.graph_folders():
        for path in sorted(folder.glob("*.yaml")):
            found.setdefault(path.name, path)
    return dict(sorted(found.items()))


class _Problems:
    def __init__(self, doc: _Doc, file: Path, missing_ok: bool = False) -> None:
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


def _validate(
    doc: _Doc,
    file: Path,
    out: Path,
    missing_ok: bool = False,
    values: Mapping[str, Any] | None = None,
) -> Graph:
    problems = _Problems(doc, file, missing_ok)
    values = dict(values or {})
    data = doc.data
    for key in data:
        if key not in TOP_KEYS:
            problems.add((key,), f"unknown key {key!r}{_did_you_mean(str(key), TOP_KEYS)}")
    raw_nodes = data.get("nodes") or {}
    if not isinstance(raw_nodes, dict):
        problems.add(("nodes",), "nodes: must be a mapping of node names")
        raw_nodes = {}

    # 1. Node variants, parameters and raw wiring.
    nodes: dict[str, GraphNode] = {}
    raw_inputs: dict[str, dict[str, Any]] = {}
    aliases: dict[str, str] = {}
    for name, entry in raw_nodes.items():
        here = ("nodes", name)
        if not isinstance(name, str) or not NODE_NAME.match(name):
            problems.add(here, f"bad node name {name!r}: letters, digits, _ and - only")
            continue
        if name in values:
            nodes[name] = _value_node(name, entry, values[name], problems)
            raw_inputs[name] = {}
            continue
        if isinstance(entry, str) and entry:
            aliases[name] = entry  # `name: other.port` stands for that output
            continue
        if not isinstance(entry, dict):
            problems.add(
                here,
                f"node {name!r} must be a mapping with node:, params:, inputs:, "
                "or another node's output (an alias: `name: node.port`)",
            )
            continue
        for key in entry:
            if key not in NODE_KEYS:
                hint = _did_you_mean(str(key), NODE_KEYS)
                problems.add(here + (key,), f"{name}: unknown key {key!r}{hint}")
        variant = entry.get("node")
        if not isinstance(variant, str) or not variant:
            problems.add(here, f"node {name!r} needs node: <registered name>")
            continue
        try:
            spec = plugins.get(variant)
        except node_api.UnknownNodeError as error:
            problems.add(here + ("node",), str(error))
            continue
        params = _check_params(name, spec, entry.get("params"), problems, out)
        inputs = entry.get("inputs") or {}
        if not isinstance(inputs, dict):
            problems.add(here + ("inputs",), f"{name}: inputs: must be a mapping port: source")
            inputs = {}
        raw_inputs[name] = inputs
        nodes[name] = GraphNode(name, spec, params, {}, problems.where(*here))

    resolved = _resolve_aliases(aliases, nodes, raw_nodes, problems)

    for name in values.keys() - raw_nodes.keys():  # a new node holding a value
        nodes[name] = _value_node(name, None, values[name], problems)
        raw_inputs[name] = {}

    # 2. Wiring: every port known, wired, pointing at an existing output of the right type.
    dag = nx.DiGraph()
    dag.add_nodes_from(nodes)
    for name, graph_node in nodes.items():
        spec = graph_node.spec
        for port, source in raw_inputs[name].items():
            key = ("nodes", name, "inputs", port)
            if port not in spec.inputs:
                if key in doc.inherited:
                    continue
                hint = _did_you_mean(str(port), spec.inputs)
                ports = ", ".join(spec.inputs) or "none"
                problems.add(
                    key, f"{name}: {spec.name} has no input {port!r}{hint} (inputs: {ports})"
                )
                continue
            wire = _resolve_wire(
                source, key, nodes, raw_nodes, problems, f"{name}.{port}", resolved
            )
            if wire is None:
                continue
            produced = nodes[wire.node].spec.outputs[wire.port].type
            expected = spec.inputs[port].type
            if not compatible(produced, expected):
                problems.add(
                    key,
                    f"{name}.{port} expects {type_name(expected)} but {wire} is "
                    f"{type_name(produced)}",
                )
                continue
            graph_node.inputs[port] = wire
            dag.add_edge(wire.node, name, port=port)
        optional = _optional_ports(spec)
        for port in spec.inputs:
            if port not in raw_inputs[name] and port not in optional:
                problems.add(
                    ("nodes", name, "inputs"),
                    f"{name}: input {port!r} ({spec.inputs[port].type_name}) of {spec.name} "
                    "is not wired",
                )

    # 3. Outputs and frames.
    outputs: dict[str, Wire] = {}
    raw_outputs = data.get("outputs") or {}
    if isinstance(raw_outputs, list):
        raw_outputs = {str(item): item for item in raw_outputs}
    if not isinstance(raw_outputs, dict):
        problems.add(("outputs",), "outputs: must be a mapping name: node[.port]")
        raw_outputs = {}
    for out_name, source in raw_outputs.items():
        wire = _resolve_wire(
            source,
            ("outputs", out_name),
            nodes,
            raw_nodes,
            problems,
            f"output {out_name}",
            resolved,
        )
        if wire is not None:
            outputs[str(out_name)] = wire
    frames = None
    if data.get("frames") is not None:
        try:
            frames = parse_frames(data["frames"])
        except ValueError as error:
            problems.add(("frames",), str(error))

    # 4. Cycles.
    if not problems.items and not nx.is_directed_acyclic_graph(dag):
        cycle = nx.find_cycle(dag)
        names = [edge[0] for edge in cycle] + [cycle[0][0]]
        first = cycle[-1]
        problems.add(
            ("nodes", first[1], "inputs", dag.edges[first]["port"]),
            f"cycle: {' -> '.join(names)}",
        )

    if problems.items:
        raise GraphError.collect(problems.items)
    order = list(nx.lexicographical_topological_sort(dag, key=list(nodes).index))
    return Graph(
        path=file,
        nodes={n: nodes[n] for n in order},
        frames=frames,
        outputs=outputs,
        dag=dag,
        out=out,
        description=str(data.get("description") or ""),
        missing=problems.missing,
        values={n: values[n] for n in order if n in values},
    )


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


def _from_dict(data: Mapping[str, Any], file: Path) -> tuple[_Doc, list[Path]]:
    """A graph given as a dict, as if read from ``file``; includes are followed."""
    import copy

    doc = _Doc(copy.deepcopy(dict(data)), {(): Where("<dict>", None, Path.cwd())})
    include = doc.data.pop("include", None)
    if include is None:
        return doc, []
    merged: _Doc | None = None
    files: list[Path] = []
    for target in include if isinstance(include, list) else [include]:
        path = Path(target)
        base, base_files = _read_with_includes(
            path.resolve() if path.is_file() else resolve_graph_path(str(target))
        )
        merged = base if merged is None else _merge(merged, base)
        files += base_files
    assert merged is not None
    return _merge(merged, doc), files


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
                    hint = _did_you_mean(other, nodes)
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
        problems.add(key, f"{what}: no node {other!r} in the graph{_did_you_mean(other, nodes)}")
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
        hint = _did_you_mean(port, outputs)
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
            hint = _did_you_mean(str(key), spec.params)
            known = ", ".join(spec.params) or "none"
            problems.add(
                here + (key,),
                f"{name}: {spec.name} has no parameter {key!r}{hint} (parameters: {known})",
            )
            continue
        param = spec.params[key]
        where = problems.where(*here, key)
        value = _expand(value, out)
        try:
            try:
                value = coerce(value, param.type)
            except TypeError:
                if where.text is None or isinstance(value, str):
                    raise
                value = coerce(_expand(where.text, out), param.type)  # e.g. a str "1:30"
        except TypeError:
            problems.add(
                here + (key,),
                f"{name}: parameter {key!r} of {spec.name} must be {describe(param.type)}, "
                f"got {_show(value)}",
            )
            continue
        values[key] = _resolve_paths(value, param.type, where.folder or Path.cwd(), out)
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
            default = _resolve_paths(_expand(default, out), param.type, Path.cwd(), out)
        values[key] = default
    return {k: values[k] for k in spec.params if k in values}


# --------------------------------------------------------------------------------------
# Parameter values


def coerce(value: Any, annotation: Any) -> Any:
    """``value`` checked against a parameter annotation (ints become floats for float).

    Raises ``TypeError`` when the value does not fit.
    """
    if annotation is Any or annotation is inspect.Parameter.empty:
        return value
    origin = get_origin(annotation)
    args = get_args(annotation)
    if origin is Annotated:
        return coerce(value, args[0])
    if origin is Literal:
        for choice in args:
            if value == choice and type(value) is type(choice):
                return value
        raise TypeError
    if origin in (Union, types.UnionType):
        for option in args:
            try:
                return coerce(value, option)
            except TypeError:
                continue
        raise TypeError
    if annotation is type(None) or annotation is None:
        if value is None:
            return None
        raise TypeError
    if annotation is InputGlob:
        if isinstance(value, str) or (
            isinstance(value, list) and value and all(isinstance(v, str) for v in value)
        ):
            return value
        raise TypeError
    if annotation is bool:
        if isinstance(value, bool):
            return value
        raise TypeError
    if annotation is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise TypeError
    if annotation is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise TypeError
    if isinstance(annotation, type) and issubclass(annotation, str):
        if isinstance(value, str):
            return value
        raise TypeError
    if annotation is Path:
        if isinstance(value, str):
            return value
        raise TypeError
    if origin in (list, tuple, Sequence, typing.Sequence) or annotation in (list, tuple):
        if not isinstance(value, list):
            raise TypeError
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise TypeError
            return [coerce(v, a) for v, a in zip(value, args, strict=True)]
        item = args[0] if args else Any
        return [coerce(v, item) for v in value]
    if origin in (dict, Mapping, typing.Mapping) or annotation is dict:
        if not isinstance(value, dict):
            raise TypeError
        item = args[1] if len(args) == 2 else Any
        return {k: coerce(v, item) for k, v in value.items()}
    if isinstance(annotation, type):
        if isinstance(value, annotation):
            return value
        raise TypeError
    return value


def describe(annotation: Any) -> str:
    """A parameter type for people: ``float``, ``one of 'left', 'right'``, ``int or null``."""
    origin = get_origin(annotation)
    args = get_args(annotation)
    if annotation is Any:
        return "any value"
    if origin is Annotated:
        return describe(args[0])
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (Union, types.UnionType):
        return " or ".join(describe(a) for a in args)
    if annotation is type(None) or annotation is None:
        return "null"
    if annotation is InputFile:
        return "a file path"
    if annotation is InputGlob:
        return "a glob pattern or a list of paths"
    if annotation is OutputPath:
        return "an output path"
    if origin in (list, tuple, Sequence, typing.Sequence):
        return f"a list of {describe(args[0])}" if args else "a list"
    if origin in (dict, Mapping, typing.Mapping):
        return "a mapping"
    if annotation is list or annotation is tuple:
        return "a list"
    return getattr(annotation, "__name__", str(annotation))


def _show(value: Any) -> str:
    if value is None:
        return "null"
    return f"{type(value).__name__} {value!r}"


def _expand(value: Any, out: Path) -> Any:
    if isinstance(value, str):
        return expand_vars(value, out)
    if isinstance(value, list):
        return [_expand(v, out) for v in value]
    if isinstance(value, dict):
        return {k: _expand(v, out) for k, v in value.items()}
    return value


_VARIABLE = re.compile(r"\$(\w+)|\$\{(\w+)\}")


def expand_vars(text: str, out: Path | None = None) -> str:
    """Expand ``$NAME`` / ``${NAME}``: OUT, the environment, then the defaults that
    applications declare (``ebdt.variables`` entry points)."""

    def replace(match: re.Match[str]) -> str:
        name = match.group(1) or match.group(2)
        if name == "OUT" and out is not None:
            return str(out)
        if name in os.environ:
            return os.environ[name]
        default = extensions.variable_default(name)
        return default if default is not None else match.group(0)

    return _VARIABLE.sub(replace, text)


_path_kind = path_kind


def _resolve_paths(value: Any, annotation: Any, folder: Path, out: Path) -> Any:
    kind = _path_kind(annotation)
    if kind is None or value is None:
        return value
    base = out if kind is OutputPath else folder
    if isinstance(value, list):
        return [_resolve_paths(v, annotation, folder, out) for v in value]
    if isinstance(value, dict):  # e.g. dict[int, InputFile]: frame -> file
        return {k: _resolve_paths(v, annotation, folder, out) for k, v in value.items()}
    if isinstance(value, str) and value and "$" not in value:
        path = Path(value).expanduser()
        return str(path if path.is_absolute() else base / path)
    return value


def parse_frames(value: Any) -> list[int]:
    """A frame selection: ``"1:48"`` (inclusive), ``"1:48:2"``, ``7``, ``[1, 5, 9]``."""
    if isinstance(value, bool):
        raise ValueError(f"frames: expected 'start:stop', a number or a list, got {value!r}")
    if isinstance(value, int):
        return [value]
    if isinstance(value, list) and all(
        isinstance(v, int) and not isinstance(v, bool) for v in value
    ):
        return sorted(set(value))
    if isinstance(value, str):
        text = value.strip()
        try:
            if "," in text:
                return sorted({int(v) for v in text.split(",")})
            if ":" not in text:
                return [int(text)]
            parts = [int(p) for p in text.split(":")]
        except ValueError:
            parts = []
        if len(parts) in (2, 3):
            step = parts[2] if len(parts) == 3 else 1
            if step > 0 and parts[1] >= parts[0]:
                return list(range(parts[0], parts[1] + 1, step))
    raise ValueError(
        f"frames: expected 'start:stop' (inclusive, start <= stop), 'start:stop:step', "
        f"a number or a list of numbers, got {value!r}"
    )


def _did_you_mean(name: str, choices: Iterable[Any]) -> str:
    close = difflib.get_close_matches(name, [str(c) for c in choices], n=3, cutoff=0.6)
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""


__all__ = [
    "Graph",
    "GraphError",
    "GraphNode",
    "Where",
    "Wire",
    "coerce",
    "describe",
    "load_graph",
    "parse_frames",
]
