"""Graph loading and validation: every error names its file and line, exit status 2."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ebdt.runner.graph import GraphError, load_graph, parse_frames

GOOD = """
nodes:
  seq:
    node: toy.sequence
    params: {count: 4}
  offset:
    node: toy.constant
    params: {value: 10}
  add:
    node: toy.add
    inputs: {x: seq, offset: offset}
"""


def check_error(cli, path: Path, line: int | None, *fragments: str, args=()) -> str:
    """Validate via the CLI; the first stderr line must be FILE:LINE: message."""
    status, out, err = cli("validate", path, *args)
    assert status == 2, (out, err)
    first = err.splitlines()[0]
    prefix = f"{path}:{line}: " if line is not None else f"{path}"
    assert first.startswith(prefix), err
    for fragment in fragments:
        assert fragment in err, err
    assert "Traceback" not in err
    return err


def test_valid_graph_loads_in_topological_order(write_graph, cli):
    path = write_graph("g.yaml", GOOD)
    graph = load_graph(path)
    assert list(graph.nodes) == ["seq", "offset", "add"]
    assert graph.nodes["add"].inputs["x"].port == "out"
    assert graph.nodes["offset"].params == {"value": 10.0}
    assert isinstance(graph.nodes["offset"].params["value"], float)  # int accepted for float
    status, out, _ = cli("validate", path)
    assert status == 0 and "ok (3 nodes, 1 per-frame)" in out


def test_yaml_syntax_error(write_graph, cli):
    path = write_graph("g.yaml", "nodes:\n  a:\n    node: toy.constant\n    params: {value: [1,\n")
    check_error(cli, path, 5, "YAML syntax error")


def test_unknown_node_with_suggestion(write_graph, cli):
    path = write_graph("g.yaml", "nodes:\n  a:\n    node: toy.constnt\n")
    check_error(cli, path, 3, "unknown node 'toy.constnt'", "did you mean 'toy.constant'")


def test_unknown_parameter_with_suggestion(write_graph, cli):
    path = write_graph(
        "g.yaml", "nodes:\n  a:\n    node: toy.constant\n    params:\n      valu: 2\n"
    )
    check_error(cli, path, 5, "no parameter 'valu'", "did you mean 'value'")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("value: abc", "must be float, got str 'abc'"),
        ("value: true", "must be float, got bool True"),
    ],
)
def test_wrong_parameter_type(write_graph, cli, text, expected):
    path = write_graph(
        "g.yaml", f"nodes:\n  a:\n    node: toy.constant\n    params:\n      {text}\n"
    )
    check_error(cli, path, 5, expected)


OPTIONS = """
nodes:
  x:
    node: toy.constant
  o:
    node: toy.options
    params:
      needed: 3
      {param}
    inputs: {{x: x}}
