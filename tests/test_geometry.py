"""Geometry core against analytic values (nodes/geometry.py)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from ebdt.nodes.geometry import (
    DegenerateFaceError,
    bbox_diagonal,
    best_rotation,
    columns,
    components,
    corner_angles,
    edge_lengths,
    face_adjacency,
    face_areas,
    face_normals,
    frames,
    gradients,
    inverse3,
    polar,
    polar_svd,
    product3,
    require_vertices,
    shared_edge_lengths,
    vertex_faces,
)
from ebdt.nodes.types import MeshError

RNG = np.random.default_rng(7)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random proper rotation (QR of a Gaussian matrix, sign-fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def sphere() -> tuple[np.ndarray, np.ndarray]:
    m = trimesh.creation.icosphere(subdivisions=2)
    return np.array(m.vertices), np.array(m.faces)


SQUARE_V = np.array([[0.0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]])
SQUARE_F = np.array([[0, 1, 2], [0, 2, 3]])


def test_frames_of_a_known_triangle() -> None:
    V = np.array([[1.0, 1, 1], [3, 1, 1], [1, 3, 1]])
    O = frames(V, np.array([[0, 1, 2]]))[0]
    # n = (2,0,0) x (0,2,0) = (0,0,4), |n| = 4, v4 - v1 = n / 2
    np.testing.assert_allclose(O, [[2, 0, 0], [0, 2, 0], [0, 0, 2]])


def test_gradients_of_a_similarity_are_the_similarity() -> None:
    V, F = sphere()
    R, s, t = random_rotation(RNG), 1.7, np.array([0.3, -2.0, 5.0])
    Q = gradients(V, s * V @ R.T + t, F)
    np.testing.assert_allclose(Q, np.broadcast_to(s * R, Q.shape), atol=1e-12)


def test_gradients_map_each_triangle_edge_like_a_general_affine_map() -> None:
    V, F = sphere()
    A = RNG.normal(size=(3, 3)) + 2 * np.eye(3)
    Q = gradients(V, V @ A.T, F)
    for k in (1, 2):  # the in-plane part of Q is A: edges map exactly
        e = V[F[:, k]] - V[F[:, 0]]
        np.testing.assert_allclose(np.einsum("fij,fj->fi", Q, e), e @ A.T, atol=1e-12)


def test_gradients_name_the_degenerate_face() -> None:
    V = np.vstack([SQUARE_V, [[1.0, 0, 0]]])
    F = np.vstack([SQUARE_F, [[0, 4, 1]]])  # collinear: face 2
    with pytest.raises(DegenerateFaceError, match="face 2"):
        gradients(V, V, F)


@pytest.mark.parametrize("count", [20, 2000])  # the SVD alone; the Newton iteration
def test_polar_recovers_a_known_rotation_and_stretch(count: int) -> None:
    R0 = np.stack([random_rotation(RNG) for _ in range(count)])
    B = RNG.normal(size=(count, 3, 3))
    S0 = B @ B.transpose(0, 2, 1) + 0.1 * np.eye(3)  # symmetric positive definite
    R, S = polar(R0 @ S0)
    np.testing.assert_allclose(R, R0, atol=1e-10)
    np.testing.assert_allclose(S, S0, atol=1e-10)


@pytest.mark.parametrize("count", [50, 2000])  # the SVD alone; the Newton iteration
def test_polar_of_a_reflection_keeps_det_r_positive(count: int) -> None:
    M = RNG.normal(size=(count, 3, 3))
    M[:, 0] *= np.sign(np.linalg.det(M))[:, None] * -1  # every det M < 0
    R, S = polar(M)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(
        R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), M.shape), atol=1e-12
    )
    np.testing.assert_allclose(S, S.transpose(0, 2, 1), atol=1e-14)
    np.testing.assert_allclose(R @ S, M, atol=1e-12)


def test_face_adjacency_and_shared_edge_lengths() -> None:
    np.testing.assert_array_equal(face_adjacency(SQUARE_F), [[0, 1]])
    np.testing.assert_allclose(
        shared_edge_lengths(SQUARE_V, SQUARE_F, face_adjacency(SQUARE_F)), [np.sqrt(8)]
    )
    V, F = sphere()
    adjacency = face_adjacency(F)
    assert len(adjacency) == 3 * len(F) // 2  # closed manifold: every edge has two faces
    np.testing.assert_array_equal(np.bincount(adjacency.ravel()), 3)


def test_normals_areas_angles_lengths_diagonal() -> None:
    np.testing.assert_allclose(face_normals(SQUARE_V, SQUARE_F), [[0, 0, 1], [0, 0, 1]])
    np.testing.assert_allclose(face_areas(SQUARE_V, SQUARE_F), [2.0, 2.0])
    np.testing.assert_allclose(
        np.degrees(corner_angles(SQUARE_V, SQUARE_F)), [[45, 90, 45], [45, 45, 90]]
    )
    np.testing.assert_allclose(edge_lengths(SQUARE_V, SQUARE_F)[0], [2, 2, np.sqrt(8)])
    assert bbox_diagonal(SQUARE_V) == pytest.approx(np.sqrt(8))
    equilateral = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0]])
    np.testing.assert_allclose(np.degrees(corner_angles(equilateral, np.array([[0, 1, 2]]))), 60)


def test_best_rotation_recovers_a_rigid_motion() -> None:
    V, _ = sphere()
    R = random_rotation(RNG)
    np.testing.assert_allclose(best_rotation(V, V @ R.T + [1, 2, 3]), R, atol=1e-12)


def test_components_and_vertex_faces() -> None:
    F = np.vstack([SQUARE_F, SQUARE_F + 4])
    count, labels = components(F, 9)  # vertex 8 is isolated
    assert count == 3
    np.testing.assert_array_equal(labels[:4], labels[0])
    assert labels[4] != labels[0] and labels[8] not in (labels[0], labels[4])
    incidence = vertex_faces(SQUARE_F, 4).toarray()
    np.testing.assert_array_equal(incidence, [[1, 1], [1, 0], [1, 1], [0, 1]])


def test_require_vertices_names_where() -> None:
    with pytest.raises(MeshError, match="source frame 4: expected"):
        require_vertices(np.zeros((3, 3)), 4, "source frame 4")
    bad = np.zeros((4, 3))
    bad[2, 1] = np.nan
    with pytest.raises(MeshError, match="vertex 2 is not finite"):
        require_vertices(bad, 4, "frame 1")


def test_batched_3x3_algebra_matches_numpy() -> None:
    A, B = RNG.normal(size=(2, 50, 3, 3))
    out = np.empty((50, 3, 3))
    product3(columns(A), columns(B), out=columns(out))
    np.testing.assert_allclose(out, A @ B, rtol=0, atol=1e-14)
    np.testing.assert_allclose(inverse3(A), np.linalg.inv(A), rtol=1e-10, atol=1e-12)


def test_polar_newton_agrees_with_the_svd_and_leaves_hard_cases_to_it() -> None:
    """Large batches take the Newton iteration: the same factors as the SVD, det R = +1
    also for reflections, singular, zero, tiny and huge matrices."""
    count = 2000
    R0 = np.stack(
        [best_rotation(RNG.normal(size=(4, 3)), RNG.normal(size=(4, 3))) for _ in range(8)]
    )
    A = RNG.normal(size=(count, 3, 3))
    M = R0[np.arange(count) % 8] @ (np.eye(3) + 0.2 * (A + A.transpose(0, 2, 1)))
    M[:5] *= -1.0  # reflections
    M[5:10, :, 2] = M[5:10, :, 1]  # singular
    M[10:15] = 0.0
    M[15:20] *= 1e-200
    M[20:25] *= 1e200
    R, S = polar(M)
    R_svd, S_svd = polar_svd(M)
    np.testing.assert_allclose(R, R_svd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(S[:15], S_svd[:15], rtol=0, atol=1e-12)
    np.testing.assert_allclose(S[25:], S_svd[25:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(R[25:] @ S[25:], M[25:], rtol=0, atol=1e-12)
