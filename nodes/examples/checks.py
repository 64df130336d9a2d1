"""Invariants every ``examples`` variant must pass (``check_stage("examples")``).

- suggest: K distinct frame numbers of the feature frames, ascending, for K = 1 .. 3; the
  answer does not depend on the frames' numbering (renumbered frames, renumbered answer);
  the most extreme pose (the frame of largest features) is among them;
- select: exactly the named frames, their values unchanged.
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.cases import creature_case
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant
from ebdt.runner.types import Frames


@invariant("examples", role="suggest")
def suggests_distinct_feature_frames_with_the_extreme_pose(spec: NodeSpec) -> None:
    """K distinct ascending frame numbers among the features', with the extreme pose."""
    case = creature_case()
    features = case.features
    extreme = max(features.numbers, key=lambda n: float(np.linalg.norm(features[n])))
    for count in (1, 2, 3):
        keys = np.asarray(call(spec, {"features": features}, {"count": count})["out"])
        assert keys.shape == (count,), f"count {count}: shape {keys.shape}"
        assert list(keys) == sorted(set(keys.tolist())), f"count {count}: {keys}"
        assert set(keys.tolist()) <= set(features.numbers), f"count {count}: {keys}"
        assert extreme in keys.tolist(), f"count {count}: {keys} lacks frame {extreme}"
    shifted = Frames({n + 100: features[n] for n in features.numbers})
    moved = np.asarray(call(spec, {"features": shifted}, {"count": 3})["out"])
    keys = np.asarray(call(spec, {"features": features}, {"count": 3})["out"])
    assert list(moved) == [k + 100 for k in keys], f"renumbered frames: {moved} vs {keys}"


@invariant("examples", role="select")
def selects_the_named_frames(spec: NodeSpec) -> None:
    """Exactly the named frames, unchanged."""
    case = creature_case()
    keys = np.array(case.keys[:2], dtype=np.int64)
    out = call(spec, {"frames": case.truth, "keys": keys})["out"]
    assert out.numbers == sorted(keys.tolist()), f"frames {out.numbers}"
    for k in keys:
        assert np.array_equal(out[int(k)], case.truth[int(k)]), f"frame {k} changed"
