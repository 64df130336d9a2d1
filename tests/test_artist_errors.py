"""Refusals of an input mesh an artist can act on: the real ``ebdt transfer`` command on
bad meshes prints one line that names the file and what to do in Blender, and nothing
about ebdt's own code (no node setup, no source path, no rerun note)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ebdt.nodes import io, synthetic

EBDT = Path(sys.executable).with_name("ebdt")
INTERNALS = ("setup", "rerun", ".py:", "Traceback", "raised at", "input files:")


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """A source (reference and frames) and a sound target, written as OBJ files."""
    folder = tmp_path_factory.mktemp("shot")
    creature = synthetic.creature(frames=3, resolution=1)
    io.write_mesh(folder / "source_ref.obj", creature.source_ref)
    for n in creature.source:
        io.write_obj(
            folder / "source" / f"walk_{n:02d}.obj", creature.source[n], creature.source_ref.faces
        )
    return folder, creature


def ebdt_transfer(folder: Path, target: Path, source: str = "source/walk_*.obj") -> tuple[int, str]:
    """The installed ``ebdt transfer`` command: (exit status, stderr)."""
    done = subprocess.run(
        [str(EBDT), "transfer", "--source-ref", "source_ref.obj", "--source", source,
         "--target", str(target), "--out", str(folder.parent / f"{folder.name}-{target.stem}"),
         "--cache", str(folder.parent / f"{folder.name}-cache"), "--backend", "sequential", "-q"],
        cwd=folder, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    return done.returncode, done.stderr


def refusal(stderr: str) -> str:
    """The error line of a run's stderr, after checking it is the only one."""
    errors = [line for line in stderr.splitlines() if line.startswith("error")]
    assert len(errors) == 1, stderr
    (line,) = errors
    assert stderr.rstrip().endswith(line), stderr  # nothing after it
    for word in INTERNALS:
        assert word not in line, line
    return line


def assert_refused(folder: Path, target: Path, words: tuple[str, ...], **source: str) -> None:
    """``ebdt transfer`` onto ``target`` exits 1 with one error line holding ``words``."""
    status, err = ebdt_transfer(folder, target, **source)
    line = refusal(err)
    assert status == 1, err
    for word in words:
        assert word in line, line


def target_with(folder: Path, creature, name: str, faces: np.ndarray, V=None) -> Path:
    path = folder / name
    io.write_obj(path, creature.target.vertices if V is None else V, faces)
    return path


def test_a_degenerate_face_names_blenders_clean_up(shot):
    folder, creature = shot
    V = creature.target.vertices.copy()
    a, b, c = creature.target.faces[7]
    V[c] = 0.5 * (V[a] + V[b])  # face 7 collapses onto its edge a-b
    assert_refused(
        folder,
        target_with(folder, creature, "flat.obj", creature.target.faces, V),
        ("flat.obj", "face 7", "zero area", "Mesh > Clean Up > Degenerate Dissolve"),
    )


def test_a_flipped_face_names_recalculate_outside(shot):
    folder, creature = shot
    F = creature.target.faces.copy()
    F[12] = F[12, ::-1]
    assert_refused(
        folder,
        target_with(folder, creature, "flipped.obj", F),
        ("flipped.obj", "face 12", "reversed", "Mesh > Normals > Recalculate Outside"),
    )


def test_another_mesh_names_markers_and_modifiers(shot):
    folder, creature = shot
    assert_refused(
        folder,
        target_with(folder, creature, "fewer.obj", creature.target.faces[:-3]),
        (
            "fewer.obj",
            f"{len(creature.target.faces) - 3} triangles",
            "--markers",
            "Apply Modifiers",
        ),
    )


def test_a_vertex_order_from_another_export_is_named(shot):
    """The same faces on renumbered vertices: not in scope of identity (markers are)."""
    folder, creature = shot
    order = np.random.default_rng(0).permutation(len(creature.target.vertices))
    new_index = np.argsort(order)  # vertex v is written as new_index[v]
    V = creature.target.vertices[order]
    path = target_with(folder, creature, "renumbered.obj", new_index[creature.target.faces], V)
    words = ("renumbered.obj", "vertices in another order", "Sort Elements", "--markers")
    assert_refused(folder, path, words)


def test_a_frame_of_another_mesh_names_the_export_settings(shot):
    folder, creature = shot
    other = folder / "other"
    for n in creature.source:
        V = creature.source[n] if n != 1 else creature.source[n][:-1]
        F = creature.source_ref.faces if n != 1 else creature.source_ref.faces[:-40]
        F = F[(F < len(V)).all(axis=1)]
        io.write_obj(other / f"walk_{n:02d}.obj", V, F)
    words = ("walk_01.obj", "the reference", "Apply Modifiers")
    assert_refused(folder, folder / "source_ref.obj", words, source="other/walk_*.obj")


def test_a_face_outside_the_vertices_is_named_with_its_line(shot):
    folder, creature = shot
    text = (folder / "source_ref.obj").read_text() + "f 1 2 99999\n"
    (folder / "broken.obj").write_text(text)
    status, err = ebdt_transfer(folder, folder / "broken.obj")
    line = refusal(err)
    assert status in (1, 2)
    assert "broken.obj" in line and "99999" in line, line
