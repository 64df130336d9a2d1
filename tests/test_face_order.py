"""`correspondence.identity` up to face order: a target written with its faces shuffled,
each polygon starting at another corner, and grouped by material as Blender's OBJ
exporter writes it, is the source's own mesh.

Truth is built here: the OBJ text of the permuted target is written by the test (shuffled
``f`` lines, cyclically rotated corners, ``o`` / ``usemtl`` lines), and the result must be
the unpermuted run's vertices, with the permuted file's own ``f`` / ``usemtl`` / ``g`` /
``o`` lines.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_cli_transfer import cli as cli_with_output

from ebdt.nodes import io, synthetic
from ebdt.nodes.correspondence import CorrespondenceError, correspondence_identity
from ebdt.nodes.correspondence.face_order import match_faces, match_rows, same_connectivity
from ebdt.nodes.types import Mesh, Surface

FRAMES = 4
MATERIALS = ("Skin", "Cloth", "Eyes")
FACE_LINES = ("f ", "usemtl ", "g ", "o ")


def blender_obj(path: Path, V: np.ndarray, polygons: list[list[int]], groups: list[int]) -> None:
    """An OBJ as Blender writes one object: ``o``, the vertices, then the polygons grouped
    by material (``usemtl`` before each run), 1-based corners."""
    lines = ["# Blender 4.2.0", "o Creature"]
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in V.tolist()]
    lines.append("s 0")
    current = None
    for polygon, group in zip(polygons, groups, strict=True):
        if group != current:
            lines.append(f"usemtl {MATERIALS[group]}")
            current = group
        lines.append("f " + " ".join(str(v + 1) for v in polygon))
    path.write_text("\n".join(lines) + "\n")


def shuffled(polygons: np.ndarray | list[list[int]], seed: int, rotations: list[int] | None = None):
    """(the polygons reordered by material and shuffled, each cyclically rotated; their
    material; the permutation: new polygon j is old polygon order[j])."""
    rng = np.random.default_rng(seed)
    material = rng.integers(0, len(MATERIALS), len(polygons))
    order = np.lexsort((rng.random(len(polygons)), material))  # by material, shuffled within
    turns = rng.integers(0, 4, len(polygons)) if rotations is None else rotations
    out = [list(np.roll(polygons[i], -int(turns[i]))) for i in order]
    return out, [int(material[i]) for i in order], order


def face_lines(path: Path) -> list[str]:
    return [line for line in path.read_text().splitlines() if line.startswith(FACE_LINES)]


def cli(*args: str | Path, cwd: Path) -> tuple[int, str]:
    """``ebdt ARGS`` in-process: (exit status, stderr)."""
    status, _, err = cli_with_output(*args, cwd=cwd)
    return status, err


def transfer(folder: Path, target: str, out: str, *more: str) -> tuple[int, str]:
    return cli(
        "transfer",
        *("--source-ref", "source_ref.obj", "--source", "source/walk_*.obj"),
        *("--target", target, "--out", str(outputs(folder) / out)),
        *("--cache", str(outputs(folder) / "cache"), "--backend", "sequential", "-q"),
        *more,
        cwd=folder,
    )


def assert_ran(outcome: tuple[int, str]) -> None:
    status, err = outcome
    assert status == 0, err


def outputs(folder: Path) -> Path:
    """Where the runs of the inputs in ``folder`` write: beside it, not inside it."""
    return folder.with_name(folder.name + "-out")


def both_runs(folder: Path, plain: str, permuted: str, out: str, *more: str):
    """The frames of a run onto ``plain`` and of one onto ``permuted`` (the same mesh),
    after checking both ran; ``{file name: (V, 3)}`` each."""
    assert_ran(transfer(folder, plain, f"{out}-plain", "--method", "dt", *more))
    assert_ran(transfer(folder, permuted, out, "--method", "dt", *more))
    first, second = results(folder, f"{out}-plain"), results(folder, out)
    assert first.keys() == second.keys() and len(first) == FRAMES
    return first, second


def results(folder: Path, out: str) -> dict[str, np.ndarray]:
    files = sorted((outputs(folder) / out).glob("frame_*.obj"))
    assert files, f"no frames in {out}"
    return {f.name: io.read_obj_vertices(f) for f in files}


def diagonal(V: np.ndarray) -> float:
    return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))


# ------------------------------------------------------------------ matching, in arrays


def test_match_rows_pairs_each_row_once_even_repeated():
    A = np.array([[1, 2, 3], [4, 5, 6], [1, 2, 3]])
    B = np.array([[4, 5, 6], [1, 2, 3], [7, 8, 9], [1, 2, 3]])
    s, t, matched = match_rows(A, B)
    assert matched.tolist() == [True, True, True]
    assert sorted(zip(s.tolist(), t.tolist(), strict=True)) == [(0, 1), (1, 0), (2, 3)]


def test_match_faces_finds_the_permutation_of_shuffled_rotated_triangles():
    creature = synthetic.creature(frames=2, resolution=1)
    F = creature.target.faces
    polygons, _, order = shuffled(F, seed=3)
    G = np.array(polygons)
    match = match_faces(creature.target, Mesh(creature.target.vertices, G))
    assert match.target_of is not None
    assert same_connectivity(creature.target, Mesh(creature.target.vertices, G))
    G[0] = G[0, ::-1]
    assert not same_connectivity(creature.target, Mesh(creature.target.vertices, G))
    # the truth: new face j is old face order[j], so old face i is new face inverse[i]
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    assert np.array_equal(match.target_of, inverse)


def test_a_rotated_quad_with_another_fan_pairs_within_its_polygon():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0.3]], float)
    quads = np.array([[0, 1, 2, 3], [1, 4, 5, 2]])
    source = Mesh.from_surface(V, Surface(np.full(2, 4), quads.ravel()))
    turned = [[2, 3, 0, 1], [4, 5, 2, 1]]  # polygon 0: same diagonal; polygon 1: the other
    target = Mesh.from_surface(V, Surface(np.full(2, 4), np.ravel(turned)))
    match = match_faces(source, target)
    assert match.target_of is not None and match.refanned == 1
    # polygon 0's triangles are the same triangles: (0 1 2) is (2 0 1), (0 2 3) is (2 3 0)
    assert match.target_of[:2].tolist() == [1, 0]
    assert sorted(match.target_of[2:].tolist()) == [2, 3]  # within polygon 1


def test_mixed_polygons_match_and_a_reversed_quad_is_named():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0.3]], float)
    counts, corners = [4, 3, 3], [0, 1, 2, 3, 1, 4, 5, 1, 5, 2]
    source = Mesh.from_surface(V, Surface(counts, corners), "s.obj")
    target = Mesh.from_surface(V, Surface([3, 4, 3], [5, 2, 1, 3, 0, 1, 2, 4, 5, 1]), "t.obj")
    match = match_faces(source, target)
    assert match.target_of is not None and match.refanned == 1
    assert sorted(match.target_of[:2].tolist()) == [1, 2]  # the quad's two triangles
    assert match.target_of[2:].tolist() == [3, 0]  # (1 4 5) is (4 5 1); (1 5 2) is (5 2 1)
    flipped = Mesh.from_surface(V, Surface([3, 4, 3], [5, 2, 1, 3, 2, 1, 0, 4, 5, 1]), "t.obj")
    with pytest.raises(CorrespondenceError, match="face 0 .* is reversed in the target t.obj"):
        correspondence_identity(source=source, target=flipped)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ("reverse", ["face 5", "reversed", "Recalculate Outside"]),
        ("renumber", ["not a face of", "vertices in another order", "--markers"]),
        ("drop", ["different meshes", "1807 triangles", "--markers"]),
    ],
)
def test_another_mesh_is_refused_with_what_to_do(change, words):
    creature = synthetic.creature(frames=2, resolution=1)
    F = creature.target.faces.copy()
    if change == "reverse":
        F[5] = F[5, ::-1]
    elif change == "renumber":  # two vertices swapped: a different vertex order
        F = np.where(F == 0, -1, np.where(F == 1, 0, F))
        F[F == -1] = 1
    else:
        F = F[:-1]
    target = Mesh(creature.target.vertices, F, "target.obj")
    with pytest.raises(CorrespondenceError) as caught:
        correspondence_identity(source=creature.source_ref, target=target)
    message = str(caught.value)
    assert "\n" not in message
    for word in words:
        assert word in message, message


# ------------------------------------------------------------------ end to end, in files


@pytest.fixture(scope="module")
def creature_files(tmp_path_factory):
    """The creature as OBJ files, its target also written permuted (Blender's way)."""
    folder = tmp_path_factory.mktemp("faceorder")
    creature = synthetic.creature(frames=FRAMES, resolution=1)
    io.write_mesh(folder / "source_ref.obj", creature.source_ref)
    for n in creature.source:
        io.write_obj(
            folder / "source" / f"walk_{n:02d}.obj", creature.source[n], creature.source_ref.faces
        )
    T = creature.target.vertices
    F = creature.target.faces
    blender_obj(folder / "target.obj", T, F.tolist(), [0] * len(F))
    polygons, materials, _ = shuffled(F, seed=1)
    blender_obj(folder / "target_shuffled.obj", T, polygons, materials)
    for number, example in creature.examples.items():  # examples in the target's order
        blender_obj(folder / f"key_{number:02d}.obj", example, polygons, materials)
        blender_obj(folder / f"plain_key_{number:02d}.obj", example, F.tolist(), [0] * len(F))
    return folder, creature


def test_a_shuffled_target_gives_the_unshuffled_result(creature_files):
    folder, creature = creature_files
    plain, permuted = both_runs(folder, "target.obj", "target_shuffled.obj", "shuffled")
    scale = diagonal(creature.target.vertices)
    for name in plain:
        assert np.abs(plain[name] - permuted[name]).max() <= 1e-9 * scale, name
        assert face_lines(outputs(folder) / "shuffled" / name) == face_lines(
            folder / "target_shuffled.obj"
        )


def test_ebdt_with_examples_in_the_targets_order(creature_files):
    folder, creature = creature_files
    keys = [a for n in creature.examples for a in ("--example", f"{n}=plain_key_{n:02d}.obj")]
    assert_ran(transfer(folder, "target.obj", "ebdt-plain", "--method", "ebdt", *keys))
    keys = [a for n in creature.examples for a in ("--example", f"{n}=key_{n:02d}.obj")]
    status, err = transfer(
        folder, "target_shuffled.obj", "ebdt-shuffled", "--method", "ebdt", *keys
    )
    assert status == 0, err
    plain, permuted = results(folder, "ebdt-plain"), results(folder, "ebdt-shuffled")
    scale = diagonal(creature.target.vertices)
    for name in plain:
        assert np.abs(plain[name] - permuted[name]).max() <= 1e-9 * scale, name


@pytest.mark.parametrize("format", ["ply", "glb", "usd", "npz"])
def test_every_format_keeps_the_targets_face_order(creature_files, format):
    """The written mesh has the shuffled target's faces, in its order (read back by the
    format's reader, or pxr for the material subsets of a USD)."""
    if format == "usd":
        pytest.importorskip("pxr")
    folder, _ = creature_files
    out = f"format-{format}"
    status, err = transfer(folder, "target_shuffled.obj", out, "--method", "dt", "--format", format)
    assert status == 0, err
    polygons = [line.split()[1:] for line in face_lines(folder / "target_shuffled.obj")]
    corners = np.array([[int(c) - 1 for c in p] for p in polygons if p and p[0].isdigit()])
    materials = [line.split()[1] for line in face_lines(folder / "target_shuffled.obj")
                 if line.startswith("usemtl")]  # fmt: skip
    assert len(materials) == len(MATERIALS)  # one run per material, as Blender writes
    written = outputs(folder) / out
    if format == "npz":
        assert np.array_equal(io.read_npz_faces(written / "frames.npz"), corners)
        return
    path = {"ply": written / "frame_000.ply"}.get(format, written / f"animation.{format}")
    assert np.array_equal(io.read_mesh(path).faces, corners)
    if format == "usd":
        from pxr import Usd, UsdGeom

        stage = Usd.Stage.Open(str(path))
        mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
        assert np.array_equal(np.array(mesh.GetFaceVertexIndicesAttr().Get()), corners.ravel())
        subsets = {
            s.GetPrim().GetName(): np.array(s.GetIndicesAttr().Get())
            for s in UsdGeom.Subset.GetAllGeomSubsets(mesh)
        }
        lines = face_lines(folder / "target_shuffled.obj")
        material_of, current = [], None
        for line in lines:  # the material of each polygon, as the file says
            if line.startswith("usemtl"):
                current = line.split()[1]
            elif line.startswith("f "):
                material_of.append(current)
        for name in MATERIALS:
            expected = [i for i, m in enumerate(material_of) if m == name]
            assert np.array_equal(subsets[name], expected), name


# ------------------------------------------------------------------ quads


def tube(rings: int = 6, segments: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A quad tube along z: vertices (rings·segments, 3), quads (Q, 4) outward."""
    angle = 2 * np.pi * np.arange(segments) / segments
    V = np.array([[np.cos(a), np.sin(a), z] for z in range(rings) for a in angle], float)
    quads = [
        [r * segments + s, r * segments + (s + 1) % segments,
         (r + 1) * segments + (s + 1) % segments, (r + 1) * segments + s]
        for r in range(rings - 1) for s in range(segments)
    ]  # fmt: skip
    return V, np.array(quads)


def bend(V: np.ndarray, amount: float) -> np.ndarray:
    """The tube bent about the y axis, more with height (a non-affine motion)."""
    theta = amount * V[:, 2] / V[:, 2].max()
    x, z = V[:, 0], V[:, 2]
    return np.column_stack(
        [x * np.cos(theta) + z * np.sin(theta), V[:, 1], -x * np.sin(theta) + z * np.cos(theta)]
    )


def similarity(n: int) -> np.ndarray:
    """Frame n's rotation about (1, 2, 2)/3 by 0.4 n rad, scaled by 1 + 0.1 n, (3, 3)."""
    axis, angle = np.array([1.0, 2.0, 2.0]) / 3, 0.4 * n
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rotation = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    return (1 + 0.1 * n) * rotation


@pytest.fixture(scope="module")
def quad_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("quads")
    V, quads = tube()
    blender_obj(folder / "source_ref.obj", V, quads.tolist(), [0] * len(quads))
    (folder / "source").mkdir()
    for n in range(FRAMES):
        blender_obj(
            folder / "source" / f"walk_{n:02d}.obj",
            bend(V, 0.3 * n),
            quads.tolist(),
            [0] * len(quads),
        )
        blender_obj(
            folder / "source" / f"similar_{n:02d}.obj",
            V @ similarity(n).T,
            quads.tolist(),
            [0] * len(quads),
        )
    T = V * [1.0, 1.4, 0.9] + 0.05 * np.sin(3 * V[:, [2, 0, 1]])  # another shape, one mesh
    blender_obj(folder / "target.obj", T, quads.tolist(), [0] * len(quads))
    even, materials, _ = shuffled(quads, seed=2, rotations=[2 * (i % 2) for i in range(len(quads))])
    blender_obj(folder / "target_even.obj", T, even, materials)
    odd, materials, _ = shuffled(
        quads, seed=4, rotations=[1 + 2 * (i % 2) for i in range(len(quads))]
    )
    blender_obj(folder / "target_odd.obj", T, odd, materials)
    return folder, T


def test_quads_shuffled_with_the_same_fan_give_the_same_result(quad_files):
    folder, T = quad_files
    plain, permuted = both_runs(folder, "target.obj", "target_even.obj", "quads-even")
    for name in plain:
        assert np.abs(plain[name] - permuted[name]).max() <= 1e-9 * diagonal(T), name
        assert face_lines(outputs(folder) / "quads-even" / name) == face_lines(
            folder / "target_even.obj"
        )


def test_quads_with_another_fan_are_accepted_and_follow_a_similarity(quad_files):
    """Every quad starts at another corner (its other diagonal): a source moved by a
    similarity S carries the target exactly to S T, whatever the triangles (up to
    placement: deformation transfer's frames, normal included, follow a similarity)."""
    folder, T = quad_files
    source = ("--source", "source/similar_*.obj")
    status, err = transfer(folder, "target_odd.obj", "quads-odd", "--method", "dt", *source)
    assert status == 0, err
    for n, (name, R) in enumerate(sorted(results(folder, "quads-odd").items())):
        truth = T @ similarity(n).T
        offset = R - truth
        assert np.abs(offset - offset.mean(axis=0)).max() <= 1e-9 * diagonal(T), name
        assert face_lines(outputs(folder) / "quads-odd" / name) == face_lines(
            folder / "target_odd.obj"
        )
    # under a bend, the other diagonal changes the result a little, not the shape
    plain, odd = both_runs(folder, "target.obj", "target_odd.obj", "quads-odd-bend")
    for name in plain:
        assert np.abs(plain[name] - odd[name]).max() <= 0.02 * diagonal(T), name
