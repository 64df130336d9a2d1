"""Cache keys by the code a node uses (``ebdt.runner.codehash``), not by whole modules."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from ebdt_runner_helpers import run_ebdt, toy_environment

from ebdt.runner import node as node_api
from ebdt.runner.codehash import code_digests

HELPERS = '''
"""Helpers shared by the nodes of chpkg."""

import math

SCALE = 2.0
"""The factor of scale()."""

OFFSET = 1.0


def _square(x):
    return x * x


def scale(x):
    """x times SCALE."""
    return _square(1.0) * SCALE * x


def shift(x):
    return x + OFFSET


class Accumulator:
    """Adds shifted numbers."""

    start = 0.0

    def add(self, x):
        return self.start + shift(x)
'''

NODES = """
from typing import Annotated

from chpkg import helpers
from chpkg.helpers import Accumulator
from ebdt.runner.node import node


@node("chtest.scaled")
def scaled(*, x: Annotated[float, "x"] = 1.0) -> float:
    return helpers.scale(x)


@node("chtest.shifted")
def shifted(*, x: Annotated[float, "x"] = 1.0) -> float:
    return Accumulator().add(x)
"""

OTHER = """
from chpkg import helpers
from ebdt.runner.node import node


@node("chtest.offset")
def offset() -> float:
    return helpers.OFFSET
"""


class Package:
    """A package written under tmp_path and importable while the test runs."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.stamp = 1_700_000_000 * 10**9

    def write(self, name: str, text: str) -> None:
        path = self.root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text).lstrip("\n"))
        self.stamp += 10**9  # a new mtime even for an edit of the same size
        os.utime(path, ns=(self.stamp, self.stamp))

    def edit(self, name: str, old: str, new: str) -> None:
        text = (self.root / name).read_text()
        assert old in text, old
        self.write(name, text.replace(old, new))


