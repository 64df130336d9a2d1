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
