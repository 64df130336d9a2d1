"""Evaluation measures on analytic cases (nodes/evaluate/)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from ebdt.nodes.evaluate import (
    QualityReference,
    evaluate_quality,
    evaluate_truth,
    flipped_faces,
    frame_quality,
    truth_error,
)
from ebdt.nodes.geometry import bbox_diagonal
from ebdt.nodes.types import Mesh
from ebdt.runner.types import Frames

RNG = np.random.default_rng(3)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


@pytest.fixture(scope="module")
def sphere() -> Mesh:
    m = trimesh.creation.icosphere(subdivisions=2)
    return Mesh(m.vertices, m.faces, "sphere")


def grid(n: int = 6) -> Mesh:
    """A flat n×n vertex grid in the z = 0 plane, two triangles per cell, normals +z."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    V = np.column_stack([i.ravel(), j.ravel(), np.zeros(n * n)]).astype(float)
    a = (i[:-1, :-1] * n + j[:-1, :-1]).ravel()
    F = np.vstack([np.column_stack([a, a + n, a + n + 1]), np.column_stack([a, a + n + 1, a + 1])])
    return Mesh(V, F, "grid")


def test_translation_has_zero_error(sphere: Mesh) -> None:
    mean, maximum = truth_error(sphere.vertices + [3.0, -1, 2], sphere.vertices, sphere.vertices)
    assert mean == pytest.approx(0, abs=1e-15) and maximum == pytest.approx(0, abs=1e-15)


def test_one_vertex_offset_has_the_analytic_error(sphere: Mesh) -> None:
    N, delta = len(sphere.vertices), np.array([0.3, 0.0, 0.4])  # |delta| = 0.5
    result = sphere.vertices.copy()
    result[10] += delta
    diagonal = bbox_diagonal(sphere.vertices)
    # after removing the mean offset delta/N: vertex 10 is off by delta (1 - 1/N), the
    # others by delta/N
    expected_max = 0.5 * (1 - 1 / N) / diagonal
    expected_mean = (0.5 * (1 - 1 / N) + (N - 1) * 0.5 / N) / N / diagonal
    mean, maximum = truth_error(result, sphere.vertices, sphere.vertices)
    assert maximum == pytest.approx(expected_max, rel=1e-12)
    assert mean == pytest.approx(expected_mean, rel=1e-12)


def test_truth_node_reads_lazy_frames(sphere: Mesh) -> None:
    N = len(sphere.vertices)
    result = Frames(loaders={k: (lambda k=k: sphere.vertices + k) for k in range(1, 4)})
    offset = sphere.vertices.copy()
    offset[0] += [0.0, 0.0, 1.0]
    truth = Frames({1: sphere.vertices, 2: offset, 3: sphere.vertices, 9: sphere.vertices})
    metrics = evaluate_truth(result, truth, sphere)
    assert metrics["frames"] == [1, 2, 3]
    diagonal = bbox_diagonal(sphere.vertices)
    assert metrics["max"][0] == pytest.approx(0, abs=1e-15)
    assert metrics["max"][1] == pytest.approx((1 - 1 / N) / diagonal, rel=1e-12)
    assert metrics["overall_max"] == pytest.approx(metrics["max"][1])
    assert metrics["overall_mean"] == pytest.approx(np.mean(metrics["mean"]))


def test_truth_without_common_frames_is_an_error(sphere: Mesh) -> None:
    with pytest.raises(ValueError, match="no frame has both"):
        evaluate_truth(Frames({1: sphere.vertices}), Frames({2: sphere.vertices}), sphere)


def test_rigid_motion_has_perfect_quality(sphere: Mesh) -> None:
    V = sphere.vertices @ random_rotation(RNG).T + [1.0, 2.0, 3.0]
    q = frame_quality(QualityReference.of(sphere), V)
    assert q["flipped"] == 0
    assert q["edge_distortion"] == pytest.approx(0, abs=1e-12)
    assert q["angle_distortion"] == pytest.approx(0, abs=1e-10)
    assert q["smoothness"] == pytest.approx(0, abs=1e-12)


def test_uniform_scale_distorts_lengths_only(sphere: Mesh) -> None:
    q = frame_quality(QualityReference.of(sphere), 1.25 * sphere.vertices)
    assert q["edge_distortion"] == pytest.approx(0.25, rel=1e-12)
    assert q["angle_distortion"] == pytest.approx(0, abs=1e-10)
    assert q["smoothness"] == pytest.approx(0, abs=1e-12)  # Q = 1.25 I everywhere
    assert q["flipped"] == 0


def test_flipped_faces_of_a_folded_grid_match_the_signed_areas() -> None:
    mesh = grid()
    reference = QualityReference.of(mesh)
    V = mesh.vertices.copy()
    V[14] = [2.3, 0.6, 0.0]  # vertex (2, 2) dragged past its neighbour (2, 1)
    e1 = V[mesh.faces[:, 1]] - V[mesh.faces[:, 0]]
    e2 = V[mesh.faces[:, 2]] - V[mesh.faces[:, 0]]
    inverted = np.flatnonzero(np.cross(e1, e2)[:, 2] < 0)  # the independent truth
    assert len(inverted) > 0
    R = random_rotation(RNG)  # the measure does not depend on a global rotation
    np.testing.assert_array_equal(flipped_faces(reference, V @ R.T), inverted)


def test_quality_nodes_and_fidelity(sphere: Mesh) -> None:
    moved = sphere.vertices.copy()
    moved[4] += [0.0, 0.2, 0.0]
    result = Frames({1: sphere.vertices, 2: moved, 3: 2 * sphere.vertices})
    metrics = evaluate_quality(result, sphere)
    assert metrics["frames"] == [1, 2, 3]
    assert metrics["edge_distortion"][2] == pytest.approx(1.0)
    assert metrics["overall_flipped_max"] == 0
    assert "fidelity" not in metrics
    examples = Frames({2: moved + [5.0, 0, 0]})  # the example, translated
    with_examples = evaluate_quality(result, sphere, examples)
    assert with_examples["fidelity"]["frames"] == [2]
    assert with_examples["overall_fidelity_max"] == pytest.approx(0, abs=1e-15)
    assert with_examples["smoothness"] == metrics["smoothness"]
