"""Composing a graph document: ``include:`` (deep merge), ``--set`` overrides and graphs
given as dicts."""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ebdt.runner import extensions
from ebdt.runner.graph_model import NODE_KEYS, GraphError, PathKey, Where
from ebdt.runner.graph_params import did_you_mean, expand_vars
from ebdt.runner.graph_yaml import Doc, read_yaml
from ebdt.runner.yaml12 import YamlError, parse_value


def read_with_includes(path: Path, chain: tuple[Path, ...] = ()) -> tuple[Doc, list[Path]]:
    """A graph file with its ``include:`` chain merged under it; and the files read."""
    path = path.resolve()
    doc = read_yaml(path)
    include = doc.data.pop("include", None)
    if include is None:
        return doc, [path]
    where = doc.where.get(("include",), Where(str(path), 1))
    targets = include if isinstance(include, list) else [include]
    merged: Doc | None = None
    files: list[Path] = []
    for target in targets:
        if not isinstance(target, str) or not target:
            raise GraphError.at(where, "include: must be a file name or a list of file names")
        target_path = (path.parent / expand_vars(target)).resolve()
        if target_path in chain + (path,):
            cycle = " -> ".join(p.name for p in chain + (path, target_path))
            raise GraphError.at(where, f"include cycle: {cycle}")
        if not target_path.is_file():
            raise GraphError.at(where, f"bad include: no file {target_path}")
        base, base_files = read_with_includes(target_path, chain + (path,))
        merged = base if merged is None else merge_docs(merged, base)
        files += [f for f in base_files if f not in files]
    assert merged is not None
    doc.where = {k: v for k, v in doc.where.items() if k[:1] != ("include",)}
    return merge_docs(merged, doc), files + [path]


def merge_docs(base: Doc, over: Doc) -> Doc:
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
    return Doc(data, where, inherited)


def _mark_inherited(
    node: dict[str, Any], prefix: PathKey, own: dict[str, Any], inherited: set[PathKey]
) -> None:
    for section in ("params", "inputs"):
        given = own.get(section)
        mine: dict[Any, Any] = given if isinstance(given, dict) else {}
        values = node.get(section)
        if isinstance(values, dict):
            inherited.update(prefix + (section, k) for k in values if k not in mine)


# --------------------------------------------------------------------------------------
# --set overrides


def apply_override(doc: Doc, text: str) -> None:
    """Apply one ``--set KEY=VALUE`` to ``doc`` (in place); ``GraphError`` names it."""
    where = Where(_set_label(text), None, Path.cwd(), text.partition("=")[2].strip())
    if "=" not in text:
        raise GraphError.at(where, "expected NODE.KEY=VALUE, e.g. weights.params.beta=2")
    dotted, raw = text.split("=", 1)
    parts = dotted.strip().split(".")
    if parts == ["frames"]:
        doc.data["frames"] = raw.strip()  # parse_frames reads it (a YAML list too)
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
        raise GraphError.at(where, f"no node {name!r} in the graph{did_you_mean(name, nodes)}")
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
    if section == "cache" and not rest:
        entry["cache"] = raw.strip()
        doc.where[("nodes", name, "cache")] = where
        return
    if section not in ("params", "inputs"):
        choices = ", ".join(NODE_KEYS)
        raise GraphError.at(where, f"unknown key {section!r} (expected one of {choices})")
    if len(rest) != 1:
        raise GraphError.at(where, f"expected {name}.{section}.NAME=VALUE")
    values = entry.setdefault(section, {})
    if not isinstance(values, dict):
        raise GraphError.at(where, f"{name}.{section} is not a mapping in the graph")
    value = _parsed(raw, where) if section == "params" else raw.strip()
    values[rest[0]] = value
    key = ("nodes", name, section, rest[0])
    doc.where = {k: v for k, v in doc.where.items() if k[: len(key)] != key}
    doc.where[key] = where
    doc.where.setdefault(("nodes", name, section), where)
    doc.inherited.discard(key)


def _parsed(raw: str, where: Where) -> Any:
    """A ``--set`` VALUE as YAML (``yaml12``: 1.2 numbers, bounded size and depth)."""
    try:
        return parse_value(raw)
    except YamlError as error:
        raise GraphError.at(where, f"cannot read the value: {error.message}") from None


SET_LABEL_CHARS = 80
"""Longest ``--set KEY=VALUE`` an error quotes whole (longer values are cut)."""


def _set_label(text: str) -> str:
    """``--set KEY=VALUE`` as errors name it, its VALUE cut when long."""
    if len(text) <= SET_LABEL_CHARS:
        return f"--set {text}"
    key, _, raw = text.partition("=")
    return f"--set {key[:SET_LABEL_CHARS]}={raw[:20]}..."


def from_dict(data: Mapping[str, Any], file: Path) -> tuple[Doc, list[Path]]:
    """A graph given as a dict, as if read from ``file``; includes are followed."""

    doc = Doc(copy.deepcopy(dict(data)), {(): Where("<dict>", None, Path.cwd())})
    include = doc.data.pop("include", None)
    if include is None:
        return doc, []
    merged: Doc | None = None
    files: list[Path] = []
    for target in include if isinstance(include, list) else [include]:
        path = Path(target)
        base, base_files = read_with_includes(
            path.resolve() if path.is_file() else resolve_graph_path(str(target))
        )
        merged = base if merged is None else merge_docs(merged, base)
        files += base_files
    assert merged is not None
    return merge_docs(merged, doc), files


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
