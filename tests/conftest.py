"""Shared test fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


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


def require_module(name: str, extra: str) -> object:
    """Import the optional library ``name`` (from ebdt's ``[extra]``) for a test module.

    Skips when it is missing, or fails when EBDT_REQUIRE_TOOLS=1 (as in CI, which installs
    every extra through ``.[dev]``), so that CI never passes by skipping.
    """
    try:
        return __import__(name)
    except ImportError as error:
        message = f"{name} not importable ({error}); pip install -e '.[{extra}]'"
        if os.environ.get("EBDT_REQUIRE_TOOLS") == "1":
            pytest.fail(f"{message} (EBDT_REQUIRE_TOOLS=1)", pytrace=False)
        pytest.skip(message, allow_module_level=True)
