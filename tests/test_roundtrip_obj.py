"""An OBJ result keeps what an artist keeps of an OBJ target: its ``s`` (smoothing group)
and ``usemtl`` lines in place, an ``mtllib`` that opens from the output folder, and, with
``--precision float32``, coordinates no longer than their float32 needs.

The truths: the target written as text by the test (``test_roundtrip_glb.grid_target``,
with ``s off`` and ``s 2`` runs added here), its lines filtered by a plain loop, the .mtl
opened through the written ``mtllib`` path, and numpy's float32 rounding.
"""

from __future__ import annotations

import contextlib
import io as text_io
from pathlib import Path

import numpy as np
import pytest
from test_roundtrip_glb import bend, grid_target

from ebdt.nodes import io
from ebdt.runner.cli import main as ebdt_main

NUMBERS = [1, 2, 3]


def state_lines(path: Path, head: str) -> list[tuple[int, str]]:
    """(number of ``f`` lines before it, the line) of each ``head`` line of an OBJ file."""
    found, faces = [], 0
    for line in path.read_text().splitlines():
        if line.startswith("f "):
            faces += 1
        elif line.split(" ", 1)[0] == head:
            found.append((faces, line))
    return found


def scene(tmp_path: Path) -> Path:
    """``in/``: the grid as source (reference and bent frames) and as target, whose ``s``
    lines change inside a material (``s 1``, ``s off``, ``s 2``)."""
    target = grid_target(tmp_path / "in")
    lines = target.read_text().splitlines()
    faces = [k for k, line in enumerate(lines) if line.startswith("f ")]
    lines.insert(faces[3], "s off")
    lines.insert(faces[10] + 1, "s 2")
    target.write_text("\n".join(lines) + "\n")
    V = io.read_obj_vertices(target)
    F = io.read_obj_faces(target)
    io.write_obj(tmp_path / "in" / "source_ref.obj", V, F)
    for n in NUMBERS:
        io.write_obj(tmp_path / "in" / "source" / f"frame_{n:03d}.obj", bend(V, n), F)
    return target


def transfer(tmp_path: Path, out: str, *extra: str) -> Path:
    """``ebdt transfer --method dt`` on ``scene``; the output folder."""
    folder = tmp_path / "in"
    err = text_io.StringIO()
    args = [
        "transfer", "--method", "dt",
        "--source-ref", folder / "source_ref.obj",
        "--source", folder / "source" / "frame_*.obj",
        "--target", folder / "grid.obj",
        "--out", tmp_path / out, "--no-cache", "--backend", "sequential", "-q", *extra,
    ]  # fmt: skip
    with contextlib.redirect_stdout(text_io.StringIO()), contextlib.redirect_stderr(err):
        try:
            ebdt_main([str(a) for a in args])
        except SystemExit as exit:
            assert exit.code in (0, None), err.getvalue()
    return tmp_path / out


def test_obj_keeps_smoothing_materials_and_a_reachable_mtllib(tmp_path):
    target = scene(tmp_path)
    out = transfer(tmp_path, "out")
    for n in NUMBERS:
        written = out / f"frame_{n:03d}.obj"
        for head in ("s", "usemtl", "g", "o", "mtllib"):
            assert state_lines(written, head) == state_lines(target, head), (n, head)
        [(_, mtllib)] = state_lines(written, "mtllib")
        library = out / mtllib.split(" ", 1)[1]  # opens from the output folder: a copy
        assert library.read_bytes() == (target.parent / "grid.mtl").read_bytes()
    assert {line for _, line in state_lines(target, "s")} == {"s 1", "s off", "s 2"}


def test_float32_precision_is_shorter_and_reads_back_as_float32(tmp_path):
    scene(tmp_path)
    exact, short = (
        transfer(tmp_path, "exact"),
        transfer(tmp_path, "short", "--precision", "float32"),
    )
    before = sum((exact / f"frame_{n:03d}.obj").stat().st_size for n in NUMBERS)
    after = sum((short / f"frame_{n:03d}.obj").stat().st_size for n in NUMBERS)
    assert after < 0.85 * before, (before, after)  # 17 digits a coordinate down to <= 9
    for n in NUMBERS:
        V64 = io.read_obj_vertices(exact / f"frame_{n:03d}.obj")
        V32 = io.read_obj_vertices(short / f"frame_{n:03d}.obj")
        # read back as float32 (as a DCC stores them), the very float32 of the exact values
        assert np.array_equal(V32.astype(np.float32), V64.astype(np.float32)), n
        assert not np.array_equal(V32, V64), n  # and shortened
        # nothing else changed: the same lines but v
        other = [
            [line for line in (folder / f"frame_{n:03d}.obj").read_text().splitlines()
             if not line.startswith("v ")]
            for folder in (exact, short)
        ]  # fmt: skip
        assert other[0] == other[1], n


def test_unknown_precision_is_refused(tmp_path):
    mesh = io.read_mesh(grid_target(tmp_path / "in"))
    with pytest.raises(ValueError, match="precision must be one of float64, float32"):
        io.write_frames(
            {1: mesh.vertices}, mesh.faces, tmp_path / "out", mesh=mesh, precision="f16"
        )
