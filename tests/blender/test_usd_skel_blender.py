"""A Blender armature exported as UsdSkel (Blender's own USD exporter) and baked by ebdt.

The scene is built in bpy: a capped tube rigged with a two-bone armature whose bend is
keyframed (``rig`` of the add-on's tests), the mesh object and the armature moved off the
origin. ``bpy.ops.wm.usd_export`` writes it with Blender 5.0's defaults, under which the
armature becomes a UsdSkel ``Skeleton`` + ``SkelAnimation`` and the mesh keeps its rest
points (Armatures on); Animation is off by default, so the first export has no motion and
ebdt must say which setting to turn on. The truth is what Blender's depsgraph evaluates:
the Armature modifier's vertices per frame, in the object's own space. ebdt's frames are
in the mesh prim's own space, which is that object space (Blender writes the object's
transform on the mesh's parent Xform), and the stage is Z-up as Blender is
(``convert_orientation`` off), so they are compared as they are, to float32 precision.
"""

from __future__ import annotations

import numpy as np
import pytest
from ebdt_tools import require_module

from ebdt.nodes import io
from ebdt.nodes.io.usd_skel import UsdSkelError
from ebdt.nodes.types import Mesh, Surface

bpy = require_module("bpy", "blender")  # Blender as a Python module: CPython 3.11 only
from test_blender_addon import rig, tube  # noqa: E402  (after bpy: it needs it)

FRAMES = [1, 2, 3, 4, 5]
TOLERANCE = 1e-6  # of the tube's diagonal: float32 skinning in Blender and in pxr


def rigged_scene():
    """The rigged tube (frames 1..5), the mesh object and the armature off the origin."""
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = FRAMES[0], FRAMES[-1]
    source = tube("Source", 12, 9, 0.3, 2.0)
    source.location = (0.3, 0.0, 0.1)
    armature = rig(source, 2.0, {1: 0.0, 3: 50.0, 5: 100.0})
    armature.location = (0.0, 0.2, -0.05)
    return scene, source


def evaluated_local(obj, frame: int) -> np.ndarray:
    """(V, 3) float64 vertices of ``obj`` evaluated at ``frame``, in its own space."""
    bpy.context.scene.frame_set(frame)
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    V = np.empty(len(mesh.vertices) * 3, np.float64)
    mesh.vertices.foreach_get("co", V)
    evaluated.to_mesh_clear()
    return V.reshape(-1, 3)


def evaluated_world(obj, frame: int) -> np.ndarray:
    """(V, 3) float64 vertices of ``obj`` evaluated at ``frame``, in world space: where
    ebdt reads a USD mesh (its local-to-world applied), Blender's export being Blender's
    world (Z-up, as the stage says)."""
    V = evaluated_local(obj, frame)
    M = np.array(obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).matrix_world)
    return V @ M[:3, :3].T + M[:3, 3]


def test_default_export_names_the_animation_setting(scene, tmp_path):
    """Blender's defaults write the rig but no animation: one line naming the prim and
    the exporter settings (Animation on; Armatures on, or off for points)."""
    rigged_scene()
    path = tmp_path / "default.usda"
    assert bpy.ops.wm.usd_export(filepath=str(path)) == {"FINISHED"}
    with pytest.raises(UsdSkelError) as error:
        io.read_usd_frames(path)
    message = str(error.value)
    assert "/root/Source/Source" in message and "\n" not in message, message
    assert "Animation" in message and "export_animation" in message, message


def test_usdskel_export_equals_blenders_evaluated_mesh(scene, tmp_path):
    """Defaults with Animation on (Armatures stay on: UsdSkel): ebdt's frames are those
    Blender evaluates, numbered by Blender's frames."""
    _, source = rigged_scene()
    path = tmp_path / "rig.usda"
    assert bpy.ops.wm.usd_export(filepath=str(path), export_animation=True) == {"FINISHED"}
    assert "SkelAnimation" in path.read_text()  # a rig, not points: the path under test
    frames = io.read_usd_frames(path)
    assert list(frames) == FRAMES
    rest = io.read_usd_mesh(path).vertices
    size = float(np.linalg.norm(np.ptp(rest, axis=0)))
    for number in FRAMES:
        truth = evaluated_world(source, number)
        assert np.abs(frames[number] - truth).max() <= TOLERANCE * size, number
    assert np.abs(frames[FRAMES[-1]] - frames[FRAMES[0]]).max() > 0.2 * size  # it bends


def test_armatures_off_writes_points_ebdt_reads(scene, tmp_path):
    """The other setting the refusal names: Armatures off, Animation on: Blender writes the
    deformed points per frame (no rig), which ebdt reads as they are."""
    _, source = rigged_scene()
    path = tmp_path / "points.usda"
    assert bpy.ops.wm.usd_export(
        filepath=str(path), export_animation=True, export_armatures=False
    ) == {"FINISHED"}
    assert "SkelAnimation" not in path.read_text()
    frames = io.read_usd_frames(path)
    size = float(np.linalg.norm(np.ptp(io.read_usd_mesh(path).vertices, axis=0)))
    for number in FRAMES:
        assert np.abs(frames[number] - evaluated_world(source, number)).max() <= TOLERANCE * size


@pytest.mark.parametrize("suffix", [".glb", ".fbx"])
def test_skinned_gltf_and_fbx_sources_name_the_settings(scene, tmp_path, suffix):
    """A glTF (Skinning on, its default) or FBX export of the rig: ebdt evaluates no
    skins, so ``ebdt transfer`` says in one line what to export instead."""
    from test_cli_transfer import cli

    _, source = rigged_scene()
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    path = inputs / f"rig{suffix}"
    if suffix == ".glb":
        assert bpy.ops.export_scene.gltf(filepath=str(path)) == {"FINISHED"}
    else:
        assert bpy.ops.export_scene.fbx(filepath=str(path)) == {"FINISHED"}
    polygons = source.data.polygons
    counts = np.array([len(p.vertices) for p in polygons])
    corners = np.concatenate([list(p.vertices) for p in polygons])
    rest = Mesh.from_surface(evaluated_local(source, FRAMES[0]), Surface(counts, corners), "rest")
    io.write_mesh(inputs / "rest.obj", rest)
    status, out, err = cli(
        "transfer", "--source-ref", "rest.obj", "--source", path.name, "--target", "rest.obj",
        "--out", tmp_path / "out", cwd=inputs,
    )  # fmt: skip
    assert status == 2, (out, err)
    assert len(err.strip().splitlines()) == 1, err
    assert path.name in err and "glTF / FBX skins" in err and "export_animation" in err, err
    assert suffix == ".fbx" or "is a skinned mesh" in err, err  # read, and refused
    assert not (tmp_path / "out").exists()
