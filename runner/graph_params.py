"""Parameter values of graph nodes: checking them against their types, expanding
``${VARIABLES}``, resolving paths, and frame selections."""

from __future__ import annotations

import difflib
import inspect
import os
import re
import reprlib
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from ebdt.runner import extensions
from ebdt.runner.frame_selection import FrameSelection as FrameSelection  # re-exported
from ebdt.runner.frame_selection import parse_frames as parse_frames
from ebdt.runner.types import (
    InputFile,
    InputGlob,
    OutputPath,
    path_kind,
)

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


SHOWN_CHARS = 80
"""Longest value an error message shows whole (a longer one is cut)."""


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxstring, _SHORT.maxother = 3, SHOWN_CHARS, SHOWN_CHARS


def show_value(value: Any) -> str:
    """A value as an error message shows it: ``null`` or ``type value``, at most
    ``SHOWN_CHARS`` characters of the value."""
    if value is None:
        return "null"
    text = _SHORT.repr(value)
    text = text if len(text) <= SHOWN_CHARS else text[: SHOWN_CHARS - 3] + "..."
    return f"{type(value).__name__} {text}"


def expand_values(value: Any, out: Path) -> Any:
    """``value`` with ``${VARIABLES}`` expanded in every string (through lists and dicts)."""
    if isinstance(value, str):
        return expand_vars(value, out)
    if isinstance(value, list):
        return [expand_values(v, out) for v in value]
    if isinstance(value, dict):
        return {k: expand_values(v, out) for k, v in value.items()}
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


def resolve_paths(value: Any, annotation: Any, folder: Path, out: Path) -> Any:
    """Path parameters made absolute: inputs against ``folder``, outputs against ``out``.

    ``value`` has its ``${VARIABLES}`` expanded already (``expand_values``); a ``$`` left
    in it is a character of the file name (``price$.obj``, or a variable nobody set) and
    the path is resolved all the same.
    """
    kind = _path_kind(annotation)
    if kind is None or value is None:
        return value
    base = out if kind is OutputPath else folder
    if isinstance(value, list):
        return [resolve_paths(v, annotation, folder, out) for v in value]
    if isinstance(value, dict):  # e.g. dict[int, InputFile]: frame -> file
        return {k: resolve_paths(v, annotation, folder, out) for k, v in value.items()}
    if isinstance(value, str) and value:
        path = Path(value).expanduser()
        return str(path if path.is_absolute() else base / path)
    return value


def did_you_mean(name: str, choices: Iterable[Any]) -> str:
    """`` (did you mean 'x'?)`` for the choices close to ``name``, or ``""``."""
    close = difflib.get_close_matches(name, [str(c) for c in choices], n=3, cutoff=0.6)
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
