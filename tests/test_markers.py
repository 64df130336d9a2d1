"""Marker-driven correspondence (Sumner & Popović 2004 §5): marker files, fit, pairing.

Truths used: hand-written marker files; a shape against a rigidly moved, differently
sampled copy of itself (the true fit is the rigid motion); a mesh against itself (the
true fit is the identity); Sumner's published lion poses (shared data).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from ebdt.nodes.correspondence import (
    THRESHOLD,
    MarkerError,
    TargetSurface,
    closest_points_on_triangles,
    correspondence_markers,
    correspondence_trimesh_nricp,
    fit_source_to_target,
    read_markers,
    triangle_correspondence,
)
from ebdt.nodes.geometry import bbox_diagonal, edge_lengths, face_normals
from ebdt.nodes.types import Correspondence, Mesh

# --------------------------------------------------------------------------- marker files


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_text_markers_with_comments(tmp_path: Path) -> None:
    path = write(tmp_path, "m.txt", "# header\n\n3 7  # paw\n 4,8\n5\t9\n")
    assert read_markers(path).tolist() == [[3, 7], [4, 8], [5, 9]]


def test_one_based_markers(tmp_path: Path) -> None:
    path = write(tmp_path, "m.txt", "1 1\n2 2\n10 5\n")
    markers = read_markers(path, 10, 5, index_base=1)
    assert markers.tolist() == [[0, 0], [1, 1], [9, 4]]


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("m.yaml", "- [3, 7]\n- [4, 8]\n- [5, 9]\n"),
        (
            "m.yml",
            "markers:\n  - {source: 3, target: 7}\n  - {source: 4, target: 8}\n"
            "  - {source: 5, target: 9}\n",
        ),
        ("m.json", '[{"source": 3, "target": 7}, [4, 8],\n {"source": 5, "target": 9}]'),
    ],
)
def test_structured_markers(tmp_path: Path, name: str, text: str) -> None:
    assert read_markers(write(tmp_path, name, text)).tolist() == [[3, 7], [4, 8], [5, 9]]


@pytest.mark.parametrize(
    ("name", "text", "where", "what"),
    [
        ("m.txt", "1 2\n3 4 5\n6 7\n", ":2:", "two integers"),
        ("m.txt", "1 2\nthree 4\n6 7\n", ":2:", "two integers"),
        ("m.txt", "1 2\n3 4\n99 7\n", ":3:", "source vertex 99 out of range"),
        ("m.txt", "1 2\n3 40\n6 7\n", ":2:", "target vertex 40 out of range"),
        ("m.txt", "1 2\n-1 4\n6 7\n", ":2:", "source vertex -1 out of range"),
        ("m.txt", "1 2\n3 4\n1 7\n", ":3:", "source vertex 1 is already a marker on line 1"),
        ("m.txt", "# c\n1 2\n3 4\n6 2\n", ":4:", "target vertex 2 is already a marker on line 2"),
        ("m.txt", "1 2\n3 4\n", "m.txt:", "need at least 3"),
        ("m.yaml", "- [1, 2]\n- [3, 4]\n- [5]\n", ":3:", "expected [source, target]"),
        ("m.yaml", "- [1, 2]\n- {source: 3, tar: 4}\n", ":2:", "'source' and 'target'"),
        ("m.yaml", "- [1, 2]\n- [3, x]\n- [5, 6]\n", ":2:", "must be integers"),
        ("m.yaml", "- [1, 2]\n- [3, 4\n", ":", "not valid YAML"),
        ("m.json", '{"pairs": [[1, 2]]}', ":1:", "expected a list of markers"),
        ("m.json", "[[1, 2],\n [3, 4],\n [5, 60]]", ":3:", "target vertex 60 out of range"),
    ],
)
def test_marker_errors_name_file_and_line(
    tmp_path: Path, name: str, text: str, where: str, what: str
) -> None:
    path = write(tmp_path, name, text)
    with pytest.raises(MarkerError) as error:
        read_markers(path, source_vertex_count=10, target_vertex_count=20)
    message = str(error.value)
    assert message.startswith(str(path)), message
    assert where in message and what in message, message


def test_markers_for_another_mesh_are_caught(tmp_path: Path) -> None:
    path = write(tmp_path, "m.txt", "1 2\n3 4\n5 6\n")
    read_markers(path, 6, 7)  # fits
    with pytest.raises(MarkerError, match=r"m.txt:3: source vertex 5 out of range.*5 vertices"):
        read_markers(path, 5, 7, index_base=0)
    with pytest.raises(MarkerError, match="cannot read"):
        read_markers(tmp_path / "missing.txt")


# --------------------------------------------------------------------------- closest points


def test_closest_point_on_triangle_matches_dense_sampling() -> None:
    rng = np.random.default_rng(1)
    A, B, C = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.3, 0.8, 0])
    P = rng.uniform(-1, 2, size=(120, 3))
    Q = closest_points_on_triangles(P, A, B, C)
    u, v = np.meshgrid(np.linspace(0, 1, 251), np.linspace(0, 1, 251))
    inside = u + v <= 1
    samples = A + u[inside, None] * (B - A) + v[inside, None] * (C - A)  # (S, 3)
    brute = np.linalg.norm(P[:, None] - samples[None], axis=2).min(axis=1)
    assert np.allclose(np.linalg.norm(Q - P, axis=1), brute, atol=4e-3)


def test_closest_compatible_point_skips_back_faces() -> None:
    # Two parallel squares facing each other: a point just outside the upper one whose
    # normal points up must land on the upper square; pointing down, on the lower one.
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    V = np.vstack([square, square + [0, 0, 1]])
    F = np.array([[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6]])  # lower faces up, upper down
    surface = TargetSurface(Mesh(V, F), candidates=4)
    P = np.array([[0.4, 0.6, 0.9], [0.4, 0.6, 0.9]])
    N = np.array([[0.0, 0, -1], [0, 0, 1]])
    closest, found = surface.closest(P, N)
    assert found.all()
    assert np.allclose(closest, [[0.4, 0.6, 1.0], [0.4, 0.6, 0.0]])


# --------------------------------------------------------------------------- fit + pairing


def blob(subdivisions: int, sampling: np.ndarray) -> Mesh:
    """An asymmetric closed shape (ellipsoid with a bump) sampled by a rotated icosphere."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    p = sphere.vertices @ sampling.T
    bump = 1.0 + 0.35 * np.exp(-np.sum((p - [0.6, 0.5, 0.6]) ** 2, axis=1) / 0.15)
    return Mesh(p * [1.0, 0.7, 0.45] * bump[:, None], sphere.faces, f"blob{subdivisions}")


