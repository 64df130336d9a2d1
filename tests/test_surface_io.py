"""A target's own mesh read and written back: polygons, UV seams, normals, groups, materials.

The truths are files written here line by line (an OBJ as a DCC exports it), parsed back
with plain Python (``float``, ``str.split``), PLY bytes unpacked with ``struct``, GLB
accessors read with pygltflib, and normals known analytically (planes, a sphere, a cube).
"""

from __future__ import annotations

import contextlib
import io as text_io
import struct
from pathlib import Path

import numpy as np
import pygltflib
import pytest

from ebdt.nodes import io
from ebdt.nodes.io.obj import vector_lines
from ebdt.nodes.types import Mesh, MeshError, Surface
from ebdt.runner.cli import main as ebdt_main
from ebdt.runner.types import Frames

# A DCC's export: a mtllib, quads, a triangle, a pentagon, UV seams (vertex 3 has vt 5 in
# one face and vt 7 in the next; vertex 6 has vt 6 and vt 9), vn lines, two groups, two
# materials, each face form (v/vt/vn, v//vn, v/vt, v), and vt lines in odd spellings.
DCC_OBJ = """\
# exported by a DCC
mtllib creature.mtl
o creature
v 0 0 0
v 1 0 0
v 2 0 0
v 0 1 0
v 1 1 0
v 2 1 0
v 3 0.5 0
v 1 2 0
v -0.5 2 0
v 0.5 2.5 0
v 2.5 2 0
vt 0 0
vt 0.5 0
vt 0.5 0.5
vt 0 0.5
vt 1.000 0
vt 1 0.5 0
vt 0.25 0.75
vt 0.125 0.875
vt 0.0625 0.9375
vt 1e-3 0.999
vn 0 0 1
vn 0 0 1
vn 0 0 1
s 1
g body
usemtl skin
f 1/1/1 2/2/1 5/3/1 4/4/1
f 2/2/1 3/5/1 6/6/1 5/3/1
usemtl eyes
f 3/7/2 7/8/2 6/9/2
g head
f 4//3 5//3 8//3 10//3 9//3
f 5/3 6/6 8/10
usemtl skin
f 6 11 8
"""


def polygon_lines(text: str) -> list[str]:
    """The lines that carry the surface: vt, f, g, usemtl, mtllib, in file order."""
    heads = ("vt", "f", "g", "usemtl", "mtllib")
    return [line for line in text.splitlines() if line.split()[:1] and line.split()[0] in heads]


def v_lines(text: str) -> np.ndarray:
    """The ``v`` lines parsed by Python's ``float``: (V, 3)."""
    rows = [line.split()[1:4] for line in text.splitlines() if line.startswith("v ")]
    return np.array([[float(x) for x in row] for row in rows])


def vn_lines(text: str) -> np.ndarray:
    rows = [line.split()[1:4] for line in text.splitlines() if line.startswith("vn ")]
    return np.array([[float(x) for x in row] for row in rows])


@pytest.fixture
def dcc(tmp_path) -> Path:
    path = tmp_path / "creature.obj"
    path.write_text(DCC_OBJ)
    return path


# ------------------------------------------------------------------ reading


