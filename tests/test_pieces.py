"""Separate pieces and loose vertices land where they belong, in every path.

The truth is built here, not by ebdt: ``synthetic.pieces.pieced_creature`` puts a small
icosphere (its own connected component) on the creature's head on both characters and
carries it with the head bone's known rigid transform (``forward_kinematics``), turning
about its own centre like an eye in its socket when ``spin`` is given; the target's
loose vertices sit at known normal offsets from faces that one bone moves rigidly, and
their truth is that bone's transform. Errors are measured after removing the best
translation of the main body (the free global translation), as % of the target's
bounding-box diagonal. Tuning seeds and held-out seeds; the worst is asserted.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from ebdt_tools import require_module
from test_cli_transfer import cli  # ``ebdt ARGS`` in-process

from ebdt.nodes import io
from ebdt.nodes.correspondence.fit import fit_source_to_target
from ebdt.nodes.correspondence.pairing import triangle_correspondence
from ebdt.nodes.geometry import gradients
from ebdt.nodes.reconstruct import GradientSolver
from ebdt.nodes.synthetic.pieces import PiecedCreature, piece_errors, pieced_creature
from ebdt.nodes.transfer import DeformationTransfer, GradientSystem, UnconstrainedVertexError
from ebdt.nodes.types import Mesh

FRAMES = 12
TUNING = [(False, 0), (True, 1), (True, 2)]
HELD_OUT = [(True, 7), (True, 11)]


@functools.cache
def case(variety: bool, seed: int, loose: int = 12, spin: float = 35.0) -> PiecedCreature:
    return pieced_creature(seed=seed, variety=variety, frames=FRAMES, loose=loose, spin=spin)


def errors(c: PiecedCreature, X: np.ndarray, i: int) -> dict[str, float]:
    """Frame i's errors (fractions of the diagonal) once the body's offset is removed."""
    T = c.truth[i]
    centroid, loose = piece_errors(c, X, i)
    piece, true_piece = X[c.piece], T[c.piece]
    shape = piece - piece.mean(axis=0) - (true_piece - true_piece.mean(axis=0))
    return {
        "centroid": centroid,
        "shape": np.linalg.norm(shape, axis=1).max() / c.diagonal,
        "loose": loose,
    }


def worst_transfer(c: PiecedCreature, transfer: DeformationTransfer) -> dict[str, float]:
    per_frame = [errors(c, transfer.transfer(c.source[i]), i) for i in range(FRAMES)]
    return {k: max(e[k] for e in per_frame) for k in per_frame[0]}


@pytest.mark.parametrize(("variety", "seed"), TUNING + HELD_OUT)
def test_identity_piece_rides_on_the_head_and_loose_vertices_on_their_faces(
    variety: bool, seed: int
) -> None:
    c = case(variety, seed)
    worst = worst_transfer(c, DeformationTransfer(c.source_ref, c.target))
    assert worst["centroid"] <= 0.01, worst  # the bar: 1 % of the diagonal
    assert worst["shape"] <= 0.01, worst  # its own turn in the socket is kept
    assert worst["loose"] <= 0.02, worst


def test_markers_piece_rides_on_the_head() -> None:
    c = case(False, 0)
    body_markers = np.linspace(0, len(c.body) - 1, 40).astype(np.int64)
    chosen = np.concatenate([body_markers, c.piece[::40]])
    markers = np.column_stack([chosen, chosen])
    fitted = fit_source_to_target(c.source_ref, c.target, markers)
    pairs = triangle_correspondence(Mesh(fitted, c.source_ref.faces), c.target)
    worst = worst_transfer(c, DeformationTransfer(c.source_ref, c.target, pairs))
    assert worst["centroid"] <= 0.01, worst
    assert worst["loose"] <= 0.02, worst


def test_option_source_follows_the_source_piece_exactly_on_the_source_itself() -> None:
    # target = source: the source piece's own motion is the truth, for both options
    c = case(False, 0, loose=0)
    for pieces in ("ride", "source"):
        transfer = DeformationTransfer(c.source_ref, c.source_ref, pieces=pieces)
        for i in (3, 7):
            X, S = transfer.transfer(c.source[i]), c.source[i]
            X = X + (S[c.body] - X[c.body]).mean(axis=0)
            np.testing.assert_allclose(X[c.piece], S[c.piece], atol=1e-6 * c.diagonal)


@pytest.mark.parametrize(("variety", "seed"), [TUNING[0], HELD_OUT[0]])
def test_reconstruct_rides_pieces_on_the_reconstructed_body(variety: bool, seed: int) -> None:
    # a frame's own gradients reconstruct it, wherever the placement put the piece
    c = case(variety, seed)
    solver = GradientSolver(c.target)
    for i in (2, 9):
        G = gradients(c.target.vertices, c.truth[i], c.target.faces)
        placement = c.truth[i].copy()
        placement[c.piece] += 0.3 * c.diagonal  # a piece flown off (today's transfer)
        placement[c.loose] = 0.0
        X = solver.solve(G, placement)
        offset = (placement[c.body] - c.truth[i][c.body]).mean(axis=0)
        np.testing.assert_allclose(X - offset, c.truth[i], atol=1e-7 * c.diagonal)
    # "placement" keeps each piece at its centroid in the placement instead
    keep = GradientSolver(c.target, pieces="placement").solve(G, placement)
    np.testing.assert_allclose(
        keep[c.piece].mean(axis=0), placement[c.piece].mean(axis=0), atol=1e-9
    )


def test_loose_vertices_keep_their_index_and_the_solve_runs() -> None:
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2)
    V = np.vstack([sphere.vertices[:5], [[0.0, 0.0, 1.3]], sphere.vertices[5:]])
    F = np.where(sphere.faces >= 5, sphere.faces + 1, sphere.faces)  # vertex 5 is loose
    mesh = Mesh(V, F, "ball")
    system = GradientSystem(mesh)
    assert system.loose.tolist() == [5]
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    X = system.solve(np.broadcast_to(R, (len(F), 3, 3)))
    surface = np.delete(np.arange(len(V)), 5)
    centre = V[surface].mean(axis=0)
    np.testing.assert_allclose(X, (V - centre) @ R.T + centre, atol=1e-9)


def test_a_vertex_only_in_faces_without_correspondence_is_still_named() -> None:
    c = case(False, 0, loose=0)
    pairs = np.column_stack([np.arange(100)] * 2)
    with pytest.raises(UnconstrainedVertexError, match="only in faces without correspondence"):
        DeformationTransfer(c.source_ref, c.target, pairs)


# ------------------------------------------------------------------ end to end, every format


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict:
    folder = tmp_path_factory.mktemp("pieced")
    c = pieced_creature(seed=3, variety=True, frames=8, loose=5, spin=30.0, resolution=1)
    io.write_mesh(folder / "source_ref.obj", c.source_ref)
    io.write_mesh(folder / "target.obj", c.target)
    for i in range(len(c.source)):
        io.write_obj(folder / "source" / f"walk_{i:02d}.obj", c.source[i], c.source_ref.faces)
    for i in (2, 5):
        io.write_obj(folder / "examples" / f"key_{i:02d}.obj", c.truth[i], c.target.faces)
    return {"folder": folder, "case": c, "out": tmp_path_factory.mktemp("results")}


@pytest.mark.parametrize(
    ("method", "format", "pattern"),
    [
        ("dt", "obj", "frame_*.obj"),
        ("dt", "glb", "animation.glb"),
        ("ebdt", "pc2", "frames.pc2"),
        ("pyun", "ply", "frame_*.ply"),
        ("ebdt", "usd", "animation.usd"),
    ],
)
def test_cli_every_path_and_format(files: dict, method: str, format: str, pattern: str) -> None:
    if format == "usd":
        require_module("pxr", "usd")  # usd-core: skip without it, fail where required
    c, out = files["case"], files["out"] / f"{method}-{format}"
    examples = ["--examples", "examples"] if method != "dt" else []
    status, _, err = cli(
        "transfer", "--method", method, "--source-ref", "source_ref.obj",
        "--source", "source/walk_*.obj", "--target", "target.obj", *examples,
        "--format", format, "--out", out, "--no-cache", "--backend", "sequential", "-q",
        cwd=files["folder"],
    )  # fmt: skip
    assert status == 0, err
    assert "has 5 vertices in no face: they ride with the surface" in err
    frames = io.read_frames(str(out / pattern), lazy=False)
    assert sorted(frames) == list(range(len(c.source)))
    for i in frames:
        X = np.asarray(frames[i], dtype=np.float64)
        assert X.shape == c.truth[i].shape
        e = errors(c, X, i)
        assert e["centroid"] <= 0.01 and e["loose"] <= 0.02, (i, e)


def rigid_fit(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t minimizing ||A R^T + t − B|| (Kabsch, with numpy's SVD)."""
    a, b = A.mean(axis=0), B.mean(axis=0)
    U, _, Wt = np.linalg.svd((A - a).T @ (B - b))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Wt))])
    R = (U @ D @ Wt).T
    return R, b - a @ R.T