@pytest.fixture(scope="module")
def moved_copy() -> dict:
    """A source, a target = the same shape remeshed and rigidly moved, and markers."""
    source = blob(3, np.eye(3))
    sampling = Rotation.from_euler("xyz", [0.3, 0.5, 0.2]).as_matrix()
    target_rest = blob(3, sampling)
    R = Rotation.from_euler("zyx", [0.7, -0.4, 1.1]).as_matrix()
    t = np.array([2.0, -1.0, 0.5])
    target = Mesh(target_rest.vertices @ R.T + t, target_rest.faces, "moved")
    truth = source.vertices @ R.T + t  # where each source vertex truly lies on the target
    chosen = np.linspace(0, len(source.vertices) - 1, 12).astype(int)
    nearest = np.argmin(np.linalg.norm(truth[chosen, None] - target.vertices[None], axis=2), axis=1)
    markers = np.column_stack([chosen, nearest])
    fitted = fit_source_to_target(source, target, markers)
    return {
        "source": source,
        "target": target,
        "truth": truth,
        "markers": markers,
        "fitted": fitted,
    }


def test_fit_lies_on_the_moved_copy(moved_copy: dict) -> None:
    target, fitted, truth = moved_copy["target"], moved_copy["fitted"], moved_copy["truth"]
    edge = edge_lengths(target.vertices, target.faces).mean()
    # Distance to the target surface (brute force over all triangles, independent).
    corners = target.vertices[target.faces]
    Q = closest_points_on_triangles(
        fitted[:, None], corners[None, :, 0], corners[None, :, 1], corners[None, :, 2]
    )
    distance = np.linalg.norm(Q - fitted[:, None], axis=2).min(axis=1)
    assert distance.mean() < 0.02 * edge and distance.max() < 0.15 * edge
    # And close to where the rigid motion puts each vertex (sliding only a little).
    slide = np.linalg.norm(fitted - truth, axis=1)
    assert slide.mean() < 0.3 * edge and slide.max() < 1.0 * edge


