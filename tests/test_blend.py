"""Blending (seed §5.2, Eq. 6–8): rotation log/exp, blend laws, key-frame exactness, sides."""

from __future__ import annotations

import dataclasses
import functools

import networkx as nx
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ebdt.nodes import blend
from ebdt.nodes.blend.corrections import face_weights, patch_coefficients
from ebdt.nodes.geometry import face_adjacency, gradients, polar
from ebdt.nodes.types import Mesh, Segmentation
from ebdt.runner.types import Frames


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def limb(subdivisions: int = 2) -> Mesh:
    """A closed box 2 × 0.4 × 0.4 along x, each side split in 2^s × 2^s squares."""
    import trimesh

    box = trimesh.creation.box(extents=[2.0, 0.4, 0.4])
    for _ in range(subdivisions):
        box = box.subdivide()
    return Mesh(box.vertices, box.faces, "limb")


def one_patch(mesh: Mesh) -> Segmentation:
    graph = nx.Graph()
    graph.add_node(0)
    return Segmentation(np.zeros(len(mesh.faces), dtype=int), graph)


# -- rotations -------------------------------------------------------------------------


def test_log_matches_scipy_and_exp_inverts_it():
    rotations = Rotation.random(300, random_state=2)
    small = Rotation.from_rotvec(np.random.default_rng(0).normal(size=(20, 3)) * 1e-9)
    R = Rotation.concatenate([rotations, small]).as_matrix()
    omega = blend.rotation_log(R)
    np.testing.assert_allclose(omega, Rotation.from_matrix(R).as_rotvec(), atol=1e-9)
    np.testing.assert_allclose(blend.rotation_exp(omega), R, atol=1e-12)


def test_log_exp_near_pi():
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    for angle in (np.pi, np.pi - 1e-7, np.pi - 1e-3):
        R = Rotation.from_rotvec(angle * axis).as_matrix()
        omega = blend.rotation_log(R)
        assert np.linalg.norm(omega) == pytest.approx(angle, abs=1e-9)
        np.testing.assert_allclose(blend.rotation_exp(omega), R, atol=1e-10)


def test_exp_matches_scipy():
    omega = np.random.default_rng(4).normal(size=(100, 3)) * 2
    np.testing.assert_allclose(
        blend.rotation_exp(omega), Rotation.from_rotvec(omega).as_matrix(), atol=1e-12
    )


# -- blend laws ------------------------------------------------------------------------


