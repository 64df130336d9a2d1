"""Fixtures of the Blender tests: the add-on registered, an empty scene per test.

The test modules import ``bpy`` through ``require_module("bpy", "blender")`` (they skip
without it, or fail where EBDT_REQUIRE_TOOLS names ``blender``, as in CI's Blender
environment); these fixtures import it only when used.
"""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Every test of this folder is a ``blender`` test (``pytest -m blender``)."""
    for item in items:
        if "tests/blender/" in item.nodeid.replace("\\", "/"):
            item.add_marker(pytest.mark.blender)


@pytest.fixture(scope="session")
def addon():
    """The add-on (``ebdt.blender``), registered for the session."""
    import ebdt.blender as package

    package.register()
    yield package
    package.unregister()


@pytest.fixture
def scene(addon):
    """An empty scene (Blender's factory settings, no objects), the add-on registered."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy.context.scene
    bpy.ops.wm.read_factory_settings(use_empty=True)
