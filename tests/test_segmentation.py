"""Segmentation: analytic articulated tubes (two halves; a four-segment chain with its own
bulge and twist), the synthetic creature's part labels, file labels, error cases."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from ebdt.nodes import segmentation as seg
from ebdt.nodes.geometry import face_adjacency
from ebdt.nodes.types import Mesh
from ebdt.runner.types import Frames


def tube(rings: int = 41, segments: int = 16, length: float = 2.0, radius: float = 0.2) -> Mesh:
    """A closed tube along z, z ∈ [−length/2, length/2], capped by fans (analytic mesh)."""
    z = np.linspace(-length / 2, length / 2, rings)
    a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)
    V = np.concatenate(
        [
            np.column_stack([np.tile(ring, (rings, 1)), np.repeat(z, segments)]),
            [[0, 0, z[0]], [0, 0, z[-1]]],
        ]
    )
    i, j = np.meshgrid(np.arange(rings - 1), np.arange(segments), indexing="ij")
    v00 = i * segments + j
    v01 = i * segments + (j + 1) % segments
    v10 = v00 + segments
    v11 = v01 + segments
    quads = np.concatenate(
        [np.stack([v00, v01, v11], -1).reshape(-1, 3), np.stack([v00, v11, v10], -1).reshape(-1, 3)]
    )
    bottom, top = rings * segments, rings * segments + 1
    jj = np.arange(segments)
    caps = np.concatenate(
        [
            np.column_stack([np.full(segments, bottom), (jj + 1) % segments, jj]),
            np.column_stack(
                [
                    np.full(segments, top),
                    (rings - 1) * segments + jj,
                    (rings - 1) * segments + (jj + 1) % segments,
                ]
            ),
        ]
    )
    return Mesh(V, np.concatenate([quads, caps]), "tube")


def rotation_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def bend(mesh: Mesh, angle: float, width: float = 0.15) -> np.ndarray:
    """Skinned bend at z = 0: upper half rotates rigidly by ``angle`` about y, lower fixed,
    a linear-blend band of half-width ``width`` between (the joint)."""
    V = mesh.vertices
    s = np.clip((V[:, 2] + width) / (2 * width), 0.0, 1.0)
    s = s * s * (3 - 2 * s)  # smoothstep skinning weight
    return (1 - s)[:, None] * V + s[:, None] * (V @ rotation_y(angle).T)


def truth_halves(mesh: Mesh) -> np.ndarray:
    centroid_z = mesh.vertices[mesh.faces].mean(axis=1)[:, 2]
    return (centroid_z > 0).astype(int)


@pytest.fixture(scope="module")
def bent_tube():
    mesh = tube()
    poses = Frames({k: bend(mesh, a) for k, a in enumerate([0.3, 0.7, 1.1, -0.5])})
    return mesh, poses


def test_deformation_distance_recovers_two_rigid_halves(bent_tube):
    mesh, poses = bent_tube
    result = seg.deformation_distance(mesh, poses)
    assert result.count == 2
    assert adjusted_rand_score(truth_halves(mesh), result.labels) >= 0.9
    # one boundary between the halves: a loop around the tube, so at least its
    # circumference (the shortest such loop) and less than twice it (a clean cut)
    assert result.adjacency.number_of_edges() == 1
    length = result.adjacency.edges[0, 1]["length"]
    circumference = 16 * 2 * 0.2 * np.sin(np.pi / 16)
    assert circumference - 1e-9 <= length < 2 * circumference
    assert result.info["threshold"] > 0


def test_rigid_motion_gives_one_patch(bent_tube):
    mesh, _ = bent_tube
    R = rotation_y(0.8)
    poses = Frames({0: mesh.vertices @ R.T + [1.0, 2.0, 3.0]})
    result = seg.deformation_distance(mesh, poses)
    assert result.count == 1


def test_rotation_clusters_recovers_two_rigid_halves(bent_tube):
    mesh, poses = bent_tube
    result = seg.rotation_clusters(mesh, poses)
    assert adjusted_rand_score(truth_halves(mesh), result.labels) >= 0.9
    # connectivity: every patch is one connected piece of the dual graph
    pairs = face_adjacency(mesh.faces)
    for patch in range(result.count):
        inside = seg.mask_components(result.labels == patch, pairs, len(mesh.faces))
        assert inside.max() == 0


def test_small_patches_merge_into_most_similar_neighbour():
    # a strip of 6 faces: patches {0,1,2}, {3}, {4,5}; face 3 is closer to face 4
    pairs = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]])
    cost = np.array([0.0, 0.0, 5.0, 1.0, 0.0])
    labels = np.array([0, 0, 0, 1, 2, 2])
    merged = seg.merge_small(labels, pairs, cost, min_faces=2)
    assert merged.tolist() == [0, 0, 0, 1, 1, 1]


def test_from_file_text_and_npy(tmp_path, bent_tube):
    mesh, _ = bent_tube
    truth = truth_halves(mesh) * 7  # arbitrary label values are renumbered
    text = tmp_path / "labels.txt"
    np.savetxt(text, truth, fmt="%d")
    binary = tmp_path / "labels.npy"
    np.save(binary, truth)
    for path in (text, binary):
        result = seg.from_file(mesh, path=str(path))
        assert adjusted_rand_score(truth, result.labels) == 1.0
        assert result.count == 2 and result.adjacency.number_of_edges() == 1


def test_from_file_wrong_length_names_the_file(tmp_path, bent_tube):
    mesh, _ = bent_tube
    path = tmp_path / "short.txt"
    np.savetxt(path, np.zeros(5), fmt="%d")
    with pytest.raises(seg.SegmentationError, match="short.txt"):
        seg.from_file(mesh, path=str(path))


def test_bad_frame_is_named(bent_tube):
    mesh, _ = bent_tube
    with pytest.raises(ValueError, match="frame 3"):
        seg.deformation_distance(mesh, Frames({3: np.zeros((4, 3))}))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_creature_segmentation_follows_the_parts(seed):
    # Ground truth: the generator's part labels (dominant bone of each face, 12 parts).
    # Segmentation input as in the pipeline: plain deformation transfer of the source
    # animation onto the target. The transferred limbs are far from rigid (the source's
    # muscle bulge and wrist twist, smooth skinning at the joints). Lee et al.'s steps
    # alone reach ARI ~0.83; with the rigid refinement, split and merge ~0.97 and
    # exactly the 12 parts (rotation clusters likewise).
    from ebdt.nodes.synthetic import creature
    from ebdt.nodes.transfer import DeformationTransfer

    c = creature(seed=seed)
    transfer = DeformationTransfer(c.source_ref, c.target)
    poses = Frames({k: transfer.transfer(c.source[k]) for k in c.source.numbers})
    by_distance = seg.deformation_distance(c.target, poses)
    assert adjusted_rand_score(c.labels, by_distance.labels) >= 0.9
    assert 12 <= by_distance.count <= 13
    if seed == 0:
        by_rotation = seg.rotation_clusters(c.target, poses)
        assert adjusted_rand_score(c.labels, by_rotation.labels) >= 0.9
        assert by_rotation.count == 12


# -- a second articulated ground truth: a four-segment chain --------------------------

CHAIN_JOINTS = np.array([-1.0, 0.0, 1.0])
CHAIN_AXES = [(0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (1.0, 1.0, 0.0)]
CHAIN_POSES = [  # joint angles (radians) and the twist of segment 2 (radians)
    ((0.6, 0.0, -0.4), 0.8),
    ((1.0, 0.5, 0.0), -0.5),
    ((-0.3, 0.9, 0.7), 1.2),
    ((0.2, -0.6, 1.1), 0.0),
    ((0.0, 0.3, -0.8), -1.0),
]


def rotation(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    """Rotation matrix about ``axis`` by ``angle`` (Rodrigues)."""
    k = np.asarray(axis) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def chain_pose(
    V: np.ndarray, angles: tuple, twist: float, *, own: float, width: float = 0.25
) -> np.ndarray:
    """Pose a tube along z as a chain of 4 rigid segments (joints at z = −1, 0, 1).

    Forward kinematics: joint j rotates everything above it about ``CHAIN_AXES[j]``
    through its pivot; linear-blend skinning with smoothstep weights over ±``width``
    around each joint. With ``own`` > 0 each segment also deforms its own way in its
    rest frame first (like the creature's limbs): segment 1 bulges by up to
    25 % · own · |angle of joint 1| of the radius, segment 2 twists about its axis by up
    to ``own`` · ``twist`` toward its far end.
    """
    z = V[:, 2]
    X = V.copy()
    u = np.clip(z + 1.0, 0.0, 1.0)
    X[:, :2] *= (1 + 0.25 * own * abs(angles[1]) * np.sin(np.pi * u) ** 2)[:, None]
    u = np.clip(z, 0.0, 1.0)
    phi = own * twist * u * u * (3 - 2 * u)
    c, s = np.cos(phi), np.sin(phi)
    X[:, 0], X[:, 1] = c * X[:, 0] - s * X[:, 1], s * X[:, 0] + c * X[:, 1]
    blend = np.clip((z[:, None] - CHAIN_JOINTS + width) / (2 * width), 0.0, 1.0)
    blend = blend * blend * (3 - 2 * blend)
    ones, zeros = np.ones((len(V), 1)), np.zeros((len(V), 1))
    w = np.concatenate([ones, blend], axis=1) - np.concatenate([blend, zeros], axis=1)
    R, t = np.eye(3), np.zeros(3)
    out = w[:, :1] * X
    for j, (axis, angle) in enumerate(zip(CHAIN_AXES, angles, strict=True)):
        pivot = np.array([0.0, 0.0, CHAIN_JOINTS[j]])
        Rj = rotation(axis, angle)
        t = R @ (pivot - Rj @ pivot) + t  # x ↦ R (Rj (x − pivot) + pivot) + t
        R = R @ Rj
        out += w[:, j + 1 : j + 2] * (X @ R.T + t)
    return out


@pytest.fixture(scope="module")
def chain():
    mesh = tube(rings=81, segments=16, length=4.0, radius=0.2)
    truth = np.searchsorted(CHAIN_JOINTS, mesh.vertices[mesh.faces].mean(axis=1)[:, 2])
    return mesh, truth


def chain_frames(mesh: Mesh, own: float) -> Frames:
    return Frames(
        {k: chain_pose(mesh.vertices, a, tw, own=own) for k, (a, tw) in enumerate(CHAIN_POSES)}
    )


def test_rigid_chain_gives_its_four_segments(chain):
    mesh, truth = chain
    poses = chain_frames(mesh, own=0.0)
    for method in (seg.deformation_distance, seg.rotation_clusters):
        result = method(mesh, poses)
        assert result.count == 4
        assert adjusted_rand_score(truth, result.labels) >= 0.95
        assert result.adjacency.number_of_edges() == 3  # a chain: 3 joints


def test_rigid_refinement_recovers_a_bulging_twisting_chain(chain):
    # segments with their own bulge and twist: Lee et al.'s threshold alone misplaces
    # the boundaries; the rigid-motion refinement puts them back near the joints
    mesh, truth = chain
    poses = chain_frames(mesh, own=0.5)
    refined = seg.deformation_distance(mesh, poses)
    plain = seg.deformation_distance(mesh, poses, refine=False)
    assert refined.count == 4
    assert adjusted_rand_score(truth, refined.labels) >= 0.9
    assert adjusted_rand_score(truth, plain.labels) < 0.8  # the case is not trivial
    # rotation clusters split the twisting segment; the rigid merge joins the pieces
    # while the three real joints survive
    clusters = seg.rotation_clusters(mesh, poses)
    assert clusters.count == 4 and clusters.adjacency.number_of_edges() == 3
    assert adjusted_rand_score(truth, clusters.labels) >= 0.9
    assert seg.rotation_clusters(mesh, poses, merge_ratio=0.0).count > 4


def test_split_rigid_cuts_at_the_joint_only(bent_tube):
    mesh, poses = bent_tube
    pairs = face_adjacency(mesh.faces)
    whole = np.zeros(len(mesh.faces), dtype=np.int64)
    moments = seg.face_moments(mesh.vertices, [poses[k] for k in poses.numbers], mesh.faces)
    split = seg.split_rigid(whole, pairs, moments)
    assert split.max() == 1
    assert adjusted_rand_score(truth_halves(mesh), split) >= 0.9
    R, t = rotation_y(0.8), np.array([1.0, 2.0, 3.0])
    rigid = seg.face_moments(mesh.vertices, [mesh.vertices @ R.T + t], mesh.faces)
    assert seg.split_rigid(whole, pairs, rigid).max() == 0


def test_merge_rigid_joins_rigid_pieces_and_keeps_a_joint(bent_tube):
    mesh, poses = bent_tube
    pairs = face_adjacency(mesh.faces)
    halves = truth_halves(mesh)
    # a rigid motion of the whole tube: the halves are one rigid body (misfit round-off)
    R, t = rotation_y(0.8), np.array([1.0, 2.0, 3.0])
    moments = seg.face_moments(mesh.vertices, [mesh.vertices @ R.T + t], mesh.faces)
    assert seg.merge_rigid(halves, pairs, moments).max() == 0
    # the bent tube: a joint at z = 0, the halves stay apart
    moments = seg.face_moments(mesh.vertices, [poses[k] for k in poses.numbers], mesh.faces)
    kept = seg.merge_rigid(halves, pairs, moments)
    assert kept.max() == 1 and adjusted_rand_score(halves, kept) >= 0.9


def test_rigid_motions_from_moments_match_a_known_motion(chain):
    # analytic truth: a rigid motion of the whole mesh is recovered exactly, misfit 0
    mesh, _ = chain
    R = rotation((1.0, 2.0, 0.5), 0.7)
    t = np.array([0.3, -1.0, 2.0])
    moments = seg.face_moments(mesh.vertices, [mesh.vertices @ R.T + t], mesh.faces)
    labels = np.zeros(len(mesh.faces), dtype=np.int64)
    patch = seg.patch_moments(moments, labels, 1)
    R_fit, t_fit = seg.rigid_motions(patch)
    assert np.allclose(R_fit[0, 0], R) and np.allclose(t_fit[0, 0], t)
    # misfit from moments: round-off of sums of squares (mean |x|² ≈ 1.4 here)
    assert seg.rigid_residuals(R_fit, t_fit, patch)[0] < 1e-10


def test_rigid_steps_use_a_bounded_evenly_spaced_subset_of_poses():
    from ebdt.nodes.segmentation import evenly_spaced

    numbers = list(range(10, 510))
    picked = evenly_spaced(numbers, 24)
    assert len(picked) == 24 and picked[0] == 10 and picked[-1] == 509
    gaps = np.diff(picked)
    assert gaps.max() - gaps.min() <= 1  # evenly spaced
    assert evenly_spaced(numbers[:7], 24) == numbers[:7]
    assert evenly_spaced(numbers, 0) == numbers


# -- the fast paths against independent truths ----------------------------------------


def test_face_adjacency_is_trimesh_face_adjacency():
    # truth: trimesh's face adjacency, pairs and order, on
    # closed meshes and on random triangle soups (open, non-manifold, degenerate faces)
    import trimesh

    from ebdt.nodes.synthetic import creature

    meshes = [tube().faces, tube(rings=81, length=4.0).faces, creature().target.faces]
    rng = np.random.default_rng(7)
    meshes += [
        rng.integers(0, rng.integers(3, 12), size=(rng.integers(0, 40), 3)) for _ in range(200)
    ]
    for F in meshes:
        theirs = trimesh.graph.face_adjacency(faces=np.asarray(F, dtype=np.int64))
        theirs = np.sort(np.asarray(theirs, dtype=np.int64).reshape(-1, 2), axis=1)
        assert np.array_equal(face_adjacency(F), theirs)


def reference_grow(labels: np.ndarray, pairs: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """``grow`` as specified: every round scans every dual edge (the unoptimized rule)."""
    labels = labels.copy()
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    c = np.concatenate([cost, cost])
    while True:
        front = (labels[a] < 0) & (labels[b] >= 0)
        if not front.any():
            return labels
        order = np.lexsort((c[front], a[front]))
        faces, first = np.unique(a[front][order], return_index=True)
        labels[faces] = labels[b[front][order][first]]


def test_grow_matches_the_full_scan_rule_ties_included():
    rng = np.random.default_rng(3)
    mesh = tube(rings=41, segments=16)
    mesh_pairs = face_adjacency(mesh.faces)
    for trial in range(60):
        if trial % 2:  # the tube: seeds grow over a closed surface, costs with ties
            pairs, n = mesh_pairs, len(mesh.faces)
        else:  # random graphs with isolated parts
            n = int(rng.integers(1, 40))
            pairs = np.sort(rng.integers(0, n, (int(rng.integers(0, 80)), 2)), axis=1)
            pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        labels = np.where(rng.random(n) < 0.1, rng.integers(0, 5, n), -1)
        cost = np.round(rng.random(len(pairs)), 1)
        assert np.array_equal(seg.grow(labels, pairs, cost), reference_grow(labels, pairs, cost))


def test_renumber_orders_patches_by_their_first_face():
    rng = np.random.default_rng(5)
    for trial in range(200):
        n = int(rng.integers(1, 50))
        low = -3 if trial % 4 == 0 else 0
        labels = rng.integers(low, int(rng.integers(1, 3 * n + 2)), n)
        _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
        truth = np.argsort(np.argsort(first))[inverse.ravel()]
        assert np.array_equal(seg.renumber(labels), truth)


def test_keep_connected_keeps_the_largest_piece_of_each_patch():
    # a strip of 7 faces: patch 0 = {0, 1, 2} and {5}, patch 1 = {3, 4}, patch 2 = {6}
    pairs = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 6]])
    labels = np.array([0, 0, 0, 1, 1, 0, 2])
    # face 5 (cut off from patch 0) joins a neighbour, all dual edges costing alike: the
    # first pair that has it first, (5, 6), so patch 2
    assert seg.keep_connected(labels, pairs).tolist() == [0, 0, 0, 1, 1, 2, 2]
    # with patch 0's pieces swapped in size, {0} is the one cut off and joins patch 1's
    labels = np.array([0, 1, 1, 0, 0, 0, 2])
    assert seg.keep_connected(labels, pairs).tolist() == [0, 0, 0, 1, 1, 1, 2]


def test_face_moments_are_the_weighted_sums_over_the_corners(chain):
    # truth: the sums written out face by face (weight = area / 3 per corner)
    mesh, _ = chain
    poses = [chain_pose(mesh.vertices, a, tw, own=0.5) for a, tw in CHAIN_POSES[:3]]
    moments = seg.face_moments(mesh.vertices, poses, mesh.faces)
    X = mesh.vertices[mesh.faces]  # (F, 3 corners, 3)
    w = 0.5 * np.linalg.norm(np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), axis=1) / 3
    assert np.allclose(moments.n, 3 * w, rtol=1e-14)
    assert np.allclose(moments.Sx, w[:, None] * X.sum(axis=1), rtol=1e-13)
    assert np.allclose(moments.Sxx, w * (X**2).sum(axis=(1, 2)), rtol=1e-13)
    for k, V in enumerate(poses):
        Y = V[mesh.faces]
        assert np.allclose(moments.Sy[k], w[:, None] * Y.sum(axis=1), rtol=1e-13)
        assert np.allclose(moments.Syy[k], w * (Y**2).sum(axis=(1, 2)), rtol=1e-13)
        Syx = np.einsum("f,fci,fcj->fij", w, Y, X)
        assert np.allclose(moments.Syx[k], Syx, rtol=1e-12, atol=1e-15)


def frames_by_hand(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """[v2 − v1, v3 − v1, n / sqrt|n|] (seed §4) with np.cross, (F, 3, 3)."""
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    n = np.cross(e1, e2)
    return np.stack([e1, e2, n / np.sqrt(np.linalg.norm(n, axis=1))[:, None]], axis=2)


def test_deformation_distances_are_the_largest_gradient_differences(chain):
    # truth: Q per pose by LAPACK (seed Eq. 1: Q V_ref = V_pose), max ||Q_f − Q_g||_F
    mesh, _ = chain
    poses = [chain_pose(mesh.vertices, a, tw, own=0.5) for a, tw in CHAIN_POSES]
    pairs = face_adjacency(mesh.faces)
    truth = np.zeros(len(pairs))
    O_ref = frames_by_hand(mesh.vertices, mesh.faces)
    for V in poses:
        O = frames_by_hand(V, mesh.faces)  # Q^T = O_ref^-T O^T
        Q = np.linalg.solve(O_ref.transpose(0, 2, 1), O.transpose(0, 2, 1)).transpose(0, 2, 1)
        difference = np.linalg.norm(Q[pairs[:, 0]] - Q[pairs[:, 1]], axis=(1, 2))
        truth = np.maximum(truth, difference)
    distance = seg.deformation_distances(mesh.vertices, iter(poses), mesh.faces, pairs)
    assert np.allclose(distance, truth, rtol=1e-12, atol=1e-14)


def test_split_rigid_cuts_several_patches_at_once(chain):
    # the four-segment chain given as two patches, each spanning one joint: both are cut
    # in the same pass, and cut again where needed, into the four true segments
    mesh, truth = chain
    poses = chain_frames(mesh, own=0.0)
    pairs = face_adjacency(mesh.faces)
    moments = seg.face_moments(mesh.vertices, [poses[k] for k in poses.numbers], mesh.faces)
    two = (truth >= 2).astype(np.int64)  # segments 0-1 and 2-3
    split = seg.split_rigid(two, pairs, moments)
    assert split.max() == 3
    assert adjusted_rand_score(truth, split) >= 0.95
    # from one patch, pass after pass: every joint is cut (each piece lies in one segment;
    # a segment may be cut once more, which merge_rigid then undoes)
    one = seg.split_rigid(np.zeros(len(mesh.faces), dtype=np.int64), pairs, moments)
    assert 4 <= one.max() + 1 <= 6
    majority = [np.bincount(truth[one == p]).max() for p in range(one.max() + 1)]
    assert sum(majority) >= 0.97 * len(truth)
    assert adjusted_rand_score(truth, seg.merge_rigid(one, pairs, moments)) >= 0.95


@pytest.mark.parametrize("method", [seg.deformation_distance, seg.rotation_clusters])
def test_segmentation_does_not_depend_on_the_thread_count(chain, monkeypatch, method):
    # the per-frame loop, the moments' chunks and the rigid steps' candidate moves run on
    # threads; every figure is computed row by row, so one thread gives the same labels
    # and the same deformation distances, bit for bit
    from ebdt.nodes.segmentation import patches, rigid

    mesh, _ = chain
    poses = chain_frames(mesh, own=0.5)
    pairs = face_adjacency(mesh.faces)
    monkeypatch.setattr(rigid, "RESIDUAL_CHUNK", 8)  # small meshes share out too
    runs = {}
    for threads in (1, 2, 3):
        monkeypatch.setattr(patches, "MAX_THREADS", threads)
        monkeypatch.setattr(patches, "worker_threads", lambda t=threads: t)
        distances = seg.deformation_distances(
            mesh.vertices, (poses[k] for k in poses.numbers), mesh.faces, pairs
        )
        runs[threads] = (method(mesh, poses).labels, distances)
    for threads in (2, 3):
        assert np.array_equal(runs[threads][0], runs[1][0])
        assert np.array_equal(runs[threads][1], runs[1][1])


def test_helpers_map_slices_in_order_whatever_the_thread_count():
    from ebdt.nodes.segmentation.patches import Helpers

    values = np.arange(1000) ** 2
    for threads in (1, 2, 4):
        with Helpers(threads) as helpers:
            parts = helpers.map(lambda piece: values[piece].copy(), len(values), 100)
        assert np.array_equal(np.concatenate(parts), values)
        assert len(parts) == min(threads, 10)
    with Helpers(4) as helpers:  # too small to share: one slice, in this thread
        assert len(helpers.map(lambda piece: piece, 150, 100)) == 1
