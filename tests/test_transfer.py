"""Deformation transfer against analytic cases (nodes/transfer/, correspondence.identity)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from ebdt.nodes.correspondence import CorrespondenceError, correspondence_identity
from ebdt.nodes.geometry import DegenerateFaceError, bbox_diagonal, gradients
from ebdt.nodes.transfer import (
    DeformationTransfer,
    GradientSystem,
    UnconstrainedVertexError,
    face_weights,
    factorize,
)
from ebdt.nodes.types import Correspondence, Mesh, MeshError
from ebdt.runner import node as registry

RNG = np.random.default_rng(11)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def relative_error(A: np.ndarray, B: np.ndarray) -> float:
    return float(np.abs(A - B).max() / bbox_diagonal(B))


def smooth_deformation(V: np.ndarray, amplitude: float = 0.15) -> np.ndarray:
    """A non-affine, smooth displacement field (bends and bulges)."""
    x, y, z = V.T
    return V + amplitude * np.column_stack([np.sin(2 * y), np.cos(1.5 * z) * x, np.sin(x + y)])


@pytest.fixture(scope="module")
def capsule() -> Mesh:
    m = trimesh.creation.capsule(height=2.0, radius=0.6, count=[12, 12])
    return Mesh(m.vertices, m.faces, "capsule")


@pytest.fixture(scope="module")
def other_target(capsule: Mesh) -> Mesh:
    """Same connectivity, a different shape: stretched, bent and shifted."""
    V = capsule.vertices * [1.5, 0.7, 1.2]
    V = V + [0.0, 0.0, 0.2] * V[:, [0]] ** 2 + [3.0, -1.0, 0.5]
    return Mesh(V, capsule.faces, "other")


def test_target_equal_to_source_reproduces_the_source_frames(capsule: Mesh) -> None:
    transfer = DeformationTransfer(capsule, capsule)
    for amplitude in (0.05, 0.2):
        frame = smooth_deformation(capsule.vertices, amplitude) + [0.4, 0.1, -0.3]
        assert relative_error(transfer.transfer(frame), frame) <= 1e-8


@pytest.mark.parametrize("solver", ["splu", "cholespy"])
def test_rotation_and_scale_carry_over_with_the_anchor_rule(
    capsule: Mesh, other_target: Mesh, solver: str
) -> None:
    if solver == "cholespy":
        pytest.importorskip("cholespy")
    R, s, t = random_rotation(RNG), 1.3, np.array([0.5, 2.0, -1.0])
    source_frame = s * capsule.vertices @ R.T + t
    P = other_target.vertices
    posed = s * (P - P.mean(axis=0)) @ R.T  # target rotated and scaled about its centroid
    ratio = bbox_diagonal(P) / bbox_diagonal(capsule.vertices)
    displacement = source_frame.mean(axis=0) - capsule.vertices.mean(axis=0)

    centroid = DeformationTransfer(capsule, other_target, solver=solver)
    expected = posed + P.mean(axis=0) + ratio * displacement
    assert relative_error(centroid.transfer(source_frame), expected) <= 1e-8

    none = DeformationTransfer(capsule, other_target, anchor="none", solver=solver)
    assert relative_error(none.transfer(source_frame), posed + P.mean(axis=0)) <= 1e-8

    pinned = DeformationTransfer(capsule, other_target, anchor="vertex:17", solver=solver)
    expected = posed + (P[17] - posed[17])
    assert relative_error(pinned.transfer(source_frame), expected) <= 1e-8


def test_random_affine_frames_are_transferred_exactly(capsule: Mesh) -> None:
    target = Mesh(capsule.vertices + [10.0, 0, 0], capsule.faces)  # a translated copy
    transfer = DeformationTransfer(capsule, target)
    P, c = target.vertices, target.vertices.mean(axis=0)
    for _ in range(4):
        A = RNG.normal(size=(3, 3)) * 0.4 + np.eye(3)
        b = RNG.normal(size=3)
        frame = capsule.vertices @ A.T + b
        displacement = frame.mean(axis=0) - capsule.vertices.mean(axis=0)
        expected = (P - c) @ A.T + c + displacement  # size ratio 1
        assert relative_error(transfer.transfer(frame), expected) <= 1e-8


def test_duplicated_pairs_give_the_identity_result(capsule: Mesh, other_target: Mesh) -> None:
    frame = smooth_deformation(capsule.vertices)
    identity = DeformationTransfer(capsule, other_target).transfer(frame)
    faces = np.arange(len(capsule.faces))
    twice = np.column_stack([np.tile(faces, 2), np.tile(faces, 2)])
    shuffled = twice[RNG.permutation(len(twice))]
    result = DeformationTransfer(capsule, other_target, shuffled).transfer(frame)
    assert relative_error(result, identity) <= 1e-10


def test_many_sources_per_target_face_from_a_subdivided_source() -> None:
    coarse = trimesh.creation.icosphere(subdivisions=1)
    V, F, index = trimesh.remesh.subdivide(coarse.vertices, coarse.faces, return_index=True)
    source = Mesh(V, F)  # each coarse face split in four coplanar children
    parent = np.empty(len(F), dtype=np.int64)
    for coarse_face, children in index.items():
        parent[children] = coarse_face
    pairs = np.column_stack([np.arange(len(F)), parent])
    target = Mesh(coarse.vertices * 2.0, coarse.faces)
    transfer = DeformationTransfer(source, target, pairs, anchor="none")
    A = RNG.normal(size=(3, 3)) * 0.3 + np.eye(3)
    P = target.vertices
    expected = (P - P.mean(axis=0)) @ A.T + P.mean(axis=0)
    assert relative_error(transfer.transfer(V @ A.T), expected) <= 1e-8


def test_uncovered_target_faces_are_fine_while_every_vertex_is_constrained(
    capsule: Mesh,
) -> None:
    faces = np.arange(0, len(capsule.faces), 7)  # drop every 7th face
    kept = np.setdiff1d(np.arange(len(capsule.faces)), faces)
    pairs = np.column_stack([kept, kept])
    transfer = DeformationTransfer(capsule, capsule, pairs)
    A = np.diag([1.2, 0.8, 1.0]) + 0.1
    frame = capsule.vertices @ A.T
    assert relative_error(transfer.transfer(frame), frame) <= 1e-8


def test_transfer_gradients_matches_transfer(capsule: Mesh, other_target: Mesh) -> None:
    transfer = DeformationTransfer(capsule, other_target)
    frame = smooth_deformation(capsule.vertices)
    Q = gradients(capsule.vertices, frame, capsule.faces)
    shift = frame.mean(axis=0) - capsule.vertices.mean(axis=0)
    result = transfer.transfer_gradients(Q, shift)
    assert relative_error(result, transfer.transfer(frame)) <= 1e-10


def test_factorizations_agree() -> None:
    pytest.importorskip("cholespy")
    B = RNG.normal(size=(40, 40))
    A = B @ B.T + 40 * np.eye(40)
    b = RNG.normal(size=(40, 3))
    import scipy.sparse as sp

    for solver in ("splu", "cholespy"):
        np.testing.assert_allclose(factorize(sp.csr_matrix(A), solver)(b), np.linalg.solve(A, b))


def test_reconstruction_shares_the_transfer_factorization(
    capsule: Mesh, other_target: Mesh
) -> None:
    """Identity pairs and area weights: reconstruct.poisson's system is transfer's own."""
    from ebdt.nodes.reconstruct import GradientSolver

    transfer = DeformationTransfer(capsule, other_target)
    solver = GradientSolver(other_target)
    assert solver.system is transfer.system
    assert GradientSolver(other_target, weighting="pairs").system is not transfer.system
    moved = Mesh(other_target.vertices * 1.5, other_target.faces)  # same faces, other mesh
    assert GradientSolver(moved).system is not transfer.system
    frame = smooth_deformation(capsule.vertices)
    Q = gradients(capsule.vertices, frame, capsule.faces)  # the same targets, same solve
    expected = GradientSystem(other_target, face_weights(other_target, "area")).solve(Q)
    assert relative_error(solver.solve(Q), expected) <= 1e-12


# ------------------------------------------------------------------ preconditions


def test_degenerate_target_face_is_named(capsule: Mesh) -> None:
    V = capsule.vertices.copy()
    f = capsule.faces[5]
    V[f[2]] = 0.5 * (V[f[0]] + V[f[1]])  # face 5 collapses onto its first edge
    with pytest.raises(DegenerateFaceError, match="face 5"):
        DeformationTransfer(capsule, Mesh(V, capsule.faces, "flat"))


def test_degenerate_faces_are_named_by_their_mesh_index_under_partial_pairs(
    capsule: Mesh,
) -> None:
    V = capsule.vertices.copy()
    f = capsule.faces[40]
    V[f[2]] = 0.5 * (V[f[0]] + V[f[1]])  # face 40 (and its neighbours' shapes) change
    flat = Mesh(V, capsule.faces, "flat")
    kept = np.setdiff1d(np.arange(len(capsule.faces)), np.arange(0, len(capsule.faces), 7))
    pairs = np.column_stack([kept, kept])  # face 40 is the 35th pair
    with pytest.raises(DegenerateFaceError, match="flat: face 40"):  # target side
        DeformationTransfer(capsule, flat, pairs)
    with pytest.raises(DegenerateFaceError, match="flat: face 40"):  # source side
        DeformationTransfer(flat, capsule, pairs)


def test_frame_with_the_wrong_vertex_count_is_named(capsule: Mesh) -> None:
    spec = registry.get("transfer.sumner")
    inputs = {
        "source_ref": capsule,
        "target": capsule,
        "correspondence": Correspondence(np.column_stack([np.arange(len(capsule.faces))] * 2)),
    }
    state = spec.prepare(inputs, {"anchor": "centroid", "solver": "auto"})
    with pytest.raises(MeshError, match="source frame 12"):
        spec.run_frame(
            state, {**inputs, "source": capsule.vertices[:-1]}, {"anchor": "centroid"}, 12
        )
    out = spec.run_frame(state, {**inputs, "source": capsule.vertices}, {"anchor": "centroid"}, 1)
    assert relative_error(out["out"], capsule.vertices) <= 1e-8


def test_pairs_out_of_range_and_identity_mismatch(capsule: Mesh) -> None:
    bad = np.array([[0, 0], [1, len(capsule.faces)]])
    with pytest.raises(CorrespondenceError, match="pair 1 names target face"):
        DeformationTransfer(capsule, capsule, bad)
    small = trimesh.creation.icosphere(subdivisions=1)
    other = Mesh(small.vertices, small.faces, "small")
    with pytest.raises(CorrespondenceError, match="correspondence.markers"):
        DeformationTransfer(capsule, other)
    with pytest.raises(CorrespondenceError, match="correspondence.markers"):
        correspondence_identity(capsule, other)


def test_vertices_outside_every_paired_face_are_reported(capsule: Mesh) -> None:
    pairs = np.array([[0, 0], [1, 1]])
    with pytest.raises(UnconstrainedVertexError, match="lie in no constrained face"):
        DeformationTransfer(capsule, capsule, pairs)


def test_bad_anchor(capsule: Mesh) -> None:
    with pytest.raises(ValueError, match="unknown anchor"):
        DeformationTransfer(capsule, capsule, anchor="middle")
    with pytest.raises(ValueError, match="vertex:"):
        DeformationTransfer(capsule, capsule, anchor=f"vertex:{len(capsule.vertices)}")


def test_identity_node_pairs_face_i_with_face_i(capsule: Mesh) -> None:
    out = correspondence_identity(capsule, capsule)["correspondence"]
    np.testing.assert_array_equal(out.pairs, np.column_stack([np.arange(len(capsule.faces))] * 2))
    assert out.method == "correspondence.identity"


def test_disconnected_target_keeps_each_part_in_place() -> None:
    a = trimesh.creation.icosphere(subdivisions=1)
    V = np.vstack([a.vertices, a.vertices + [5.0, 0, 0]])
    F = np.vstack([a.faces, a.faces + len(a.vertices)])
    mesh = Mesh(V, F)
    system = GradientSystem(mesh)
    assert system.component_count == 2
    R = random_rotation(RNG)
    result = system.solve(np.broadcast_to(R, (len(F), 3, 3)))
    for part in (slice(0, len(a.vertices)), slice(len(a.vertices), None)):
        P = V[part]
        expected = (P - P.mean(axis=0)) @ R.T + P.mean(axis=0)
        assert relative_error(result[part], expected) <= 1e-8


def test_area_weighting_ignores_how_densely_pairs_cover_the_target(
    capsule: Mesh, other_target: Mesh
) -> None:
    # Source faces paired three times with half the target faces: a denser cover there.
    # The least-squares problem per target face is the same (mean of identical Q), so
    # the area-weighted result equals the one-pair-per-face result; Sumner's literal
    # sum over pairs weights the densely covered half three times and moves away from it.
    frame = smooth_deformation(capsule.vertices)
    faces = np.arange(len(capsule.faces))
    single = np.column_stack([faces, faces])
    dense = np.vstack([single, single[::2], single[::2]])
    reference = DeformationTransfer(capsule, other_target, single).transfer(frame)
    area = DeformationTransfer(capsule, other_target, dense, weighting="area").transfer(frame)
    pairs = DeformationTransfer(capsule, other_target, dense, weighting="pairs").transfer(frame)
    assert relative_error(area, reference) <= 1e-10
    assert relative_error(pairs, reference) > 1e-4


def test_both_weightings_are_exact_when_the_target_is_the_source(capsule: Mesh) -> None:
    frame = smooth_deformation(capsule.vertices)
    for weighting in ("area", "pairs"):
        result = DeformationTransfer(capsule, capsule, weighting=weighting).transfer(frame)
        assert relative_error(result, frame) <= 1e-8
    with pytest.raises(ValueError, match="unknown weighting"):
        DeformationTransfer(capsule, capsule, weighting="volume")