def test_read_keeps_polygons_uvs_normals_groups_materials(dcc):
    mesh = io.read_mesh(dcc)
    surface = mesh.surface
    assert surface is not None
    assert mesh.vertices.shape == (11, 3) and mesh.vertices[6].tolist() == [3, 0.5, 0]
    assert surface.counts.tolist() == [4, 4, 3, 5, 3, 3]
    polygons = [0, 1, 4, 3], [1, 2, 5, 4], [2, 6, 5], [3, 4, 7, 9, 8], [4, 5, 7], [5, 10, 7]
    assert surface.corners.tolist() == sum(polygons, [])
    uv = [0, 1, 2, 3, 1, 4, 5, 2, 6, 7, 8, -1, -1, -1, -1, -1, 2, 5, 9, -1, -1, -1]
    assert surface.uv_corners.tolist() == uv
    assert surface.normal_corners.tolist() == [0] * 8 + [1] * 3 + [2] * 5 + [-1] * 6
    assert surface.normal_count == 3
    assert surface.uvs[9].tolist() == [1e-3, 0.999] and surface.uvs[5].tolist() == [1, 0.5]
    assert surface.uv_text == "".join(line + "\n" for line in DCC_OBJ.splitlines() if "vt" in line)
    assert surface.groups == ("creature", "body", "head")
    assert surface.polygon_groups.tolist() == [1, 1, 1, 2, 2, 2]
    assert surface.materials == ("skin", "eyes")
    assert surface.polygon_materials.tolist() == [0, 0, 1, 1, 1, 0]
    assert surface.libraries == ("creature.mtl",)
    # faces: the fan triangulation, polygon after polygon
    assert mesh.faces.tolist()[:2] == [[0, 1, 4], [0, 4, 3]]
    assert mesh.faces.tolist()[5:8] == [[3, 4, 7], [3, 7, 9], [3, 9, 8]]
    assert np.array_equal(mesh.faces, surface.triangles())


