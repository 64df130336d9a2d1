"""An ``InputError`` (an input's data refused) prints as its message alone, wherever the
node raised it: in a setup, on a frame, in a whole node. Any other exception (a bug) keeps
the node, the source line, the input files and, on a frame, the rerun note."""

from __future__ import annotations

from typing import Annotated

import pytest

from ebdt.runner import InputError, RunError, run
from ebdt.runner.node import node
from ebdt.runner.types import Frame, Frames

MESSAGE = "mesh.obj: face 3 has zero area: in Blender, Mesh > Clean Up > Degenerate Dissolve"


Where = Annotated[str, "where to refuse: whole, setup, frame, or bug (a bug at frame 2)"]
Bug = Annotated[bool, "fail as a bug"]


def _refuse_in_setup(values: Frames[float], *, where: Where) -> dict:
    if where == "setup":
        raise InputError(MESSAGE)
    return {"where": where}


def register_nodes() -> None:
    """Nodes that refuse their input (``where``: whole, setup, frame) or fail as a bug."""

    @node("refuse.numbers")
    def numbers(*, where: Where = "", bug: Bug = False) -> Frames[float]:
        if where == "whole":
            raise InputError(MESSAGE)
        if bug:
            raise KeyError("a bug")
        return Frames({f: float(f) for f in range(4)})

    @node("refuse.per_frame", setup=_refuse_in_setup)
    def per_frame(state: dict, x: Frame[float], *, frame: int) -> float:
        where = state["where"]
        if where == "frame" and frame == 2:
            raise InputError(MESSAGE)
        if where == "bug" and frame == 2:
            raise ZeroDivisionError("a bug")
        return x + 1

    del numbers, per_frame


def graph(write_graph, where: str, bug: bool = False):
    return write_graph(
        "g.yaml",
        f"""
        nodes:
          numbers:
            node: refuse.numbers
            params: {{where: "{where}", bug: {str(bug).lower()}}}
          step:
            node: refuse.per_frame
            params: {{where: "{where}"}}
            inputs: {{x: numbers, values: numbers}}
        """,
    )


@pytest.mark.parametrize("where", ["whole", "setup", "frame"])
def test_an_input_refusal_is_its_message_alone(write_graph, tmp_path, where):
    register_nodes()
    with pytest.raises(RunError) as caught:
        run(graph(write_graph, where), cache=tmp_path / "c", backend="sequential")
    assert str(caught.value) == MESSAGE
    assert "InputError" in caught.value.details  # the traceback is kept for EBDT_DEBUG


@pytest.mark.parametrize(("where", "bug", "words"), [
    ("bug", False, ["node step (refuse.per_frame) failed at frame 2: ZeroDivisionError",
                    "raised at", "a rerun resumes from there"]),
    ("", True, ["node numbers (refuse.numbers) failed: KeyError", "raised at"]),
])  # fmt: skip
def test_a_bug_keeps_node_source_line_and_rerun_note(write_graph, tmp_path, where, bug, words):
    register_nodes()
    with pytest.raises(RunError) as caught:
        run(graph(write_graph, where, bug), cache=tmp_path / "c", backend="sequential")
    for word in words:
        assert word in str(caught.value)
    assert "test_input_errors.py" in str(caught.value)


def test_the_cli_prints_an_input_refusal_on_one_line(write_graph, tmp_path, cli):
    register_nodes()
    path = graph(write_graph, "setup")
    status, _, err = cli(
        "run", str(path), "--cache", str(tmp_path / "c"), "--backend", "sequential", "-q"
    )
    assert status == 1
    assert err.strip().splitlines()[-1] == f"error: {MESSAGE}"
