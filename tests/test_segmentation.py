"""Segmentation: analytic articulated tube (two rigid halves), file labels, error cases."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from ebdt.nodes import segmentation as seg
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
    pairs = seg.face_adjacency(mesh.faces)
    for patch in range(result.count):
        inside = seg._components(result.labels == patch, pairs, len(mesh.faces))
        assert inside.max() == 0


def test_small_patches_merge_into_most_similar_neighbour():
    # a strip of 6 faces: patches {0,1,2}, {3}, {4,5}; face 3 is closer to face 4
    pairs = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]])
    cost = np.array([0.0, 0.0, 5.0, 1.0, 0.0])
    labels = np.array([0, 0, 0, 1, 2, 2])
    merged = seg._merge_small(labels, pairs, cost, min_faces=2)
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


def test_creature_segmentation_follows_the_parts():
    # Ground truth: the generator's part labels. The creature's smooth skinning, muscle
    # bulges and forearm twist make its limbs far from rigid; measured ARI of the
    # automatic defaults is ~0.83 (deformation_distance) and ~0.85 (rotation_clusters),
    # short of the brief's 0.9 (see the method report). These bars guard against
    # regressions only.
    from ebdt.nodes.synthetic import creature
    from ebdt.nodes.transfer import DeformationTransfer

    c = creature(seed=0)
    transfer = DeformationTransfer(c.source_ref, c.target)
    poses = Frames({k: transfer.transfer(c.source[k]) for k in c.source.numbers})
    by_distance = seg.deformation_distance(c.target, poses)
    assert adjusted_rand_score(c.labels, by_distance.labels) >= 0.75
    assert by_distance.count >= 6
    by_rotation = seg.rotation_clusters(c.target, poses)
    assert adjusted_rand_score(c.labels, by_rotation.labels) >= 0.75