def test_negative_indices_crlf_tabs_and_indentation(tmp_path):
    path = tmp_path / "odd.obj"
    text = "v 0 0 0\r\nv 1 0 0\r\n  v 1 1 0\r\nvt 0 0\r\nvt 1 1\r\nf\t-3/-2 -2/-1  -1/-1\r\n"
    path.write_bytes(text.encode() + b"v 5 5 5\nf 1 2 -1")
    mesh = io.read_mesh(path)
    assert mesh.vertices.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [5, 5, 5]]
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 1, 3]]
    assert mesh.surface is not None
    assert mesh.surface.uv_corners.tolist() == [0, 1, 1, -1, -1, -1]
    assert mesh.surface.uv_text == "vt 0 0\nvt 1 1\n"
    assert np.array_equal(io.read_obj_faces(path), mesh.faces)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("f 1 2 x", "line 5: bad face"),
        ("f 1 2", "line 5: a face needs 3 vertices"),
        ("f 1 2 9", "line 5: vertex index 9 is outside 1..4"),
        ("f 1/7 2/1 3/1", "line 5: texture index 7 is outside 1..1"),
        ("f 1 -5 3", "line 5: vertex index -5 is outside"),
        ("f 1 0 3", "line 5: bad face .index 0."),
        ("f 1/1/1/1 2 3", "line 5: bad face .more than v/vt/vn."),
        ("f /1 2 3", "line 5: bad face .a corner without a vertex index."),
        ("f 1 2- 3", "line 5: bad face .misplaced sign."),
    ],
)
def test_errors_name_file_and_line(tmp_path, line, message):
    path = tmp_path / "broken.obj"
    path.write_text(f"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n{line}\nvt 0 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=rf"broken\.obj {message}"):
        io.read_mesh(path)
    if "texture" not in message:  # frames check their faces through the same parser
        with pytest.raises(MeshError, match=rf"broken\.obj {message}"):
            io.read_obj_faces(path)


@pytest.mark.parametrize("chunk", [1, 7, 16, 100])
def test_face_lines_parsed_in_chunks_give_the_same_faces_and_errors(tmp_path, monkeypatch, chunk):
    """Face lines are parsed a chunk of bytes at a time (``obj._CHUNK``): chunks cut
    anywhere give the faces of one pass, and an error the same line."""
    from ebdt.nodes.io import obj

    rng = np.random.default_rng(3)
    counts = rng.integers(3, 7, 60)
    corners = [rng.choice(40, size=n, replace=False) + 1 for n in counts]
    vertices = "".join(f"v {x} {y} {z}\n" for x, y, z in rng.random((40, 3)))
    faces = "".join("f " + " ".join(map(str, c)) + "\n" for c in corners)
    path = tmp_path / "chunks.obj"
    path.write_text(vertices + faces)
    whole = io.read_mesh(path)
    monkeypatch.setattr(obj, "_CHUNK", chunk)
    chunked = io.read_mesh(path)
    assert np.array_equal(chunked.faces, whole.faces)
    assert np.array_equal(chunked.surface.counts, counts)
    bad = faces.splitlines()
    bad[37] = "f 1 2 99"
    path.write_text(vertices + "\n".join(bad) + "\n")
    with pytest.raises(MeshError, match=r"chunks\.obj line 78: vertex index 99"):
        io.read_mesh(path)


def test_a_nan_vertex_is_named_by_its_line(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("# a comment\nv 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"nan\.obj line 3: vertex 1 is NaN: 'v nan 0 0'"):
        io.read_mesh(path)


def test_bad_vt_and_v_lines_are_named(tmp_path):
    path = tmp_path / "uv.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 zero\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"uv\.obj line 4: bad texture coordinate 'vt 0 zero'"):
        io.read_mesh(path)
    path.write_text("v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"uv\.obj line 2: a vertex needs 3 or more numbers"):
        io.read_mesh(path)
    # one line short, another long: the totals agree, the lines do not
    path.write_text("v 0 0 0 1\nv 1 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"uv\.obj line 2: a vertex needs 3 or more numbers"):
        io.read_obj_vertices(path)


def test_extra_values_and_indentation_are_read_as_arrays(tmp_path):
    """``v x y z r g b`` (colours), ``vt u v w`` and indented lines: the values written here."""
    path = tmp_path / "extra.obj"
    path.write_text("v 0 0 0 1 0 0\n  v 1 0 0 0 1 0\n\tv 0 1 0.5 0 0 1\n")
    with path.open("a") as handle:
        handle.write("vt 0.5 0.25 0\nvt 1 1\nf 1/1 2/2 3/1\n")
    mesh = io.read_mesh(path)
    assert mesh.vertices.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0.5]]
    assert mesh.surface is not None and mesh.surface.uvs.tolist() == [[0.5, 0.25], [1, 1]]
    assert mesh.surface.uv_text == "vt 0.5 0.25 0\nvt 1 1\n"


def test_seam_obj_that_trimesh_could_not_keep_in_order(tmp_path):
    """UV seams made trimesh split vertices; ebdt reads the file's vertices as they are."""
    V, surface = quad_grid(4, 3)
    path = tmp_path / "grid.obj"
    io.write_obj(path, V, surface.triangles(), surface=surface)
    mesh = io.read_mesh(path)
    assert np.array_equal(mesh.vertices, V)
    assert mesh.surface is not None and np.array_equal(mesh.surface.counts, surface.counts)


# ------------------------------------------------------------------ writing OBJ


def test_frames_written_on_the_target_have_its_lines(dcc, tmp_path):
    mesh = io.read_mesh(dcc)
    rng = np.random.default_rng(3)
    frames = {n: mesh.vertices + rng.normal(scale=0.1, size=mesh.vertices.shape) for n in (4, 9)}
    out = tmp_path / "out"
    written = io.write_frames(Frames(frames), mesh.faces, out, "obj", mesh=mesh)
    assert [p.name for p in written] == ["frame_004.obj", "frame_009.obj"]
    for path, V in zip(written, frames.values(), strict=True):
        text = path.read_text()
        assert polygon_lines(text) == polygon_lines(DCC_OBJ)  # the file's own f / vt lines
        assert np.array_equal(v_lines(text), V)  # exact: Python's float reads the same
        assert len(vn_lines(text)) == 3
    back = io.read_mesh(written[1])
    assert back.surface is not None
    assert mesh.surface is not None
    for name in ("counts", "corners", "uv_corners", "normal_corners", "polygon_materials"):
        assert np.array_equal(getattr(back.surface, name), getattr(mesh.surface, name)), name
    assert back.surface.uv_text == mesh.surface.uv_text
    names = [back.surface.groups[k] for k in back.surface.polygon_groups]
    assert names == [mesh.surface.groups[k] for k in mesh.surface.polygon_groups]
    # frames of a quad mesh still match the reference's (fan) faces
    assert np.array_equal(io.read_frames(str(out / "*.obj"), faces=mesh.faces)[9], frames[9])


def test_objects_only_file_keeps_its_o_lines(tmp_path):
    # as Blender writes it: objects (o), no groups (g)
    text = "o Sphere\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\ns 0\nf 1 2 3 4\no Cap\nf 1 3 4\n"
    (tmp_path / "in").mkdir()
    source = tmp_path / "in" / "blender.obj"
    source.write_text(text)
    mesh = io.read_mesh(source)
    assert mesh.surface is not None and mesh.surface.group_keyword == "o"
    written = io.write_frames(Frames({1: mesh.vertices * 2}), mesh.faces, tmp_path, mesh=mesh)
    lines = written[0].read_text().splitlines()
    assert [line for line in lines if line[:2] in ("o ", "g ", "f ")] == [
        "o Sphere",
        "f 1 2 3 4",
        "o Cap",
        "f 1 3 4",
    ]


def test_write_mesh_obj_and_ply_keep_the_surface(dcc, tmp_path):
    mesh = io.read_mesh(dcc)
    io.write_mesh(tmp_path / "again.obj", mesh)
    text = (tmp_path / "again.obj").read_text()
    assert polygon_lines(text) == polygon_lines(DCC_OBJ)
    assert text.splitlines()[0] == f"# {dcc}"
    io.write_mesh(tmp_path / "again.ply", mesh)
    V, polygons, texcoords = read_binary_ply(tmp_path / "again.ply")
    assert np.array_equal(V, mesh.vertices)
    assert mesh.surface is not None
    split = np.split(mesh.surface.corners, np.cumsum(mesh.surface.counts)[:-1])
    assert [p.tolist() for p in polygons] == [p.tolist() for p in split]
    uv = mesh.surface.uvs[mesh.surface.uv_corners]
    uv[mesh.surface.uv_corners < 0] = 0
    assert np.array_equal(np.concatenate(texcoords).reshape(-1, 2), uv.astype(np.float32))


def read_binary_ply(path: Path) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Vertices, polygons and per-face texcoords of a binary PLY, unpacked with struct."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode().splitlines()
    count = int(next(h for h in header if h.startswith("element vertex")).split()[-1])
    faces = int(next(h for h in header if h.startswith("element face")).split()[-1])
    has_uv = any("texcoord" in h for h in header)
    V = np.frombuffer(data, "<f8", count * 3, end).reshape(-1, 3)
    at = end + 24 * count
    polygons, texcoords = [], []
    for _ in range(faces):
        (n,) = struct.unpack_from("<B", data, at)
        polygons.append(np.array(struct.unpack_from(f"<{n}i", data, at + 1)))
        at += 1 + 4 * n
        if has_uv:
            (m,) = struct.unpack_from("<B", data, at)
            texcoords.append(np.array(struct.unpack_from(f"<{m}f", data, at + 1), np.float32))
            at += 1 + 4 * m
    assert at == len(data)
    return V, polygons, texcoords


def test_triangle_mesh_without_surface_is_written_as_before(tmp_path):
    rng = np.random.default_rng(0)
    V = rng.normal(size=(5, 3))
    F = np.array([[0, 1, 2], [2, 3, 4]])
    io.write_obj(tmp_path / "t.obj", V, F, comment="c")
    expected = "# c\n" + "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in V.tolist())
    assert (tmp_path / "t.obj").read_text() == expected + "f 1 2 3\nf 3 4 5\n"


@pytest.mark.parametrize("writer", [io.write_obj, io.write_ply])
def test_writers_refuse_the_same_bad_arguments(tmp_path, writer):
    """OBJ and PLY check (V, F, surface) alike: F must be the surface's triangulation."""
    V, surface = quad_grid(2, 1)
    path = tmp_path / f"bad.{writer.__name__[-3:]}"
    F = surface.triangles()
    with pytest.raises(MeshError, match="not the fan triangulation"):
        writer(path, V, F[:, ::-1], surface=surface)  # same shape, other triangles
    with pytest.raises(MeshError, match="outside"):
        writer(path, V[:-1], F, surface=surface)
    with pytest.raises(MeshError, match="NaN"):
        writer(path, np.where(np.arange(len(V))[:, None] == 2, np.nan, V), F, surface=surface)
    assert not list(tmp_path.iterdir())


def test_vector_lines_round_trip_exactly():
    rng = np.random.default_rng(7)
    values = np.concatenate(
        [
            rng.normal(size=20000),
            rng.normal(size=20000) * 10.0 ** rng.integers(-320, 300, 20000),
            rng.integers(0, 2**63 - 1, 20000, dtype=np.int64).view(np.float64),
            np.nextafter(10.0 ** np.arange(-6, 16), 0),
            2.0 ** np.arange(-20, 50),
            [0.0, -0.0, 5e-324, -5e-324, 1.7976931348623157e308, 1e-4, 0.1, 3.0, -1e14],
        ]
    )
    values = values[np.isfinite(values)]
    values = values[: len(values) // 3 * 3].reshape(-1, 3)
    lines = vector_lines("v", values).decode().splitlines()
    assert len(lines) == len(values) and all(line.startswith("v ") for line in lines)
    back = np.array([[float(t) for t in line.split()[1:]] for line in lines])
    assert np.array_equal(back.view(np.int64), values.view(np.int64))  # -0.0 too
    shortest = [len(repr(float(x))) for x in values.ravel()]  # repr is the shortest
    written = [len(t) for line in lines for t in line.split()[1:]]
    assert all(w <= s + 2 for w, s in zip(written, shortest, strict=True))  # 'e-07' vs 'e-7'


def test_obj_round_trip_of_awkward_values(tmp_path):
    rng = np.random.default_rng(11)
    V = rng.normal(size=(300, 3)) * 10.0 ** rng.integers(-310, 305, (300, 3))
    V[0] = [-0.0, 0.0, -1e-300]
    F = np.array([[0, 1, 2]])
    io.write_obj(tmp_path / "a.obj", V, F)
    back = io.read_obj_vertices(tmp_path / "a.obj")
    assert np.array_equal(back.view(np.int64), V.view(np.int64))


# ------------------------------------------------------------------ normals


def quad_grid(columns: int, rows: int) -> tuple[np.ndarray, Surface]:
    """A flat grid of quads with UVs and a seam down the middle column (vertices there
    have two UVs), smooth normals (normal index = vertex)."""
    x, y = np.meshgrid(np.arange(columns + 1, dtype=float), np.arange(rows + 1, dtype=float))
    V = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    k = np.arange(rows)[:, None] * (columns + 1) + np.arange(columns)[None, :]
    quads = np.stack([k, k + 1, k + columns + 2, k + columns + 1], axis=-1).reshape(-1, 4)
    uvs = np.vstack([V[:, :2] / [columns, rows], V[:, :2] / [columns, rows] + [0.5, 0]])
    right = (quads % (columns + 1)).min(axis=1) >= columns // 2  # right half: other UVs
    uv_corners = np.where(right[:, None], quads + len(V), quads).ravel()
    surface = Surface(
        counts=np.full(len(quads), 4),
        corners=quads.ravel(),
        uvs=uvs,
        uv_corners=uv_corners,
        normal_corners=quads.ravel(),
        normal_count=len(V),
    )
    return V, surface


def test_normals_flat_tilted_plane_and_hard_edged_cube():
    V, grid = quad_grid(3, 2)
    V[:, 2] = 0.3 * V[:, 0] - 0.2 * V[:, 1]  # a plane: every normal is its normal
    plane = np.array([-0.3, 0.2, 1.0]) / np.linalg.norm([-0.3, 0.2, 1.0])
    np.testing.assert_allclose(io.corner_normals(V, grid), np.tile(plane, (len(V), 1)), atol=1e-15)
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    hard = Surface(
        counts=np.full(6, 4),
        corners=np.ravel(quads),
        normal_corners=np.repeat(np.arange(6), 4),  # one normal per face: hard edges
        normal_count=6,
    )
    axes = [[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]]
    np.testing.assert_allclose(io.corner_normals(cube, hard), axes, atol=1e-15)


def test_normals_smooth_on_a_sphere_and_written_as_vn(tmp_path):
    rings, segments = 41, 80
    theta = np.linspace(0.2, np.pi - 0.2, rings)  # no poles: quads only
    phi = np.arange(segments) * 2 * np.pi / segments
    t, p = np.meshgrid(theta, phi, indexing="ij")
    V = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(rings - 1), np.arange(segments), indexing="ij")
    a, b = i * segments + j, i * segments + (j + 1) % segments
    quads = np.stack([a, a + segments, b + segments, b], axis=-1).reshape(-1, 4)
    smooth = Surface(np.full(len(quads), 4), quads.ravel(), normal_corners=quads.ravel(),
                     normal_count=len(V))  # fmt: skip
    N = io.corner_normals(V, smooth)
    ring = np.arange(len(V)) // segments
    inner = (ring > 0) & (ring < rings - 1)  # the two boundary rings see one side only
    # Area weighting on a latitude-longitude grid: radial up to O(h^2) (h = 0.07 here) ...
    np.testing.assert_allclose(N[inner], V[inner], atol=6e-3)
    equator = ring == rings // 2  # ... and exactly radial where the grid is symmetric
    np.testing.assert_allclose(N[equator], V[equator], atol=1e-12)
    mesh = Mesh.from_surface(V, smooth)
    io.write_mesh(tmp_path / "sphere.obj", mesh)
    np.testing.assert_allclose(vn_lines((tmp_path / "sphere.obj").read_text()), N, atol=1e-12)


# ------------------------------------------------------------------ GLB


def test_glb_splits_vertices_at_uv_seams(tmp_path):
    V, surface = quad_grid(4, 2)
    mesh = Mesh.from_surface(V, surface, "grid")
    rng = np.random.default_rng(5)
    frames = {n: V + rng.normal(scale=0.05, size=V.shape) for n in range(3)}
    [path] = io.write_frames(Frames(frames), mesh.faces, tmp_path, "glb", mesh=mesh)
    gltf = pygltflib.GLTF2.load_binary(str(path))
    primitive = gltf.meshes[0].primitives[0]
    uv = accessor(gltf, primitive.attributes.TEXCOORD_0)
    position = accessor(gltf, primitive.attributes.POSITION)
    indices = accessor(gltf, primitive.indices).reshape(-1, 3)
    # the glTF vertex of each triangle corner has the corner's UV (t = 1 - v)
    corner_uv = surface.uvs[surface.uv_corners[surface.triangle_corners()]]
    expected = np.stack([corner_uv[..., 0], 1 - corner_uv[..., 1]], axis=-1).astype(np.float32)
    assert np.array_equal(uv[indices], expected)
    base = frames[0][surface.triangles()]  # the GLB's base: the first frame
    assert np.array_equal(position[indices], base.astype(np.float32))
    seam = (V[:, 0] == 2).sum()  # the middle column: two UVs per vertex
    assert len(position) == len(V) + seam
    for k, target in enumerate(primitive.targets):
        moved = position + accessor(gltf, target["POSITION"] if isinstance(target, dict)
                                    else target.POSITION)  # fmt: skip
        np.testing.assert_allclose(moved[indices], frames[k][surface.triangles()], atol=1e-6)
    # read back on the mesh's own vertices (tests/test_glb_seams.py)
    assert np.array_equal(io.read_glb_faces(path), mesh.faces)


def accessor(gltf: pygltflib.GLTF2, index: int) -> np.ndarray:
    access = gltf.accessors[index]
    view = gltf.bufferViews[access.bufferView]
    dtype = {pygltflib.FLOAT: "<f4", pygltflib.UNSIGNED_INT: "<u4"}[access.componentType]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[access.type]
    data = gltf.binary_blob()[view.byteOffset : view.byteOffset + view.byteLength]
    return np.frombuffer(data, dtype).reshape(access.count, width).squeeze()


def test_glb_without_uvs_is_unchanged(tmp_path):
    V, surface = quad_grid(2, 2)
    plain = Surface(surface.counts, surface.corners)
    mesh = Mesh.from_surface(V, plain)
    [with_surface] = io.write_frames([V, V + 1], mesh.faces, tmp_path / "a", "glb", mesh=mesh)
    [without] = io.write_frames([V, V + 1], mesh.faces, tmp_path / "b", "glb")
    assert with_surface.read_bytes() == without.read_bytes()


# ------------------------------------------------------------------ end to end


def test_transfer_writes_frames_on_the_quad_target(tmp_path):
    """``ebdt transfer --method dt``: the source is a triangulated grid, the target the
    same grid as quads with a UV seam; the outputs carry the target's f and vt lines."""
    V, surface = quad_grid(6, 4)
    inputs = tmp_path / "in"
    target = inputs / "T0.obj"
    io.write_obj(target, V * 1.5, surface.triangles(), surface=surface)
    target_text = target.read_text()
    F = surface.triangles()
    io.write_obj(inputs / "S0.obj", V, F)
    for n in range(3):
        bent = V.copy()
        bent[:, 2] = 0.05 * (n + 1) * V[:, 0] ** 2  # a bend along x
        io.write_obj(inputs / "S" / f"s_{n:03d}.obj", bent, F)
    out, err = text_io.StringIO(), text_io.StringIO()
    redirect = contextlib.redirect_stdout(out), contextlib.redirect_stderr(err)
    with redirect[0], redirect[1], contextlib.chdir(inputs):
        try:
            ebdt_main(
                ["transfer", "--method", "dt", "--source-ref", "S0.obj",
                 "--source", "S/*.obj", "--target", "T0.obj", "--out", str(tmp_path / "OUT"),
                 "--cache", str(tmp_path / "cache"), "--backend", "sequential", "-q"]
            )  # fmt: skip
        except SystemExit as exit:
            assert not exit.code, err.getvalue()
    written = sorted((tmp_path / "OUT").glob("*.obj"))
    assert [p.name for p in written] == ["frame_000.obj", "frame_001.obj", "frame_002.obj"]
    for path in written:
        text = path.read_text()
        assert polygon_lines(text) == polygon_lines(target_text)
        assert v_lines(text).shape == V.shape
    last = v_lines(written[-1].read_text())
    assert np.ptp(last[:, 2]) > 0.1  # the target bent too


@pytest.mark.parametrize("n", [3, 4, 7])
def test_polygons_of_one_size_triangulate_as_mixed_ones(n):
    """Surface.triangle_corners' one-size path (triangle or quad meshes) gives the fans
    of the general one: the same polygons followed by a triangle take the general path."""
    rng = np.random.default_rng(n)
    alike = Surface(np.full(50, n), rng.integers(0, 30, 50 * n))
    mixed = Surface(np.append(alike.counts, 3), np.append(alike.corners, [0, 1, 2]))
    assert np.array_equal(alike.triangle_corners(), mixed.triangle_corners()[:-1])
    assert alike.triangles().shape == (50 * (n - 2), 3)
