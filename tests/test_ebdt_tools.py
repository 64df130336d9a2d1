"""EBDT_REQUIRE_TOOLS: a missing optional tool skips its tests, unless the environment
must have it; then they fail, and the session stops at its start naming it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import ebdt_tools
import pytest
from ebdt_tools import Tool, missing_tool, require_module, required_tools, tool_report

TESTS = Path(__file__).resolve().parent


@pytest.fixture
def tools(monkeypatch):
    """Two fake tools: ``here`` (a module that exists) and ``gone`` (one that does not)."""
    fake = {"here": Tool("pip install here", module="json"), "gone": Tool("get gone", "no_such_x")}
    monkeypatch.setattr(ebdt_tools, "TOOLS", fake)
    tool_report.cache_clear()
    yield fake
    tool_report.cache_clear()


BOTH = {"here", "gone"}


@pytest.mark.parametrize(
    ("value", "expected"),
    [("", set()), ("gone", {"gone"}), (" here , gone ", BOTH), ("all", BOTH), ("1", BOTH)],
)
def test_the_variable_names_the_required_tools(tools, monkeypatch, value, expected):
    monkeypatch.setenv("EBDT_REQUIRE_TOOLS", value)
    assert required_tools() == expected


def test_an_unknown_tool_is_a_usage_error(tools, monkeypatch):
    monkeypatch.setenv("EBDT_REQUIRE_TOOLS", "here,bogus")
    with pytest.raises(pytest.UsageError, match="no tool bogus"):
        required_tools()


def test_a_missing_tool_skips_unless_required(tools, monkeypatch):
    monkeypatch.setenv("EBDT_REQUIRE_TOOLS", "here")
    with pytest.raises(pytest.skip.Exception, match="no_such_x not importable.*get gone"):
        require_module("no_such_x", "gone")
    monkeypatch.setenv("EBDT_REQUIRE_TOOLS", "gone")
    with pytest.raises(pytest.fail.Exception, match="EBDT_REQUIRE_TOOLS requires gone"):
        missing_tool("gone", "not here")
    assert require_module("json", "here").dumps([1]) == "[1]"


def test_the_report_says_what_is_missing_and_required(tools, monkeypatch):
    monkeypatch.setenv("EBDT_REQUIRE_TOOLS", "gone")
    lines, absent = tool_report()
    assert lines == [
        "  here: present",
        "  gone: missing (required), its tests fail: no module no_such_x; get gone",
    ]
    assert absent == ["gone (no module no_such_x; get gone)"]


def test_a_session_missing_a_required_tool_stops_naming_it(tmp_path):
    """A real session (a subprocess) in which a tool this environment lacks is required."""
    absent = [name for name, tool in ebdt_tools.TOOLS.items() if tool.missing() is not None]
    if not absent:
        pytest.skip("every optional tool is installed here: none can be missing")
    (tmp_path / "test_nothing.py").write_text("def test_nothing():\n    pass\n")
    (tmp_path / "conftest.py").write_text((TESTS / "conftest.py").read_text())
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", str(tmp_path)],
        env={**os.environ, "EBDT_REQUIRE_TOOLS": absent[0], "PYTHONPATH": str(TESTS)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 4, run.stdout + run.stderr  # pytest's usage error
    assert f"EBDT_REQUIRE_TOOLS requires tools that are missing: {absent[0]}" in run.stderr
