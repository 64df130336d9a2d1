"""The example-based method against the synthetic creature's ground truth, as users run it.

Through ``bench/truth.py``'s ``measure``: graphs/demo.yaml run by ``ebdt.runner.run``
with automatic segmentation and RBF width, the variants added by ``--set`` only. The
truth is the creature's own target animation (``synthetic.creature``), independent of the
method. Two ground-truth cases: the creature's default, and another seed (other joint
phases and key frames) with the target's forearms twisting the other way.
"""

from __future__ import annotations

import functools

import pytest
from ebdt_tools import load_bench

truth = load_bench("truth")
SMALL = {"frames": 12, "resolution": 1, "backend": "sequential"}
CASES = {"default creature": (0, "same"), "seed 7, opposite twist": (7, "opposite")}


@functools.cache
def _measure(case: str):
    return truth.measure(*CASES[case], **SMALL)


@pytest.fixture(params=list(CASES))
def measured(request: pytest.FixtureRequest):
    return _measure(request.param)


def test_default_method_removes_most_of_dt_error(measured) -> None:
    assert measured.ratio(truth.DEFAULT) <= truth.RATIO_BOUND, measured.error


def test_default_method_beats_displacement_blending(measured) -> None:
    assert measured.error[truth.DEFAULT] < measured.error["pyun"], measured.error


def test_example_frames_are_reproduced(measured) -> None:
    assert measured.key_error[truth.DEFAULT] <= truth.KEY_BOUND
    assert measured.key_error["dt"] > 1e-3  # the examples do differ from plain transfer


def test_opposite_twist_is_hard_and_polar_beats_linear() -> None:
    m = _measure("seed 7, opposite twist")
    assert m.angle["right"] >= 45.0
    assert m.error[truth.DEFAULT] < m.error["linear/right"], m.error