@pytest.fixture
def package(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    yield Package(tmp_path)
    for name in list(sys.modules):
        if name.split(".")[0] in {"chpkg", "srcpkg"}:
            del sys.modules[name]


@pytest.fixture
def chpkg(package):
    package.write("chpkg/__init__.py", "")
    package.write("chpkg/helpers.py", HELPERS)
    package.write("chpkg/nodes.py", NODES)
    package.write("chpkg/other.py", OTHER)
    import chpkg.nodes  # noqa: F401
    import chpkg.other  # noqa: F401

    return package


def keys() -> dict[str, dict[str, str]]:
    """The code ingredient of each chtest node's key."""
    specs = {n: node_api.get(n) for n in ("chtest.scaled", "chtest.shifted", "chtest.offset")}
    return {name: code_digests(s.function, s.setup) for name, s in specs.items()}


def edited(before: dict[str, dict[str, str]]) -> dict[str, set[str]]:
    """{node: the entries whose digest changed, appeared or went} since ``before``."""
    after = keys()
    result = {}
    for node in after:
        names = before[node].keys() | after[node].keys()
        diff = {k for k in names if before[node].get(k) != after[node].get(k)}
        if diff:
            result[node] = diff
    return result


def test_a_node_uses_its_function_and_what_it_calls(chpkg):
    found = keys()
    assert set(found["chtest.scaled"]) == {
        "chpkg.nodes.scaled",
        "chpkg.helpers.scale",
        "chpkg.helpers._square",
        "chpkg.helpers.SCALE",
    }
    assert set(found["chtest.shifted"]) == {
        "chpkg.nodes.shifted",
        "chpkg.helpers.Accumulator",  # its body, and what its methods use:
        "chpkg.helpers.shift",
        "chpkg.helpers.OFFSET",
    }
    assert set(found["chtest.offset"]) == {"chpkg.other.offset", "chpkg.helpers.OFFSET"}


def test_comments_and_docstrings_invalidate_nothing(chpkg):
    before = keys()
    chpkg.edit("chpkg/helpers.py", '"""Helpers shared', '"""Helpers, shared')
    chpkg.edit("chpkg/helpers.py", '"""x times SCALE."""', '"""Scale x.\n\n    By SCALE."""')
    chpkg.edit("chpkg/helpers.py", '"""Adds shifted numbers."""', '"""Sums."""')
    chpkg.edit("chpkg/helpers.py", '"""The factor of scale()."""', '"""Doubles."""')
    chpkg.edit("chpkg/helpers.py", "    return x * x", "    # squared\n\n    return x * x  # !")
    chpkg.edit("chpkg/helpers.py", "import math\n", "import math\n\n\ndef unused():\n    pass\n")
    chpkg.edit("chpkg/nodes.py", "    return helpers.scale(x)", "    return helpers.scale(x)  # ok")
    assert keys() == before


def test_a_helper_edit_invalidates_only_the_nodes_that_call_it(chpkg):
    before = keys()
    chpkg.edit("chpkg/helpers.py", "    return x * x", "    return x**2")
    assert edited(before) == {"chtest.scaled": {"chpkg.helpers._square"}}  # via scale()

    before = keys()
    chpkg.edit("chpkg/helpers.py", "    return x + OFFSET", "    return OFFSET + x")
    assert edited(before) == {"chtest.shifted": {"chpkg.helpers.shift"}}  # via a method

    before = keys()
    chpkg.edit("chpkg/helpers.py", "    start = 0.0", "    start = -0.0")
    assert edited(before) == {"chtest.shifted": {"chpkg.helpers.Accumulator"}}

    before = keys()  # the node's own module: the other node in it keeps its key
    chpkg.edit("chpkg/nodes.py", "return Accumulator().add(x)", "return Accumulator().add(+x)")
    assert edited(before) == {"chtest.shifted": {"chpkg.nodes.shifted"}}


def test_a_module_constant_invalidates_the_nodes_that_read_it(chpkg):
    before = keys()
    chpkg.edit("chpkg/helpers.py", "OFFSET = 1.0", "OFFSET = 2.0")
    assert edited(before) == {
        "chtest.offset": {"chpkg.helpers.OFFSET"},
        "chtest.shifted": {"chpkg.helpers.OFFSET"},
    }
    before = keys()
    chpkg.edit("chpkg/helpers.py", "SCALE = 2.0", "SCALE = 3.0")
    assert edited(before) == {"chtest.scaled": {"chpkg.helpers.SCALE"}}


def test_lazy_relative_and_reexported_imports_are_followed_without_importing(package):
    package.write("srcpkg/__init__.py", "")
    package.write("srcpkg/sub/__init__.py", "")
    package.write(
        "srcpkg/node.py",
        """
        import json

        import srcpkg.sub.deep
        from ebdt.runner.types import Frames
        from . import helper
        from .sub.deep import thing


        def run(x: Frames):
            return helper.lazy() + thing() + srcpkg.sub.deep.LIMIT + len(json.dumps(x))
        """,
    )
    package.write(
        "srcpkg/helper.py",
        """
        def lazy():
            from srcpkg.late import X  # imported when called only

            return X


        def unused():
            return 0
        """,
    )
    package.write("srcpkg/late.py", "X = 1\n")
    package.write("srcpkg/sub/deep.py", "from ..helper import lazy as thing\n\nLIMIT = 3\n")
    from srcpkg.node import run

    found = code_digests(run)
    assert set(found) == {
        "srcpkg.node.run",
        "srcpkg.helper.lazy",
        "srcpkg.late.X",
        "srcpkg.sub.deep.LIMIT",
    }
    assert "srcpkg.late" not in sys.modules  # found without importing it
    package.write("srcpkg/late.py", "X = 2\n")
    assert code_digests(run)["srcpkg.late.X"] != found["srcpkg.late.X"]


def test_the_framework_and_libraries_are_not_followed():
    spec = node_api.get("reconstruct.poisson")
    found = code_digests(spec.function, spec.setup)
    assert spec.function.__module__ + "." + spec.function.__qualname__ in found
    assert all(name.startswith("ebdt.nodes.") for name in found), sorted(found)
    others = [s.function for n, s in node_api.registry().items() if n != "reconstruct.poisson"]
    assert not {f"{f.__module__}.{f.__qualname__}" for f in others} & set(found)


def test_nested_functions_count_their_closure():
    def make(factor: float):
        def helper(x: float) -> float:
            return factor * x

        def run(x: float) -> float:
            return helper(x) + 1

        return run

    two, three = code_digests(make(2.0)), code_digests(make(3.0))
    qualname = f"{__name__}.{make.__qualname__}.<locals>"
    assert set(two) == {f"{qualname}.run", f"{qualname}.helper", f"{qualname}.helper.factor"}
    assert two[f"{qualname}.run"] == three[f"{qualname}.run"]
    assert two[f"{qualname}.helper.factor"] != three[f"{qualname}.helper.factor"]


def test_functions_without_source_fall_back(package):
    package.write("srcpkg/__init__.py", "")
    package.write(
        "srcpkg/made.py",
        """
        SOURCE = "def made(x):\\n    return x + 1\\n"
        namespace = {"__name__": __name__}
        exec(SOURCE, namespace)
        made = namespace["made"]
        """,
    )
    from srcpkg.made import made

    assert set(code_digests(made)) >= {"srcpkg.made"}  # the whole module stands for it
    script = "from ebdt.runner.codehash import code_digests\ndef f(x):\n    return x\n"
    script += "import json; print(json.dumps(code_digests(f)))"
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout)
    assert list(found) == ["__main__.f"] and found["__main__.f"]  # its code object


