"""Invariants every ``parameterize`` variant must pass (``check_stage("parameterize")``).

A pose feature is a function of the pose that tells poses apart:

- every transferred frame gets one finite row per patch, (P, D), D the same for all;
- two frames holding the same pose get the same features, whatever their numbers;
- a pose whose every patch turns (the whole frame rotated by 90°) gets other features
  for every patch.
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.cases import creature_case, rotation
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant
from ebdt.runner.types import Frames


def _features(spec: NodeSpec, transferred: Frames[np.ndarray]) -> Frames[np.ndarray]:
    case = creature_case()
    inputs = {"target": case.target, "segmentation": case.segmentation}
    return call(spec, {**inputs, "transferred": transferred})["out"]


@invariant("parameterize")
def gives_one_row_per_patch_for_every_frame(spec: NodeSpec) -> None:
    """(P, D) finite features for every transferred frame, one D for all."""
    case = creature_case()
    out = _features(spec, case.transferred)
    assert out.numbers == case.transferred.numbers, f"frames {out.numbers}"
    shapes = {np.shape(out[n]) for n in out.numbers}
    assert len(shapes) == 1, f"feature shapes differ between frames: {shapes}"
    (shape,) = shapes
    assert len(shape) == 2 and shape[0] == case.segmentation.count, f"shape {shape}"
    assert all(np.isfinite(out[n]).all() for n in out.numbers), "features are not finite"


@invariant("parameterize")
def depends_on_the_pose_only(spec: NodeSpec) -> None:
    """Same pose under two frame numbers: same features; every patch turned: new features."""
    case = creature_case()
    pose = case.transferred[case.keys[-1]]
    turned = pose @ rotation([0.0, 0.0, 1.0], 90.0).T
    out = _features(spec, Frames({2: pose, 9: pose.copy(), 5: turned}))
    assert np.allclose(out[2], out[9], atol=1e-12), "one pose, two frame numbers: features differ"
    unchanged = np.all(np.isclose(out[5], out[2], atol=1e-6), axis=1)
    assert not unchanged.any(), f"turning every patch by 90° left {unchanged.sum()} rows alike"
