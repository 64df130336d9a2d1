"""Invariants every ``segmentation`` variant must pass (``check_stage("segmentation")``).

On the small creature's transferred poses:

- every face of the target has a patch, the patches are numbered 0..P-1 and each has a
  face;
- the adjacency graph has exactly the patch pairs that share an edge of the mesh (read
  off the faces independently), each with a positive shared boundary length.

Variants that read labels from a file get the creature's true parts.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ebdt.nodes.cases import creature_case, params_for
from ebdt.nodes.geometry import face_adjacency
from ebdt.nodes.types import Segmentation
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant


def _segment(spec: NodeSpec) -> Segmentation:
    case = creature_case()
    with tempfile.TemporaryDirectory() as folder:
        labels = Path(folder) / "labels.txt"
        np.savetxt(labels, case.labels, fmt="%d")
        params = params_for(spec, Path(folder), {"InputFile": labels})
        inputs = {"target": case.target, "transferred": case.transferred}
        out = call(spec, inputs, params)["out"]
    assert isinstance(out, Segmentation), f"output is {type(out).__name__}, not Segmentation"
    return out


@invariant("segmentation")
def labels_every_face(spec: NodeSpec) -> None:
    """(F,) integer labels 0..P-1, every patch with at least one face."""
    faces = len(creature_case().target.faces)
    labels = np.asarray(_segment(spec).labels)
    assert labels.shape == (faces,), f"labels {labels.shape}, expected ({faces},)"
    assert np.issubdtype(labels.dtype, np.integer), f"labels are {labels.dtype}"
    used = np.unique(labels)
    assert np.array_equal(used, np.arange(len(used))), f"patches are not 0..P-1: {used[:10]}"


@invariant("segmentation")
def gives_the_patch_adjacency_of_the_mesh(spec: NodeSpec) -> None:
    """Graph nodes 0..P-1; an edge exactly where two patches share a mesh edge, length > 0."""
    case = creature_case()
    out = _segment(spec)
    labels = np.asarray(out.labels)
    pairs = labels[face_adjacency(case.target.faces)]
    crossing = pairs[pairs[:, 0] != pairs[:, 1]]
    expected = {(int(min(a, b)), int(max(a, b))) for a, b in crossing}
    graph = out.adjacency
    assert set(graph.nodes) == set(range(int(labels.max()) + 1)), "graph nodes are not 0..P-1"
    found = {(min(a, b), max(a, b)) for a, b in graph.edges}
    assert found == expected, (
        f"edges: {len(found - expected)} extra, {len(expected - found)} missing"
    )
    short = [e for e in graph.edges if not graph.edges[e].get("length", 0.0) > 0]
    assert not short, f"edges without a positive boundary length: {short[:5]}"