@pytest.mark.parametrize("threshold", [0.0, 0.75, THRESHOLD])
def test_pairs_overlap_on_the_moved_copy(moved_copy: dict, threshold: float) -> None:
    source, target = moved_copy["source"], moved_copy["target"]
    fitted = Mesh(moved_copy["fitted"], source.faces)
    pairs = triangle_correspondence(fitted, target, threshold)
    edge = edge_lengths(target.vertices, target.faces).mean()
    true_centroids = moved_copy["truth"][source.faces].mean(axis=1)
    target_centroids = target.vertices[target.faces].mean(axis=1)
    gap = np.linalg.norm(true_centroids[pairs[:, 0]] - target_centroids[pairs[:, 1]], axis=1)
    # within the pairing radius, plus the fit's sliding (test_fit_lies_on_the_moved_copy)
    assert gap.max() < (threshold + 1.0) * edge
    assert np.unique(pairs[:, 0]).size == len(source.faces)  # every triangle paired
    assert np.unique(pairs[:, 1]).size == len(target.faces)
    assert len(np.unique(pairs, axis=0)) == len(pairs)  # deduplicated


def test_self_target_gives_identity() -> None:
    mesh = blob(3, np.eye(3))
    markers = np.column_stack([[0, 100, 300, 500], [0, 100, 300, 500]])
    fitted = fit_source_to_target(mesh, mesh, markers)
    assert np.allclose(fitted, mesh.vertices, atol=1e-9 * bbox_diagonal(mesh.vertices))
    fitted_mesh = Mesh(fitted, mesh.faces)
    exact = triangle_correspondence(fitted_mesh, mesh, threshold=0.0)
    assert exact.tolist() == [[f, f] for f in range(len(mesh.faces))]
    pairs = triangle_correspondence(fitted_mesh, mesh)  # default radius
    assert set(map(tuple, exact)) <= set(map(tuple, pairs))
    centroids = mesh.vertices[mesh.faces].mean(axis=1)
    normals = face_normals(mesh.vertices, mesh.faces)
    edge = edge_lengths(mesh.vertices, mesh.faces).mean()
    a, b = pairs[:, 0], pairs[:, 1]
    assert (np.linalg.norm(centroids[a] - centroids[b], axis=1) <= THRESHOLD * edge).all()
    # compatible normals (< 90°), and only pairs within the radius on this smooth blob
    assert (np.einsum("kd,kd->k", normals[a], normals[b]) > 0.3).all()


def test_fit_rejects_bad_markers() -> None:
    mesh = blob(2, np.eye(3))
    with pytest.raises(MarkerError, match="at least|M ≥ 3"):
        fit_source_to_target(mesh, mesh, np.array([[0, 0], [1, 1]]))
    with pytest.raises(MarkerError, match="target vertex 999 out of range"):
        fit_source_to_target(mesh, mesh, np.array([[0, 0], [1, 1], [2, 999]]))
    with pytest.raises(MarkerError, match="source vertex 1 is used by two"):
        fit_source_to_target(mesh, mesh, np.array([[0, 0], [1, 1], [1, 2]]))


def test_released_markers_undo_a_misplaced_marker(moved_copy: dict) -> None:
    # One marker moved to a target vertex ~2 edges from where it belongs. The truth is the
    # rigid motion: no edge stretches. Pinned to the end, the misplaced marker stretches the
    # fit around it; released for the last steps, E_S / E_I relax that stretch.
    source, target, truth = moved_copy["source"], moved_copy["target"], moved_copy["truth"]
    edge = edge_lengths(target.vertices, target.faces).mean()
    markers = moved_copy["markers"].copy()
    s = markers[3, 0]
    offset = np.linalg.norm(target.vertices - truth[s], axis=1)
    markers[3, 1] = np.argmin(np.abs(offset - 2.0 * edge))  # a vertex 2 edges away
    edges = source.faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
    near = (np.linalg.norm(truth[edges[:, 0]] - truth[s], axis=1) < 3 * edge).nonzero()[0]
    rest = np.linalg.norm(np.subtract(*source.vertices[edges[near]].transpose(1, 0, 2)), axis=1)
    strain = {}
    for release in (0, 2):
        fitted = fit_source_to_target(source, target, markers, release=release)
        length = np.linalg.norm(np.subtract(*fitted[edges[near]].transpose(1, 0, 2)), axis=1)
        strain[release] = np.abs(length / rest - 1).max()
    assert strain[0] > 0.4  # the pinned, misplaced marker stretches its edges by > 40 %
    assert strain[2] < 0.4 * strain[0]


