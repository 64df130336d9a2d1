"""Invariants every ``blend`` variant must pass (``ebdt.runner.stages.check_stage("blend")``).

On the small creature (``ebdt.nodes.cases``), with weights written down by hand so that
the truths do not depend on ``weights.rbf``:

- at a key frame (weights e_j) the refined gradients are the example's own gradients
  relative to the target reference (seed Eq. 1), and their reconstruction is the example;
- with no weight on any key frame (the remainder "no correction" is 1) they are the
  transferred frame's gradients: the blend leaves plain transfer alone;
- every frame of the weights gets (F, 3, 3) finite gradients.
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.cases import TOLERANCE, creature_case, translation_free_error
from ebdt.nodes.geometry import gradients
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant
from ebdt.runner.types import Frames


def _hand_weights() -> tuple[Frames[np.ndarray], int]:
    """Per frame (P, K): e_j at key frame j, 0 at one other frame, 1/(K+1) elsewhere."""
    case = creature_case()
    P, K = case.segmentation.count, len(case.keys)
    others = [n for n in case.transferred.numbers if n not in case.keys]
    weights = {}
    for n in case.transferred.numbers:
        w = np.full((P, K), 1.0 / (K + 1))
        if n in case.keys:
            w = np.zeros((P, K))
            w[:, case.keys.index(n)] = 1.0
        elif n == others[0]:
            w = np.zeros((P, K))
        weights[n] = w
    return Frames(weights), others[0]


def _blend(spec: NodeSpec) -> tuple[Frames[np.ndarray], int]:
    case = creature_case()
    weights, unweighted = _hand_weights()
    inputs = {
        "target": case.target,
        "transferred": case.transferred,
        "examples": case.examples,
        "segmentation": case.segmentation,
        "weights": weights,
    }
    return call(spec, inputs)["out"], unweighted


@invariant("blend")
def gives_gradients_for_every_weighted_frame(spec: NodeSpec) -> None:
    """(F, 3, 3) finite gradients for every frame of the weights, and only those."""
    case = creature_case()
    out, _ = _blend(spec)
    assert out.numbers == case.transferred.numbers, f"frames {out.numbers}"
    for n in out.numbers:
        G = np.asarray(out[n])
        assert G.shape == (len(case.target.faces), 3, 3), f"frame {n}: shape {G.shape}"
        assert np.isfinite(G).all(), f"frame {n}: gradients are not finite"


@invariant("blend")
def reproduces_the_examples_at_key_frames(spec: NodeSpec) -> None:
    """Weights e_j at key frame j give the example's gradients, which rebuild the example."""
    from ebdt.nodes.reconstruct import GradientSolver

    case = creature_case()
    out, _ = _blend(spec)
    solver = GradientSolver(case.target)
    for k in case.keys:
        truth = gradients(case.target.vertices, case.examples[k], case.target.faces)
        error = np.abs(np.asarray(out[k]) - truth).max() / np.abs(truth).max()
        assert error < TOLERANCE, f"key frame {k}: gradients off the example's by {error:.2e}"
        V = solver.solve(out[k], case.transferred[k])
        off = translation_free_error(V, case.examples[k], case.diagonal)
        assert off < TOLERANCE, f"key frame {k}: reconstruction {off:.2e} off the example"


@invariant("blend")
def leaves_plain_transfer_alone_without_weights(spec: NodeSpec) -> None:
    """All weights 0 (only "no correction") give the transferred frame's own gradients."""
    case = creature_case()
    out, unweighted = _blend(spec)
    V = case.transferred[unweighted]
    truth = gradients(case.target.vertices, V, case.target.faces)
    error = np.abs(np.asarray(out[unweighted]) - truth).max() / np.abs(truth).max()
    assert error < TOLERANCE, f"frame {unweighted} (no weight): {error:.2e} off plain transfer"
