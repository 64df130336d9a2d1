"""Invariants every ``reconstruct`` variant must pass (``check_stage("reconstruct")``).

- The gradients of a mesh's own poses (relative to the target reference, seed Eq. 1)
  give those poses back, up to translation: an integrable gradient field is integrated
  exactly.
- ``placement`` fixes the free translation: the result's centroid is the placement's.
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.cases import TOLERANCE, creature_case, translation_free_error
from ebdt.nodes.geometry import gradients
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