def test_nodes_in_a_script_follow_the_script(tmp_path):
    script = tmp_path / "bench.py"
    script.write_text(
        textwrap.dedent(
            """
            import json
            from ebdt.runner.codehash import code_digests

            LIMIT = 3


            def helper(x):
                return min(x, LIMIT)


            def node_function(x):
                return helper(x)


            if __name__ == "__main__":
                print(json.dumps(code_digests(node_function)))
            """
        )
    )
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert set(json.loads(done.stdout)) == {
        "__main__.node_function",
        "__main__.helper",
        "__main__.LIMIT",
    }


PLUGIN_HELPERS = '''
"""Helpers."""


def scale(x):
    """Scaled."""
    return 2.0 * x


def shift(x):
    return x + 1.0
'''

PLUGIN_NODES = """
from typing import Annotated

from cplug import helpers
from ebdt.runner.node import node


@node("cplug.scaled")
def scaled(*, x: Annotated[float, "x"] = 1.0) -> float:
    return helpers.scale(x)


@node("cplug.shifted")
def shifted(*, x: Annotated[float, "x"] = 1.0) -> float:
    return helpers.shift(x)
"""


def test_end_to_end_a_comment_reruns_nothing_a_helper_reruns_its_user(tmp_path):
    package = Package(tmp_path / "plugins")
    package.write("cplug/__init__.py", "")
    package.write("cplug/helpers.py", PLUGIN_HELPERS)
    package.write("cplug/nodes.py", PLUGIN_NODES)
    graph = tmp_path / "g.yaml"
    graph.write_text(
        "nodes:\n  scaled: {node: cplug.scaled}\n  shifted: {node: cplug.shifted}\n"
        "outputs: {scaled: scaled, shifted: shifted}\n"
    )
    env = toy_environment(tmp_path / "plugins", plugins="cplug")
    summary = tmp_path / "summary.json"

    def run() -> tuple[str, dict[str, tuple[int, int]]]:
        done = run_ebdt("run", graph, "--summary-json", summary, "--explain", cwd=tmp_path, env=env)
        assert done.returncode == 0, done.stderr
        nodes = json.loads(summary.read_text())["nodes"]
        return done.stderr, {n: (v["computed"], v["cached"]) for n, v in nodes.items()}

    assert run()[1] == {"scaled": (1, 0), "shifted": (1, 0)}
    package.edit("cplug/helpers.py", '"""Scaled."""', '"""Twice x."""\n    # the factor')
    package.edit("cplug/helpers.py", '"""Helpers."""', '"""Helpers of cplug."""')
    assert run()[1] == {"scaled": (0, 1), "shifted": (0, 1)}
    package.edit("cplug/helpers.py", "return 2.0 * x", "return 3.0 * x")
    explained, counts = run()
    assert counts == {"scaled": (1, 0), "shifted": (0, 1)}
    assert "code of cplug.helpers.scale changed" in explained


