"""PLY read by ebdt itself: mixed polygons, UVs, the three formats, errors that name the fault.

The truths are files written here record by record with ``struct`` (binary) or as plain
text (ascii), the polygons and their fan triangles listed by hand, trimesh's reader for
triangle-only files (which it reads fine; it refuses faces of mixed sizes, trimesh
issues #1911, #2147), and ``read_obj`` for the same polygons written as OBJ.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

from ebdt.nodes import io
from ebdt.nodes.io import ply
from ebdt.nodes.types import Mesh, MeshError, Surface
from ebdt.runner.types import Frames

# ------------------------------------------------------------------ files written by hand

CODES = {
    "char": "b",
    "uchar": "B",
    "short": "h",
    "ushort": "H",
    "int": "i",
    "uint": "I",
    "float": "f",
    "double": "d",
    "int8": "b",
    "uint8": "B",
    "int16": "h",
    "uint16": "H",
    "int32": "i",
    "uint32": "I",
    "float32": "f",
    "float64": "d",
}

Property = tuple[str, str | tuple[str, str]]  # (name, type) or (name, (count type, type))
Element = tuple[str, list[Property], list[tuple]]  # (name, properties, rows)


def ply_bytes(format: str, elements: list[Element], header_extra: tuple[str, ...] = ()) -> bytes:
    """A PLY file: its header line by line, its records value by value (``struct.pack``
    for the binary formats, ``repr`` for ascii); a list value is a Python list."""
    lines = ["ply", f"format {format} 1.0", *header_extra]
    for name, properties, rows in elements:
        lines.append(f"element {name} {len(rows)}")
        for prop, kind in properties:
            if isinstance(kind, tuple):
                lines.append(f"property list {kind[0]} {kind[1]} {prop}")
            else:
                lines.append(f"property {kind} {prop}")
    header = ("\n".join([*lines, "end_header"]) + "\n").encode()
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(format)
    body = []
    for _, properties, rows in elements:
        for row in rows:
            if order is None:
                words = []
                for (_, kind), value in zip(properties, row, strict=True):
                    values = [len(value), *value] if isinstance(kind, tuple) else [value]
                    words += [repr(v) for v in values]
                body.append((" ".join(words) + "\n").encode())
                continue
            for (_, kind), value in zip(properties, row, strict=True):
                if isinstance(kind, tuple):
                    count, item = CODES[kind[0]], CODES[kind[1]]
                    body.append(struct.pack(order + count, len(value)))
                    body.append(struct.pack(f"{order}{len(value)}{item}", *value))
                else:
                    body.append(struct.pack(order + CODES[kind], value))
    return header + b"".join(body)


def fan(polygons: list[list[int]]) -> list[list[int]]:
    """The fan triangles (c0 ck ck+1) of each polygon, polygon after polygon."""
    return [[p[0], p[k], p[k + 1]] for p in polygons for k in range(1, len(p) - 1)]


def corner_uvs(polygons: list[list[int]], texcoords: list[list[float]]) -> np.ndarray:
    """(C, 2) float64 the UV of each corner, NaN at the corners of a face without."""
    rows = [
        np.reshape(t, (-1, 2)) if t else np.full((len(p), 2), np.nan)
        for p, t in zip(polygons, texcoords, strict=True)
    ]
    return np.concatenate(rows)


# A small mesh of a quad, a triangle, a pentagon and a hexagon; vertex values that need
# every bit of a double (or of a float, for float properties).
POSITIONS = [
    (0.0, 0.0, 0.0),
    (1.0, 0.0, 0.1),
    (1.0, 1.0, -0.2),
    (0.0, 1.0, 1 / 3),
    (2.0, 0.5, 1e-300),
    (2.5, 1.5, -7.25),
    (1.5, 2.0, 2 / 7),
    (-1.0, 0.5, 0.0),
]
POLYGONS = [[0, 1, 2, 3], [1, 4, 2], [2, 4, 5, 6, 3], [0, 3, 6, 5, 7, 4]]
TEXCOORDS = [[0.0, 0.0, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5], [], [0.25] * 10, [0.125, 0.75] * 6]


def mesh_elements(
    position: str = "double",
    faces: tuple[str, str] = ("uchar", "int"),
    extras: bool = False,
    texcoord: bool = False,
    after: bool = False,
    before: bool = False,
) -> list[Element]:
    """The small mesh as elements: ``position`` the x y z type, ``faces`` the count and
    index types of ``vertex_indices``; ``extras``: normals and colours among the vertex
    properties, x y z not first and out of order; ``texcoord``: a per-face UV list (the
    triangle's empty); ``after`` / ``before``: elements of edges and materials after the
    faces, of variable-length groups before the vertices."""
    positions = POSITIONS
    if position[0] in "iu":  # integer coordinates: the truncated values
        positions = [(int(x), int(y), int(z)) for x, y, z in POSITIONS]
    if extras:
        properties: list[Property] = [
            ("nx", "float"),
            ("z", position),
            ("red", "uchar"),
            ("x", position),
            ("ny", "float"),
            ("y", position),
            ("nz", "float"),
            ("green", "uchar"),
            ("blue", "uchar"),
        ]
        rows = [(0.0, z, 200, x, 0.5, y, 1.0, 10, 255) for x, y, z in positions]
    else:
        properties = [("x", position), ("y", position), ("z", position)]
        rows = list(positions)
    face_properties: list[Property] = [("vertex_indices", faces)]
    if texcoord:
        face_properties.append(("texcoord", ("uchar", "float")))
        face_rows = [(p, t) for p, t in zip(POLYGONS, TEXCOORDS, strict=True)]
    else:
        face_rows = [(p,) for p in POLYGONS]
    elements: list[Element] = []
    if before:
        groups: list[Property] = [("id", "int"), ("members", ("uchar", "short"))]
        elements.append(("group", groups, [(1, [0, 1]), (2, [5, 6, 7])]))
    elements += [("vertex", properties, rows), ("face", face_properties, face_rows)]
    if after:
        elements.append(("edge", [("vertex1", "int"), ("vertex2", "int")], [(0, 1), (1, 2)]))
        elements.append(("material", [("ambient_red", "uchar"), ("shine", "float")], [(3, 0.5)]))
    return elements


def expected_vertices(format: str, position: str) -> np.ndarray:
    V = np.array(POSITIONS)
    if position[0] in "iu":
        return np.trunc(V)  # integer coordinates
    if position in ("float", "float32"):  # ascii too: the declared type rounds the text
        return V.astype(np.float32).astype(np.float64)
    return V


FORMATS = ["binary_little_endian", "binary_big_endian", "ascii"]


def write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# ------------------------------------------------------------------ round trip


def mixed_surface() -> tuple[np.ndarray, Surface]:
    """A grid of quads with a UV seam, one quad split into two triangles, one corner
    without a UV, and a pentagon over two more vertices."""
    columns, rows = 5, 4
    x, y = np.meshgrid(np.arange(columns + 1.0), np.arange(rows + 1.0))
    rng = np.random.default_rng(3)
    V = np.column_stack([x.ravel(), y.ravel(), rng.normal(size=x.size)])
    V = np.vstack([V, [[6.5, 1.0, 0.3], [6.5, 3.0, -0.1]]])  # two vertices for the pentagon
    k = np.arange(rows)[:, None] * (columns + 1) + np.arange(columns)[None, :]
    quads = np.stack([k, k + 1, k + columns + 2, k + columns + 1], axis=-1).reshape(-1, 4)
    polygons = [list(q) for q in quads[:-1]]
    a, b, c, d = quads[-1]
    polygons += [[a, b, c], [a, c, d]]
    right = [5, 11, 17, 23]  # the grid's right column
    polygons.append([right[1], 30, 31, right[3], right[2]])
    counts = np.array([len(p) for p in polygons])
    corners = np.concatenate(polygons)
    uvs = rng.random((len(corners) // 2, 2))
    uv_corners = rng.integers(0, len(uvs), len(corners))  # shared and seamed UVs
    uv_corners[7] = -1
    surface = Surface(counts, corners, uvs=uvs, uv_corners=uv_corners)
    return V, surface


def test_round_trip_of_mixed_polygons_with_uvs(tmp_path):
    V, surface = mixed_surface()
    mesh = Mesh.from_surface(V, surface, "mixed")
    path = io.write_ply(tmp_path / "mixed.ply", V, mesh.faces, surface=surface)
    back = io.read_mesh(path)
    # write_ply stores double: the positions come back bit for bit
    assert back.vertices.dtype == np.float64
    assert np.array_equal(back.vertices.view(np.int64), V.view(np.int64))
    assert back.surface is not None
    assert np.array_equal(back.surface.counts, surface.counts)
    assert np.array_equal(back.surface.corners, surface.corners)
    assert np.array_equal(back.faces, mesh.faces)
    # UVs: float32 in the file, 0 0 where the corner had none
    written = surface.uvs[surface.uv_corners].astype(np.float32).astype(np.float64)
    written[surface.uv_corners < 0] = 0
    assert np.array_equal(back.surface.uvs[back.surface.uv_corners], written)
    # shared as an OBJ shares vt lines: distinct values, in order of first use
    assert len(back.surface.uvs) == len(np.unique(written, axis=0))
    first_use = [tuple(r) for r in dict.fromkeys(tuple(r) for r in written.tolist())]
    assert back.surface.uvs.tolist() == [list(r) for r in first_use]
    # written again: the same bytes
    again = io.write_ply(tmp_path / "again.ply", back.vertices, back.faces, surface=back.surface)
    assert again.read_bytes() == path.read_bytes()


def test_same_polygons_as_read_obj(tmp_path):
    V, surface = mixed_surface()
    # float32 UVs on every corner: what a PLY holds
    uvs = surface.uvs.astype(np.float32)
    uv_corners = np.maximum(surface.uv_corners, 0)
    surface = Surface(surface.counts, surface.corners, uvs=uvs, uv_corners=uv_corners)
    mesh = Mesh.from_surface(V, surface, "mixed")
    from_obj = io.read_mesh(io.write_obj(tmp_path / "m.obj", V, mesh.faces, surface=surface))
    from_ply = io.read_mesh(io.write_ply(tmp_path / "m.ply", V, mesh.faces, surface=surface))
    assert from_obj.surface is not None and from_ply.surface is not None
    assert np.array_equal(from_ply.vertices, from_obj.vertices)
    assert np.array_equal(from_ply.faces, from_obj.faces)
    for name in ("counts", "corners"):
        assert np.array_equal(getattr(from_ply.surface, name), getattr(from_obj.surface, name))
    obj_uv = from_obj.surface.uvs[from_obj.surface.uv_corners]
    assert np.array_equal(from_ply.surface.uvs[from_ply.surface.uv_corners], obj_uv)


def test_triangle_file_has_a_surface_like_an_obj(tmp_path):
    F = np.array(fan(POLYGONS))
    path = io.write_ply(tmp_path / "t.ply", np.array(POSITIONS), F)
    mesh = io.read_mesh(path)
    obj = io.read_mesh(io.write_obj(tmp_path / "t.obj", np.array(POSITIONS), F))
    assert mesh.surface is not None and obj.surface is not None  # as read_obj: a surface
    assert mesh.surface.counts.tolist() == [3] * len(F)
    assert np.array_equal(mesh.faces, F) and np.array_equal(mesh.faces, obj.faces)
    assert not mesh.surface.has_uvs
    assert np.array_equal(io.read_ply_faces(path), F)


# ------------------------------------------------------------------ files written by hand


@pytest.mark.parametrize("format", FORMATS)
@pytest.mark.parametrize(
    ("position", "faces"),
    [
        ("double", ("uchar", "int")),
        ("float", ("int", "uint")),
        ("float32", ("uint8", "int32")),
        ("int", ("ushort", "short")),
        ("double", ("char", "uint")),
    ],
)
def test_hand_written_files(tmp_path, format, position, faces):
    path = write(tmp_path / "m.ply", ply_bytes(format, mesh_elements(position, faces)))
    mesh = io.read_mesh(path)
    assert np.array_equal(mesh.vertices, expected_vertices(format, position))
    assert mesh.faces.tolist() == fan(POLYGONS)
    assert mesh.surface is not None
    assert mesh.surface.counts.tolist() == [len(p) for p in POLYGONS]
    assert mesh.surface.corners.tolist() == sum(POLYGONS, [])
    assert np.array_equal(io.read_vertices(path), mesh.vertices)
    assert io.read_ply_faces(path).tolist() == fan(POLYGONS)


@pytest.mark.parametrize("format", FORMATS)
def test_extra_properties_elements_and_texcoords(tmp_path, format):
    """Normals and colours among x y z (out of order), groups before the vertices, edges
    and materials after the faces, per-face UVs (one face without)."""
    elements = mesh_elements("float", ("uchar", "uint"), True, True, True, True)
    header = ("comment made by hand", "obj_info a test file", "comment another")
    path = write(tmp_path / "m.ply", ply_bytes(format, elements, header))
    mesh = io.read_mesh(path)
    assert np.array_equal(mesh.vertices, expected_vertices(format, "float"))
    assert mesh.faces.tolist() == fan(POLYGONS)
    surface = mesh.surface
    assert surface is not None and surface.has_uvs
    expected = corner_uvs(POLYGONS, TEXCOORDS).astype(np.float32)  # declared float
    has = ~np.isnan(expected[:, 0])
    assert ((surface.uv_corners >= 0) == has).all()
    assert np.array_equal(surface.uvs[surface.uv_corners[has]], expected[has])
    assert np.array_equal(io.read_vertices(path), mesh.vertices)


def test_ascii_with_crlf_blank_lines_and_tabs(tmp_path):
    text = (
        "ply\r\nformat ascii 1.0\r\ncomment crlf\r\nelement vertex 4\r\nproperty float x\r\n"
        "property float y\r\nproperty float z\r\nelement face 1\r\n"
        "property list uchar int vertex_index\r\nend_header\r\n"
        "0 0 0\r\n\r\n  1\t0 0\r\n1 1 0.5\r\n0 1 -2e-3\r\n4 0 1 2 3\r\n\r\n"
    )
    mesh = io.read_mesh(write(tmp_path / "crlf.ply", text.encode()))
    expected = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.5], [0, 1, -2e-3]], np.float32)
    assert np.array_equal(mesh.vertices, expected)  # declared float: the text as a float32
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_a_point_cloud_is_a_frame_not_a_mesh(tmp_path):
    elements = mesh_elements()[:1]
    path = write(tmp_path / "points.ply", ply_bytes("binary_little_endian", elements))
    assert np.array_equal(io.read_vertices(path), np.array(POSITIONS))
    assert io.read_ply_faces(path).shape == (0, 3)
    with pytest.raises(MeshError, match=r"points\.ply has no triangles \(8 vertices\)"):
        io.read_mesh(path)


@pytest.mark.parametrize("format", ["binary_little_endian", "binary_big_endian"])
@pytest.mark.parametrize("window", [None, 64, 1000])
def test_many_mixed_polygons_in_windows(tmp_path, monkeypatch, format, window):
    """Random polygon sizes (3..9), UV lists of 2n or 0 values, and a variable element
    after the faces: the record chain found as struct wrote it, in windows of any size."""
    if window is not None:
        monkeypatch.setattr(ply, "_WINDOW", window)
    rng = np.random.default_rng(11)
    V = rng.normal(size=(300, 3))
    sizes = rng.integers(3, 10, 2000)
    sizes[:50] = 4  # a uniform start: the first record's lengths are not every record's
    polygons = [rng.integers(0, len(V), n).tolist() for n in sizes]
    texcoords = [[] if rng.random() < 0.1 else rng.random(2 * n).tolist() for n in sizes]
    face: list[Property] = [
        ("vertex_indices", ("uchar", "int")),
        ("flags", "short"),
        ("texcoord", ("int", "float")),
    ]
    elements: list[Element] = [
        ("vertex", [("x", "double"), ("y", "double"), ("z", "double")], [tuple(v) for v in V]),
        ("face", face, [(p, 7, t) for p, t in zip(polygons, texcoords, strict=True)]),
        ("path", [("points", ("uint", "uint"))], [([1, 2, 3],), ([],), ([4] * 30,)]),
    ]
    path = write(tmp_path / "many.ply", ply_bytes(format, elements))
    mesh = io.read_mesh(path)
    assert np.array_equal(mesh.vertices, V)
    assert mesh.faces.tolist() == fan(polygons)
    assert mesh.surface is not None
    expected = corner_uvs(polygons, texcoords)
    has = ~np.isnan(expected[:, 0])
    assert ((mesh.surface.uv_corners >= 0) == has).all()
    uv = mesh.surface.uvs[mesh.surface.uv_corners[has]]
    assert np.array_equal(uv, expected[has].astype(np.float32))


@pytest.mark.parametrize(
    "names",
    [
        ["groups", "vertex_indices", "texcoord"],  # another list first
        ["texcoord", "vertex_indices"],  # the UVs before the corners
        ["quality", "vertex_index", "flags", "texcoord"],  # scalars before and between
    ],
)
def test_face_properties_in_any_order(tmp_path, names):
    rng = np.random.default_rng(len(names))
    V = rng.normal(size=(40, 3))
    sizes = rng.integers(3, 7, 500)
    polygons = [rng.integers(0, len(V), n).tolist() for n in sizes]
    texcoords = [rng.random(2 * n).tolist() for n in sizes]
    kinds = {
        "groups": ("uchar", "ushort"),
        "vertex_indices": ("ushort", "int"),
        "vertex_index": ("uint", "uint"),
        "texcoord": ("ushort", "float"),
        "quality": "double",
        "flags": "char",
    }
    rows = []
    for k, (polygon, uv) in enumerate(zip(polygons, texcoords, strict=True)):
        row = {"vertex_indices": polygon, "vertex_index": polygon, "texcoord": uv}
        row |= {"groups": [k % 7] * (k % 3), "quality": 0.5, "flags": -1}
        rows.append(tuple(row[n] for n in names))
    vertex: list[Property] = [("x", "double"), ("y", "double"), ("z", "double")]
    face: list[Property] = [(n, kinds[n]) for n in names]
    elements: list[Element] = [("vertex", vertex, [tuple(v) for v in V]), ("face", face, rows)]
    path = write(tmp_path / "order.ply", ply_bytes("binary_little_endian", elements))
    mesh = io.read_mesh(path)
    assert np.array_equal(mesh.vertices, V)
    assert mesh.faces.tolist() == fan(polygons)
    assert mesh.surface is not None
    expected = corner_uvs(polygons, texcoords).astype(np.float32)
    assert np.array_equal(mesh.surface.uvs[mesh.surface.uv_corners], expected)


def test_chain_follows_every_start():
    """``_chain`` against the chain followed step by step, on random jumps."""
    rng = np.random.default_rng(5)
    for trial in range(200):
        W = int(rng.integers(1, 400))
        nxt = np.arange(W) + rng.integers(1, 1 + int(rng.integers(1, 40)), W)
        limit = int(rng.integers(1, 60)) if trial % 2 else W + 5
        walked, p = [], 0
        while p < W and len(walked) < limit:
            walked.append(p)
            p = int(nxt[p])
        assert ply._chain(nxt, limit).tolist() == walked


# ------------------------------------------------------------------ against trimesh


def trimesh_files(tmp_path: Path) -> list[Path]:
    """Triangle-only PLY files: ebdt's, trimesh's own (binary and ascii), big-endian and
    ascii by hand with extra vertex properties."""
    rng = np.random.default_rng(2)
    shape = trimesh.creation.icosphere(subdivisions=3)
    V = np.asarray(shape.vertices) + rng.normal(scale=1e-3, size=shape.vertices.shape)
    F = np.asarray(shape.faces)
    paths = [io.write_ply(tmp_path / "ebdt.ply", V, F)]
    colored = trimesh.Trimesh(V, F, process=False)
    colored.visual.vertex_colors = rng.integers(0, 255, (len(V), 4))
    for encoding in ("binary", "ascii"):
        path = tmp_path / f"trimesh_{encoding}.ply"
        path.write_bytes(colored.export(file_type="ply", encoding=encoding))
        paths.append(path)
    rows = [(float(z), 0.5, float(x), float(y), 9) for x, y, z in V]
    vertex = [("z", "double"), ("nx", "float"), ("x", "double"), ("y", "double"), ("red", "uchar")]
    for format in ("binary_big_endian", "ascii"):
        elements: list[Element] = [
            ("vertex", vertex, rows),
            ("face", [("vertex_indices", ("uchar", "uint"))], [(f.tolist(),) for f in F]),
        ]
        paths.append(write(tmp_path / f"hand_{format}.ply", ply_bytes(format, elements)))
    return paths


def test_triangle_files_read_as_trimesh_reads_them(tmp_path):
    for path in trimesh_files(tmp_path):
        loaded = trimesh.load(path, process=False, maintain_order=True)
        mesh = io.read_mesh(path)
        assert np.array_equal(mesh.vertices, np.asarray(loaded.vertices)), path.name
        assert np.array_equal(mesh.faces, np.asarray(loaded.faces)), path.name
        assert np.array_equal(io.read_vertices(path), mesh.vertices), path.name


# ------------------------------------------------------------------ frames


def test_read_frames_of_a_mixed_polygon_target(tmp_path):
    V, surface = mixed_surface()
    mesh = Mesh.from_surface(V, surface, "mixed")
    rng = np.random.default_rng(8)
    frames = {n: V + rng.normal(scale=0.1, size=V.shape) for n in (3, 4, 12)}
    written = io.write_frames(Frames(frames), mesh.faces, tmp_path / "out", "ply", mesh=mesh)
    assert [p.name for p in written] == ["frame_003.ply", "frame_004.ply", "frame_012.ply"]
    for faces in (None, mesh.faces):
        back = io.read_frames(str(tmp_path / "out" / "frame_*.ply"), faces=faces)
        assert back.numbers == [3, 4, 12]
        for n, expected in frames.items():
            assert np.array_equal(back[n], expected)
    numbered = io.read_numbered_frames({7: written[2]}, faces=mesh.faces)
    assert np.array_equal(numbered[7], frames[12])
    # a frame with other faces is named
    other = surface.corners.copy()
    other[[0, 1]] = other[[1, 0]]
    flipped = Surface(surface.counts, other)
    io.write_ply(written[1], frames[4], flipped.triangles(), surface=flipped)
    with pytest.raises(MeshError, match=r"frame_004\.ply: face 0 is"):
        io.read_frames([str(p) for p in written], faces=mesh.faces, lazy=False)


# ------------------------------------------------------------------ errors

HEADER = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
HEADER += "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
BODY = "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
NO_X = HEADER.replace("property float x\n", "")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("plx\n" + HEADER[4:] + BODY, r"line 1: not a PLY file: the first line must be 'ply'"),
        (HEADER.replace("ascii 1.0", "binary 1.0") + BODY, r"line 2: expected 'format ascii"),
        (HEADER.replace("ascii 1.0", "ascii 2.0") + BODY, r"line 2: unknown PLY version"),
        (HEADER.replace("float y", "real y") + BODY, r"line 5: expected 'property TYPE NAME'"),
        (HEADER.replace("vertex 3", "vertex three") + BODY, r"line 3: expected 'element NAME"),
        (HEADER.replace("list uchar", "list float") + BODY, r"line 8: a list count must be"),
        (HEADER.replace("element vertex 3\n", "") + BODY, r"line 3: a property before any"),
        (HEADER.replace("float z", "float y") + BODY, r"line 6: a second property 'y'"),
        (HEADER.replace("element face", "elements face") + BODY, r"line 7: not a PLY header"),
        (HEADER.replace("end_header", "end header") + BODY, r"no 'end_header' line"),
        (HEADER + "0 0 0\n1 0 zero\n0 1 0\n3 0 1 2\n", r"line 11: not a number in '1 0 zero'"),
        (HEADER + "0 0 0\n1 0\n0 1 0\n3 0 1 2\n", r"line 11: vertex 1 has too few numbers"),
        (HEADER + "0 0 0\n1 0 0 1\n0 1 0\n3 0 1 2\n", r"line 11: vertex 1 has more numbers"),
        (HEADER + BODY.replace("3 0 1 2", "3 0 1.5 2"), r"line 13: face 0: vertex_indices is not"),
        (HEADER + BODY.replace("3 0 1 2", "4 0 1 2"), r"line 13: face 0: bad count of list"),
        (HEADER + BODY.replace("3 0 1 2", "3 0 1 2 5"), r"line 13: face 0 has more numbers"),
        (HEADER + BODY.replace("3 0 1 2", "3 0 1 7"), r"face 0 names vertex 7, outside 0\.\.2"),
        (HEADER + BODY.replace("3 0 1 2", "2 0 1"), r"face 0 has 2 corners \(a polygon needs 3"),
        (HEADER + BODY[:-8], r"the file ends at face 0 of element 'face' \(1 in the header\)"),
        (HEADER + BODY + "1 1 1\n", r"line 14: a line after the last element"),
        (NO_X + "0 0\n0 0\n1 0\n3 0 1 2\n", r"line 3: element vertex has no property 'x'"),
        (HEADER.replace("face 1", "face 0") + BODY[:-8], r"has no triangles \(3 vertices\)"),
        (HEADER + BODY.replace("1 0 0", "1 nan 0"), r"vertex 1 is NaN"),
    ],
)
def test_ascii_errors_name_file_and_line(tmp_path, text, message):
    path = write(tmp_path / "bad.ply", text.encode())
    with pytest.raises(MeshError, match=rf"bad\.ply:? {message}"):
        io.read_mesh(path)


def binary_mesh(order: str = "<", count: str = "B") -> tuple[bytes, bytes]:
    """(header, data) of 4 vertices (double x y z) and faces [0 1 2 3], [1 2 3] with
    ``count`` (a struct code) counts and int indices."""
    name = {"B": "uchar", "b": "char", "i": "int"}[count]
    fmt = "binary_little_endian" if order == "<" else "binary_big_endian"
    header = (
        f"ply\nformat {fmt} 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
        f"property double z\nelement face 2\nproperty list {name} int vertex_indices\n"
        "end_header\n"
    ).encode()
    V = struct.pack(f"{order}12d", *range(12))
    F = struct.pack(f"{order}{count}4i{count}3i", 4, 0, 1, 2, 3, 3, 1, 2, 3)
    return header, V + F


def test_binary_errors_name_the_record(tmp_path):
    header, data = binary_mesh()
    path = tmp_path / "bad.ply"
    mesh = io.read_mesh(write(path, header + data))
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3], [1, 2, 3]]
    cases = [
        (header + data[:50], r"bad\.ply: vertex 2 \(of 4\) runs past the end of the file"),
        (header + data[:-4], r"bad\.ply: face 1 \(of 2\) runs past the end of the file"),
        (header + data[:96], r"bad\.ply: face 0 \(of 2\) runs past the end"),
        (header + data + b"\0\0", r"bad\.ply: 2 bytes after the last element \('face'\)"),
        (header + data[:96] + b"\x09" + data[97:], r"face 0 \(of 2\) runs past the end"),
        (header + data[:-4] + struct.pack("<i", 4), r"bad\.ply: face 1 names vertex 4, outside"),
        (header + data[:-4] + struct.pack("<i", -1), r"bad\.ply: face 1 names vertex -1"),
        (header + data[:113] + b"\x02" + data[114:-4], r"bad\.ply: face 1 has 2 corners"),
    ]
    for content, message in cases:
        with pytest.raises(MeshError, match=message):
            io.read_mesh(write(path, content))
    header, data = binary_mesh(">", "b")
    negative = header + data[:96] + b"\xff" + data[97:]
    with pytest.raises(MeshError, match=r"face 0 \(of 2\) has a negative count \(-1\) in list"):
        io.read_mesh(write(path, negative))
    for text in ("element vertex 4000000000000\n", "element vertex 6\n"):  # counts too large
        with pytest.raises(MeshError, match=r"vertex 5 \(of \d+\) runs past the end"):
            io.read_mesh(write(path, (header + data).replace(b"element vertex 4\n", text.encode())))
    uv = (header + data).replace(
        b"end_header", b"property list uchar float texcoord\nend_header"
    )  # the lists of the first face then run into the second: texcoord count 3 -> 4 floats
    with pytest.raises(MeshError, match=r"bad\.ply: face 1 \(of 2\) runs past|texcoord"):
        io.read_mesh(write(path, uv))


def test_texcoord_count_must_match_the_corners(tmp_path):
    elements = mesh_elements(texcoord=True)
    elements[1][2][0] = (POLYGONS[0], [0.0] * 6)  # 6 values for 4 corners
    path = write(tmp_path / "uv.ply", ply_bytes("binary_little_endian", elements))
    with pytest.raises(MeshError, match=r"uv\.ply: face 0 has 6 texcoord values for 4 corners"):
        io.read_mesh(path)


def test_missing_file_and_frames_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        io.read_ply(tmp_path / "none.ply")
    with pytest.raises(FileNotFoundError):
        io.read_ply_vertices(tmp_path / "none.ply")
    header, data = binary_mesh()
    write(tmp_path / "f_001.ply", header + data)
    write(tmp_path / "f_002.ply", header + data[:50])
    frames = io.read_frames(str(tmp_path / "f_*.ply"))
    assert np.array_equal(frames[1], np.arange(12.0).reshape(4, 3))
    with pytest.raises(MeshError, match=r"f_002\.ply: vertex 2 \(of 4\) runs past"):
        frames[2]
