"""A quick start: the command line and the loading of a graph import no heavy library.

Each check runs in a fresh interpreter (this process has imported everything already) and
lists the heavy libraries in its ``sys.modules``, so a module-level ``import scipy.sparse``
(or networkx, joblib, trimesh, ...) added on these paths fails here. Node modules import
such libraries inside the functions that use them (``bench/startup.py`` measures the
start-up itself).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

HEAVY = ("scipy", "networkx", "joblib", "trimesh", "matplotlib", "dask", "distributed", "pxr")
"""Libraries that ``ebdt --help`` must not import."""


REPORT = """
import json, sys
print(json.dumps(sorted({name.split(".")[0] for name in sys.modules})))
"""


def imported(code: str) -> set[str]:
    """The top-level packages in ``sys.modules`` after running ``code`` in a fresh
    interpreter (without the toy nodes of ``$EBDT_PLUGINS``)."""
    environment = {k: v for k, v in os.environ.items() if k != "EBDT_PLUGINS"}
    script = textwrap.dedent(code) + REPORT
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        env=environment,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return set(json.loads(done.stdout.splitlines()[-1]))


def test_the_entry_points_import_no_heavy_library():
    packages = imported("import ebdt.runner.cli, ebdt.app.cli")
    assert not packages & set(HEAVY), sorted(packages & set(HEAVY))


def test_help_imports_no_heavy_library():
    packages = imported(
        """
        import contextlib, io
        from ebdt.runner.cli import main
        with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
            main(["--help"])
        """
    )
    assert "ebdt" in packages
    assert not packages & set(HEAVY), sorted(packages & set(HEAVY))


@pytest.mark.parametrize("name", ["demo", "dt", "ebdt", "pyun"])
def test_loading_a_packaged_graph_imports_no_heavy_library(name):
    """What a fully cached run imports before its nodes' keys: the graph's node modules."""
    packages = imported(
        f"""
        from ebdt.runner.graph import load_graph
        graph = load_graph({name!r}, missing_ok=True)
        assert graph.nodes
        """
    )
    assert not packages & set(HEAVY), sorted(packages & set(HEAVY))