def test_a_fresh_process_reads_the_analysis_kept_beside_the_pyc(chpkg, monkeypatch):
    from ebdt.runner import codehash

    monkeypatch.setattr(sys, "dont_write_bytecode", False)
    before = keys()
    memo = chpkg.root / "chpkg" / "__pycache__"
    names = sorted(p.name.split(".")[0] for p in memo.glob("*.ebdt-code.json"))
    assert names == ["__init__", "helpers", "nodes", "other"]

    def fresh_process() -> None:  # what a new process starts with: no analysis in memory
        monkeypatch.setattr(codehash, "_MODULES", {})
        monkeypatch.setattr(codehash, "_RESULTS", {})

    def no_parsing(*args, **kwargs):
        raise AssertionError("parsed a file whose analysis is kept")

    fresh_process()
    with monkeypatch.context() as patch:
        patch.setattr(codehash._Module, "parse", no_parsing)
        assert keys() == before

    # The analysis is bound to the bytes: an edit keeping size and mtime is seen too.
    path = chpkg.root / "chpkg" / "helpers.py"
    stat = path.stat()
    chpkg.edit("chpkg/helpers.py", "OFFSET = 1.0", "OFFSET = 3.0")
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert path.stat().st_size == stat.st_size
    fresh_process()
    assert edited(before) == {
        "chtest.offset": {"chpkg.helpers.OFFSET"},
        "chtest.shifted": {"chpkg.helpers.OFFSET"},
    }


def test_without_bytecode_the_analysis_is_kept_in_a_folder_of_its_own(chpkg, monkeypatch, tmp_path):
    """Under ``python -B`` (the package fixture) nothing is written beside the sources,
    and a fresh process still reads the analyses instead of parsing the files again."""
    from ebdt.runner import codehash

    folder = tmp_path / "analyses"
    monkeypatch.setenv("EBDT_CODE_CACHE", str(folder))
    before = keys()
    assert not list(chpkg.root.rglob("__pycache__"))
    kept = sorted(p.name.split(".")[0] for p in folder.glob("*.ebdt-code.json"))
    assert kept == ["__init__", "helpers", "nodes", "other"]
    monkeypatch.setattr(codehash, "_MODULES", {})  # a fresh process: nothing in memory
    monkeypatch.setattr(codehash, "_RESULTS", {})

    def no_parsing(*args, **kwargs):
        raise AssertionError("parsed a file whose analysis is kept")

    with monkeypatch.context() as patch:
        patch.setattr(codehash._Module, "parse", no_parsing)
        assert keys() == before
    # two files of the same name in different folders keep analyses of their own
    chpkg.write("srcpkg/helpers.py", HELPERS)
    assert codehash._memo_path(str(chpkg.root / "srcpkg" / "helpers.py")) != (
        codehash._memo_path(str(chpkg.root / "chpkg" / "helpers.py"))
    )


def test_explain_names_the_code_that_changed():
    from ebdt.runner.scheduler import explain_change

    before = {"node": "a.b", "version": 1, "code": {"m.f": "1", "m.g": "2", "m.h": "3"}}
    after = {**before, "code": {"m.f": "1", "m.g": "9", "m.k": "4"}}
    assert explain_change(before, after) == (
        "code of m.g changed; now uses m.k; no longer uses m.h"
    )
    many = {f"m.f{i}": "1" for i in range(5)}
    edited_all = {**before, "code": dict.fromkeys(many, "2")}
    assert explain_change({**before, "code": many}, edited_all) == (
        "code of m.f0, m.f1, m.f2 (+2 more) changed"
    )
    older = {"node": "a.b", "version": 1, "sources": {"m": "1"}}  # keys of an older ebdt
    assert explain_change(older, before) == (
        "keys now hash the functions a node uses, not whole modules"
    )
