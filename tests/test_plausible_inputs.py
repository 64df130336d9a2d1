"""Implausible inputs are named: faces that differ from the reference's, NaN and infinite
vertices, zero-area faces (one rule at every scale), and bad lines quoted only in part."""

from __future__ import annotations

import numpy as np
import pytest

from ebdt.nodes import io
from ebdt.nodes.correspondence.marker_files import MarkerError, read_markers
from ebdt.nodes.geometry import DegenerateFaceError
from ebdt.nodes.transfer.system import face_weights
from ebdt.nodes.types import EXCERPT, Mesh, MeshError


def tetrahedra(count: int = 3) -> Mesh:
    """A strip of tetrahedra: a small closed-ish mesh with distinct faces."""
    V, F = [], []
    for k in range(count):
        base = len(V)
        V += [[k, 0, 0], [k + 1, 0, 0], [k, 1, 0], [k, 0, 1]]
        F += [
            [base, base + 2, base + 1],
            [base, base + 1, base + 3],
            [base, base + 3, base + 2],
            [base + 1, base + 2, base + 3],
        ]
    return Mesh(np.array(V, float), np.array(F))


def write_raw(path, V, F):
    """An OBJ written by hand (the writers refuse what these tests need)."""
    lines = [f"v {x} {y} {z}" for x, y, z in V] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    path.write_text("\n".join(lines) + "\n")


def test_frames_must_have_the_reference_faces(tmp_path):
    mesh = tetrahedra()
    for n in range(3):
        F = mesh.faces.copy()
        if n == 2:
            F[[4, 7]] = F[[7, 4]]
        write_raw(tmp_path / f"frame_{n:03d}.obj", mesh.vertices + n, F)
    frames = io.read_frames(str(tmp_path / "frame_*.obj"), faces=mesh.faces)
    assert np.allclose(frames[1], mesh.vertices + 1)
    with pytest.raises(MeshError, match=r"frame_002\.obj: face 4 is .* reference's face 4"):
        frames[2]
    quads = tmp_path / "quads" / "frame_000.obj"
    quads.parent.mkdir()
    quads.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    fan = np.array([[0, 1, 2], [0, 2, 3]])
    assert np.allclose(io.read_frames(str(quads), faces=fan)[0][2], [1, 1, 0])
    reference = io.read_mesh(quads)  # trimesh splits the quad its own way: still the same
    assert np.allclose(io.read_frames(str(quads), faces=reference.faces)[0][2], [1, 1, 0])
    with pytest.raises(MeshError, match="has 2 triangles"):
        io.read_frames(str(quads), faces=fan[:1])[0]


@pytest.mark.parametrize(("value", "name"), [(np.nan, "NaN"), (np.inf, "infinite")])
def test_nan_and_inf_are_named_with_the_file_and_the_vertex(tmp_path, value, name):
    mesh = tetrahedra()
    V = mesh.vertices.copy()
    V[5, 1] = value
    write_raw(tmp_path / "frame_000.obj", V, mesh.faces)
    with pytest.raises(MeshError, match=rf"frame_000\.obj: vertex 5 is {name}"):
        io.read_frames(str(tmp_path / "frame_*.obj"))[0]
    write_raw(tmp_path / "mesh.obj", V, mesh.faces)
    with pytest.raises(MeshError, match=rf"mesh\.obj line 6: vertex 5 is {name}"):
        io.read_mesh(tmp_path / "mesh.obj")  # a mesh file: its line too
    pc2 = tmp_path / "anim.pc2"
    io.write_pc2(pc2, np.stack([mesh.vertices, mesh.vertices]))
    data = bytearray(pc2.read_bytes())
    data[-4:] = np.float32(value).tobytes()  # the last coordinate of the last frame
    pc2.write_bytes(bytes(data))
    with pytest.raises(MeshError, match=rf"anim\.pc2 \(frame index 1\): vertex 11 is {name}"):
        io.read_frames(str(pc2))[1]


@pytest.mark.parametrize("scale", [1e-20, 1e-8, 1.0, 1e8, 1e20])
def test_zero_area_faces_are_one_named_error_at_every_scale(scale):
    mesh = tetrahedra()
    V = mesh.vertices * scale
    weights = face_weights(Mesh(V, mesh.faces), "area")
    assert np.isfinite(weights).all() and np.allclose(weights, face_weights(mesh, "area"))
    flat = V.copy()
    flat[3] = flat[0] + 1e-9 * (flat[1] - flat[0])  # on the edge 0-1: face 1 is flat
    for weighting in ("area", "pairs"):
        with pytest.raises(DegenerateFaceError, match="face 1 ") as error:
            face_weights(Mesh(flat, mesh.faces), weighting)
        assert list(error.value.faces) == [1]
    exactly = V.copy()
    exactly[3] = exactly[0]
    with pytest.raises(DegenerateFaceError, match="face 1, 2"):
        face_weights(Mesh(exactly, mesh.faces), "area")


def test_errors_quote_only_a_short_escaped_excerpt(tmp_path):
    secret = "root:x:0:0:" + "s" * 200 + "\x1b[31m"
    (tmp_path / "markers.txt").write_text(f"0 0\n{secret}\n")
    with pytest.raises(MarkerError) as error:
        read_markers(tmp_path / "markers.txt")
    message = str(error.value)
    assert "markers.txt:2" in message and secret not in message and "\x1b" not in message
    assert len(message) < 120 + len(str(tmp_path)) and "s" * (EXCERPT + 1) not in message
