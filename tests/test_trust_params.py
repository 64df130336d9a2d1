"""Trust, parameters: YAML 1.2 numbers, bounded YAML and ``--set``, frame selections as
ranges, ``$`` in paths and included files that are not graphs (issue 21).

Every test here failed on the code before this change; the truths are built by the
tests themselves (Python's own ``float``/``int``, a path joined by hand, a text that must
not appear).
"""

from __future__ import annotations

import importlib.util
import os
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from test_cli_transfer import cli  # in-process `ebdt`: (status, stdout, stderr)

from ebdt.nodes import io
from ebdt.runner.graph import GraphError, load_graph, parse_frames


def _load_bench() -> ModuleType:
    """``bench/trust_params.py`` as a module (main's ``ebdt_tools.load_bench`` does this
    too: use it once both are merged)."""
    path = Path(__file__).resolve().parents[1] / "bench" / "trust_params.py"
    spec = importlib.util.spec_from_file_location("ebdt_bench_trust_params", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


bench = _load_bench()
SMALL = bench.SMALL_GRAPH  # a 4-frame creature through plain transfer


def ebdt_limited(*args: str | Path, cwd: Path, memory_mb: int = 1000, seconds: float = 60):
    """``ebdt ARGS`` in a child limited to ``memory_mb`` of address space and ``seconds``;
    returns (exit status or None when killed, stderr, CPU seconds, peak MB)."""
    case = bench.Case("test", [str(a) for a in args], 0)
    row = bench.run_case(case, cwd, memory_mb, seconds)
    return row.status, row.stderr, row.cpu_seconds, row.peak_mb


def one_line_error(status: int | None, err: str, *fragments: str) -> str:
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], err
    return lines[0]


# ------------------------------------------------------------------ YAML 1.2 numbers


@pytest.mark.parametrize("text", ["1e-3", "1E+3", ".5", "-2.", "+1.5e2", "6.02e23", "-.5E-2"])
def test_set_reads_yaml_1_2_floats(text):
    graph = load_graph("demo", [f"weights.params.beta={text}"], missing_ok=True)
    beta = graph.nodes["weights"].params["beta"]
    assert type(beta) is float and beta == float(text)


@pytest.mark.parametrize(("text", "number"), [("7", 7), ("-3", -3), ("017", 17), ("0o17", 15)])
def test_set_reads_yaml_1_2_integers(text, number):
    graph = load_graph("demo", [f"creature.params.seed={text}"], missing_ok=True)
    seed = graph.nodes["creature"].params["seed"]
    assert type(seed) is int and seed == number


def test_graph_file_reads_yaml_1_2_floats(tmp_path):
    path = tmp_path / "g.yaml"
    path.write_text("include: " + str(_packaged("demo")) + "\nnodes:\n  weights:\n"
                    "    params: {beta: 2.5e-4}\n")  # fmt: skip
    assert load_graph(path, missing_ok=True).nodes["weights"].params["beta"] == 2.5e-4


def _packaged(name: str) -> Path:
    from ebdt.runner.graph import packaged_graphs

    return packaged_graphs()[f"{name}.yaml"]


def _transfer_files(folder: Path) -> list[str]:
    """A one-triangle source (two frames) and target on disk: `ebdt transfer` options."""
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2]])
    io.write_obj(folder / "rest.obj", V, F)
    io.write_obj(folder / "target.obj", 2 * V, F)
    for n in (1, 2):
        io.write_obj(folder / f"walk_{n}.obj", V + n, F)
    return [
        "--source-ref", "rest.obj", "--source", "walk_*.obj", "--target", "target.obj",
        "--out", str(folder / "out"), "--format", "glb",
    ]  # fmt: skip


@pytest.mark.parametrize("fps", ["1e-5", "0.30000000000000004", "1e300", "24"])
def test_typed_options_read_back_exactly(tmp_path, monkeypatch, fps):
    """``--fps`` becomes a ``--set`` that the graph reads back as the same float."""
    from ebdt.app import cli as app_cli

    seen = {}

    def load_and_stop(name, overrides, out=None):
        seen["graph"] = load_graph(name, overrides, out=out)
        raise GraphError("stop", None, "loaded")

    monkeypatch.setattr(app_cli, "load_graph", load_and_stop)
    status, _, err = cli("transfer", *_transfer_files(tmp_path), "--fps", fps, cwd=tmp_path)
    assert status == 2 and "stop: loaded" in err, err
    assert seen["graph"].nodes["write"].params["fps"] == float(fps)


def test_typed_paths_read_back_exactly(tmp_path, monkeypatch):
    """A path with a quote, a backslash and a character beyond the BMP (JSON would write
    it as two surrogates, which YAML reads as two characters) reaches the graph as is."""
    from ebdt.app import cli as app_cli

    seen = {}

    def load_and_stop(name, overrides, out=None):
        seen["graph"] = load_graph(name, overrides, out=out)
        raise GraphError("stop", None, "loaded")

    monkeypatch.setattr(app_cli, "load_graph", load_and_stop)
    args = _transfer_files(tmp_path)
    odd = tmp_path / 'lion \U0001f981 "big" \\ 1e-3.obj'
    (tmp_path / "target.obj").rename(odd)
    args[args.index("target.obj")] = odd.name
    status, _, err = cli("transfer", *args, cwd=tmp_path)
    assert status == 2 and "stop: loaded" in err, err
    assert seen["graph"].nodes["load_target"].params["path"] == str(odd)


# ------------------------------------------------------------------ bounded YAML