def decomposed(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    R, S = polar(M)
    return blend.rotation_log(R), S


def test_half_weights_of_two_rotations_about_one_axis_give_the_half_angle():
    theta = 1.9
    M = np.stack([np.eye(3), rotation_z(theta)])[:, None]  # (K=2, F=1, 3, 3)
    out = blend.blend_polar_exp(*decomposed(M), np.array([[0.5, 0.5]]))
    np.testing.assert_allclose(out[0], rotation_z(theta / 2), atol=1e-12)


def test_linear_shrinks_where_polar_exp_keeps_the_determinant():
    M = np.stack([rotation_z(np.pi / 4), rotation_z(-np.pi / 4)])[:, None]  # 90° apart
    w = np.array([[0.5, 0.5]])
    linear = blend.blend_linear(M, w)[0]
    polar_exp = blend.blend_polar_exp(*decomposed(M), w)[0]
    assert np.linalg.det(linear) == pytest.approx(0.5)  # cos²45°: a shrunk limb
    assert np.linalg.det(polar_exp) == pytest.approx(1.0)
    np.testing.assert_allclose(polar_exp, np.eye(3), atol=1e-12)


def test_zero_weights_mean_no_correction():
    M = np.stack([rotation_z(0.7) * 1.3])[:, None]
    w = np.zeros((1, 1))
    np.testing.assert_allclose(blend.blend_linear(M, w)[0], np.eye(3))
    np.testing.assert_allclose(blend.blend_polar_exp(*decomposed(M), w)[0], np.eye(3))


# -- the nodes -------------------------------------------------------------------------


def key_setup(mesh: Mesh, seed: int = 0):
    """Two key frames: non-rigid transferred key models and examples differing from them."""
    rng = np.random.default_rng(seed)
    V = mesh.vertices
    keys, examples = {}, {}
    for k, angle in ((3, 0.4), (8, -1.2)):
        T = V @ rotation_z(angle).T + rng.normal(scale=0.01, size=V.shape)
        keys[k] = T
        examples[k] = T * [1.0, 1.2, 0.9] + rng.normal(scale=0.01, size=V.shape)
    return Frames(keys), Frames(examples)


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize(
    "prepare,run",
    [(blend.prepare_polar_exp, blend.polar_exp), (blend.prepare_linear, blend.linear)],
)
def test_key_frame_reproduces_the_examples_gradients(side, prepare, run):
    mesh = limb()
    keys, examples = key_setup(mesh)
    state = prepare(mesh, keys, examples, one_patch(mesh), side=side)
    for j, k in enumerate(keys.numbers):
        w = np.zeros((1, 2))
        w[0, j] = 1.0
        G = run(state, w, frame=k)  # the key frame is read from the transferred frames
        np.testing.assert_allclose(G, gradients(mesh.vertices, examples[k], mesh.faces), atol=1e-9)


def test_right_side_rides_with_the_limb_left_side_does_not():
    # key: limb at rest; example: the limb with its own shape (thicker along y).
    # Frame i: the limb turned 90° away from its key orientation, weights e_1. Truth: the
    # example's shape turned with the limb.
    mesh = limb()
    S = np.diag([1.0, 1.4, 0.8])
    R = rotation_z(np.pi / 2)
    examples = Frames({0: mesh.vertices @ S.T})
    turned = mesh.vertices @ R.T
    transferred = Frames({0: mesh.vertices, 5: turned})  # key frame 0, frame 5 to blend
    truth = gradients(mesh.vertices, examples[0] @ R.T, mesh.faces)
    w = np.ones((1, 1))
    errors = {}
    for side in ("left", "right"):
        state = blend.prepare_polar_exp(mesh, transferred, examples, one_patch(mesh), side=side)
        errors[side] = np.abs(blend.polar_exp(state, w, frame=5) - truth).max()
    assert errors["right"] < 1e-12
    assert errors["left"] > 0.3  # S R: the thickening stays along world y


def test_displacement_blends_vertex_offsets():
    mesh = limb()
    keys, examples = key_setup(mesh)
    transferred = Frames({**{k: keys[k] for k in keys}, 1: mesh.vertices})
    state = blend.prepare_displacement(mesh, transferred, examples, one_patch(mesh))
    np.testing.assert_allclose(
        blend.displaced(state, keys[3], np.array([[1.0, 0.0]]), 3), examples[3], atol=1e-12
    )
    T = mesh.vertices
    half = blend.displaced(state, T, np.array([[0.5, 0.25]]), 1)
    expected = T + 0.5 * (examples[3] - keys[3]) + 0.25 * (examples[8] - keys[8])
    np.testing.assert_allclose(half, expected, atol=1e-12)
    # the node gives the displaced frame's gradients, which integrate back to it
    from ebdt.nodes.reconstruct import GradientSolver

    G = blend.displacement(state, np.array([[0.5, 0.25]]), frame=1)
    np.testing.assert_allclose(G, gradients(T, expected, mesh.faces), atol=1e-12)
    np.testing.assert_allclose(GradientSolver(mesh).solve(G, expected), expected, atol=1e-9)


def test_errors_name_the_problem():
    mesh = limb()
    keys, examples = key_setup(mesh)
    with pytest.raises(blend.BlendError, match="side"):
        blend.prepare_polar_exp(mesh, keys, examples, one_patch(mesh), side="up")
    with pytest.raises(blend.BlendError, match="frame 8"):
        blend.prepare_linear(mesh, Frames({3: keys[3]}), examples, one_patch(mesh))
    state = blend.prepare_polar_exp(mesh, keys, examples, one_patch(mesh))
    with pytest.raises(blend.BlendError, match="weights of frame 3"):
        blend.polar_exp(state, np.ones((2, 2)), frame=3)
    offsets = blend.prepare_displacement(mesh, keys, examples, one_patch(mesh))
    with pytest.raises(blend.BlendError, match=r"weights of frame 3: expected \(1, 2\)"):
        blend.displacement(offsets, np.ones((2, 2)), frame=3)
    with pytest.raises(blend.BlendError, match="frame 4 has weights but no transferred frame"):
        blend.polar_exp(state, np.ones((1, 2)), frame=4)


@pytest.mark.parametrize("side", ["left", "right"])
def test_key_frame_reconstructs_the_example(side):
    from ebdt.nodes.reconstruct import GradientSolver

    mesh = limb()
    keys, examples = key_setup(mesh, seed=1)
    state = blend.prepare_polar_exp(mesh, keys, examples, one_patch(mesh), side=side)
    solver = GradientSolver(mesh)
    G = blend.polar_exp(state, np.array([[0.0, 1.0]]), frame=8)
    V = solver.solve(G, examples[8])  # centroid placed at the example's
    np.testing.assert_allclose(V, examples[8], atol=1e-8)


def test_creature_example_based_beats_plain_transfer_and_displacement():
    # Ground truth: the synthetic creature's target animation. Goal of the method:
    # polar_exp (right side) error ≤ 0.6 × plain deformation transfer's, and below the
    # displacement baseline's, on the frames without an example.
    from ebdt.nodes import parameterize, segmentation, weights
    from ebdt.nodes.evaluate import truth_error
    from ebdt.nodes.reconstruct import GradientSolver
    from ebdt.nodes.synthetic import creature
    from ebdt.nodes.transfer import DeformationTransfer

    c = creature(seed=1, frames=12)
    transfer = DeformationTransfer(c.source_ref, c.target)
    T = Frames({k: transfer.transfer(c.source[k]) for k in c.source.numbers})
    patches = segmentation.deformation_distance(c.target, T)
    features_state = parameterize.prepare_patch_rotations(c.target, patches)
    features = Frames(
        {k: parameterize.patch_rotations(features_state, T[k], frame=k) for k in T.numbers}
    )
    W = weights.rbf(features, c.examples)
    polar_state = blend.prepare_polar_exp(c.target, T, c.examples, patches, side="right")
    shift_state = blend.prepare_displacement(c.target, T, c.examples, patches)
    solver = GradientSolver(c.target)
    others = [k for k in T.numbers if k not in c.examples]
    reference = c.target.vertices

    def error(result, k):
        return truth_error(result, c.truth[k], reference)[0]

    dt = np.mean([error(T[k], k) for k in others])
    ebdt = np.mean(
        [error(solver.solve(blend.polar_exp(polar_state, W[k], frame=k), T[k]), k) for k in others]
    )
    pyun = np.mean(
        [
            error(solver.solve(blend.displacement(shift_state, W[k], frame=k), T[k]), k)
            for k in others
        ]
    )
    assert ebdt <= 0.6 * dt
    assert ebdt < pyun


# -- smooth per-face weights (``smooth``: blended across patch boundaries) --------------


def two_patches(mesh: Mesh) -> Segmentation:
    """The limb split at x = 0: patch 0 for x < 0, patch 1 for x > 0."""
    centroids = mesh.vertices[mesh.faces].mean(axis=1)
    graph = nx.Graph()
    graph.add_edge(0, 1)
    return Segmentation((centroids[:, 0] > 0).astype(int), graph)


def test_smooth_coefficients_keep_each_patch_deep_inside_and_share_the_boundary():
    mesh = limb(4)  # squares 0.125 long along x
    patches = two_patches(mesh)
    labels = patches.labels
    width = 0.2  # r = 0.2 × diagonal ≈ 0.42 (vertex units)
    radius = width * np.linalg.norm(np.ptp(mesh.vertices, axis=0))
    C = patch_coefficients(mesh.vertices, mesh.faces, labels, width).toarray()
    assert C.shape == (len(mesh.faces), 2) and (C >= 0).all()
    np.testing.assert_allclose(C.sum(axis=1), 1.0, atol=1e-15)
    # farther than r (along x, a lower bound of the path) from the other patch: its own only
    x = mesh.vertices[mesh.faces].mean(axis=1)[:, 0]
    deep = np.abs(x) > radius
    assert deep.sum() > len(x) / 3
    np.testing.assert_array_equal(C[deep], np.eye(2)[labels[deep]])
    W = np.array([[0.7, 0.1], [0.0, 0.4]])  # per-patch weights (P = 2, K = 2)
    w = face_weights(W, labels, patch_coefficients(mesh.vertices, mesh.faces, labels, width))
    np.testing.assert_array_equal(w[deep], W[labels[deep]])  # the per-patch weights, exactly
    # at the boundary the two patches weigh about equally, and nothing jumps from face to face
    edge = np.abs(x) < 0.1
    assert np.allclose(C[edge, 0], 0.5, atol=0.1)
    adjacency = face_adjacency(mesh.faces)
    jump = np.abs(w[adjacency[:, 0]] - w[adjacency[:, 1]]).max()
    assert jump < 0.25 * np.abs(W[0] - W[1]).max()
    # smooth 0: every face its patch's weights (today's blend)
    np.testing.assert_array_equal(
        patch_coefficients(mesh.vertices, mesh.faces, labels, 0.0).toarray(),
        np.eye(2)[labels],
    )
    np.testing.assert_array_equal(face_weights(W, labels), W[labels])


@pytest.mark.parametrize(
    "prepare,run",
    [(blend.prepare_polar_exp, blend.polar_exp), (blend.prepare_linear, blend.linear)],
)
@pytest.mark.parametrize("side", ["left", "right"])
def test_smooth_weights_are_cardinal_at_the_key_frames(prepare, run, side):
    mesh = limb()
    keys, examples = key_setup(mesh)
    state = prepare(mesh, keys, examples, two_patches(mesh), side=side, smooth=0.2)
    assert state.coefficients is not None
    for j, k in enumerate(keys.numbers):
        w = np.zeros((2, 2))
        w[:, j] = 1.0  # e_j on every patch
        e_j = np.eye(2)[[j] * len(mesh.faces)]
        np.testing.assert_allclose(state.weights(w, k), e_j, rtol=0, atol=1e-15)
        G = run(state, w, frame=k)
        np.testing.assert_allclose(G, gradients(mesh.vertices, examples[k], mesh.faces), atol=1e-9)


def test_smooth_displacement_reproduces_the_examples():
    mesh = limb()
    keys, examples = key_setup(mesh)
    state = blend.prepare_displacement(mesh, keys, examples, two_patches(mesh), smooth=0.2)
    for j, k in enumerate(keys.numbers):
        w = np.zeros((2, 2))
        w[:, j] = 1.0
        np.testing.assert_allclose(blend.displaced(state, keys[k], w, k), examples[k], atol=1e-12)


def test_smooth_blends_pass_the_stage_invariants_on_the_creature():
    # the creature case of nodes/blend/checks.py (true parts), with a smooth blend
    from ebdt.nodes.blend import checks
    from ebdt.runner.node import registry

    for name in ("blend.polar_exp", "blend.linear", "blend.displacement"):
        spec = registry()[name]
        assert spec.setup is not None
        smooth = dataclasses.replace(spec, setup=functools.partial(spec.setup, smooth=0.05))
        checks.reproduces_the_examples_at_key_frames(smooth)
        checks.leaves_plain_transfer_alone_without_weights(smooth)


def test_smooth_must_be_a_width():
    mesh = limb()
    keys, examples = key_setup(mesh)
    with pytest.raises(blend.BlendError, match="smooth"):
        blend.prepare_polar_exp(mesh, keys, examples, one_patch(mesh), smooth=-1.0)
