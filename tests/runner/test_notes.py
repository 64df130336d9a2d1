"""A node's notes reach the user: summary table, --summary-json, report, even with -q."""

from __future__ import annotations

import json

import pytest

from ebdt.runner import run
from ebdt.runner.cli import main as ebdt_main
from ebdt.runner.report import write_report
from ebdt.runner.summary import format_summary

GRAPH = """
nodes:
  first: {node: toy.noted, params: {value: 2}}
  second: {node: toy.constant, params: {value: 3}}
outputs: {first: first}
"""


def test_a_nodes_notes_are_in_its_summary_once(write_graph, tmp_path):
    result = run(write_graph("g.yaml", GRAPH), cache=tmp_path / "c", backend="sequential")
    assert result.summary["first"].notes == ["the value is 2.0"]
    assert result.summary["second"].notes == []
    assert result.summary_json()["notes"] == ["first: the value is 2.0"]
    assert format_summary(result).splitlines()[-1] == "note: first: the value is 2.0"
    page = write_report(result, tmp_path / "report").read_text()
    assert "<li>first: the value is 2.0</li>" in page
    again = run(write_graph("g.yaml", GRAPH), cache=tmp_path / "c", backend="sequential")
    assert "notes" not in again.summary_json()  # read from the cache: nothing noted


def test_the_cli_says_the_notes_even_when_quiet(write_graph, tmp_path, capsys):
    path = write_graph("g.yaml", GRAPH)
    summary = tmp_path / "summary.json"
    with pytest.raises(SystemExit) as exit:
        ebdt_main(["run", str(path), "--no-cache", "-q", "--summary-json", str(summary)])
    assert exit.value.code == 0
    assert capsys.readouterr().err.splitlines() == ["note: first: the value is 2.0"]
    assert json.loads(summary.read_text())["notes"] == ["first: the value is 2.0"]