def test_alias_bomb_is_refused_fast(tmp_path):
    path = tmp_path / "bomb.yaml"
    head = "nodes:\n  c:\n    node: synthetic.creature\n    params:\n      seed: 1\n      bomb:\n"
    path.write_text(head + bench.alias_bomb(9, indent=" " * 8))
    status, err, cpu, peak_mb = ebdt_limited("validate", path, cwd=tmp_path, seconds=60)
    line = one_line_error(status, err, str(path))
    assert "alias" in line and cpu < bench.TARGET_SECONDS and peak_mb < bench.TARGET_MB


def test_alias_bomb_in_set_is_refused(tmp_path):
    value = "{" + bench.alias_bomb(9).strip().replace("\n", ", ") + "}"
    status, _, err = cli("validate", "demo", "--set", f"weights.params.beta={value}", cwd=tmp_path)
    line = one_line_error(status, err, "weights.params.beta")
    assert "alias" in line and len(line) < 300


@pytest.mark.parametrize(
    "value", ["[" * 2000 + "]" * 2000, "{a: " * 500 + "1" + "}" * 500, "&a [*a]", "&a {x: *a}"]
)
def test_nested_or_recursive_set_value_is_one_line(tmp_path, value):
    status, _, err = cli("validate", "demo", "--set", f"weights.params.beta={value}", cwd=tmp_path)
    line = one_line_error(status, err, "weights.params.beta")
    assert len(line) < 300


def test_deeply_nested_graph_value_names_the_file(tmp_path):
    path = tmp_path / "deep.yaml"
    path.write_text("nodes:\n  c:\n    node: synthetic.creature\n    params: {seed: "
                    + "[" * 3000 + "]" * 3000 + "}\n")  # fmt: skip
    status, _, err = cli("validate", path, cwd=tmp_path)
    one_line_error(status, err, f"{path}:", "nested")


# ------------------------------------------------------------------ frame selections


def test_huge_frame_range_is_lazy():
    start = time.perf_counter()
    selection = parse_frames("0:10000000000")
    assert time.perf_counter() - start < 0.5
    assert 0 in selection and 10_000_000_000 in selection and 10_000_000_001 not in selection
    assert len(selection) == 10_000_000_001
    assert [f for f in (-1, 3, 7, 10**10, 10**11) if f in selection] == [3, 7, 10**10]


def test_huge_frames_option_runs_in_bounded_memory(tmp_path):
    (tmp_path / "g.yaml").write_text(SMALL)
    status, err, cpu, peak_mb = ebdt_limited(
        "run", "g.yaml", "--no-cache", "--backend", "sequential", "-q",
        "--frames", "0:10000000000", cwd=tmp_path, memory_mb=1500,
    )  # fmt: skip
    assert status == 0, err
    assert cpu < 10 and peak_mb < bench.TARGET_MB


def test_huge_frames_in_graph_show_and_validate(tmp_path):
    path = tmp_path / "g.yaml"
    path.write_text("frames: 0:10000000000000\n" + SMALL)
    status, out, err = cli("show", path, cwd=tmp_path)
    assert status == 0, err
    assert "0..10000000000000" in out
    graph = load_graph(path)
    assert 10**13 in graph.frames and 10**13 + 1 not in graph.frames


@pytest.mark.parametrize("text", ["1_000", "１２", "0:1e3", "2.0", "[1, 2.5]", "1:1_0"])
def test_frames_must_be_plain_integers(tmp_path, text):
    (tmp_path / "g.yaml").write_text(SMALL)
    status, _, err = cli("run", "g.yaml", "--no-cache", "--frames", text, cwd=tmp_path)
    one_line_error(status, err, f"--frames {text}")


# ------------------------------------------------------------------ paths with $


@pytest.mark.parametrize("name", ["price$.obj", "a$b/c.obj", "$EBDT_NO_SUCH_VARIABLE_X/c.obj"])
def test_paths_with_a_literal_dollar_resolve_against_the_graph(tmp_path, name, monkeypatch):
    monkeypatch.delenv("EBDT_NO_SUCH_VARIABLE_X", raising=False)
    folder = tmp_path / "project"
    folder.mkdir()
    path = folder / "g.yaml"
    path.write_text(f"nodes:\n  load:\n    node: io.load_mesh\n    params: {{path: '{name}'}}\n")
    monkeypatch.chdir(tmp_path)
    graph = load_graph(path)
    assert graph.nodes["load"].params["path"] == os.path.join(str(folder), name)


# ------------------------------------------------------------------ includes that are no graph

SHADOW = "root:$6$s3cretHashValue:19000:0:99999:7:::\ndaemon:*:19000:0:99999:7:::\n"


@pytest.mark.parametrize(
    "content",
    [SHADOW, "- s3cretHashValue\n", "s3cretHashValue\n", b"\x00\x01s3cretHashValue\xff\n"],
)
def test_included_file_that_is_no_graph_is_not_quoted(tmp_path, content):
    secret = tmp_path / "secret"
    secret.write_bytes(content.encode() if isinstance(content, str) else content)
    graph = tmp_path / "g.yaml"
    graph.write_text(f"include: {secret}\nnodes: {{}}\n")
    status, _, err = cli("validate", graph, cwd=tmp_path)
    one_line_error(status, err, str(secret))
    assert "s3cret" not in err and "daemon" not in err


def test_unreadable_include_says_why(tmp_path, monkeypatch):
    secret = tmp_path / "secret.yaml"
    secret.write_text("nodes: {}\n")
    read_text = Path.read_text

    def refuse(self, *args, **kwargs):
        if self == secret:
            raise PermissionError(13, "Permission denied", str(self))
        return read_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", refuse)
    monkeypatch.setattr(Path, "read_bytes", lambda self: refuse(self).encode())
    graph = tmp_path / "g.yaml"
    graph.write_text(f"include: {secret}\nnodes: {{}}\n")
    status, _, err = cli("validate", graph, cwd=tmp_path)
    one_line_error(status, err, str(secret), "ermission denied")
