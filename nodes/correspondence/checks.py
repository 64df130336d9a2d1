"""Invariants every ``correspondence`` variant must pass (``check_stage("correspondence")``).

- On the small creature (source and target of one connectivity but different shapes) the
  pairs are valid (K, 2) face indices, and every target face is paired (so that
  deformation transfer constrains every target vertex).
- A mesh against itself pairs every face with itself: the truth of a self-correspondence.

Variants that need markers get a marker file of the creature's own vertex pairs
(vertex i of the source is vertex i of the target: the meshes share connectivity).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ebdt.nodes.cases import creature_case, params_for
from ebdt.nodes.types import Correspondence, Mesh
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant

MARKERS = 12
"""Marker pairs written for the variants that take a marker file (evenly spaced vertices)."""


def _pairs(spec: NodeSpec, source: Mesh, target: Mesh) -> np.ndarray:
    with tempfile.TemporaryDirectory() as folder:
        markers = Path(folder) / "markers.txt"
        chosen = np.linspace(0, len(source.vertices) - 1, MARKERS).round().astype(int)
        markers.write_text("".join(f"{i} {i}\n" for i in chosen))
        params = params_for(spec, Path(folder), {"markers": markers})
        out = call(spec, {"source": source, "target": target}, params)["correspondence"]
    assert isinstance(out, Correspondence), f"output is {type(out).__name__}, not Correspondence"
    return np.asarray(out.pairs)


@invariant("correspondence")
def gives_valid_pairs_covering_the_target(spec: NodeSpec) -> None:
    """(K, 2) integer face pairs in range; every target face is in a pair."""
    case = creature_case()
    pairs = _pairs(spec, case.source_ref, case.target)
    assert pairs.ndim == 2 and pairs.shape[1] == 2 and len(pairs), f"pairs {pairs.shape}"
    assert np.issubdtype(pairs.dtype, np.integer), f"pairs are {pairs.dtype}"
    for column, mesh, side in ((0, case.source_ref, "source"), (1, case.target, "target")):
        bad = (pairs[:, column] < 0) | (pairs[:, column] >= len(mesh.faces))
        assert not bad.any(), f"{bad.sum()} pairs name a {side} face out of range"
    unpaired = len(case.target.faces) - np.unique(pairs[:, 1]).size
    assert unpaired == 0, f"{unpaired} target faces have no pair"


@invariant("correspondence")
def pairs_a_mesh_with_itself_face_by_face(spec: NodeSpec) -> None:
    """A mesh against itself: every face i is paired with face i."""
    mesh = creature_case().target
    pairs = _pairs(spec, mesh, mesh)
    own = np.zeros(len(mesh.faces), dtype=bool)
    own[pairs[pairs[:, 0] == pairs[:, 1], 0]] = True
    assert own.all(), f"{(~own).sum()} of {len(own)} faces are not paired with themselves"
