"""Plugins: node modules found through entry points, and registries scoped to tests."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
from ebdt_runner_helpers import run_ebdt, toy_environment

from ebdt.runner import node as node_api
from ebdt.runner import plugins
from ebdt.runner.catalog import markdown_table
from ebdt.runner.node import UnknownNodeError, node, scoped_registry

PYPROJECT = """
[build-system]
requires = ["setuptools>=70.1"]
build-backend = "setuptools.build_meta"

[project]
name = "ebdt-test-myplugin"
version = "0.1"

[project.entry-points."ebdt.nodes"]
myplugin = "myplugin"
broken = "myplugin_broken"

[tool.setuptools]
packages = ["myplugin"]
py-modules = ["myplugin_broken"]
"""

BLEND = '''
"""A blend variant: blend.linear's blending under another name, with its ports."""

import functools

import ebdt.nodes.blend  # noqa: F401  (registers blend.linear)
from ebdt.runner.node import get, node

linear = get("blend.linear")


@node("blend.my_blend", setup=linear.setup)
@functools.wraps(linear.function, assigned=("__annotations__",))
def my_blend(*args, **kwargs):
    """Entrywise-blended corrections, from a plugin."""
    return linear.function(*args, **kwargs)
'''

NUMBERS = """
from typing import Annotated

from ebdt.runner.node import node
from ebdt.runner.types import Frame, Frames, port_type

Number = port_type("Number", float, "a number")


@node("numbers.count")
def count(*, n: Annotated[int, "how many"] = 3) -> Frames[Number]:
    return Frames({f: float(f) for f in range(1, n + 1)})


@node("numbers.double")
def double(x: Frame[Number]) -> Number:
    return 2 * x


@node("numbers.triple")
def triple(x: Frame[Number]) -> Number:
    return 3 * x


@node("numbers.total")
def total(values: Frames[Number]) -> Number:
    return sum(values[f] for f in values)
"""

GRAPH = """
nodes:
  count: {node: numbers.count}
  scale: {node: numbers.double, inputs: {x: count}}
  total: {node: numbers.total, inputs: {values: scale}}
outputs: {total: total}
"""


def test_an_installed_plugin_is_found_through_its_entry_point(tmp_path):
    source = tmp_path / "myplugin-src"
    (source / "myplugin").mkdir(parents=True)
    (source / "pyproject.toml").write_text(PYPROJECT)
    (source / "myplugin" / "__init__.py").write_text("")
    (source / "myplugin" / "blend.py").write_text(BLEND)
    (source / "myplugin" / "numbers.py").write_text(NUMBERS)
    (source / "myplugin_broken.py").write_text("raise ImportError('missing dependency')\n")
    # Installed with pip (offline) into a folder of its own, not into the venv: other
    # runs sharing the venv must not see the plugin's nodes.
    site = tmp_path / "site"
    install = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index"]
    install += ["--no-build-isolation", "--disable-pip-version-check", "--target", site]
    done = subprocess.run([*map(str, install), str(source)], capture_output=True, text=True)
    assert done.returncode == 0, "needs setuptools>=70.1 (pip install -e '.[dev]')\n" + done.stderr
    assert list(site.glob("ebdt_test_myplugin-0.1.dist-info/entry_points.txt"))
    env = toy_environment(site, plugins="")  # no $EBDT_PLUGINS: the entry points only

    listing = run_ebdt("nodes", cwd=tmp_path, env=env)
    assert listing.returncode == 0, listing.stderr
    assert "blend.my_blend  (v1, per-frame, setup)" in listing.stdout
    assert "numbers.triple  (v1, per-frame)" in listing.stdout
    assert "blend.linear" in listing.stdout and "toy." not in listing.stdout
    assert "myplugin_broken" in listing.stderr and "missing dependency" in listing.stderr

    ports = [
        run_ebdt("nodes", n, cwd=tmp_path, env=env).stdout
        for n in ("blend.linear", "blend.my_blend")
    ]
    assert ports[0].split("inputs:")[1] == ports[1].split("inputs:")[1]  # the same ports

    graph = tmp_path / "g.yaml"
    graph.write_text(GRAPH)
    result = run_ebdt(
        "run", graph, "-q", "--set", "scale.node=numbers.triple", cwd=tmp_path, env=env
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout == "total: 18.0\n"
    unknown = run_ebdt(
        "validate", graph, "--set", "scale.node=numbers.quadruple", cwd=tmp_path, env=env
    )
    assert unknown.returncode == 2
    assert "unknown node 'numbers.quadruple'" in unknown.stderr
    assert "could not import myplugin_broken (ImportError: missing dependency)" in unknown.stderr


def test_scoped_registries_keep_test_nodes_out_of_the_global_one(toy_nodes):
    assert "toy.add" in toy_nodes and "toy.add" in node_api.registry()
    with scoped_registry() as inner:

        @node("scoped.only")
        def only() -> int:
            return 1

        assert list(inner) == ["scoped.only"]
        assert node_api.get("scoped.only").function is only
        assert "toy.add" in node_api.registry()  # the outer scopes stay visible
    assert "scoped.only" not in node_api.registry() and "scoped.only" not in toy_nodes
    with pytest.raises(UnknownNodeError):
        node_api.get("scoped.only")
    assert not any(name.startswith("toy.") for name in node_api._REGISTRY.nodes)
    with node_api._REGISTRY.global_only():  # what `ebdt nodes` and the README list
        assert "`toy." not in markdown_table() and "`blend.linear`" in markdown_table()


def test_discovery_registers_globally_and_records_what_fails(tmp_path, monkeypatch):
    (tmp_path / "plug_ok.py").write_text(
        textwrap.dedent(
            """
            from ebdt.runner.node import node


            @node("plugok.one")
            def one() -> int:
                return 1
            """
        )
    )
    (tmp_path / "plug_bad.py").write_text("raise ImportError('no such thing')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("EBDT_PLUGINS", "plug_ok, plug_bad")
    monkeypatch.setattr(plugins, "_DISCOVERED", False)
    monkeypatch.setattr(plugins, "_BROKEN", {})
    monkeypatch.setattr(plugins, "_IMPORTED", [])
    monkeypatch.setattr(node_api._REGISTRY, "nodes", dict(node_api._REGISTRY.nodes))
    try:
        with scoped_registry():  # discovery happens inside a scope, as in a test
            assert plugins.broken() == {"plug_bad": "ImportError: no such thing"}
        assert "plugok.one" in node_api._REGISTRY.nodes  # global all the same
        assert plugins.imported()[-1] == "plug_ok"
        with pytest.raises(UnknownNodeError, match=r"could not import plug_bad \(ImportError"):
            node_api.get("plugok.two")
    finally:
        sys.modules.pop("plug_ok", None)
