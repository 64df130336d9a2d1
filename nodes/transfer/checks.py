"""Invariants every ``transfer`` variant must pass (``check_stage("transfer")``).

- Onto a target identical to the source, transfer is the identity: each result is the
  source frame (up to the free translation).
- A source frame that is a rigid motion of the source reference gives the target moved by
  the same rotation (up to translation): deformation gradients carry rigid motions exactly.
- On the small creature every source frame gives (V, 3) finite target vertices.
- A separate piece (a sphere on the head) and loose vertices (in no face) follow the
  head's known rigid motion (``synthetic.pieces``).
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.cases import TOLERANCE, creature_case, rotation, translation_free_error
from ebdt.nodes.correspondence import identity_pairs
from ebdt.nodes.geometry import bbox_diagonal
from ebdt.nodes.synthetic.pieces import piece_errors, pieced_case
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


@invariant("transfer")
def places_a_separate_piece_and_loose_vertices_with_the_body(spec: NodeSpec) -> None:
    """A sphere on the head (its own component) and loose vertices follow the head's motion.

    The truth is the head bone's rigid motion (``synthetic.pieces``); errors after removing
    the main body's offset: the piece's centroid within 1 %, loose vertices within 2 % of
    the diagonal.
    """
    case = pieced_case()
    out = _transfer(spec, case.source_ref, case.target, Frames(dict(enumerate(case.source))))
    for n in out.numbers:
        piece, loose = piece_errors(case, np.asarray(out[n]), n)
        assert piece < 0.01, f"frame {n}: the piece's centroid is {piece:.2%} off"
        assert loose < 0.02, f"frame {n}: a loose vertex is {loose:.2%} off"
