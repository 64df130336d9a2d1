"""`ebdt sweep`: the grid's points, one shared cache, the table and the comparison page."""

from __future__ import annotations

import csv
import textwrap
import time
from pathlib import Path

import pytest
from ebdt_runner_helpers import run_ebdt, toy_environment

from ebdt.runner.graph import GraphError
from ebdt.runner.sweep import parse_axis

# A metrics node and a picture sink, as a plugin module the subprocesses import.
SWEEP_NODES = '''
import os, struct, zlib
from typing import Annotated
from ebdt.runner.node import node
from ebdt.runner.types import OutputPath, port_type
from ebdt_toy_nodes import Number

Metrics = port_type("Metrics", dict, "named figures")


@node("sweeptoy.score")
def score(x: Number, y: Number) -> Metrics:
    """Figures of two numbers."""
    return {"sum": x + y, "product": x * y, "label": "not a number", "series": [1, 2]}


@node("sweeptoy.counted")
def counted(x: Number, *, log: Annotated[str, "file that gets a line per computation"]) -> Number:
    """x, noting each computation in the log."""
    with open(log, "a") as handle:
        handle.write(f"{x}\\n")
    return x


@node("sweeptoy.doubled")
def doubled(x: Number, *, log: Annotated[str, "file that gets a line per computation"]) -> Number:
    """2 x, noting each computation in the log."""
    with open(log, "a") as handle:
        handle.write(f"{x}\\n")
    return 2 * x


@node("sweeptoy.picture", sink=True)
def picture(x: Number, *, path: Annotated[OutputPath, "PNG file"]) -> dict:
    """A 1x1 grey PNG whose shade is x."""
    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))
    raw = b"\\x00" + bytes([int(x) % 256])
    png = (b"\\x89PNG\\r\\n\\x1a\\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as handle:
        handle.write(png)
    return {"files": [path]}
'''

GRAPH = """
nodes:
  a: {node: toy.constant, params: {value: 1}}
  b: {node: toy.constant, params: {value: 10}}
  seq: {node: toy.sequence, params: {count: 4}}
  slow: {node: toy.slow, params: {seconds: 0.25}, inputs: {x: seq}}
  total: {node: toy.sum, inputs: {values: slow}}
  c: {node: toy.constant, params: {value: 7}}
  shared: {node: sweeptoy.counted, params: {log: "${LOG}"}, inputs: {x: c}}
  per_a: {node: sweeptoy.counted, params: {log: "${LOG}"}, inputs: {x: a}}
  score: {node: sweeptoy.score, inputs: {x: a, y: b}}
  picture: {node: sweeptoy.picture, params: {path: "${OUT}/shade.png"}, inputs: {x: b}}
"""


@pytest.fixture
def sweep_env(tmp_path):
    (tmp_path / "sweeptoy.py").write_text(textwrap.dedent(SWEEP_NODES))
    (tmp_path / "g.yaml").write_text(textwrap.dedent(GRAPH))
    env = toy_environment(tmp_path, plugins="ebdt_toy_nodes,sweeptoy")
    env["LOG"] = str(tmp_path / "computed.log")
    return env


def read_table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_grid_values_are_yaml_scalars_split_at_top_level_commas():
    axis = parse_axis("weights.params.beta=0, 2.5,[1,2],'a,b'")
    assert axis.key == "weights.params.beta"
    assert axis.values == (0, 2.5, [1, 2], "a,b")
    for bad in ("beta=1,2", "x.params.y=", "x.params.y=1,,2", "noequals"):
        with pytest.raises(GraphError):
            parse_axis(bad)


