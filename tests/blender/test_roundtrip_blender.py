"""ebdt's GLB, OBJ and PC2 results brought back into real Blender (``bpy``) as an artist
does: ``import_scene.gltf``, ``wm.obj_import``, and a Mesh Cache modifier set by hand as
the README says.

The truths are the frames the test writes (``test_roundtrip_glb``'s grid target with two
``.mtl`` materials, and its normals summed by a plain loop); Blender evaluates them through
its depsgraph, in float32.
"""

from __future__ import annotations

import numpy as np
from ebdt_tools import require_module
from test_roundtrip_glb import COLOURS, NUMBERS, bend, grid_target, smooth_normals, write_result

from ebdt.nodes import io
from ebdt.runner.types import Frames

bpy = require_module("bpy", "blender")  # Blender as a Python module: CPython 3.11 only

FLOAT32 = 2e-6  # float32 against float64, relative to the mesh's size


def evaluate(obj, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``obj`` evaluated on scene frame ``frame``: (V, 3) vertices, (C,) corner vertices,
    (C, 3) corner normals."""
    bpy.context.scene.frame_set(frame)
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    try:
        V = np.array([tuple(v.co) for v in mesh.vertices])
        corners = np.array([loop.vertex_index for loop in mesh.loops])
        normals = np.array([tuple(n.vector) for n in mesh.corner_normals])
    finally:
        evaluated.to_mesh_clear()
    return V, corners, normals


def nearest(points: np.ndarray, to: np.ndarray) -> np.ndarray:
    """For each row of ``points``, the index of the nearest row of ``to``."""
    return np.linalg.norm(points[:, None] - to[None], axis=2).argmin(axis=1)


def test_blender_imports_the_glb_with_normals_materials_and_frames(scene, tmp_path):
    path, frames, polygons = write_result(tmp_path)
    bpy.ops.import_scene.gltf(filepath=str(path))
    (obj,) = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    # the target's materials, by name, with the .mtl's colours
    materials = obj.data.materials
    assert [m.name for m in materials] == list(COLOURS)
    for material in materials:
        colour = material.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value
        assert np.allclose(tuple(colour), (*COLOURS[material.name], 1.0), atol=1e-6)
    assert obj.data.has_custom_normals  # the file's NORMAL, not flat shading
    for n in NUMBERS:  # Blender's frame n shows frame n, with frame n's normals
        x, y, z = frames[n].T
        expected = np.stack([x, -z, y], axis=1)  # glTF is y-up: Blender shows (x, -z, y)
        V, corners, normals = evaluate(obj, n)
        which = nearest(V, expected)
        scale = float(np.linalg.norm(np.ptp(expected, axis=0)))
        assert np.abs(V - expected[which]).max() <= FLOAT32 * scale, n
        nx, ny, nz = smooth_normals(frames[n], polygons).T
        truth = np.stack([nx, -nz, ny], axis=1)[which[corners]]
        bx, by, bz = smooth_normals(frames[NUMBERS[0]], polygons).T
        base = np.stack([bx, -bz, by], axis=1)[which[corners]]
        # The base frame's normals as written (Blender stores them at 16 bits); on the
        # other frames Blender turns the custom normals with the surface (a shape key has
        # no normals): within 0.25 of how far they turned (0.14 - 0.18 on this grid).
        error, turn = np.abs(normals - truth).max(), np.abs(truth - base).max()
        assert error < (1e-3 if n == NUMBERS[0] else 0.25 * turn), (n, error, turn)


def test_mesh_cache_by_hand_shows_frame_n_on_frame_n(scene, tmp_path):
    """The README's settings: Frame Start = the header's start frame (ebdt writes the
    first frame's number), Frame Scale 1 (one frame a sample), Interpolation None."""
    mesh = io.read_mesh(write_result(tmp_path)[0].parents[1] / "in" / "grid.obj")
    numbers = [3, 4, 5, 6]
    frames = {n: mesh.vertices * (1.0 + 0.1 * n) for n in numbers}
    [pc2] = io.write_frames(Frames(frames), mesh.faces, tmp_path / "pc2", "pc2")
    bpy.ops.wm.obj_import(filepath=str(tmp_path / "in" / "grid.obj"), forward_axis="Y", up_axis="Z")
    (obj,) = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    modifier = obj.modifiers.new("ebdt", "MESH_CACHE")
    modifier.cache_format, modifier.filepath = "PC2", str(pc2)
    modifier.interpolation = "NONE"
    modifier.frame_start = numbers[0]  # the header's start frame
    for n in numbers:
        V, _, _ = evaluate(obj, n)
        assert np.abs(V - frames[n]).max() <= 1e-6, n


def test_blender_imports_the_obj_frames_with_materials_and_smoothing(scene, tmp_path):
    """An OBJ frame opens in Blender with the target's materials (from the .mtl copied
    beside it) and its smoothing groups: smooth where ``s 1``, flat where ``s off``."""
    target = grid_target(tmp_path / "in")
    lines = target.read_text().splitlines()
    first_blue = lines.index("usemtl blue")
    lines[first_blue + 1] = "s off"  # the blue half flat
    target.write_text("\n".join(lines) + "\n")
    mesh = io.read_mesh(target)
    frames = {n: bend(mesh.vertices, n) for n in NUMBERS}
    written = io.write_frames(Frames(frames), mesh.faces, tmp_path / "out", "obj", mesh=mesh)
    assert (tmp_path / "out" / "grid.mtl").is_file()
    bpy.ops.wm.obj_import(filepath=str(written[-1]), forward_axis="Y", up_axis="Z")
    (obj,) = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    materials = obj.data.materials
    assert [m.name for m in materials] == list(COLOURS)
    for material in materials:
        colour = material.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value
        assert np.allclose(tuple(colour)[:3], COLOURS[material.name], atol=1e-6)
    smooth = {materials[p.material_index].name: set() for p in obj.data.polygons}
    for polygon in obj.data.polygons:
        smooth[materials[polygon.material_index].name].add(polygon.use_smooth)
    assert smooth == {"red": {True}, "blue": {False}}
    V, _, _ = evaluate(obj, 1)
    assert np.abs(V - frames[NUMBERS[-1]]).max() <= 1e-6
