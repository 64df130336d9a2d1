"""What the applications built on the runner add to it, found through entry points.

The runner knows no application by name. An application package declares, in its
``pyproject.toml``::

    [project.entry-points."ebdt.nodes"]        # modules (or packages) of nodes
    [project.entry-points."ebdt.commands"]     # register(subcommands) -> example lines
    [project.entry-points."ebdt.graphs"]       # packages holding ready YAML graphs
    [project.entry-points."ebdt.variables"]    # NAME = module:function() -> default value

``ebdt.variables`` give defaults to ``${NAME}`` in graph files when the environment does
not set ``NAME`` (for example where a data folder usually is).
"""

from __future__ import annotations

import importlib.metadata
import importlib.resources
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

COMMANDS = "ebdt.commands"
GRAPHS = "ebdt.graphs"
VARIABLES = "ebdt.variables"


@cache
def entry_points(group: str) -> tuple[importlib.metadata.EntryPoint, ...]:
    """The installed entry points of ``group``, sorted by name (read once per process)."""
    return tuple(sorted(importlib.metadata.entry_points(group=group), key=lambda e: e.name))


def commands() -> list[Callable[..., Any]]:
    """The ``register(subcommands)`` functions of the installed applications."""
    return [point.load() for point in entry_points(COMMANDS)]


def graph_folders() -> list[Path]:
    """The folders of packaged graphs, one per ``ebdt.graphs`` entry point."""
    folders = []
    for point in entry_points(GRAPHS):
        folders.append(Path(str(importlib.resources.files(point.value))))
    return folders


def variable_default(name: str) -> str | None:
    """The default of ``${name}`` from the ``ebdt.variables`` entry point of that name."""
    for point in entry_points(VARIABLES):
        if point.name == name:
            value = point.load()()
            return None if value is None else str(value)
    return None
