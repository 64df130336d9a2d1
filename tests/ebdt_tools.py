"""Optional tools in tests: skipped where missing, or failed where the environment must
have them.

``EBDT_REQUIRE_TOOLS`` names the tools this environment must have, comma-separated
(``usd,dask,gltf-validator``), or ``all`` (``1`` means the same). A test whose tool is
missing skips with the reason and the install command, unless the tool is required: then
it fails. ``.ci/run`` requires in each environment what it installs there.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import NoReturn

import pytest

VARIABLE = "EBDT_REQUIRE_TOOLS"


@dataclass(frozen=True)
class Tool:
    """An optional tool: how to tell it is there, and how to install it."""

    install: str
    module: str = ""  # a Python module, found without importing it
    find: Callable[[], str | None] | None = None  # else: None when present, or why not

    def missing(self) -> str | None:
        """``None`` when the tool is present, else why not (one line)."""
        if self.find is not None:
            return self.find()
        if importlib.util.find_spec(self.module) is None:
            return f"no module {self.module}"
        return None


def gltf_validator() -> tuple[str, dict[str, str]] | str:
    """(node, the environment in which it finds the npm package ``gltf-validator``), or
    why the Khronos glTF validator cannot run here."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None:
        return "node not found: the Khronos glTF validator runs on it"
    folders = [os.environ.get("NODE_PATH", "")]
    if npm is not None:
        root = subprocess.run([npm, "root", "-g"], capture_output=True, text=True, timeout=60)
        folders.append(root.stdout.strip())
    env = {**os.environ, "NODE_PATH": os.pathsep.join(f for f in folders if f)}
    found = subprocess.run(
        [node, "-e", 'require.resolve("gltf-validator")'], env=env, capture_output=True
    )
    if found.returncode != 0:
        return "npm package gltf-validator not installed"
    return node, env


def _why_no_gltf_validator() -> str | None:
    found = gltf_validator()
    return found if isinstance(found, str) else None


TOOLS = {
    "usd": Tool("pip install -e '.[usd]'", module="pxr"),
    "dask": Tool("pip install -e '.[dask]'", module="distributed"),
    "blender": Tool("pip install -e '.[blender]' (CPython 3.11 only)", module="bpy"),
    "gltf-validator": Tool("npm install -g gltf-validator", find=_why_no_gltf_validator),
}
"""The tools that ``EBDT_REQUIRE_TOOLS`` can name; the extra of a module is its name."""


def required_tools() -> set[str]:
    """The tools named by ``EBDT_REQUIRE_TOOLS`` (all of them for ``all`` or ``1``).

    Raises ``pytest.UsageError`` for a name that is no tool."""
    names = {n.strip() for n in os.environ.get(VARIABLE, "").split(",") if n.strip()}
    if names & {"all", "1"}:
        return set(TOOLS)
    unknown = names - set(TOOLS)
    if unknown:
        raise pytest.UsageError(
            f"{VARIABLE}: no tool {', '.join(sorted(unknown))} (tools: {', '.join(TOOLS)}, all)"
        )
    return names


def missing_tool(tool: str, message: str) -> NoReturn:
    """Skip a test whose ``tool`` is missing (``message`` says why), or fail it when the
    environment must have the tool (``EBDT_REQUIRE_TOOLS``)."""
    text = f"{message}; {TOOLS[tool].install}"
    if tool in required_tools():
        pytest.fail(f"{text} ({VARIABLE} requires {tool})", pytrace=False)
    pytest.skip(text, allow_module_level=True)


def require_module(name: str, tool: str) -> ModuleType:
    """Import the module ``name`` of the optional ``tool`` (an extra of ebdt's) for a test
    module; skips or fails as ``missing_tool`` when it cannot be imported."""
    try:
        return importlib.import_module(name)
    except ImportError as error:
        missing_tool(tool, f"{name} not importable ({error})")


@cache
def tool_report() -> tuple[list[str], list[str]]:
    """(lines saying which tools this environment has, the missing required ones):
    the header of a test session."""
    required = required_tools()
    lines, absent = [], []
    for name, tool in TOOLS.items():
        why = tool.missing()
        must = " (required)" if name in required else ""
        if why is None:
            lines.append(f"  {name}: present{must}")
            continue
        effect = "its tests fail" if must else "its tests skip"
        lines.append(f"  {name}: missing{must}, {effect}: {why}; {tool.install}")
        if must:
            absent.append(f"{name} ({why}; {tool.install})")
    return lines, absent


def load_bench(name: str) -> ModuleType:
    """The script ``bench/NAME.py`` as a module (``ebdt_bench_NAME``), to test through."""
    path = Path(__file__).resolve().parents[1] / "bench" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"ebdt_bench_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module
