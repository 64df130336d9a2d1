"""Helpers of the tests: optional libraries (skipped locally when missing, required in
CI), and the bench scripts the tests measure through."""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from pathlib import Path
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


def load_bench(name: str) -> ModuleType:
    """The script ``bench/NAME.py`` as a module (``ebdt_bench_NAME``), to test through."""
    path = Path(__file__).resolve().parents[1] / "bench" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"ebdt_bench_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module
