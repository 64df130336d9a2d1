"""Invariants every ``evaluate`` variant must pass (``check_stage("evaluate")``).

Evaluators are a family (each takes its own data); the checks offer every port by name
(``result``, ``truth``, ``reference``, ``examples``) or by type:

- the metrics are a JSON-ready dict with at least one ``overall_*`` entry, each a finite
  number;
- a perfect result scores 0: the reference pose itself, translated, in every frame (its
  truth and its examples: the same pose) has no error, no distortion, no flip;
- a damaged result (the same frames with noise) scores above 0 on some ``overall_*``.
"""

from __future__ import annotations

import json
import numbers

import numpy as np

from ebdt.nodes.cases import creature_case, inputs_for
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant
from ebdt.runner.types import Frames


def _evaluate(spec: NodeSpec, noise: float) -> dict:
    """Metrics of the reference pose translated per frame (plus ``noise`` x diagonal)."""
    case = creature_case()
    V = case.target.vertices
    rng = np.random.default_rng(0)
    result = Frames(
        {
            n: V + [0.1 * n, 0.0, -0.05 * n] + noise * case.diagonal * rng.normal(size=V.shape)
            for n in range(4)
        }
    )
    still = Frames({n: V.copy() for n in range(4)})
    pool = {
        "result": result,
        "truth": still,
        "reference": case.target,
        "examples": still.select([1, 3]),
    }
    types = {"Frames[Vertices]": still, "Mesh": case.target}
    out = call(spec, inputs_for(spec, pool, types))["out"]
    assert isinstance(out, dict), f"metrics are {type(out).__name__}, not a dict"
    return out


def _overall(metrics: dict) -> dict[str, float]:
    return {k: v for k, v in metrics.items() if k.startswith("overall_")}


@invariant("evaluate")
def returns_scalar_metrics(spec: NodeSpec) -> None:
    """A JSON-ready dict whose overall_* entries are finite numbers (at least one)."""
    metrics = _evaluate(spec, noise=1e-3)
    json.dumps(metrics, default=lambda v: v.tolist() if hasattr(v, "tolist") else str(v))
    overall = _overall(metrics)
    assert overall, f"no overall_* figure among {sorted(metrics)}"
    for name, value in overall.items():
        assert isinstance(value, numbers.Real) and not isinstance(value, bool), (
            f"{name} is {type(value).__name__}, not a number"
        )
        assert np.isfinite(value), f"{name} = {value}"


@invariant("evaluate")
def scores_a_perfect_result_zero(spec: NodeSpec) -> None:
    """The reference pose, translated: every overall_* is 0."""
    nonzero = {k: v for k, v in _overall(_evaluate(spec, noise=0.0)).items() if abs(v) > 1e-9}
    assert not nonzero, f"a perfect result scores {nonzero}"


@invariant("evaluate")
def scores_a_damaged_result_above_zero(spec: NodeSpec) -> None:
    """Noise of 0.1 % of the diagonal on every vertex: some overall_* is above 0."""
    overall = _overall(_evaluate(spec, noise=1e-3))
    assert any(v > 1e-6 for v in overall.values()), f"a damaged result scores {overall}"