def test_release_needs_a_pinned_step_and_closeness() -> None:
    mesh = blob(2, np.eye(3))
    markers = np.column_stack([[0, 10, 20], [0, 10, 20]])
    with pytest.raises(ValueError, match="release must be in 0..2"):
        fit_source_to_target(mesh, mesh, markers, w_closest=(0.0, 1.0, 10.0), release=3)
    with pytest.raises(ValueError, match="w_closest > 0"):
        fit_source_to_target(mesh, mesh, markers, w_closest=(1.0, 0.0), release=1)


@pytest.mark.parametrize("function", [correspondence_markers, correspondence_trimesh_nricp])
def test_nodes_on_the_moved_copy(tmp_path: Path, moved_copy: dict, function) -> None:
    source, target = moved_copy["source"], moved_copy["target"]
    lines = "\n".join(f"{s + 1} {t + 1}" for s, t in moved_copy["markers"])
    path = write(tmp_path, "markers.txt", f"# 1-based\n{lines}\n")
    out = function(source, target, markers=str(path), index_base=1, threshold=0.75)
    assert isinstance(out["correspondence"], Correspondence)
    pairs = out["correspondence"].pairs
    edge = edge_lengths(target.vertices, target.faces).mean()
    true_centroids = moved_copy["truth"][source.faces].mean(axis=1)
    target_centroids = target.vertices[target.faces].mean(axis=1)
    gap = np.linalg.norm(true_centroids[pairs[:, 0]] - target_centroids[pairs[:, 1]], axis=1)
    assert np.median(gap) < 0.6 * edge
    assert out["correspondence"].info["target_faces_paired"] == 1.0
    assert out["fitted"].vertices.shape == source.vertices.shape


# --------------------------------------------------------------------------- cat -> lion


@pytest.mark.slow
def test_cat_to_lion_reproduces_sumner(sumner) -> None:
    from ebdt.nodes.evaluate import truth_error
    from ebdt.nodes.io import read_mesh, read_obj_vertices
    from ebdt.nodes.transfer import DeformationTransfer

    folder = sumner
    cat = read_mesh(folder / "cat-poses/cat-reference.obj")
    lion = read_mesh(folder / "lion-poses/lion-reference.obj")
    out = correspondence_markers(cat, lion, markers=str(folder / "markers-cat-lion.txt"))
    transfer = DeformationTransfer(cat, lion, out["correspondence"].pairs)
    errors = []
    for k in range(1, 10):
        ours = transfer.transfer(read_obj_vertices(folder / f"cat-poses/cat-0{k}.obj"))
        published = read_obj_vertices(folder / f"lion-poses/lion-0{k}.obj")
        errors.append(truth_error(ours, published, lion.vertices))
    mean = np.mean([e[0] for e in errors])
    untransferred = np.mean(
        [
            truth_error(
                lion.vertices,
                read_obj_vertices(folder / f"lion-poses/lion-0{k}.obj"),
                lion.vertices,
            )[0]
            for k in range(1, 10)
        ]
    )
    assert untransferred > 0.1  # the poses are far from the rest pose
    assert mean <= 0.0075, f"mean error {mean:.5f} of the lion's diagonal"
    worst = max(e[1] for e in errors)  # measured 0.0438 (bench/cat_lion.py)
    assert worst <= 0.045, f"max error {worst:.4f} of the lion's diagonal"


def test_written_markers_read_back(tmp_path):
    """``write_markers`` writes what ``read_markers`` reads: the pairs, in order, names
    (even with blanks or a newline) only as comments."""
    from ebdt.nodes.correspondence.marker_files import write_markers

    pairs = np.array([[3, 7], [0, 2], [12, 5]])
    path = write_markers(tmp_path / "m.txt", pairs, ["nose", "left\nheel", ""])
    assert read_markers(path, 13, 8).tolist() == pairs.tolist()
    lines = path.read_text().splitlines()
    assert lines[1:] == ["3 7  # nose", "0 2  # left heel", "12 5"]
