"""Patch rotations (seed Eq. 3) and features: known rotations, sign rule, neighbour order."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ebdt.nodes import parameterize as par
from ebdt.nodes.types import Mesh, Segmentation


def two_boxes() -> tuple[Mesh, np.ndarray]:
    """Two disjoint unit-ish boxes (12 triangles each); labels = box."""
    corners = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
        dtype=float,
    ) * [1.0, 0.6, 0.3]
    quads = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    tris = np.array([[a, b, c] for a, b, c, d in quads] + [[a, c, d] for a, b, c, d in quads])
    V = np.concatenate([corners, corners + [3.0, 0.0, 0.0]])
    F = np.concatenate([tris, tris + 8])
    return Mesh(V, F, "boxes"), np.repeat([0, 1], len(tris))


def canonical(q_xyzw: np.ndarray) -> np.ndarray:
    q = np.concatenate([q_xyzw[..., 3:], q_xyzw[..., :3]], axis=-1)
    return np.where(q[..., :1] < 0, -q, q)


def test_quaternions_match_scipy_with_sign_rule():
    rotations = Rotation.random(200, random_state=1)
    extra = Rotation.from_rotvec([[0, 0, np.pi], [np.pi - 1e-9, 0, 0], [0, 1e-12, 0], [0, 0, 0]])
    both = Rotation.concatenate([rotations, extra])
    q = par.quaternions(both.as_matrix())
    assert (q[:, 0] >= 0).all()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    expected = canonical(both.as_quat())
    # at exactly π the sign of the vector part is arbitrary (q0 = 0): compare up to sign
    close = np.minimum(np.abs(q - expected).max(axis=1), np.abs(q + expected).max(axis=1))
    assert close.max() < 1e-9
    np.testing.assert_allclose(q[:200], expected[:200], atol=1e-9)


def test_kabsch_recovers_known_rotations_per_patch():
    mesh, labels = two_boxes()
    R0 = Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix()
    R1 = Rotation.from_rotvec([-2.5, 0.4, 0.1]).as_matrix()  # > 90°: sign rule matters
    V = mesh.vertices.copy()
    V[:8] = V[:8] @ R0.T + [0.5, -1.0, 2.0]
    V[8:] = V[8:] @ R1.T + [-3.0, 0.2, 0.0]
    membership = par.patch_membership(labels, mesh.faces, len(V))
    R = par.patch_rotations_of(membership, mesh.vertices, V)
    np.testing.assert_allclose(R, np.stack([R0, R1]), atol=1e-10)


def test_features_have_own_then_neighbour_quaternions_zero_padded():
    mesh, labels = two_boxes()
    segmentation = Segmentation(labels, nx.Graph([(0, 1, {"length": 1.0})]))
    R1 = Rotation.from_rotvec([0.0, 0.0, 2.0])
    V = mesh.vertices.copy()
    V[8:] = V[8:] @ R1.as_matrix().T
    state = par.prepare_patch_rotations(mesh, segmentation)
    features = par.patch_rotations(state, V, frame=0)
    assert features.shape == (2, 15)
    q1 = canonical(R1.as_quat())[1:]
    np.testing.assert_allclose(features[0], np.r_[0, 0, 0, q1, np.zeros(9)], atol=1e-12)
    np.testing.assert_allclose(features[1], np.r_[q1, 0, 0, 0, np.zeros(9)], atol=1e-12)


def test_neighbour_order_longest_boundary_then_index():
    graph = nx.Graph()
    graph.add_nodes_from(range(7))
    for neighbour, length in [(1, 0.5), (2, 2.0), (3, 0.5), (4, 1.0), (5, 0.1), (6, 0.5)]:
        graph.add_edge(0, neighbour, length=length)
    segmentation = Segmentation(np.arange(7), graph)
    order = par.neighbour_order(segmentation)
    assert order[0].tolist() == [2, 4, 1, 3]  # 2.0, 1.0, then the 0.5 ties by index
    assert order[5].tolist() == [0, -1, -1, -1]


def test_label_count_mismatch_is_an_error():
    mesh, labels = two_boxes()
    with pytest.raises(ValueError, match="labels"):
        par.prepare_patch_rotations(mesh, Segmentation(labels[:-1], nx.Graph()))


# --------------------------------------------------------------------------- relative rotations


def _posed_boxes(G: Rotation, R0: Rotation, R1: Rotation) -> tuple[Mesh, Segmentation, np.ndarray]:
    """The two boxes, box 0 turned by G·R0 and box 1 by G·R1 (plus translations)."""
    mesh, labels = two_boxes()
    segmentation = Segmentation(labels, nx.Graph([(0, 1, {"length": 1.0})]))
    V = mesh.vertices.copy()
    V[:8] = V[:8] @ (G * R0).as_matrix().T + [0.3, 1.0, -2.0]
    V[8:] = V[8:] @ (G * R1).as_matrix().T + [-1.0, 0.5, 4.0]
    return mesh, segmentation, V


def test_relative_features_give_the_known_joint_quaternions() -> None:
    G = Rotation.from_rotvec([0.7, -1.9, 0.4])  # the whole frame's orientation
    R0 = Rotation.from_rotvec([0.2, 0.5, -0.1])
    joint = Rotation.from_rotvec([0.0, 2.2, 0.3])  # box 1 relative to box 0: R0ᵀ R1 = joint
    mesh, segmentation, V = _posed_boxes(G, R0, R0 * joint)
    state = par.prepare_patch_rotations(mesh, segmentation)
    F = par.relative_rotations(state, V, frame=0, absolute=0.0)
    assert F.shape == (2, 15)
    q = canonical(joint.as_quat())[1:]  # vec q(R0ᵀ R1), independent of G
    q_inverse = canonical(joint.inv().as_quat())[1:]  # box 1 sees box 0 turned back
    np.testing.assert_allclose(F[0], np.r_[0, 0, 0, q, np.zeros(9)], atol=1e-10)
    np.testing.assert_allclose(F[1], np.r_[0, 0, 0, q_inverse, np.zeros(9)], atol=1e-10)
    weighted = par.relative_rotations(state, V, frame=0, absolute=0.5)
    own = 0.5 * canonical(np.stack([(G * R0).as_quat(), (G * R0 * joint).as_quat()]))[:, 1:]
    np.testing.assert_allclose(weighted[:, :3], own, atol=1e-10)
    np.testing.assert_allclose(weighted[:, 3:], F[:, 3:], atol=1e-12)


@pytest.mark.parametrize("rotvec", [[0.0, 0.0, 1.5], [2.9, 0.3, -0.2], [-0.4, 1.1, 0.8]])
def test_a_globally_turned_frame_has_the_rest_pose_s_relative_features(rotvec) -> None:
    """One rotation for every patch: the joint features of the rest pose (all zero)."""
    from ebdt.nodes.cases import creature_case

    case = creature_case()
    state = par.prepare_patch_rotations(case.target, case.segmentation)
    G = Rotation.from_rotvec(rotvec).as_matrix()
    rest = case.target.vertices
    turned = rest @ G.T + [1.0, -2.0, 0.5]
    at_rest = par.relative_rotations(state, rest, frame=0, absolute=0.0)
    np.testing.assert_allclose(at_rest, 0.0, atol=1e-12)
    np.testing.assert_allclose(
        par.relative_rotations(state, turned, frame=1, absolute=0.0), at_rest, atol=1e-9
    )
    # a posed frame turned as a whole: the same joint features as the posed frame
    pose = case.transferred[case.keys[-1]]
    posed = par.relative_rotations(state, pose, frame=2)
    moved = par.relative_rotations(state, pose @ G.T, frame=3)
    np.testing.assert_allclose(moved[:, 3:], posed[:, 3:], atol=1e-9)
    assert np.abs(posed[:, 3:]).max() > 0.1  # the pose does bend joints
    # the paper's absolute features do change
    assert not np.allclose(
        par.patch_rotations(state, pose @ G.T, frame=4), par.patch_rotations(state, pose, frame=5)
    )


def test_relative_features_refuse_a_negative_weight() -> None:
    mesh, labels = two_boxes()
    state = par.prepare_patch_rotations(mesh, Segmentation(labels, nx.Graph([(0, 1, {})])))
    with pytest.raises(ValueError, match="absolute must be >= 0"):
        par.relative_rotations(state, mesh.vertices, frame=0, absolute=-1.0)