"""


@pytest.mark.parametrize(
    ("param", "expected"),
    [
        ("mode: middle", "must be one of 'left', 'right'"),
        ("limit: high", "must be float or null"),
        ("steps: [1, two]", "must be a list of int"),
        ("steps: 3", "must be a list of int"),
        ("flag: 1", "must be bool"),
        ("label: [5]", "must be str"),
    ],
)
def test_parameter_kinds_rejected(write_graph, cli, param, expected):
    path = write_graph("g.yaml", OPTIONS.format(param=param))
    check_error(cli, path, 8, expected)


@pytest.mark.parametrize(
    ("param", "name", "value"),
    [
        ("mode: right", "mode", "right"),
        ("limit: 2", "limit", 2.0),
        ("limit: null", "limit", None),
        ("steps: [4, 5]", "steps", [4, 5]),
        ("flag: true", "flag", True),
        ("label: hi", "label", "hi"),
    ],
)
def test_parameter_kinds_accepted(write_graph, param, name, value):
    graph = load_graph(write_graph("g.yaml", OPTIONS.format(param=param)))
    assert graph.nodes["o"].params[name] == value


def test_required_parameter_missing(write_graph, cli):
    path = write_graph(
        "g.yaml",
        "nodes:\n  x:\n    node: toy.constant\n  o:\n    node: toy.options\n    inputs: {x: x}\n",
    )
    check_error(cli, path, 4, "needs parameter 'needed'", "int: a required parameter")


def test_optional_input_port_may_stay_unwired(write_graph):
    graph = load_graph(write_graph("g.yaml", OPTIONS.format(param="")))
    assert set(graph.nodes["o"].inputs) == {"x"}


def test_unknown_input_port(write_graph, cli):
    path = write_graph("g.yaml", GOOD.replace("offset: offset}", "offset: offset, z: seq}"))
    check_error(cli, path, 10, "toy.add has no input 'z'", "(inputs: x, offset)")


def test_missing_input_port(write_graph, cli):
    path = write_graph("g.yaml", GOOD.replace("{x: seq, offset: offset}", "{x: seq}"))
    check_error(cli, path, 10, "input 'offset' (Number) of toy.add is not wired")


def test_dangling_input_node(write_graph, cli):
    path = write_graph("g.yaml", GOOD.replace("offset: offset}", "offset: ofset}"))
    check_error(cli, path, 10, "no node 'ofset' in the graph", "did you mean 'offset'")


def test_dangling_input_port(write_graph, cli):
    path = write_graph("g.yaml", GOOD.replace("offset: offset}", "offset: offset.value}"))
    check_error(cli, path, 10, "offset has no output 'value'", "(outputs: out)")


def test_several_outputs_must_be_named(write_graph, cli):
    text = GOOD.replace("offset: offset}", "offset: sp}") + (
        "  sp:\n    node: toy.split\n    inputs: {x: offset}\n"
    )
    path = write_graph("g.yaml", text)
    check_error(cli, path, 10, "has several outputs (low, high): name one, e.g. sp.low")
    graph = load_graph(write_graph("h.yaml", text.replace("offset: sp}", "offset: sp.high}")))
    assert str(graph.nodes["add"].inputs["offset"]) == "sp.high"


def test_port_type_mismatch(write_graph, cli):
    text = GOOD.replace("offset: offset}", "offset: words}") + "  words:\n    node: toy.text\n"
    path = write_graph("g.yaml", text)
    check_error(cli, path, 10, "add.offset expects Number but words.out is Text")


def test_cycle_names_the_nodes(write_graph, cli):
    path = write_graph(
        "g.yaml",
        """
        nodes:
          a:
            node: toy.split
            inputs: {x: b.low}
          b:
            node: toy.split
            inputs: {x: a.high}
        """,
    )
    err = check_error(cli, path, None, "cycle:")
    assert "a -> b -> a" in err or "b -> a -> b" in err
    assert err.startswith(f"{path}:4: ") or err.startswith(f"{path}:7: ")


def test_several_problems_are_all_reported(write_graph, cli):
    path = write_graph(
        "g.yaml",
        "nodes:\n  a:\n    node: toy.constant\n    params: {value: x}\n  b:\n    node: toy.nope\n",
    )
    status, _, err = cli("validate", path)
    assert status == 2
    assert err.splitlines()[0].startswith(f"{path}:4: ")
    assert err.splitlines()[1].startswith(f"{path}:6: ")


def test_unknown_keys(write_graph, cli):
    path = write_graph("g.yaml", "nodez: {}\n")
    check_error(cli, path, 1, "unknown key 'nodez'", "did you mean 'nodes'")
    path = write_graph("h.yaml", "nodes:\n  a:\n    node: toy.constant\n    param: {value: 1}\n")
    check_error(cli, path, 4, "unknown key 'param'", "did you mean 'params'")


def test_names_are_never_yaml_booleans(write_graph):
    graph = load_graph(
        write_graph(
            "g.yaml",
            "nodes:\n  off:\n    node: toy.constant\n  on:\n    node: toy.split\n"
            "    inputs: {x: off}\n",
        )
    )
    assert set(graph.nodes) == {"off", "on"}


# Includes ----------------------------------------------------------------------------


def test_include_deep_merges_nodes_by_name(write_graph):
    write_graph("base.yaml", GOOD)
    path = write_graph(
        "variant.yaml",
        """
        include: base.yaml
        nodes:
          seq:
            params: {start: 3}
          extra:
            node: toy.sum
            inputs: {values: add}
        """,
    )
    graph = load_graph(path)
    assert graph.nodes["seq"].params["count"] == 4  # kept from base.yaml
    assert graph.nodes["seq"].params["start"] == 3  # merged from variant.yaml
    assert list(graph.nodes) == ["seq", "offset", "add", "extra"]
    assert [p.name for p in graph.files] == ["base.yaml", "variant.yaml"]


def test_include_errors_point_to_the_file_that_set_the_value(write_graph, cli):
    write_graph("base.yaml", GOOD)
    path = write_graph(
        "variant.yaml", "include: base.yaml\nnodes:\n  seq:\n    params: {count: x}\n"
    )
    check_error(cli, path, 4, "parameter 'count' of toy.sequence must be int")
    base = write_graph("base2.yaml", GOOD.replace("count: 4", "count: four"))
    path = write_graph("variant2.yaml", "include: base2.yaml\n")
    status, _, err = cli("validate", path)
    assert status == 2 and err.startswith(f"{base}:4: ")


def test_include_removes_node_with_null(write_graph):
    write_graph("base.yaml", GOOD + "  extra:\n    node: toy.constant\n")
    graph = load_graph(write_graph("v.yaml", "include: base.yaml\nnodes:\n  extra: null\n"))
    assert "extra" not in graph.nodes


def test_variant_change_drops_inherited_parameters(write_graph, cli):
    write_graph("base.yaml", "nodes:\n  a:\n    node: toy.sequence\n    params: {count: 2}\n")
    graph = load_graph(
        write_graph("v.yaml", "include: base.yaml\nnodes:\n  a:\n    node: toy.constant\n")
    )
    assert graph.nodes["a"].variant == "toy.constant"
    # the including file's own parameters are still checked
    path = write_graph(
        "w.yaml",
        "include: base.yaml\nnodes:\n  a:\n    node: toy.constant\n    params: {count: 3}\n",
    )
    check_error(cli, path, 5, "toy.constant has no parameter 'count'")


def test_bad_include(write_graph, cli, tmp_path):
    path = write_graph("g.yaml", "include: missing.yaml\nnodes: {}\n")
    check_error(cli, path, 1, "bad include: no file")
    write_graph("a.yaml", "include: b.yaml\n")
    write_graph("b.yaml", "include: a.yaml\n")
    write_graph("c.yaml", "include: a.yaml\n")
    status, _, err = cli("validate", "c.yaml")
    assert status == 2
    assert err.startswith(f"{tmp_path / 'b.yaml'}:1: include cycle: c.yaml -> a.yaml -> b.yaml")


# Overrides ---------------------------------------------------------------------------


def test_overrides_change_variant_params_and_inputs(write_graph):
    text = GOOD + "  other:\n    node: toy.constant\n    params: {value: 1}\n"
    path = write_graph("g.yaml", text)
    graph = load_graph(
        path,
        [
            "seq.params.count=7",
            "offset.params.value=2.5",
            "add.inputs.offset=other",
            "other.node=toy.text",
            "other.params.value=hi",
            "add.inputs.offset=offset",
            "frames=2:3",
            "outputs.sum=add",
        ],
    )
    assert str(graph.outputs["sum"]) == "add.out"
    assert graph.nodes["seq"].params["count"] == 7
    assert graph.nodes["offset"].params["value"] == 2.5
    assert graph.nodes["other"].variant == "toy.text"
    assert graph.nodes["other"].params["value"] == "hi"
    assert graph.frames == [2, 3]


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("seq.params.count", "expected NODE.KEY=VALUE"),
        ("sek.params.count=3", "no node 'sek' in the graph (did you mean 'seq'?)"),
        ("seq.parms.count=3", "unknown key 'parms'"),
        ("seq.params.count=three", "parameter 'count' of toy.sequence must be int, got str"),
        ("seq.params.cont=3", "no parameter 'cont' (did you mean 'count'?)"),
        ("seq.node=toy.sequense", "unknown node 'toy.sequense'"),
        ("add.inputs.offset=nowhere", "no node 'nowhere' in the graph"),
    ],
)
def test_override_errors_name_the_argument(write_graph, cli, override, message):
    path = write_graph("g.yaml", GOOD)
    status, _, err = cli("validate", path, "--set", override)
    assert status == 2
    assert err.startswith(f"--set {override}: "), err
    assert message in err, err


# Paths and variables ------------------------------------------------------------------


READ = """
nodes:
  r:
    node: toy.read
    params: {{path: {path}}}