def test_sweep_writes_a_row_per_point_and_a_second_sweep_is_cached(sweep_env, tmp_path):
    grid = ["--grid", "a.params.value=1,2", "--grid", "b.params.value=10,20,30"]
    args = ["sweep", "g.yaml", *grid, "--out", "s", "--cache", "c", "-j", "2"]
    start = time.perf_counter()
    first = run_ebdt(*args, cwd=tmp_path, env=sweep_env)
    cold = time.perf_counter() - start
    assert first.returncode == 0, first.stderr
    table = read_table(tmp_path / "s" / "sweep.csv")
    assert len(table) == 6
    assert list(table[0]) == [
        "point",
        "a.params.value",
        "b.params.value",
        "score.sum",
        "score.product",
        "seconds",
    ]
    for row in table:
        a, b = float(row["a.params.value"]), float(row["b.params.value"])
        assert float(row["score.sum"]) == a + b and float(row["score.product"]) == a * b
        point = tmp_path / "s" / "points" / f"{int(row['point']):03d}"
        assert (point / "shade.png").read_bytes()[:4] == b"\x89PNG"
    assert [row["point"] for row in table] == [str(n) for n in range(6)]
    # shared upstream work ran once for all six points; per_a once per value of a
    assert sorted((tmp_path / "computed.log").read_text().split()) == ["1.0", "2.0", "7.0"]
    page = (tmp_path / "s" / "report" / "index.html").read_text()
    assert page.count("<img ") == 6 and "score.product" in page and "<svg" in page
    for image in (tmp_path / "s" / "report" / "images").rglob("*.png"):
        assert image.read_bytes()[:4] == b"\x89PNG"

    start = time.perf_counter()
    again = run_ebdt(*args, cwd=tmp_path, env=sweep_env)
    warm = time.perf_counter() - start
    assert again.returncode == 0, again.stderr
    table_again = read_table(tmp_path / "s" / "sweep.csv")
    strip = [{k: v for k, v in row.items() if k != "seconds"} for row in table_again]
    assert strip == [{k: v for k, v in row.items() if k != "seconds"} for row in table]
    # nothing ran again: the log is as it was, the slow node (1 s) was not rerun
    assert sorted((tmp_path / "computed.log").read_text().split()) == ["1.0", "2.0", "7.0"]
    assert warm < cold


def test_a_bad_grid_is_reported_before_any_work(sweep_env, tmp_path):
    for grid, named in (
        ("nosuch.params.value=1,2", "nosuch.params.value"),
        ("a.params.value=1,x", "a.params.value"),
        ("a.node=toy.constant,toy.nosuch", "a.node"),
    ):
        result = run_ebdt(
            "sweep",
            "g.yaml",
            "--grid",
            grid,
            "--out",
            "bad",
            "--cache",
            "c",
            cwd=tmp_path,
            env=sweep_env,
        )
        assert result.returncode == 2, result.stderr
        assert f"--grid {named}" in result.stderr and "Traceback" not in result.stderr
        assert not (tmp_path / "bad").exists() and not (tmp_path / "c").exists()


def test_sweep_points_on_a_dask_cluster(sweep_env, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    result = run_ebdt(
        "sweep",
        "g.yaml",
        "--grid",
        "b.params.value=10,20,30",
        "--out",
        "s",
        "--cache",
        "c",
        "--backend",
        "dask",
        "-j",
        "2",
        cwd=tmp_path,
        env=sweep_env,
    )
    assert result.returncode == 0, result.stderr
    table = read_table(tmp_path / "s" / "sweep.csv")
    assert [float(r["score.sum"]) for r in table] == [11.0, 21.0, 31.0]


def test_a_value_no_point_keeps_is_computed_once_and_dropped_after_the_sweep(sweep_env, tmp_path):
    """A `cache: recompute` node every point reads (as transfer's frames for a sweep of
    blend settings) is computed by the first point, read by the others while they run in
    parallel, and dropped once the whole sweep is done: not deleted by a finished point
    under one still reading it, nor computed again by each."""
    graph = """
    nodes:
      c: {node: toy.constant, params: {value: 7}}
      shared: {node: sweeptoy.doubled, cache: recompute, params: {log: "${LOG}"}, inputs: {x: c}}
      a: {node: toy.constant, params: {value: 1}}
      score: {node: sweeptoy.score, inputs: {x: shared, y: a}}
    """
    (tmp_path / "r.yaml").write_text(textwrap.dedent(graph))
    grid = ["--grid", "a.params.value=1,2,3,4"]
    args = ["sweep", "r.yaml", *grid, "--out", "s", "--cache", "c", "-j", "2"]
    done = run_ebdt(*args, cwd=tmp_path, env=sweep_env)
    assert done.returncode == 0, done.stderr
    table = read_table(tmp_path / "s" / "sweep.csv")
    assert [float(row["score.sum"]) for row in table] == [15.0, 16.0, 17.0, 18.0]
    assert (tmp_path / "computed.log").read_text().split() == ["7.0"]
    listing = run_ebdt("cache", "info", "--cache", "c", cwd=tmp_path, env=sweep_env)
    assert listing.returncode == 0, listing.stderr
    from ebdt.runner.cache import Cache

    values = [e for e in Cache(tmp_path / "c").entries() if e.kind == "value"]
    assert "sweeptoy.doubled" not in {e.node for e in values}  # dropped at the end
    assert "sweeptoy.score" in {e.node for e in values}
