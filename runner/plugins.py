"""Where nodes come from: the modules that installed packages declare, imported once.

An application or a plugin names its modules of nodes in its ``pyproject.toml``::

    [project.entry-points."ebdt.nodes"]
    myplugin = "myplugin"        # a module; a package has its modules imported too

``registry()`` and ``ebdt nodes`` import them all, in the order of the entry points'
names. Looking up one node (``get``: loading a graph) imports only the module that
defines it: ``locate`` finds it in an index of the ``@node("name"`` decorators in the
declared modules' sources (read as text, nothing imported), so a run imports the node
modules (and their libraries) that its graph uses; a name the index does not know (a
node registered some other way) falls back to importing everything. The mesh app registers itself
the same way (see ``pyproject.toml``): the runner names no application.
``$EBDT_PLUGINS`` (comma-separated module names) adds modules without installing
anything: a folder of nodes on ``PYTHONPATH``, a script's helper module, the runner's toy
test nodes in a subprocess.

A module that fails to import is recorded in ``broken()`` instead of raising: graphs that
do not use its nodes still run, ``ebdt nodes`` warns, and an unknown node's error names
it. Discovery registers into the global registry even inside ``node.scoped_registry()``
(a module is imported once per process, so its nodes must outlive the scope).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import os
import pkgutil
import re
import sys
import threading

from ebdt.runner import node as node_api

GROUP = "ebdt.nodes"
"""The entry-point group of the modules of nodes (the group's name, not a package)."""

ENVIRONMENT = "EBDT_PLUGINS"
"""More modules of nodes, comma-separated, imported after the entry points'."""

_LOCK = threading.RLock()
_DISCOVERED = False
_BROKEN: dict[str, str] = {}
_IMPORTED: list[str] = []
_INDEX: dict[str, str] | None = None  # node name -> the module whose source registers it
_DECORATOR = re.compile(r"@node\(\s*[\"']([A-Za-z_][\w]*\.[\w.]+)[\"']")


def discover() -> dict[str, str]:
    """Import the node modules once per process; returns ``broken()``."""
    global _DISCOVERED
    with _LOCK:  # re-entrant: a module may look up another node while it is imported
        if not _DISCOVERED:
            _DISCOVERED = True
            with node_api._REGISTRY.global_only():
                for name in node_modules():
                    _import(name)
                for name in dict.fromkeys(index().values()):  # modules a package loads lazily
                    if name not in sys.modules and name not in _BROKEN:
                        _import(name)
    return dict(_BROKEN)


def locate(name: str) -> None:
    """Import the module whose source registers node ``name`` (``index()``), if any."""
    with _LOCK:
        module = index().get(name)
        if module is None or module in sys.modules:
            return
        with node_api._REGISTRY.global_only():
            try:
                importlib.import_module(module)
            except Exception as error:
                _BROKEN[module] = f"{type(error).__name__}: {error}"


def index() -> dict[str, str]:
    """``{node name: module}`` of the ``@node("name"...)`` decorators in the sources of
    the declared node modules and the modules of their packages, at any depth (built
    once per process from the files' text: nothing is imported)."""
    global _INDEX
    with _LOCK:
        if _INDEX is None:
            _INDEX = {}
            for module in node_modules():
                for path, name in _sources(module):
                    try:
                        text = open(path, encoding="utf-8").read()  # noqa: SIM115
                    except (OSError, UnicodeDecodeError):
                        continue
                    for found in _DECORATOR.findall(text):
                        _INDEX.setdefault(found, name)
        return dict(_INDEX)


def _sources(module: str) -> list[tuple[str, str]]:
    """``(path, module name)`` of ``module``'s source and, for a package, of every module
    below it (found on disk, not imported)."""
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return []
    if spec is None:
        return []
    found = [(spec.origin, module)] if spec.origin and spec.origin.endswith(".py") else []
    for folder in spec.submodule_search_locations or []:
        for root, folders, files in os.walk(folder):
            folders[:] = [f for f in folders if f.isidentifier()]
            parts = os.path.relpath(root, folder).split(os.sep)
            prefix = ".".join([module, *(p for p in parts if p != ".")])
            for file in files:
                stem, extension = os.path.splitext(file)
                if extension == ".py" and stem.isidentifier():
                    name = prefix if stem == "__init__" else f"{prefix}.{stem}"
                    found.append((os.path.join(root, file), name))
    return found


def node_modules() -> list[str]:
    """The modules to import: the ``GROUP`` entry points' (by name), then ``$EBDT_PLUGINS``."""
    names = []
    # Every distribution's, as pluggy does: a stale copy of a distribution's metadata
    # earlier on sys.path (an old ``*.egg-info`` in the working folder) hides nothing.
    points = [
        point
        for distribution in importlib.metadata.distributions()
        for point in distribution.entry_points
        if point.group == GROUP
    ]
    for point in sorted(points, key=lambda p: (p.name, p.value)):
        if point.attr:
            _BROKEN[point.value] = f"entry point {point.name!r} must name a module, not an object"
        else:
            names.append(point.module)
    names += [n.strip() for n in os.environ.get(ENVIRONMENT, "").split(",") if n.strip()]
    return list(dict.fromkeys(names))  # a distribution seen twice on sys.path counts once


def _import(name: str) -> None:
    """Import module ``name`` and, for a package, its modules (one level down)."""
    try:
        module = importlib.import_module(name)
    except Exception as error:
        _BROKEN[name] = f"{type(error).__name__}: {error}"
        return
    _IMPORTED.append(name)
    for info in pkgutil.iter_modules(getattr(module, "__path__", []), module.__name__ + "."):
        try:
            importlib.import_module(info.name)
        except Exception as error:
            _BROKEN[info.name] = f"{type(error).__name__}: {error}"


def broken() -> dict[str, str]:
    """``{module: error}`` of the node modules that failed to import."""
    discover()
    return dict(_BROKEN)


def imported() -> list[str]:
    """The node modules (and packages) that were imported, in order."""
    discover()
    return list(_IMPORTED)


def note() -> str:
    """What an unknown node's error adds: modules that failed, or that none were found."""
    if problems := broken():
        return "could not import " + "; ".join(f"{m} ({e})" for m, e in sorted(problems.items()))
    if not imported():
        return (
            f"no modules of nodes found: no {GROUP!r} entry points are installed and "
            f"${ENVIRONMENT} is empty (is the application installed? pip install -e .)"
        )
    return ""


def get(name: str) -> node_api.NodeSpec:
    """The node registered as ``name`` (``ebdt.runner.node.get``)."""
    return node_api.get(name)


def registry() -> dict[str, node_api.NodeSpec]:
    """Every registered node by name (``ebdt.runner.node.registry``)."""
    return node_api.registry()