"""


def test_relative_input_files_resolve_against_the_yaml_folder(write_graph, tmp_path):
    write_graph("sub/base.yaml", READ.format(path="data/x.txt"))
    path = write_graph("top.yaml", "include: sub/base.yaml\n")
    graph = load_graph(path)
    assert graph.nodes["r"].params["path"] == str(tmp_path / "sub" / "data" / "x.txt")


def test_relative_paths_from_set_resolve_against_the_current_directory(write_graph, tmp_path):
    path = write_graph("g.yaml", READ.format(path="x.txt"))
    cwd = tmp_path / "elsewhere"
    cwd.mkdir()
    previous = os.getcwd()
    os.chdir(cwd)
    try:
        graph = load_graph(path, ["r.params.path=y.txt"])
    finally:
        os.chdir(previous)
    assert graph.nodes["r"].params["path"] == str(cwd / "y.txt")


def test_variables_expand(write_graph, tmp_path, monkeypatch):
    monkeypatch.setenv("EBDT_DATA", str(tmp_path / "data"))
    path = write_graph("g.yaml", READ.format(path="$EBDT_DATA/a.txt"))
    assert load_graph(path).nodes["r"].params["path"] == str(tmp_path / "data" / "a.txt")
    path = write_graph("h.yaml", READ.format(path="'${EBDT_DATA}/b.txt'"))
    assert load_graph(path).nodes["r"].params["path"] == str(tmp_path / "data" / "b.txt")
    path = write_graph(
        "w.yaml",
        "nodes:\n  c:\n    node: toy.constant\n  w:\n    node: toy.write\n"
        "    params: {path: '${OUT}/v.txt'}\n    inputs: {x: c}\n",
    )
    graph = load_graph(path, out=tmp_path / "results")
    assert graph.nodes["w"].params["path"] == str(tmp_path / "results" / "v.txt")


def test_ebdt_data_defaults_to_shared_data_found_upwards(write_graph, tmp_path, monkeypatch):
    monkeypatch.delenv("EBDT_DATA", raising=False)
    (tmp_path / "shared" / "data").mkdir(parents=True)
    project = tmp_path / "project" / "deep"
    project.mkdir(parents=True)
    monkeypatch.chdir(project)
    path = write_graph("g.yaml", READ.format(path="$EBDT_DATA/a.txt"))
    assert load_graph(path).nodes["r"].params["path"] == str(tmp_path / "shared" / "data" / "a.txt")


def test_relative_output_paths_resolve_against_out(write_graph, tmp_path):
    path = write_graph(
        "g.yaml",
        "nodes:\n  c:\n    node: toy.constant\n  w:\n    node: toy.write\n"
        "    params: {path: v.txt}\n    inputs: {x: c}\n",
    )
    graph = load_graph(path, out=tmp_path / "o")
    assert graph.nodes["w"].params["path"] == str(tmp_path / "o" / "v.txt")


def test_packaged_graph_names_resolve(cli):
    status, out, err = cli("show", "demo")
    assert status == 0, err
    assert "graphs/demo.yaml" in out
    status, _, err = cli("validate", "no-such-graph")
    assert status == 2 and "packaged graphs:" in err


# Frames -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "frames"),
    [("1:4", [1, 2, 3, 4]), ("0:6:3", [0, 3, 6]), (7, [7]), ([5, 1, 5], [1, 5]), ("2", [2])],
)
def test_parse_frames(value, frames):
    assert parse_frames(value) == frames


@pytest.mark.parametrize("value", ["4:1", "a:b", True, "1:2:0", [1.5]])
def test_parse_frames_rejects(value):
    with pytest.raises(ValueError, match="frames:"):
        parse_frames(value)


def test_unquoted_frame_range_in_graph(write_graph):
    graph = load_graph(write_graph("g.yaml", "frames: 1:48\n" + GOOD))
    assert graph.frames == list(range(1, 49))


def test_bad_frames_in_graph(write_graph, cli):
    path = write_graph("g.yaml", "frames: 9:1\n" + GOOD)
    check_error(cli, path, 1, "frames: expected 'start:stop'")


def test_graph_error_fields(write_graph):
    path = write_graph("g.yaml", "nodes:\n  a:\n    node: toy.nothing\n")
    with pytest.raises(GraphError) as caught:
        load_graph(path)
    assert (caught.value.file, caught.value.line) == (str(path), 3)
    assert "unknown node 'toy.nothing'" in caught.value.message


def test_text_parameters_keep_what_was_written(write_graph):
    path = write_graph(
        "g.yaml",
        "nodes:\n  x:\n    node: toy.constant\n  o:\n    node: toy.options\n"
        "    params: {needed: 1, label: 1:30}\n    inputs: {x: x}\n",
    )
    assert load_graph(path).nodes["o"].params["label"] == "1:30"  # not YAML's base-60 90
    assert load_graph(path, ["o.params.label=no"]).nodes["o"].params["label"] == "no"
    assert load_graph(path, ["o.params.flag=no"]).nodes["o"].params["flag"] is False


def test_duplicate_keys_are_errors(write_graph, cli):
    path = write_graph("g.yaml", "nodes:\n  a:\n    node: toy.constant\n  a:\n    node: toy.text\n")
    check_error(cli, path, 4, "duplicate key 'a'")
