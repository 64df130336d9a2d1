"""A GLB result keeps what an artist keeps of an OBJ target: smooth normals per frame, the
target's materials with their ``.mtl`` colours, and frame N at time N / fps exactly.

The truths are built here: an OBJ grid of quads with two ``usemtl`` runs, UVs and a
``.mtl`` written as text by the test, normals summed by a plain loop over the polygons'
fan triangles, and the written GLB decoded with pygltflib and ``np.frombuffer``. The
Khronos validator (``test_glb_seams.gltf_validator``) must report no error and no warning.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pygltflib
import pytest
from test_glb_seams import gltf_validator  # noqa: F401 (a fixture)

from ebdt.nodes import io
from ebdt.runner.types import Frames

GRID = 5  # vertices along each side
COLOURS = {"red": (0.8, 0.1, 0.1), "blue": (0.1, 0.2, 0.9)}
NUMBERS = [1, 2, 3, 10]  # frame numbers, not contiguous
FPS = 24.0


def grid_target(folder: Path) -> Path:
    """``folder/grid.obj``: a 4 x 4 grid of quads on a bump (``s 1``), its left half
    ``red`` and right half ``blue``, a UV per vertex, and ``grid.mtl`` beside it."""
    folder.mkdir(parents=True, exist_ok=True)
    n = GRID
    lines = ["mtllib grid.mtl"]
    lines += [f"v {x} {y} {0.1 * np.sin(x + y):.6f}" for y in range(n) for x in range(n)]
    lines += [f"vt {x / (n - 1)} {y / (n - 1)}" for y in range(n) for x in range(n)]
    for name, left in (("red", True), ("blue", False)):
        lines += [f"usemtl {name}", "s 1"]
        for y in range(n - 1):
            for x in range(n - 1):
                if (x < 2) == left:
                    a = y * n + x + 1
                    corners = (a, a + 1, a + n + 1, a + n)
                    lines.append("f " + " ".join(f"{c}/{c}" for c in corners))
    (folder / "grid.obj").write_text("\n".join(lines) + "\n")
    mtl = [f"newmtl {m}\nKd {r} {g} {b}\n" for m, (r, g, b) in COLOURS.items()]
    (folder / "grid.mtl").write_text("".join(mtl))
    return folder / "grid.obj"


def bend(V: np.ndarray, number: int) -> np.ndarray:
    """Frame ``number`` of the test animation: the grid curled up along x."""
    out = V.copy()
    out[:, 2] += 0.05 * number * V[:, 0] ** 2
    return out


def smooth_normals(V: np.ndarray, polygons: list[list[int]]) -> np.ndarray:
    """(V, 3) unit vertex normals: each polygon's area vector (its fan triangles' cross
    products summed) added to its vertices, by a plain loop."""
    sums = np.zeros_like(V)
    for polygon in polygons:
        area = sum(
            np.cross(V[polygon[k]] - V[polygon[0]], V[polygon[k + 1]] - V[polygon[0]])
            for k in range(1, len(polygon) - 1)
        )
        for vertex in polygon:
            sums[vertex] += area
    return sums / np.linalg.norm(sums, axis=1, keepdims=True)


def obj_polygons(path: Path) -> list[list[int]]:
    """The 0-based vertex indices of each ``f`` line of an OBJ file."""
    return [
        [int(c.split("/")[0]) - 1 for c in line.split()[1:]]
        for line in path.read_text().splitlines()
        if line.startswith("f ")
    ]


def write_result(tmp_path: Path) -> tuple[Path, dict[int, np.ndarray], list[list[int]]]:
    """The test animation on the grid target written as GLB: (path, frames, polygons)."""
    target = grid_target(tmp_path / "in")
    mesh = io.read_mesh(target)
    frames = {n: bend(mesh.vertices, n) for n in NUMBERS}
    [path] = io.write_frames(Frames(frames), mesh.faces, tmp_path / "out", "glb", FPS, mesh=mesh)
    return path, frames, obj_polygons(target)


def accessor(gltf: pygltflib.GLTF2, index: int) -> np.ndarray:
    """The float32 or uint32 rows of accessor ``index``, decoded with ``np.frombuffer``."""
    a = gltf.accessors[index]
    view = gltf.bufferViews[a.bufferView]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[a.type]
    dtype = "<f4" if a.componentType == pygltflib.FLOAT else "<u4"
    data = np.frombuffer(gltf.binary_blob(), dtype, a.count * width, view.byteOffset or 0)
    return data.reshape(a.count, width)


def test_glb_has_frame_times_materials_and_normals_per_frame(tmp_path):
    path, frames, polygons = write_result(tmp_path)
    gltf = pygltflib.GLTF2.load_binary(str(path))
    # frame N at N / fps exactly (as float32), a last key one step on holding frame 10
    [sampler] = gltf.animations[0].samplers
    times = accessor(gltf, sampler.input)[:, 0]
    assert np.array_equal(times, np.float32([1, 2, 3, 10, 17]) / np.float32(FPS))
    # the target's materials, one primitive each, with the .mtl's Kd
    names = [m.name for m in gltf.materials]
    assert names == ["red", "blue"]
    for material in gltf.materials:
        colour = material.pbrMetallicRoughness.baseColorFactor
        assert np.allclose(colour, [*COLOURS[material.name], 1.0]), material.name
    primitives = gltf.meshes[0].primitives
    assert [p.material for p in primitives] == [0, 1]
    assert [gltf.accessors[p.indices].count for p in primitives] == [8 * 2 * 3, 8 * 2 * 3]
    # normals: base NORMAL unit, base + each target's NORMAL delta = that frame's normals
    primitive = primitives[0]
    vertex = np.arange(GRID * GRID)  # no UV seam, one normal per vertex: nothing split
    assert primitive.extras in (None, {})
    base = accessor(gltf, primitive.attributes.NORMAL)
    rest = frames[NUMBERS[0]]  # the GLB's base mesh: its first frame (no base given)
    assert np.abs(base - smooth_normals(rest, polygons)[vertex]).max() < 1e-6
    for k, n in enumerate(NUMBERS):
        delta = accessor(gltf, primitive.targets[k]["NORMAL"])
        expected = smooth_normals(frames[n], polygons)
        assert np.abs(base + delta - expected[vertex]).max() < 1e-6, n
    # the normals move with the frames
    assert np.abs(smooth_normals(frames[10], polygons) - smooth_normals(rest, polygons)).max() > 0.1


def test_khronos_validator_accepts_materials_and_normals(tmp_path, gltf_validator):  # noqa: F811
    path, _, _ = write_result(tmp_path)
    issues = gltf_validator(path)["issues"]
    assert (issues["numErrors"], issues["numWarnings"]) == (0, 0), issues["messages"]
    # infos only: the UVs (no texture) may look unused
    assert {m["code"] for m in issues["messages"]} <= {"UNUSED_OBJECT"}


def test_glb_keeps_the_triangle_order_when_materials_interleave(tmp_path):
    """Primitives group the triangles by material; the reader gives the mesh's order back."""
    target = grid_target(tmp_path / "in")
    text = target.read_text().splitlines()
    faces = [line for line in text if line.startswith("f ")]
    # alternate the materials polygon by polygon
    mixed = [line for line in text if not line.startswith(("f ", "usemtl", "s "))]
    for k, face in enumerate(faces):
        mixed += [f"usemtl {'red' if k % 2 else 'blue'}", face]
    target.write_text("\n".join(mixed) + "\n")
    mesh = io.read_mesh(target)
    frames = {n: bend(mesh.vertices, n) for n in NUMBERS}
    [path] = io.write_frames(Frames(frames), mesh.faces, tmp_path / "out", "glb", mesh=mesh)
    assert np.array_equal(io.read_glb_faces(path), mesh.faces)
    assert np.array_equal(io.read_mesh(path).faces, mesh.faces)
    assert [m.name for m in pygltflib.GLTF2.load_binary(str(path)).materials] == ["blue", "red"]


def test_glb_refuses_negative_frame_numbers(tmp_path):
    mesh = io.read_mesh(grid_target(tmp_path / "in"))
    frames = {n: mesh.vertices for n in (-2, -1, 0)}
    with pytest.raises(ValueError, match=r"frame -2 would be at time .*renumber the frames"):
        io.write_frames(Frames(frames), mesh.faces, tmp_path / "out", "glb", mesh=mesh)
    assert not (tmp_path / "out" / "animation.glb").exists()
