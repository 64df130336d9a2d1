"""Finding the node modules without letting one broken module stop everything.

``discover()`` imports every module of ``ebdt.nodes`` and of the packages named in
``$EBDT_PLUGINS`` (comma-separated) like ``ebdt.runner.node.discover``, but a module that
fails to import is recorded in ``broken()`` instead of raising: graphs that do not use
its nodes still run, and an unknown node name mentions the modules that failed.
"""

from __future__ import annotations

import importlib
import os
import pkgutil

from ebdt.runner import node as node_api

_BROKEN: dict[str, str] = {}


def discover() -> dict[str, str]:
    """Import the node modules once; returns ``{module: error}`` of those that failed."""
    if node_api._DISCOVERED:
        return dict(_BROKEN)
    node_api._DISCOVERED = True
    packages = ["ebdt.nodes"] + [p for p in os.environ.get("EBDT_PLUGINS", "").split(",") if p]
    for package_name in packages:
        try:
            package = importlib.import_module(package_name.strip())
        except Exception as error:
            _BROKEN[package_name] = f"{type(error).__name__}: {error}"
            continue
        prefix = package.__name__ + "."
        for info in pkgutil.iter_modules(getattr(package, "__path__", []), prefix):
            try:
                importlib.import_module(info.name)
            except Exception as error:
                _BROKEN[info.name] = f"{type(error).__name__}: {error}"
    return dict(_BROKEN)


def broken() -> dict[str, str]:
    """``{module: error}`` of the node modules that failed to import."""
    discover()
    return dict(_BROKEN)


def get(name: str) -> node_api.NodeSpec:
    """The node registered as ``name``; ``UnknownNodeError`` naming broken modules too."""
    discover()
    try:
        return node_api.get(name)
    except node_api.UnknownNodeError as error:
        if _BROKEN:
            notes = "; ".join(f"{m} ({e})" for m, e in sorted(_BROKEN.items()))
            error.args = (f"{error.args[0]}; note: could not import {notes}",)
        raise


def registry() -> dict[str, node_api.NodeSpec]:
    """Every registered node by name, after discovery."""
    discover()
    return node_api.registry()
