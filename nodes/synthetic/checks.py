"""Invariants every ``synthetic`` generator must pass (``check_stage("synthetic")``).

A generator is run at its smallest (``resolution: 1``, ``frames: 6`` where it has those
parameters), and its case must be one that the pipeline can run and score:

- source and target are meshes of one connectivity without degenerate faces or
  unreferenced vertices (deformation transfer needs both), closed and connected;
- source and truth are animations over the same frames, each frame (V, 3) finite, and
  the source does move;
- the examples are the truth at some of those frames, exactly.
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.geometry import components, face_adjacency, face_areas
from ebdt.nodes.types import Mesh
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant

SMALL = {"resolution": 1, "frames": 6}
"""Parameters that make a generator small (given to those that have them)."""


def _generate(spec: NodeSpec) -> dict:
    return call(spec, {}, {k: v for k, v in SMALL.items() if k in spec.params})


def _check_surface(mesh: Mesh, what: str) -> None:
    V, F = mesh.vertices, mesh.faces
    assert face_areas(V, F).min() > 0, f"{what} has a degenerate face"
    assert np.unique(F).size == len(V), f"{what} has vertices in no face"
    assert len(face_adjacency(F)) * 2 == 3 * len(F), f"{what} is not closed (border edges)"
    assert components(F, len(V))[0] == 1, f"{what} is not connected"


@invariant("synthetic")
def gives_meshes_of_one_connectivity(spec: NodeSpec) -> None:
    """Source and target: one faces array, closed, connected, nothing degenerate."""
    out = _generate(spec)
    source, target = out["source_ref"], out["target"]
    assert isinstance(source, Mesh) and isinstance(target, Mesh), "source_ref / target: not Mesh"
    assert np.array_equal(source.faces, target.faces), "source and target faces differ"
    _check_surface(source, "the source")
    _check_surface(target, "the target")


@invariant("synthetic")
def gives_animations_and_examples_that_agree(spec: NodeSpec) -> None:
    """Source and truth over the same frames; examples = truth at their frames; motion."""
    out = _generate(spec)
    source, truth, examples = out["source"], out["truth"], out["examples"]
    assert source.numbers == truth.numbers, f"frames {source.numbers} vs {truth.numbers}"
    counts = {"source": len(out["source_ref"].vertices), "truth": len(out["target"].vertices)}
    for what, frames in (("source", source), ("truth", truth)):
        for n in frames.numbers:
            V = np.asarray(frames[n])
            assert V.shape == (counts[what], 3), f"{what} frame {n}: shape {V.shape}"
            assert np.isfinite(V).all(), f"{what} frame {n}: not finite"
    assert examples.numbers, "no example"
    assert set(examples.numbers) <= set(truth.numbers), f"example frames {examples.numbers}"
    for k in examples.numbers:
        assert np.array_equal(examples[k], truth[k]), f"example {k} is not the truth there"
    moves = [np.abs(source[n] - out["source_ref"].vertices).max() for n in source.numbers]
    assert max(moves) > 0, "the source never moves"