def test_a_piece_on_a_piece_rides_on_it() -> None:
    # a bead on top of the head's sphere (a piece riding on a piece), both carried by the
    # head: the bead's truth is the sphere's rigid motion (fitted here) applied to it
    import trimesh

    c = case(True, 2, loose=0, spin=0.0)
    bead = trimesh.creation.icosphere(subdivisions=1)
    rests = {}
    for who, mesh in (("source", c.source_ref), ("target", c.target)):
        sphere = mesh.vertices[c.piece]
        radius = np.ptp(sphere[:, 1]) / 2
        top = sphere[np.argmax(sphere[:, 1])]
        rests[who] = top + [0.0, 0.45 * radius, 0.0] + 0.4 * radius * bead.vertices
    faces = np.vstack([c.target.faces, bead.faces + len(c.target.vertices)])

    def carried(who: str, motion: np.ndarray, rest: Mesh) -> np.ndarray:
        out = []
        for i in range(FRAMES):
            R, t = rigid_fit(rest.vertices[c.piece], motion[i][c.piece])
            out.append(np.vstack([motion[i], rests[who] @ R.T + t]))
        return np.array(out)

    source = carried("source", c.source, c.source_ref)
    truth = carried("target", c.truth, c.target)
    source_ref = Mesh(np.vstack([c.source_ref.vertices, rests["source"]]), faces)
    target = Mesh(np.vstack([c.target.vertices, rests["target"]]), faces)
    transfer = DeformationTransfer(source_ref, target)
    assert transfer.system.component_count == 3
    bead_index = np.arange(len(c.target.vertices), len(target.vertices))
    diagonal = c.diagonal
    for i in range(FRAMES):
        X = transfer.transfer(source[i])
        X = X + (truth[i][c.body] - X[c.body]).mean(axis=0)
        gap = np.linalg.norm(X[bead_index].mean(0) - truth[i][bead_index].mean(0))
        assert gap / diagonal <= 0.01, (i, gap / diagonal)
