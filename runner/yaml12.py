"""The one YAML dialect of graph files and of ``--set``, ``--grid`` and ``--frames``
values: YAML 1.2 numbers, bounded documents, and values written back exactly.

PyYAML implements YAML 1.1, where ``1e-3`` is a string, ``017`` is octal 15 and ``1:30``
is base-60 90. Numbers here are YAML 1.2's (its core schema): ``[-+]?[0-9]+`` (decimal,
``017`` is 17), ``0o17`` and ``0x1F`` are integers; ``1e-3``, ``1E+3``, ``.5``, ``-2.``,
``.inf``, ``-.inf`` and ``.nan`` are floats. Null and booleans are read as before
(``yes``/``no``/``on``/``off`` are booleans too); timestamps and ``=`` stay strings.

A document is bounded while it is composed, before anything is built from it: at most
``MAX_NODES`` nodes, an alias counting as every node it stands for (so an alias "bomb"
is refused after one reading, each alias looked at once), at most ``MAX_DEPTH`` levels
of nesting, and no alias inside the node it names (a structure containing itself).
"""

from __future__ import annotations

import math
import re
from typing import Any

import yaml
from yaml.composer import Composer
from yaml.constructor import ConstructorError, SafeConstructor
from yaml.events import AliasEvent
from yaml.nodes import Node, ScalarNode
from yaml.parser import Parser
from yaml.reader import Reader
from yaml.resolver import BaseResolver
from yaml.scanner import Scanner

MAX_NODES = 100_000
"""Most nodes of one document (a graph file, a ``--set`` value), aliases expanded."""
MAX_DEPTH = 32
"""Most levels of nesting of one document (a graph's root mapping is level 1)."""

INT_TAG = "tag:yaml.org,2002:int"
FLOAT_TAG = "tag:yaml.org,2002:float"
_DECIMAL = re.compile(r"[-+]?[0-9]+")
_INT = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_FLOAT = re.compile(
    r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
)


class YamlError(ValueError, yaml.YAMLError):
    """A document that is not valid YAML or goes past a limit: ``message`` on one line
    (no excerpt of the text), ``line`` 1-based or None."""

    def __init__(self, message: str, line: int | None = None) -> None:
        super().__init__(message)
        self.message, self.line = message, line


class Resolver(BaseResolver):
    """Plain scalars' types: YAML 1.2 core numbers, PyYAML's null, booleans and ``<<``."""


Resolver.add_implicit_resolver(
    "tag:yaml.org,2002:bool",
    re.compile(r"^(?:yes|Yes|YES|no|No|NO|true|True|TRUE|false|False|FALSE|on|On|ON|off|Off|OFF)$"),
    list("yYnNtTfFoO"),
)
Resolver.add_implicit_resolver(INT_TAG, _INT, list("-+0123456789"))
Resolver.add_implicit_resolver(FLOAT_TAG, _FLOAT, list("-+.0123456789"))
Resolver.add_implicit_resolver(
    "tag:yaml.org,2002:null", re.compile(r"^(?:~|null|Null|NULL|)$"), ["~", "n", "N", ""]
)
Resolver.add_implicit_resolver("tag:yaml.org,2002:merge", re.compile(r"^<<$"), ["<"])


class Constructor(SafeConstructor):
    """PyYAML's safe constructor with YAML 1.2 integers and floats."""

    def construct_int(self, node: ScalarNode) -> int:
        """``[-+]?[0-9]+`` in base 10, ``0o`` octal, ``0x`` hexadecimal."""
        text = str(self.construct_scalar(node))
        try:
            if text.startswith(("0o", "0x")):
                return int(text[2:], 8 if text[1] == "o" else 16)
            if _DECIMAL.fullmatch(text):
                return int(text)
        except ValueError:  # more digits than Python converts (sys.get_int_max_str_digits)
            raise ConstructorError(None, None, "integer too long", node.start_mark) from None
        raise ConstructorError(None, None, "not a YAML 1.2 integer", node.start_mark)

    def construct_float(self, node: ScalarNode) -> float:
        """A YAML 1.2 float: ``1e-3``, ``.5``, ``-2.``, ``.inf``, ``.nan``."""
        text = str(self.construct_scalar(node))
        if not _FLOAT.match(text):
            raise ConstructorError(None, None, "not a YAML 1.2 float", node.start_mark)
        if text.lstrip("+-").lower() in (".inf", ".nan"):
            value = math.inf if "i" in text.lower() else math.nan
            return -value if text.startswith("-") else value
        return float(text)


