"""Invariants every ``transfer`` variant must pass (``check_stage("transfer")``).

- Onto a target identical to the source, transfer is the identity: each result is the
  source frame (up to the free translation).
- A source frame that is a rigid motion of the source reference gives the target moved by
  the same rotation (up to translation): deformation gradients carry rigid motions exactly.
- On the small creature every source frame gives (V, 3) finite target vertices.
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.cases import TOLERANCE, creature_case, rotation, translation_free_error
from ebdt.nodes.correspondence import identity_pairs
from ebdt.nodes.geometry import bbox_diagonal
from ebdt.nodes.types import Correspondence
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant
from ebdt.runner.types import Frames


def _transfer(spec: NodeSpec, source_ref, target, source) -> Frames[np.ndarray]:
    pairs = Correspondence(identity_pairs(len(target.faces)), "identity")
    inputs = {"source_ref": source_ref, "target": target, "correspondence": pairs}
    return call(spec, {**inputs, "source": source})["out"]


@invariant("transfer")
def is_the_identity_onto_an_identical_target(spec: NodeSpec) -> None:
    """Source reference = target: every result is its source frame, up to translation."""
    case = creature_case()
    out = _transfer(spec, case.source_ref, case.source_ref, case.source)
    assert out.numbers == case.source.numbers, f"frames {out.numbers}"
    diagonal = bbox_diagonal(case.source_ref.vertices)
    for n in out.numbers:
        error = translation_free_error(out[n], case.source[n], diagonal)
        assert error < TOLERANCE, f"frame {n}: {error:.2e} of the diagonal off the source frame"


@invariant("transfer")
def carries_a_rigid_motion_exactly(spec: NodeSpec) -> None:
    """A rotated source reference gives the target rotated alike (up to translation)."""
    case = creature_case()
    R = rotation([1.0, 2.0, 0.5], 70.0)
    moved = Frames({0: case.source_ref.vertices @ R.T + [0.3, -0.2, 1.0]})
    out = _transfer(spec, case.source_ref, case.target, moved)
    error = translation_free_error(out[0], case.target.vertices @ R.T, case.diagonal)
    assert error < TOLERANCE, f"rotated source: the target is {error:.2e} off rotated alike"


@invariant("transfer")
def gives_target_vertices_for_every_frame(spec: NodeSpec) -> None:
    """(V, 3) finite target vertices for every source frame of the creature."""
    case = creature_case()
    out = _transfer(spec, case.source_ref, case.target, case.source)
    assert out.numbers == case.source.numbers, f"frames {out.numbers}"
    for n in out.numbers:
        V = np.asarray(out[n])
        assert V.shape == case.target.vertices.shape, f"frame {n}: shape {V.shape}"
        assert np.isfinite(V).all(), f"frame {n}: vertices are not finite"
