"""Reconstruction from gradients (nodes/reconstruct/poisson.py): a mesh from its own gradients."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from ebdt.nodes.geometry import bbox_diagonal, gradients
from ebdt.nodes.reconstruct import GradientSolver
from ebdt.nodes.transfer import DeformationTransfer
from ebdt.nodes.types import Mesh
from ebdt.runner import node as registry

RNG = np.random.default_rng(5)


def relative_error(A: np.ndarray, B: np.ndarray) -> float:
    return float(np.abs(A - B).max() / bbox_diagonal(B))


def load(path: Path) -> Mesh:
    m = trimesh.load(path, process=False, maintain_order=True, force="mesh")
    return Mesh(m.vertices, m.faces, str(path))


@pytest.fixture(scope="module")
def cylinder() -> Mesh:
    m = trimesh.creation.cylinder(radius=0.5, height=3.0, sections=24)
    m = trimesh.remesh.subdivide(m.vertices, m.faces)
    return Mesh(m[0], m[1], "cylinder")


def bend(V: np.ndarray) -> np.ndarray:
    """Bend about the y axis along z, plus a bulge: a smooth non-affine pose."""
    angle = 0.4 * V[:, 2]
    x = (V[:, 0] + 2.0) * np.cos(angle) - 2.0
    z = (V[:, 0] + 2.0) * np.sin(angle)
    bulge = 1.0 + 0.2 * np.exp(-(V[:, 2] ** 2))
    return np.column_stack([x * bulge, V[:, 1] * bulge, z])


def test_a_mesh_is_reproduced_from_its_own_gradients(cylinder: Mesh) -> None:
    solver = GradientSolver(cylinder)
    example = bend(cylinder.vertices) + [1.0, -2.0, 0.5]
    G = gradients(cylinder.vertices, example, cylinder.faces)
    assert relative_error(solver.solve(G, placement=example), example) <= 1e-8
    # without placement the centroid stays at the reference centroid
    at_rest = solver.solve(G)
    np.testing.assert_allclose(at_rest.mean(axis=0), cylinder.vertices.mean(axis=0), atol=1e-12)
    shift = example.mean(axis=0) - cylinder.vertices.mean(axis=0)
    assert relative_error(at_rest + shift, example) <= 1e-8


def test_placement_sets_only_the_translation(cylinder: Mesh) -> None:
    solver = GradientSolver(cylinder)
    example = bend(cylinder.vertices)
    G = gradients(cylinder.vertices, example, cylinder.faces)
    placement = RNG.normal(size=cylinder.vertices.shape)  # any vertices: its centroid counts
    result = solver.solve(G, placement)
    expected = example - example.mean(axis=0) + placement.mean(axis=0)
    assert relative_error(result, expected) <= 1e-8


def test_node_reproduces_the_example_at_a_key_frame(cylinder: Mesh) -> None:
    spec = registry.get("reconstruct.poisson")
    state = spec.prepare({"target": cylinder}, {"solver": "auto"})
    example = bend(cylinder.vertices)
    transferred = example + 0.01 * RNG.normal(size=example.shape)  # placement only
    G = gradients(cylinder.vertices, example, cylinder.faces)
    out = spec.run_frame(state, {"gradients": G, "placement": transferred}, {}, frame=3)["out"]
    expected = example - example.mean(axis=0) + transferred.mean(axis=0)
    assert relative_error(out, expected) <= 1e-8
    with pytest.raises(ValueError, match="frame 3: expected"):
        spec.run_frame(state, {"gradients": G[:-1], "placement": transferred}, {}, frame=3)
    bad = G.copy()
    bad[9, 1, 1] = np.inf
    with pytest.raises(ValueError, match="face 9 is not finite"):
        spec.run_frame(state, {"gradients": bad, "placement": transferred}, {}, frame=3)


def test_lion_poses_from_their_own_gradients(sumner) -> None:
    folder = sumner / "lion-poses"
    lion = load(folder / "lion-reference.obj")
    solver = GradientSolver(lion)
    for k in (1, 5):
        pose = load(folder / f"lion-0{k}.obj").vertices
        G = gradients(lion.vertices, pose, lion.faces)
        assert relative_error(solver.solve(G, placement=pose), pose) <= 1e-8


def test_transfer_onto_itself_reproduces_sumners_lion_pose(sumner) -> None:
    folder = sumner / "lion-poses"
    lion = load(folder / "lion-reference.obj")
    pose = load(folder / "lion-03.obj").vertices
    result = DeformationTransfer(lion, lion).transfer(pose)
    assert relative_error(result, pose) <= 1e-8
