"""Invariants every ``contacts`` variant must pass (``check_stage("contacts")``).

On the smallest creature (``cases.creature_case``), with the transferred animation as the
result:

- the output has the result's frames and vertex counts, and every frame has the result's
  shape: it differs from the result's frame by one translation per connected component
  (the stage places, it does not deform); the result here is the true animation moved by
  a translation growing with the frame, so that its key frames have the examples' shapes;
- the creature's source has no still vertex: without examples, the result comes back
  unmoved up to at most the translation that variant chooses, the same on every frame
  (no jitter).
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.cases import TOLERANCE, creature_case
from ebdt.nodes.correspondence import identity_pairs
from ebdt.nodes.geometry import components
from ebdt.nodes.types import Correspondence
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant
from ebdt.runner.types import Frames

SHIFT = np.array([0.02, -0.01, 0.03])
"""Translation per frame of the shifted true animation (the target's units)."""


def _inputs(with_examples: bool) -> dict:
    case = creature_case()
    inputs = {
        "source_ref": case.source_ref,
        "source": case.source,
        "target": case.target,
        "correspondence": Correspondence(identity_pairs(len(case.target.faces))),
        "result": case.transferred,
    }
    if with_examples:
        shifted = Frames({n: case.truth[n] + n * SHIFT for n in case.truth.numbers})
        inputs.update(
            result=shifted,
            examples=case.examples,
            weights=case.weights,
            segmentation=case.segmentation,
        )
    return inputs


def _translations(out: Frames, result: Frames) -> dict[int, np.ndarray]:
    """Per frame, the (C, 3) translation of each component from result to out; asserts
    that each component moved rigidly by a translation."""
    case = creature_case()
    count, labels = components(case.target.faces, len(case.target.vertices))
    moved = {}
    assert sorted(out) == sorted(result), f"frames {sorted(out)} for {sorted(result)}"
    for n in sorted(result):
        V, R = np.asarray(out[n]), np.asarray(result[n])
        assert V.shape == R.shape, f"frame {n}: shape {V.shape}"
        difference = V - R
        means = np.stack([difference[labels == c].mean(axis=0) for c in range(count)])
        spread = np.abs(difference - means[labels]).max() / case.diagonal
        assert spread < TOLERANCE, f"frame {n}: not a translation ({spread:.2e} of the diagonal)"
        moved[n] = means
    return moved


@invariant("contacts")
def moves_each_frame_by_translations(spec: NodeSpec) -> None:
    """With examples, weights and patches, every frame keeps its shape (a translation per
    component)."""
    inputs = _inputs(with_examples=True)
    _translations(call(spec, inputs)["out"], inputs["result"])


@invariant("contacts")
def leaves_an_animation_without_contacts_in_place(spec: NodeSpec) -> None:
    """No still source vertex, no example: one and the same translation on every frame."""
    inputs = _inputs(with_examples=False)
    moved = _translations(call(spec, inputs)["out"], inputs["result"])
    first = next(iter(moved.values()))
    for n, d in moved.items():
        jitter = np.abs(d - first).max() / creature_case().diagonal
        assert jitter < TOLERANCE, f"frame {n}: moved {jitter:.2e} of the diagonal more"
