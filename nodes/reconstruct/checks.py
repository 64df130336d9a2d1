"""Invariants every ``reconstruct`` variant must pass (``check_stage("reconstruct")``).

- The gradients of a mesh's own poses (relative to the target reference, seed Eq. 1)
  give those poses back, up to translation: an integrable gradient field is integrated
  exactly.
- ``placement`` fixes the free translation: the result's centroid is the placement's.
- A separate piece rides on the reconstructed body, wherever the placement put it, and
  loose vertices (in no face) ride with their nearest face (``synthetic.pieces``).
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.cases import TOLERANCE, creature_case, translation_free_error
from ebdt.nodes.geometry import gradients
from ebdt.nodes.synthetic.pieces import piece_errors, pieced_case
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant
from ebdt.runner.types import Frames

SHIFT = np.array([0.5, -1.0, 2.0])
"""Translation of the placements (the target's units)."""


def _reconstruct(spec: NodeSpec) -> tuple[Frames[np.ndarray], Frames[np.ndarray]]:
    """The creature's true poses, their gradients reconstructed, placed shifted by SHIFT."""
    case = creature_case()
    V_ref, F = case.target.vertices, case.target.faces
    G = Frames({n: gradients(V_ref, case.truth[n], F) for n in case.truth.numbers})
    placement = Frames({n: case.truth[n] + SHIFT for n in case.truth.numbers})
    inputs = {"target": case.target, "gradients": G, "placement": placement}
    return call(spec, inputs)["out"], placement


@invariant("reconstruct")
def gives_a_mesh_back_from_its_own_gradients(spec: NodeSpec) -> None:
    """Every true pose is rebuilt from its gradients, up to translation."""
    case = creature_case()
    out, _ = _reconstruct(spec)
    assert out.numbers == case.truth.numbers, f"frames {out.numbers}"
    for n in out.numbers:
        V = np.asarray(out[n])
        assert V.shape == case.target.vertices.shape, f"frame {n}: shape {V.shape}"
        error = translation_free_error(V, case.truth[n], case.diagonal)
        assert error < TOLERANCE, f"frame {n}: {error:.2e} of the diagonal off the pose"


@invariant("reconstruct")
def puts_the_result_at_the_placement(spec: NodeSpec) -> None:
    """The result's centroid is the placement's centroid (the anchor of the translation)."""
    case = creature_case()
    out, placement = _reconstruct(spec)
    for n in out.numbers:
        offset = np.linalg.norm(np.mean(out[n], axis=0) - np.mean(placement[n], axis=0))
        assert offset / case.diagonal < TOLERANCE, f"frame {n}: centroid {offset:.2e} off"


@invariant("reconstruct")
def rides_a_separate_piece_on_the_reconstructed_body(spec: NodeSpec) -> None:
    """A pose's own gradients, placed with its piece flown off, give the pose back.

    The truth is ``synthetic.pieces``'s (the head bone's rigid motion for the piece and
    the loose vertices); the placement moves the piece by 30 % of the diagonal and puts
    the loose vertices at the origin.
    """
    case = pieced_case()
    F = case.target.faces
    G = Frames({n: gradients(case.target.vertices, T, F) for n, T in enumerate(case.truth)})
    flown = {}
    for n, T in enumerate(case.truth):
        P = T + SHIFT
        P[case.piece] += 0.3 * case.diagonal
        P[case.loose] = 0.0
        flown[n] = P
    out = call(spec, {"target": case.target, "gradients": G, "placement": Frames(flown)})["out"]
    for n in out.numbers:
        piece, loose = piece_errors(case, np.asarray(out[n]), n)
        assert piece < TOLERANCE, f"frame {n}: the piece's centroid is {piece:.2e} off"
        assert loose < TOLERANCE, f"frame {n}: a loose vertex is {loose:.2e} off"
