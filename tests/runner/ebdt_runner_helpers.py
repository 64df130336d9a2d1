"""Helpers of the runner's tests that run ``ebdt`` in a fresh process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def toy_environment(*extra_paths: Path, plugins: str = "ebdt_toy_nodes") -> dict[str, str]:
    """Environment for an ``ebdt`` subprocess that knows the toy nodes.

    ``$EBDT_PLUGINS`` names the modules of nodes to import besides the installed entry
    points (``plugins=""``: none); ``extra_paths`` go on ``PYTHONPATH`` with this folder.
    """
    env = dict(os.environ)
    paths = [str(p) for p in (*extra_paths, HERE)]
    env["PYTHONPATH"] = os.pathsep.join(paths + [env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["EBDT_PLUGINS"] = plugins
    env.pop("EBDT_DEBUG", None)
    return env


def run_ebdt(
    *args: str, cwd: Path, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """Run the ``ebdt`` CLI in a fresh Python process."""
    return subprocess.run(
        [sys.executable, "-m", "ebdt.runner.cli", *map(str, args)],
        cwd=cwd,
        env=env or toy_environment(),
        capture_output=True,
        text=True,
        timeout=120,
    )
