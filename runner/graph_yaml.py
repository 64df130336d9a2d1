"""Reading a graph's YAML keeping where every key came from (file and line)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ebdt.runner.graph_model import GraphError, PathKey, Where

# --------------------------------------------------------------------------------------
# Reading YAML with line numbers


@dataclass
class Doc:
    """A parsed document (plain Python data) and where each key path came from."""

    data: dict[str, Any]
    where: dict[PathKey, Where]
    inherited: set[PathKey] = field(default_factory=set)  # dropped if the variant lacks them


def read_yaml(path: Path) -> Doc:
    """A graph file as a ``Doc`` (data plus the file and line of every key)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise GraphError(path, None, f"cannot read graph: {error.strerror or error}") from None
    except UnicodeDecodeError as error:
        bad_line = path.read_bytes()[: error.start].count(b"\n") + 1
        raise GraphError(path, bad_line, "not a text file (UTF-8): a YAML graph expected") from None
    try:
        loader = yaml.SafeLoader(text)
    except yaml.YAMLError as error:  # a character YAML does not allow
        raise GraphError(path, None, f"YAML syntax error: {_short(error)}") from None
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
        raise GraphError(path, None, f"YAML syntax error: {_short(error)}") from None
    except RecursionError:
        raise GraphError(path, None, "YAML nested too deeply") from None
    finally:
        loader.dispose()
    if not isinstance(data, dict):
        raise GraphError(path, 1, "a graph file must be a mapping (nodes:, include:, ...)")
    where.setdefault((), Where(str(path), 1, path.parent))
    return Doc(data, where)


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


def _short(error: Exception) -> str:
    """An error's message on one line, at most 200 characters."""
    text = " ".join(str(error).split())
    return text if len(text) <= 200 else text[:197] + "..."
