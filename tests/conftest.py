"""Shared test fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from ebdt_tools import VARIABLE, tool_report


def pytest_report_header(config: pytest.Config) -> list[str]:
    """Which optional tools this environment has: their tests run, skip or fail."""
    lines, _ = tool_report()
    required = os.environ.get(VARIABLE, "")
    return [f"optional tools ({VARIABLE}={required!r} must be present):", *lines]


def pytest_sessionstart(session: pytest.Session) -> None:
    """A session in an environment missing a tool it must have stops here, naming it."""
    _, absent = tool_report()
    if absent:
        raise pytest.UsageError(f"{VARIABLE} requires tools that are missing: {'; '.join(absent)}")


@pytest.fixture(scope="session", autouse=True)
def code_analyses(tmp_path_factory):
    """Processes that write no bytecode ($PYTHONDONTWRITEBYTECODE) keep their code
    analyses in a folder of the test session, not in the user's ~/.cache
    (``codehash.memo_folder``); the processes the tests start inherit it."""
    before = os.environ.get("EBDT_CODE_CACHE")
    os.environ["EBDT_CODE_CACHE"] = str(tmp_path_factory.mktemp("code-analyses"))
    yield
    if before is None:
        del os.environ["EBDT_CODE_CACHE"]
    else:
        os.environ["EBDT_CODE_CACHE"] = before


@pytest.fixture(scope="session")
def sumner() -> Path:
    """Sumner's cat/lion data: $EBDT_DATA/sumner, default ../shared/data beside the repo.

    Skips when absent, or fails when EBDT_REQUIRE_DATA=1 (as in CI).
    """
    default = Path(__file__).resolve().parents[1].parent / "shared" / "data"
    folder = Path(os.environ.get("EBDT_DATA", default)) / "sumner"
    if not (folder / "markers-cat-lion.txt").is_file():
        if os.environ.get("EBDT_REQUIRE_DATA") == "1":
            pytest.fail(f"shared data not found at {folder} (EBDT_REQUIRE_DATA=1)")
        pytest.skip(f"shared data not found at {folder} (set EBDT_DATA)")
    return folder
