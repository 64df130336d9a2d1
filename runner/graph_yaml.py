"""Reading a graph's YAML keeping where every key came from (file and line)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ebdt.runner import yaml12
from ebdt.runner.graph_model import GraphError, PathKey, Where

# --------------------------------------------------------------------------------------
# Reading YAML with line numbers


@dataclass
class Doc:
    """A parsed document (plain Python data) and where each key path came from."""

    data: dict[str, Any]
    where: dict[PathKey, Where]
    inherited: set[PathKey] = field(default_factory=set)  # dropped if the variant lacks them


MAX_GRAPH_BYTES = 4 * 2**20
"""Largest graph file read (4 MiB: a graph of ``yaml12.MAX_NODES`` values is smaller)."""

TOP_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]{0,63}")
"""What a graph's top-level key looks like; a file with other keys is no graph."""


def read_yaml(path: Path) -> Doc:
    """A graph file as a ``Doc`` (data plus the file and line of every key).

    A file that is no graph (unreadable, not UTF-8 text, not YAML, not a mapping of
    names) is refused without quoting it: an ``include:`` of a private file must not
    show its lines in the errors.
    """
    try:
        if path.stat().st_size > MAX_GRAPH_BYTES:
            raise GraphError(path, None, f"not a graph: larger than {MAX_GRAPH_BYTES} bytes")
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise GraphError(path, None, f"cannot read graph: {error.strerror or error}") from None
    except UnicodeDecodeError as error:
        bad_line = path.read_bytes()[: error.start].count(b"\n") + 1
        raise GraphError(path, bad_line, "not a text file (UTF-8): a YAML graph expected") from None
    loader = None
    try:
        loader, root = yaml12.compose(text)
        _check_graph_root(root, path)
        where: dict[PathKey, Where] = {}
        data = _construct(loader, root, (), where, path) if root is not None else {}
    except yaml.YAMLError as error:  # (a limit, or a constructor's: a bad tag, ...)
        problem = yaml12.one_line(error)
        raise GraphError(path, problem.line, problem.message) from None
    except RecursionError:
        raise GraphError(path, None, "YAML nested too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()
    where.setdefault((), Where(str(path), 1, path.parent))
    return Doc(data, where)


def _check_graph_root(root: yaml.Node | None, path: Path) -> None:
    """``GraphError`` unless ``root`` is a mapping whose keys are names (quoting none)."""
    if root is not None and not isinstance(root, yaml.MappingNode):
        raise GraphError(path, 1, "a graph file must be a mapping (nodes:, include:, ...)")
    for key, _ in root.value if root is not None else ():
        if not (isinstance(key, yaml.ScalarNode) and TOP_NAME.fullmatch(key.value)):
            raise GraphError(
                path,
                key.start_mark.line + 1,
                "not a graph: a top-level key is not a name (include:, description:, "
                "frames:, nodes:, outputs:)",
            )


def _construct(
    loader: yaml12.Loader, node: yaml.Node, key: PathKey, where: dict[PathKey, Where], path: Path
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