Constructor.add_constructor(INT_TAG, Constructor.construct_int)
Constructor.add_constructor(FLOAT_TAG, Constructor.construct_float)


class BoundedComposer(Composer):
    """PyYAML's composer counting nodes (aliases expanded) and depth as it goes."""

    def __init__(self) -> None:
        super().__init__()
        self.node_count = 0
        self.depth = 0
        self.sizes: dict[int, int] = {}  # id(node) -> its nodes, aliases expanded

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        if self.check_event(AliasEvent):
            event = self.peek_event()
            target = self.anchors.get(event.anchor)
            if target is not None:
                size = self.sizes.get(id(target))
                if size is None:
                    raise _limit(f"alias *{_name(event.anchor)} inside the node it names", event)
                self._add(size, event)
            return super().compose_node(parent, index)
        event = self.peek_event()
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise _limit(f"nested more than {MAX_DEPTH} levels deep", event)
        before = self.node_count
        self._add(1, event)
        node = super().compose_node(parent, index)
        self.depth -= 1
        self.sizes[id(node)] = self.node_count - before
        return node

    def _add(self, count: int, event: Any) -> None:
        self.node_count += count
        if self.node_count > MAX_NODES:
            raise _limit(
                f"more than {MAX_NODES} values once its aliases are expanded "
                "(an alias bomb?); aliases may stand for at most that many",
                event,
            )


def _name(anchor: str) -> str:
    return anchor if len(anchor) <= 40 else anchor[:37] + "..."


def _limit(message: str, event: Any) -> YamlError:
    mark = event.start_mark
    return YamlError(message, mark.line + 1 if mark is not None else None)


class Loader(Reader, Scanner, Parser, BoundedComposer, Constructor, Resolver):
    """The bounded YAML 1.2-numbers loader (``parse_value``, ``compose``)."""

    def __init__(self, stream: str) -> None:
        Reader.__init__(self, stream)
        Scanner.__init__(self)
        Parser.__init__(self)
        BoundedComposer.__init__(self)
        Constructor.__init__(self)
        Resolver.__init__(self)


def compose(text: str) -> tuple[Loader, Node | None]:
    """The root node of one document, and its loader (to construct its scalars; call
    ``loader.dispose()`` when done). Raises ``YamlError``."""
    try:
        loader = Loader(text)
    except yaml.YAMLError as error:  # a character YAML does not allow
        raise one_line(error) from None
    try:
        return loader, loader.get_single_node()
    except yaml.YAMLError as error:
        loader.dispose()
        raise one_line(error) from None


def parse_value(text: str) -> Any:
    """One value written in YAML (``--set`` VALUE, a ``--grid`` item, ``--frames``), as
    plain Python data; ``""`` for an empty text. Raises ``YamlError``."""
    if not text.strip():
        return ""
    loader, root = compose(text)
    try:
        return loader.construct_document(root) if root is not None else None
    except yaml.YAMLError as error:
        raise one_line(error) from None
    finally:
        loader.dispose()


def one_line(error: yaml.YAMLError) -> YamlError:
    """``error`` (PyYAML's or a limit) on one line, without PyYAML's excerpt of the text."""
    if isinstance(error, YamlError):
        return error
    if isinstance(error, yaml.MarkedYAMLError):
        mark = error.problem_mark or error.context_mark
        problem = error.problem or error.context or "syntax error"
        return YamlError(f"YAML syntax error: {problem}", mark.line + 1 if mark else None)
    text = " ".join(str(error).split("\n")[0].split())  # (reader errors: no excerpt)
    return YamlError(f"YAML syntax error: {text[:200]}")


def format_value(value: Any) -> str:
    """``value`` (None, bool, int, float, str, list, dict of those) as one line of YAML
    that ``parse_value`` reads back exactly: floats by ``repr`` (shortest round trip),
    strings double-quoted with every non-ASCII or control character escaped."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    if isinstance(value, str):
        return '"' + "".join(map(_escaped, value)) + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(map(format_value, value)) + "]"
    if isinstance(value, dict):
        items = (f"{format_value(k)}: {format_value(v)}" for k, v in value.items())
        return "{" + ", ".join(items) + "}"
    raise TypeError(f"cannot write {type(value).__name__} as a YAML value")


def _escaped(char: str) -> str:
    """One character inside a YAML double-quoted scalar."""
    if char in '"\\':
        return "\\" + char
    code = ord(char)
    if 0x20 <= code < 0x7F:
        return char
    if code <= 0xFF:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code <= 0xFFFF else f"\\U{code:08x}"
