"""Optional libraries in tests: skipped locally when missing, required in CI."""

from __future__ import annotations

import importlib
import os
from types import ModuleType
from typing import NoReturn

import pytest


def require_module(name: str, extra: str) -> ModuleType:
    """Import the optional library ``name`` (from ebdt's ``[extra]``) for a test module.

    Skips when it is missing, or fails when EBDT_REQUIRE_TOOLS=1 (as in CI, which installs
    every extra through ``.[dev]``), so that CI never passes by skipping.
    """
    try:
        return importlib.import_module(name)
    except ImportError as error:
        message = f"{name} not importable ({error}); pip install -e '.[{extra}]'"
        if os.environ.get("EBDT_REQUIRE_TOOLS") == "1":
            pytest.fail(f"{message} (EBDT_REQUIRE_TOOLS=1)", pytrace=False)
        pytest.skip(message, allow_module_level=True)


def missing_tool(message: str) -> NoReturn:
    """Skip a test whose outside tool (a program, an npm package) is missing, or fail
    when EBDT_REQUIRE_TOOLS=1 (as in CI, which installs them)."""
    if os.environ.get("EBDT_REQUIRE_TOOLS") == "1":
        pytest.fail(f"{message} (EBDT_REQUIRE_TOOLS=1)", pytrace=False)
    pytest.skip(message)
