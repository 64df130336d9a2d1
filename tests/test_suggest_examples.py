"""``examples.suggest`` and ``ebdt suggest-examples``: which frames to sculpt as examples.

Truths independent of the method: farthest-point sampling on points whose answer is
known by hand; on the synthetic creature, the creature's own joint angles (every limb
strongly bent and nearly straight in some suggested frame, each forearm twisted both
ways), not the features the suggestion is computed from.
"""

from __future__ import annotations

import contextlib
import io as text_io
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ebdt.nodes import io, synthetic
from ebdt.nodes.examples import SuggestError, farthest_points, select, suggest, suggest_frames
from ebdt.runner.cli import main as ebdt_main
from ebdt.runner.types import Frames

FRAMES = 24
OFFSET = 10  # creature frame n is written as source frame OFFSET + n


def _cli(*args: object) -> tuple[int, str, str]:
    """Run ``ebdt ARGS`` in-process: (exit status, stdout, stderr)."""
    out, err = text_io.StringIO(), text_io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            ebdt_main([str(a) for a in args])
        except SystemExit as stop:
            status = int(stop.code or 0)
        else:  # pragma: no cover - main always exits
            status = 0
    return status, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The creature as files: source reference, source frames, target."""
    folder = tmp_path_factory.mktemp("suggest")
    creature = synthetic.creature(frames=FRAMES, resolution=1)
    io.write_mesh(folder / "source_ref.obj", creature.source_ref)
    io.write_mesh(folder / "target.obj", creature.target)
    for n in creature.source:
        io.write_obj(
            folder / "source" / f"walk_{OFFSET + n:02d}.obj",
            creature.source[n],
            creature.source_ref.faces,
        )
    return {"folder": folder, "creature": creature}


def _args(data: dict[str, Any], *extra: object) -> list[object]:
    folder: Path = data["folder"]
    return [
        "suggest-examples",
        "--source-ref",
        folder / "source_ref.obj",
        "--source",
        str(folder / "source" / "walk_*.obj"),
        "--target",
        folder / "target.obj",
        "--no-cache",
        "--quiet",
        *extra,
    ]


# --------------------------------------------------------------------------- the algorithm


def test_farthest_points_start_at_the_extreme_and_spread() -> None:
    X = np.array([[0.1, 0.0], [3.0, 0.0], [-2.0, 0.0], [0.0, 1.0], [2.9, 0.1]])
    assert farthest_points(X, 1) == [1]  # largest norm: the most extreme pose
    assert farthest_points(X, 2) == [1, 2]  # farthest from (3, 0)
    assert farthest_points(X, 3) == [1, 2, 3]  # (0, 1) is farther from both than (0.1, 0)
    with pytest.raises(SuggestError, match="cannot choose 6 of 5"):
        farthest_points(X, 6)


def test_suggest_node_sorts_and_reports_distances() -> None:
    features = Frames({5: np.zeros((2, 3)), 7: np.ones((2, 3)), 9: -np.ones((2, 3)) * 0.5})
    order, distance = suggest_frames(features, 3)
    assert order == [7, 9, 5]
    np.testing.assert_allclose(distance, [np.sqrt(6), 1.5 * np.sqrt(6), 0.5 * np.sqrt(6)])
    assert suggest(features, count=2).tolist() == [7, 9]
    with pytest.raises(SuggestError, match="count must be an integer >= 1"):
        suggest(features, count=0)


def test_select_takes_the_named_frames() -> None:
    frames = Frames({n: np.full((4, 3), float(n)) for n in range(6)})
    out = select(frames, np.array([1, 4]))
    assert out.numbers == [1, 4] and np.array_equal(out[4], frames[4])
    with pytest.raises(SuggestError, match="no frame 8"):
        select(frames, np.array([8]))


# --------------------------------------------------------------------------- the command


def test_suggested_frames_span_the_creature_s_extreme_poses(data: dict[str, Any]) -> None:
    status, out, err = _cli(*_args(data, "--count", 3))
    assert status == 0, err
    frames = [int(t) for t in out.strip().splitlines()[-1].split()]  # the last line parses
    assert len(frames) == 3 and frames == sorted(set(frames))
    assert all(OFFSET <= f < OFFSET + FRAMES for f in frames)
    assert "most extreme pose" in err and "farthest-point sampling" in err
    angles, chosen = data["creature"].angles, [f - OFFSET for f in frames]
    for limb in synthetic.LIMBS:
        bend = angles[f"{limb}.bend"] / angles[f"{limb}.bend"].max()
        assert bend[chosen].max() >= 0.75, f"{limb} is bent in no suggested frame: {bend[chosen]}"
        assert bend[chosen].min() <= 0.25, f"{limb} is straight in no suggested frame"
        if f"{limb}.twist" in angles:
            twist = angles[f"{limb}.twist"][chosen] / synthetic.TWIST_MAX_DEG
            assert twist.max() >= 0.5 and twist.min() <= -0.5, f"{limb} twist {twist}"


def test_count_k_gives_k_frames_on_the_last_line(data: dict[str, Any]) -> None:
    status, out, err = _cli(*_args(data, "--count", 2))
    assert status == 0, err
    assert len(out.strip().splitlines()[-1].split()) == 2


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"--count": "0"}, "--count 0: must be between 1 and the number of source frames (24)"),
        ({"--count": "25"}, "--count 25: must be between 1 and"),
        ({"--target": "missing.obj"}, "--target missing.obj: file not found"),
        ({"--source": "nowhere/*.obj"}, "--source nowhere/*.obj:"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    data: dict[str, Any], change: dict[str, str], message: str
) -> None:
    args = _args(data, "--count", 3)
    for option, value in change.items():
        index = len(args) - 1 - args[::-1].index(option)  # the last occurrence wins
        args[index + 1] = value
    status, out, err = _cli(*args)
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
    assert out == ""
