"""Invariants every ``weights`` variant must pass (``check_stage("weights")``).

On the small creature's patch-rotation features (seed Eq. 4–5's definition of weights):

- one (P, K) row block per feature frame, K the number of key frames;
- every weight in [0, 1] and every row summing to at most 1 (the rest: no correction);
- cardinal: at key frame j every patch's weights are e_j, so that a blend reproduces the
  example there.
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.cases import TOLERANCE, creature_case
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant


def _weights(spec: NodeSpec):
    case = creature_case()
    return call(spec, {"features": case.features, "examples": case.examples})["out"]


@invariant("weights")
def are_bounded_and_sum_to_at_most_one(spec: NodeSpec) -> None:
    """(P, K) per frame, 0 <= w <= 1, Σ_j w_j <= 1 per patch."""
    case = creature_case()
    out = _weights(spec)
    assert out.numbers == case.features.numbers, f"frames {out.numbers}"
    shape = (case.segmentation.count, len(case.keys))
    for n in out.numbers:
        w = np.asarray(out[n])
        assert w.shape == shape, f"frame {n}: shape {w.shape}, expected {shape}"
        assert np.isfinite(w).all(), f"frame {n}: weights are not finite"
        assert w.min() >= -1e-12 and w.max() <= 1 + 1e-12, f"frame {n}: weights leave [0, 1]"
        assert w.sum(axis=1).max() <= 1 + 1e-12, f"frame {n}: a patch's weights sum over 1"


@invariant("weights")
def are_cardinal_at_the_key_frames(spec: NodeSpec) -> None:
    """Key frame j: every patch weighs e_j."""
    case = creature_case()
    out = _weights(spec)
    for j, k in enumerate(case.keys):
        expected = np.zeros((case.segmentation.count, len(case.keys)))
        expected[:, j] = 1.0
        error = np.abs(np.asarray(out[k]) - expected).max()
        assert error < TOLERANCE, f"key frame {k}: weights {error:.2e} off e_{j}"
