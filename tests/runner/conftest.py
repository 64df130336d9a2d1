"""Shared fixtures of the runner's tests: the toy nodes, graph files, an in-process CLI.

The toy nodes live in a registry of their own (``scoped_registry``): every test sees them
plus the global nodes, and what a test registers is gone after it. They never reach the
global registry, so ``ebdt nodes`` and the README's catalogue do not list them.
"""

from __future__ import annotations

import contextlib
import io
import sys
import textwrap
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from ebdt.runner.node import scoped_registry  # noqa: E402

with scoped_registry() as TOY_NODES:
    import ebdt_toy_nodes  # noqa: E402,F401  (registers the toy nodes into TOY_NODES)
assert TOY_NODES, "ebdt_toy_nodes was imported before this conftest: its nodes are global"


@pytest.fixture(autouse=True)
def toy_nodes():
    """The registry of this test: the toy nodes, and the nodes the test registers."""
    with scoped_registry(TOY_NODES) as nodes:
        yield nodes


@pytest.fixture
def write_graph(tmp_path):
    """Write a YAML file (dedented) under tmp_path; returns its path."""

    def write(name: str, text: str) -> Path:
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text).lstrip("\n"))
        return path

    return write


@pytest.fixture
def cli(tmp_path):
    """Call ``ebdt`` in-process: returns (exit status, stdout, stderr)."""
    from ebdt.runner.cli import main

    def call(*args: str, cwd: Path | None = None) -> tuple[int, str, str]:
        out, err = io.StringIO(), io.StringIO()
        with (
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
            contextlib.chdir(cwd or tmp_path),
        ):
            try:
                main([str(a) for a in args])
                status = 0
            except SystemExit as exit:
                status = exit.code if isinstance(exit.code, int) else 1
        return status, out.getvalue(), err.getvalue()

    return call
