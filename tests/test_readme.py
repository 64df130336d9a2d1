"""The README stays true: its node list is the registry's, its commands are CI's."""

from __future__ import annotations

import re
from pathlib import Path

from ebdt.runner.catalog import BEGIN, END, markdown_table

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_node_list_is_generated_from_the_registry():
    block = README.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert block == markdown_table(), "run: python -m ebdt.runner.catalog README.md"


def test_ci_runs_exactly_the_readme_test_command():
    commands = re.findall(r"```bash\n(.*?)\n```", README, flags=re.S)
    test_command = commands[1].strip()
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_command in [line.strip() for line in ci]
    assert "pip install -e '.[dev]'" in commands[0]


def test_every_package_is_installed():
    """pyproject.toml lists every package folder (a regular install would miss one)."""
    import tomllib

    root = Path(__file__).resolve().parents[1]
    listed = set(
        tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    folders = {
        "runner": "ebdt.runner",
        "nodes": "ebdt.nodes",
        "app": "ebdt.app",
        "graphs": "ebdt.graphs",
    }
    found = set()
    for folder, name in folders.items():
        for init in (root / folder).rglob("__init__.py"):
            parts = init.parent.relative_to(root / folder).parts
            if "__pycache__" not in parts:
                found.add(".".join([name, *parts]))
    assert found <= listed, sorted(found - listed)
