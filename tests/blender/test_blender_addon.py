"""The Blender add-on (``ebdt.blender``) in real Blender (``bpy``), against ``ebdt transfer``.

Each test builds its scene in bpy: a capped tube (quads and two n-gon caps) rigged with a
two-bone armature whose bend is keyframed, so that the source animation exists only as
what Blender's depsgraph evaluates. The same meshes are exported here as OBJ files by a
plain Python loop over the evaluated meshes (independent of the add-on's ``gather``), and
``ebdt transfer`` runs on them in-process (``ebdt.runner.cli.main``). The add-on's
float64 results must equal the command line's to 1e-9 of the target's size; what Blender
then shows (shape keys or the Mesh Cache, evaluated through the depsgraph) is float32, so
it is compared to float32 precision.
"""

from __future__ import annotations

import contextlib
import io as text_io
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from ebdt_tools import require_module

from ebdt.nodes import io
from ebdt.runner.cli import main as ebdt_main

bpy = require_module("bpy", "blender")  # Blender as a Python module: CPython 3.11 only

FRAMES = [1, 2, 3, 4, 5]
OFFSET_Z = 0.05  # the target's own Displace modifier moves it by this along z
EXACT = 1e-9  # float64 results against the command line, relative to the target's size
FLOAT32 = 2e-6  # what Blender shows (float32) against the command line, same scale


# ------------------------------------------------------------------ scenes


def tube(name: str, segments: int, rings: int, radius: float, length: float):
    """A capped tube along z from 0 to ``length``: ``rings`` rings of ``segments``
    vertices (ring-major), quads between rings and an n-gon cap at each end."""
    angles = 2 * math.pi * np.arange(segments) / segments
    V = [
        (radius * math.cos(a), radius * math.sin(a), length * r / (rings - 1))
        for r in range(rings)
        for a in angles
    ]
    faces = []
    for r in range(rings - 1):
        for s in range(segments):
            a, b = r * segments + s, r * segments + (s + 1) % segments
            faces.append((a, b, b + segments, a + segments))
    faces.append(tuple(reversed(range(segments))))  # bottom cap
    faces.append(tuple(range((rings - 1) * segments, rings * segments)))  # top cap
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(V, [], faces)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def rig(obj, length: float, bend: dict[int, float]):
    """Bend ``obj`` with a two-bone armature: the upper bone's x rotation (degrees) is
    keyframed per frame in ``bend``; the vertex weights blend smoothly at the joint."""
    armature = bpy.data.armatures.new(f"{obj.name}-rig")
    rig_object = bpy.data.objects.new(f"{obj.name}-rig", armature)
    bpy.context.scene.collection.objects.link(rig_object)
    bpy.context.view_layer.objects.active = rig_object
    bpy.ops.object.mode_set(mode="EDIT")
    lower = armature.edit_bones.new("lower")
    lower.head, lower.tail = (0, 0, 0), (0, 0, length / 2)
    upper = armature.edit_bones.new("upper")
    upper.head, upper.tail = (0, 0, length / 2), (0, 0, length)
    upper.parent = lower
    bpy.ops.object.mode_set(mode="OBJECT")
    groups = {name: obj.vertex_groups.new(name=name) for name in ("lower", "upper")}
    for vertex in obj.data.vertices:
        t = min(max((vertex.co.z / length - 0.35) / 0.3, 0.0), 1.0)
        w = t * t * (3 - 2 * t)
        groups["upper"].add([vertex.index], w, "REPLACE")
        groups["lower"].add([vertex.index], 1 - w, "REPLACE")
    modifier = obj.modifiers.new("Armature", "ARMATURE")
    modifier.object = rig_object
    pose = rig_object.pose.bones["upper"]
    pose.rotation_mode = "XYZ"
    for frame, degrees in bend.items():
        pose.rotation_euler = (math.radians(degrees), 0.0, math.radians(degrees) / 3)
        pose.keyframe_insert("rotation_euler", frame=frame)
    return rig_object


def dress(obj):
    """Give the target what the transfer must keep: a UV map, a material and a modifier
    that acts after the result (a Displace moving it by OFFSET_Z along z)."""
    obj.data.uv_layers.new(name="UVMap")
    obj.data.materials.append(bpy.data.materials.new("skin"))
    displace = obj.modifiers.new("Offset", "DISPLACE")
    displace.direction, displace.mid_level, displace.strength = "Z", 0.0, OFFSET_Z


def build_scene(markers: bool = False):
    """Source (rigged, 12 x 9 tube) and target (a thicker, shorter tube; with ``markers``
    one of other connectivity, 8 x 5, with marker vertex groups on both)."""
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = FRAMES[0], FRAMES[-1]
    source = tube("Source", 12, 9, 0.3, 2.0)
    rig(source, 2.0, {1: 0.0, 3: 50.0, 5: 100.0})
    if markers:
        target = tube("Target", 8, 5, 0.45, 1.6)
        # (source vertex, target vertex): bottom, middle and top rings at 0, 90, 180 degrees
        for name, s, t in marker_table():
            source.vertex_groups.new(name=f"ebdt_marker_{name}").add([s], 1.0, "REPLACE")
            target.vertex_groups.new(name=f"ebdt_marker_{name}").add([t], 1.0, "REPLACE")
    else:
        target = tube("Target", 12, 9, 0.45, 1.6)
    dress(target)
    settings = scene.ebdt
    settings.source, settings.target = source, target
    return scene, source, target


def marker_table() -> list[tuple[str, int, int]]:
    """Marker names and (source, target) vertices of ``build_scene(markers=True)``."""
    table = []
    for ring, (rs, rt) in {"bottom": (0, 0), "middle": (4, 2), "top": (8, 4)}.items():
        for angle, (ss, st) in {"0": (0, 0), "90": (3, 2), "180": (6, 4)}.items():
            table.append((f"{ring}_{angle}", rs * 12 + ss, rt * 8 + st))
    return table


# ------------------------------------------------------------------ independent export


def evaluated(obj, frame: int) -> np.ndarray:
    """(V, 3) float64 vertices of ``obj`` evaluated at ``frame``, by a plain loop."""
    bpy.context.scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated_object = obj.evaluated_get(depsgraph)
    mesh = evaluated_object.to_mesh()
    V = np.array([tuple(v.co) for v in mesh.vertices], dtype=np.float64)
    evaluated_object.to_mesh_clear()
    return V


def triangles(obj) -> np.ndarray:
    """Fan triangles (c0 ck ck+1) of the mesh data's polygons, by a plain loop."""
    return np.array(
        [
            (p.vertices[0], p.vertices[k], p.vertices[k + 1])
            for p in obj.data.polygons
            for k in range(1, len(p.vertices) - 1)
        ],
        dtype=np.int64,
    )


def export(folder: Path, source, target) -> Path:
    """The scene as ``ebdt transfer`` input files in ``folder/in``: ``source_ref.obj`` (the
    source's undeformed mesh), ``source/frame_NNN.obj`` (evaluated), ``target.obj``."""
    folder = folder / "in"  # outputs may not go beside the inputs
    F_s, F_t = triangles(source), triangles(target)
    rest = {o: np.array([tuple(v.co) for v in o.data.vertices]) for o in (source, target)}
    io.write_obj(folder / "source_ref.obj", rest[source], F_s)
    io.write_obj(folder / "target.obj", rest[target], F_t)
    for frame in FRAMES:
        io.write_obj(folder / "source" / f"frame_{frame:03d}.obj", evaluated(source, frame), F_s)
    return folder


def cli(*args: str | Path) -> str:
    """``ebdt ARGS`` in-process; its stderr on failure."""
    err = text_io.StringIO()
    with contextlib.redirect_stdout(text_io.StringIO()), contextlib.redirect_stderr(err):
        try:
            ebdt_main([str(a) for a in args])
        except SystemExit as exit:
            assert exit.code in (0, None), err.getvalue()
    return err.getvalue()


def transfer_cli(folder: Path, out: Path, *extra: str | Path) -> dict[int, np.ndarray]:
    """``ebdt transfer`` on the exported files; frame -> (V, 3) result (OBJ output)."""
    cli(
        "transfer",
        "--source-ref", folder / "source_ref.obj",
        "--source", folder / "source" / "frame_*.obj",
        "--target", folder / "target.obj",
        "--out", out,
        "--no-cache",
        "--backend", "sequential",
        "-q",
        *extra,
    )  # fmt: skip
    if "--format" in extra:
        return {}
    return {n: io.read_vertices(out / f"frame_{n:03d}.obj") for n in FRAMES}


def size(V: np.ndarray) -> float:
    """The bounding-box diagonal of (V, 3) positions."""
    return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))


@pytest.fixture(scope="module")
def dt_reference(addon, tmp_path_factory):
    """``ebdt transfer --method dt`` on the exported same-connectivity scene."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    _, source, target = build_scene()
    folder = export(tmp_path_factory.mktemp("dt"), source, target)
    frames = transfer_cli(folder, folder.parent / "out")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return folder, frames


# ------------------------------------------------------------------ the tests


def test_shape_keys_match_ebdt_transfer(scene, dt_reference):
    from ebdt.blender import core

    _, expected = dt_reference
    scene, source, target = build_scene()
    before = np.array([tuple(v.co) for v in target.data.vertices])
    options = core.TransferOptions(frame_start=1, frame_end=5, method="dt")
    report = core.transfer_objects(
        scene, bpy.context.evaluated_depsgraph_get(), source, target, options
    )
    scale = size(before)
    assert sorted(report.frames) == FRAMES
    for n in FRAMES:  # the add-on's float64 result is the command line's
        assert np.abs(report.frames[n] - expected[n]).max() <= EXACT * scale, n
    # the frames moved (the armature was evaluated), the reference did not
    assert np.abs(expected[5] - before).max() > 0.1 * scale
    # Blender: one key per frame, 1 on its frame and 0 on its neighbours, constant
    keys = target.data.shape_keys
    assert report.shape_keys == [f"ebdt_{n:03d}" for n in FRAMES]
    assert [b.name for b in keys.key_blocks] == ["Basis", *report.shape_keys]
    for n in FRAMES:
        bpy.context.scene.frame_set(n)
        values = {b.name: b.value for b in keys.key_blocks[1:]}
        assert values == {k: float(k == f"ebdt_{n:03d}") for k in values}, n
        shown = evaluated(target, n) - (0.0, 0.0, OFFSET_Z)  # the Displace acts on top
        assert np.abs(shown - expected[n]).max() <= FLOAT32 * scale, n
    fcurves = {c.data_path: c for c in core_fcurves(keys)}
    curve = fcurves['key_blocks["ebdt_003"].value']
    assert [tuple(p.co) for p in curve.keyframe_points] == [(2, 0), (3, 1), (4, 0)]
    assert {p.interpolation for c in fcurves.values() for p in c.keyframe_points} == {"CONSTANT"}
    # the target's mesh, UVs, material and modifiers are kept
    assert np.array_equal(np.array([tuple(v.co) for v in target.data.vertices]), before)
    assert [u.name for u in target.data.uv_layers] == ["UVMap"]
    assert [m.name for m in target.data.materials] == ["skin"]
    assert [m.name for m in target.modifiers] == ["Offset"]


def test_mesh_cache_operator_matches_ebdt_transfer(scene, dt_reference, tmp_path):
    _, expected = dt_reference
    scene, source, target = build_scene()
    settings = scene.ebdt
    settings.output = "MESH_CACHE"
    settings.cache_file = str(tmp_path / "{target}.pc2")
    bpy.context.view_layer.objects.active = target
    bpy.ops.object.mode_set(mode="EDIT")  # the operator leaves Edit Mode first
    assert bpy.ops.ebdt.transfer() == {"FINISHED"}  # the scene's range 1..5
    assert bpy.context.mode == "OBJECT"
    assert (tmp_path / "Target.pc2").is_file()
    assert [m.name for m in target.modifiers] == ["ebdt Mesh Cache", "Offset"]
    assert target.data.shape_keys is None
    scale = size(expected[1])
    for n in FRAMES:
        shown = evaluated(target, n) - (0.0, 0.0, OFFSET_Z)
        assert np.abs(shown - expected[n]).max() <= FLOAT32 * scale, n
    # outside the range the cache holds its first and last frames
    assert np.abs(evaluated(target, 0) - evaluated(target, 1)).max() == 0
    assert np.abs(evaluated(target, 9) - evaluated(target, 5)).max() == 0
    # a second run replaces the first: shape keys now, the modifier gone
    settings.output = "SHAPE_KEYS"
    assert bpy.ops.ebdt.transfer() == {"FINISHED"}
    assert [m.name for m in target.modifiers] == ["Offset"]
    assert len(target.data.shape_keys.key_blocks) == 1 + len(FRAMES)
    assert bpy.ops.ebdt.clear_results() == {"FINISHED"}
    assert [b.name for b in target.data.shape_keys.key_blocks] == ["Basis"]


def test_markers_from_vertex_groups_match_ebdt_transfer(scene, tmp_path):
    from ebdt.blender import core

    scene, source, target = build_scene(markers=True)
    folder = export(tmp_path, source, target)
    markers = folder / "markers.txt"  # written here from the table, not by the add-on
    # in the order of their names, the order the add-on documents (the fit sums the
    # markers in their order: another order changes the result by rounding, ~1e-9)
    markers.write_text("".join(f"{s} {t}\n" for _, s, t in sorted(marker_table())))
    expected = transfer_cli(folder, tmp_path / "out", "--markers", markers)
    options = core.TransferOptions(frame_start=1, frame_end=5)
    report = core.transfer_objects(
        scene, bpy.context.evaluated_depsgraph_get(), source, target, options
    )
    table = sorted(marker_table())
    assert report.inputs.marker_names == [name for name, _, _ in table]
    assert report.inputs.markers.tolist() == [[s, t] for _, s, t in table]
    scale = size(expected[1])
    for n in FRAMES:
        assert np.abs(report.frames[n] - expected[n]).max() <= EXACT * scale, n
        shown = evaluated(target, n) - (0.0, 0.0, OFFSET_Z)
        assert np.abs(shown - expected[n]).max() <= FLOAT32 * scale, n


def test_marker_errors_name_the_group(scene):
    from ebdt.blender import gather

    _, source, target = build_scene(markers=True)
    target.vertex_groups["ebdt_marker_top_90"].add([0, 1], 1.0, "REPLACE")
    with pytest.raises(gather.BlenderInputError, match="'ebdt_marker_top_90' of 'Target' has 3"):
        gather.marker_pairs(source, target)
    target.vertex_groups.remove(target.vertex_groups["ebdt_marker_top_90"])
    with pytest.raises(gather.BlenderInputError, match="ebdt_marker_top_90 of 'Source' have no"):
        gather.marker_pairs(source, target)
    source.vertex_groups.remove(source.vertex_groups["ebdt_marker_top_90"])
    target.vertex_groups["ebdt_marker_top_180"].add([0], 1.0, "REPLACE")
    target.vertex_groups["ebdt_marker_top_180"].remove([36])
    with pytest.raises(gather.BlenderInputError, match="'ebdt_marker_bottom_0' and 'ebdt_ma"):
        gather.marker_pairs(source, target)  # both on target vertex 0
    for name in [g.name for g in source.vertex_groups if g.name.startswith("ebdt_marker_")]:
        source.vertex_groups.remove(source.vertex_groups[name])
    for name in [g.name for g in target.vertex_groups if g.name.startswith("ebdt_marker_")]:
        target.vertex_groups.remove(target.vertex_groups[name])
    for obj in (source, target):
        for name, vertex in (("a", 0), ("b", 1)):
            obj.vertex_groups.new(name=f"ebdt_marker_{name}").add([vertex], 1.0, "REPLACE")
    with pytest.raises(gather.BlenderInputError, match="2 marker.*at least 3"):
        gather.marker_pairs(source, target)
    # without markers, meshes of different connectivity are refused before any work;
    # the operator reports it (bpy.ops raises it as a RuntimeError)
    for obj in (source, target):
        for name in ("a", "b"):
            obj.vertex_groups.remove(obj.vertex_groups[f"ebdt_marker_{name}"])
    with pytest.raises(RuntimeError, match="different connectivity"):
        bpy.ops.ebdt.transfer()


def test_examples_from_shape_keys_match_ebdt_transfer(scene, dt_reference, tmp_path):
    from ebdt.blender import core

    folder, dt = dt_reference
    scene, source, target = build_scene()
    # sculpted examples: the plain transfer at frames 3 and 5, thickened near the joint
    examples = {}
    for n, name in ((3, "frame_3"), (5, "frame_005")):  # both namings
        V = dt[n].copy()
        near_joint = np.exp(-8 * (V[:, 2] - 0.8) ** 2)[:, None]
        V[:, :2] += 0.15 * near_joint * (V[:, :2] - V[:, :2].mean(axis=0))
        V = V.astype(np.float32).astype(np.float64)  # what a shape key holds
        examples[n] = V
        io.write_obj(tmp_path / "poses" / f"pose-{n}.obj", V, triangles(target))
        if target.data.shape_keys is None:
            target.shape_key_add(name="Basis", from_mix=False)
        key = target.shape_key_add(name=name, from_mix=False)
        key.data.foreach_set("co", V.ravel())
    muted = target.shape_key_add(name="frame_4", from_mix=False)  # muted: not an example
    muted.mute = True
    expected = transfer_cli(
        folder,
        tmp_path / "out",
        "--method", "ebdt",
        "--example", f"3={tmp_path / 'poses' / 'pose-3.obj'}",
        "--example", f"5={tmp_path / 'poses' / 'pose-5.obj'}",
    )  # fmt: skip
    options = core.TransferOptions(frame_start=1, frame_end=5, method="ebdt")
    report = core.transfer_objects(
        scene, bpy.context.evaluated_depsgraph_get(), source, target, options
    )
    assert sorted(report.inputs.examples) == [3, 5]
    scale = size(dt[1])
    for n in FRAMES:
        assert np.abs(report.frames[n] - expected[n]).max() <= EXACT * scale, n
    # the examples were used: at their frames the result is the example (up to placement)
    for n, V in examples.items():
        offset = report.frames[n] - V
        assert np.abs(offset - offset.mean(axis=0)).max() <= 1e-5 * scale, n
    assert np.abs(report.frames[3] - dt[3]).max() > 1e-3 * scale
    # and the example keys are kept beside the results
    names = [b.name for b in target.data.shape_keys.key_blocks]
    assert names[:4] == ["Basis", "frame_3", "frame_005", "frame_4"]
    # The same examples as the evaluated target at frames 3 and 5 (its keys keyframed,
    # its Displace off): the same result, to float32 (the keys mix in float32). The
    # previous results are removed before the target is evaluated.
    target.modifiers["Offset"].show_viewport = False
    for name, frame in (("frame_3", 3), ("frame_005", 5)):
        block = target.data.shape_keys.key_blocks[name]
        for at, value in ((frame - 1, 0.0), (frame, 1.0), (frame + 1, 0.0)):
            block.value = value
            block.keyframe_insert("value", frame=at)
    options.example_source, options.example_frames = "FRAMES", [3, 5]
    again = core.transfer_objects(
        scene, bpy.context.evaluated_depsgraph_get(), source, target, options
    )
    for n, V in examples.items():
        assert np.abs(again.inputs.examples[n] - V).max() <= FLOAT32 * scale, n
    for n in FRAMES:
        assert np.abs(again.frames[n] - report.frames[n]).max() <= 10 * FLOAT32 * scale, n


def test_failed_transfer_keeps_the_previous_result(scene, monkeypatch):
    from ebdt.blender import apply, core, run

    scene, source, target = build_scene()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    options = core.TransferOptions(frame_start=1, frame_end=5)
    first = core.transfer_objects(scene, depsgraph, source, target, options)
    keys = [b.name for b in target.data.shape_keys.key_blocks]
    no_examples = core.TransferOptions(frame_start=1, frame_end=5, method="ebdt")
    with pytest.raises(run.TransferSetupError, match="at least 2 target examples"):
        core.transfer_objects(scene, depsgraph, source, target, no_examples)
    assert [b.name for b in target.data.shape_keys.key_blocks] == keys
    assert keys[1:] == first.shape_keys
    # a PC2 file beside an unsaved .blend is refused before the transfer runs
    monkeypatch.setattr(run, "transfer_frames", lambda *a, **k: pytest.fail("transfer ran"))
    unsaved = core.TransferOptions(frame_start=1, frame_end=5, output="MESH_CACHE")
    with pytest.raises(apply.BlenderOutputError, match="not saved yet"):
        core.transfer_objects(scene, depsgraph, source, target, unsaved)
    assert [b.name for b in target.data.shape_keys.key_blocks] == keys


def test_changing_vertex_count_names_the_frame(scene):
    from ebdt.blender import core

    scene, source, target = build_scene()
    decimate = source.modifiers.new("Decimate", "DECIMATE")
    decimate.ratio = 1.0
    decimate.keyframe_insert("ratio", frame=3)
    decimate.ratio = 0.5
    decimate.keyframe_insert("ratio", frame=4)
    options = core.TransferOptions(frame_start=1, frame_end=5)
    with pytest.raises(core.gather.BlenderInputError, match="'Source' evaluated at frame 4 has"):
        core.transfer_objects(scene, bpy.context.evaluated_depsgraph_get(), source, target, options)


def test_rest_frame_and_object_motion(scene):
    from ebdt.blender import gather

    scene, source, _ = build_scene()
    source.location, source.rotation_euler = (0, 0, 0), (0, 0, 0)
    source.keyframe_insert("location", frame=1)
    source.keyframe_insert("rotation_euler", frame=1)
    source.location, source.rotation_euler = (1.0, 2.0, 0.5), (0.3, 0.2, 1.0)
    source.keyframe_insert("location", frame=5)
    source.keyframe_insert("rotation_euler", frame=5)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ref, frames = gather.source_animation(
        scene, depsgraph, source, FRAMES, reference="FRAME", rest_frame=3, object_motion=True
    )
    assert scene.frame_current == 1  # the scene's frame is restored
    plain = {n: evaluated(source, n) for n in FRAMES}
    assert np.array_equal(ref.vertices, frames[3])
    world: dict[int, np.ndarray] = {}
    for n in FRAMES:
        bpy.context.scene.frame_set(n)
        world[n] = np.array(source.matrix_world)
    for n in FRAMES:  # the object's motion relative to the rest frame's: M(3)^-1 M(n)
        motion = np.linalg.inv(world[3]) @ world[n]
        expected = plain[n] @ motion[:3, :3].T + motion[:3, 3]
        assert np.allclose(frames[n], expected, atol=1e-5), n


def test_frame_step_shape_keys_and_mesh_cache(scene, tmp_path):
    from ebdt.blender import apply

    target = tube("Target", 8, 3, 0.5, 1.0)
    rest = np.array([tuple(v.co) for v in target.data.vertices])
    frames = {n: rest + (0.0, 0.0, float(n)) for n in (3, 5, 7)}  # every other frame
    shown = {}
    for output in ("keys", "cache"):
        if output == "keys":
            apply.apply_shape_keys(target, frames)
        else:
            assert apply.clear_results(target) == 3
            apply.apply_mesh_cache(target, frames, tmp_path / "step.pc2")
        shown[output] = {f: evaluated(target, f)[:, 2] - rest[:, 2] for f in range(1, 10)}
        for f in range(1, 10):
            held = min(max(f, 3), 7)  # the range's ends hold outside it
            held -= (held - 3) % 2  # between transferred frames: the previous one
            assert np.abs(shown[output][f] - held).max() <= 1e-6, (output, f)
    with pytest.raises(apply.BlenderOutputError, match="evenly spaced"):
        apply.apply_mesh_cache(target, {1: rest, 2: rest, 4: rest}, tmp_path / "x.pc2")
    with pytest.raises(apply.BlenderOutputError, match="not saved yet"):  # "//" = .blend's
        apply.apply_mesh_cache(target, frames, "//ebdt/x.pc2")
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    apply.clear_results(target)
    apply.apply_mesh_cache(target, frames, "//ebdt/x.pc2")
    assert (tmp_path / "ebdt" / "x.pc2").is_file()


def test_blender_imports_ebdt_glb(scene, dt_reference, tmp_path):
    folder, expected = dt_reference
    transfer_cli(folder, tmp_path / "out", "--format", "glb")
    bpy.ops.import_scene.gltf(filepath=str(tmp_path / "out" / "animation.glb"))
    (obj,) = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    keys = obj.data.shape_keys
    # the base and one morph target per frame, named by the frames
    assert [b.name for b in keys.key_blocks[1:]] == [f"frame_{n:03d}" for n in FRAMES]
    fcurves = list(core_fcurves(keys))
    assert len(fcurves) == len(FRAMES)
    # one key per frame (frame k at k / fps), and a last one holding the last frame
    times = sorted({p.co[0] for c in fcurves for p in c.keyframe_points})
    assert times == list(range(len(FRAMES) + 1))
    # at each key the mesh is that frame; glTF is y-up, so Blender shows (x, -z, y)
    for k, n in enumerate(FRAMES):
        x, y, z = expected[n].T
        shown = evaluated(obj, k)
        assert np.abs(shown - np.stack([x, -z, y], axis=1)).max() <= FLOAT32 * size(shown), n


def core_fcurves(key):
    """The F-curves animating a shape key datablock (``ebdt.blender.apply._fcurves``)."""
    from ebdt.blender import apply

    return apply._fcurves(key)


def test_blender_imports_ebdt_usd(scene, dt_reference, tmp_path):
    folder, expected = dt_reference
    transfer_cli(folder, tmp_path / "out", "--format", "usd")
    (stage,) = [p for p in (tmp_path / "out").iterdir() if p.suffix in (".usd", ".usda", ".usdc")]
    bpy.ops.wm.usd_import(filepath=str(stage), set_frame_range=True)
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (FRAMES[0], FRAMES[-1])  # time codes
    (obj,) = [o for o in scene.objects if o.type == "MESH"]
    assert [m.type for m in obj.modifiers] == ["MESH_SEQUENCE_CACHE"]
    # the points at each frame are the frame (the y-up stage is turned by the object)
    for n in FRAMES:
        shown = evaluated(obj, n)
        assert np.abs(shown - expected[n]).max() <= FLOAT32 * size(shown), n


def test_extension_installs_into_blender(tmp_path):
    """The zip of ``python -m ebdt.blender.package`` installs as an extension and runs."""
    from ebdt.blender import package

    archive = package.build(tmp_path / "ebdt-blender.zip")
    script = textwrap.dedent(
        """
        import sys, bpy
        bpy.ops.extensions.package_install_files(
            filepath=sys.argv[1], repo="user_default", enable_on_install=True
        )
        import addon_utils
        assert "bl_ext.user_default.ebdt" in {m.__name__ for m in addon_utils.modules()}
        bpy.ops.ebdt.transfer.get_rna_type()  # (KeyError for an operator not registered)
        assert hasattr(bpy.types.Scene, "ebdt")
        # a cube whose shape key rises over frames 1..3, onto a wider cube
        for obj in list(bpy.data.objects):  # (factory settings would disable the add-on)
            bpy.data.objects.remove(obj)
        bpy.ops.mesh.primitive_cube_add()
        source = bpy.context.active_object
        source.shape_key_add(name="Basis")
        lift = source.shape_key_add(name="lift")
        for point in lift.data:
            point.co.z += 0.5 * (point.co.z > 0)
        for frame, value in ((1, 0.0), (3, 1.0)):
            lift.value = value
            lift.keyframe_insert("value", frame=frame)
        bpy.ops.mesh.primitive_cube_add(location=(4, 0, 0), scale=(2, 1, 1))
        target = bpy.context.active_object
        scene = bpy.context.scene
        scene.frame_start, scene.frame_end = 1, 3
        scene.ebdt.source, scene.ebdt.target = source, target
        assert bpy.ops.ebdt.transfer() == {"FINISHED"}
        print("ok", bpy.ops.ebdt.transfer.idname(), len(target.data.shape_keys.key_blocks))
        """
    )
    environment = {**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "blender")}
    done = subprocess.run(
        [sys.executable, "-c", script, str(archive)],
        capture_output=True,
        text=True,
        env=environment,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "ok EBDT_OT_transfer 4" in done.stdout, done.stdout  # Basis and 3 frames


def test_transfer_inputs_are_checked_before_any_work():
    from ebdt.blender import run
    from ebdt.nodes.types import Mesh

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
    mesh = Mesh(V, np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]), "tetra")
    source = {1: V, 2: V + 0.1}
    cases = [
        ({"method": "blend"}, "unknown method 'blend'"),
        ({"backend": "dask"}, "unknown backend 'dask'"),
        ({"method": "ebdt", "examples": {1: V}}, "at least 2 target examples, got 1"),
        ({"method": "pyun", "examples": {1: V, 7: V}}, "frame 7 is for a frame that is not"),
        ({"method": "ebdt", "examples": {1: V, 2: V[:3]}}, r"frame 2 has \(3, 3\) vertices"),
    ]
    for options, message in cases:
        with pytest.raises(run.TransferSetupError, match=message):
            run.transfer_frames(mesh, source, mesh, **options)
    with pytest.raises(run.TransferSetupError, match=r"source frame 2 has \(3, 3\)"):
        run.transfer_frames(mesh, {1: V, 2: V[:3]}, mesh)


class _Layout:
    """Records what a panel's ``draw`` asks of its layout (no UI runs headless); flags
    such as ``use_property_split`` are plain attributes."""

    def __init__(self, record: list[tuple[str, str]]) -> None:
        self.record = record

    def prop(self, data, name: str, **_: object) -> None:
        self.record.append(("prop", name))

    def operator(self, idname: str, **_: object) -> None:
        self.record.append(("operator", idname))

    def label(self, text: str = "", **_: object) -> None:
        self.record.append(("label", text))

    def column(self, **_: object) -> _Layout:
        return self

    def row(self, **_: object) -> _Layout:
        return self


def test_panel_draws_every_setting_and_operator(scene):
    from ebdt.blender import panel

    settings = scene.ebdt
    names = set(settings.bl_rna.properties.keys()) - {"rna_type", "name"}
    drawn: set[str] = set()
    operators: set[str] = set()
    for method, source, reference, scene_range, output in (
        ("dt", "SHAPE_KEYS", "BASE", True, "SHAPE_KEYS"),
        ("ebdt", "SHAPE_KEYS", "FRAME", False, "MESH_CACHE"),
        ("ebdt", "FRAMES", "BASE", True, "SHAPE_KEYS"),
    ):
        settings.method, settings.example_source, settings.reference = method, source, reference
        settings.use_scene_range, settings.output = scene_range, output
        record: list[tuple[str, str]] = []
        holder = type("Panel", (), {"layout": _Layout(record)})()
        panel.EBDT_PT_transfer.draw(holder, bpy.context)
        drawn |= {name for kind, name in record if kind == "prop"}
        operators |= {name for kind, name in record if kind == "operator"}
    assert drawn == names  # every setting is reachable, and only real ones are drawn
    from dataclasses import fields

    from ebdt.blender.core import TransferOptions

    options = {f.name for f in fields(TransferOptions)} - {"settings"}  # --set: scripts only
    assert options <= names, options - names  # every option has its setting
    assert operators == {"ebdt.transfer", "ebdt.clear_results"}
    for name in operators:  # registered (bpy.ops answers any name; its RNA type does not)
        getattr(bpy.ops.ebdt, name.split(".")[1]).get_rna_type()


def test_pin_vertex_groups_hold_and_match_ebdt_transfer_pin(scene, tmp_path):
    """Target vertex groups ``ebdt_pin_1-2`` and ``ebdt_pin_4-5`` (frames 1..2, 4..5):
    their vertices stay still over their frames, and the result is ``ebdt transfer --pin
    FILE``'s with the same vertices written by hand."""
    from ebdt.blender import core, panel

    scene, source, target = build_scene()
    top = [8 * 12 + 3]  # a vertex of the top ring: it moves with the bend
    middle = [4 * 12 + 9]
    target.vertex_groups.new(name="ebdt_pin_1-2").add(top, 1.0, "REPLACE")
    target.vertex_groups.new(name="ebdt_pin_4-5").add(middle, 1.0, "REPLACE")
    assert panel.pin_summary(target, "ebdt_pin") == "Pins: ebdt_pin_1-2, ebdt_pin_4-5"
    options = core.TransferOptions(frame_start=1, frame_end=5, method="dt")
    depsgraph = bpy.context.evaluated_depsgraph_get()
    report = core.transfer_objects(scene, depsgraph, source, target, options)
    assert "2 pins" in str(report)
    frames = report.frames
    scale = size(frames[1])
    for vertex, span in ((top[0], [1, 2]), (middle[0], [4, 5])):
        P = np.stack([frames[n][vertex] for n in span])
        assert np.linalg.norm(P - P[0], axis=1).max() <= 1e-3 * scale, vertex
    folder = export(tmp_path, source, target)
    pins = folder / "pins.txt"  # beside the inputs: --out may not hold an input's folder
    pins.write_text(f"{top[0]} 1:2\n{middle[0]} 4:5  # by hand\n")
    expected = transfer_cli(folder, tmp_path / "out", "--pin", pins)
    for n in FRAMES:
        assert np.abs(frames[n] - expected[n]).max() <= EXACT * scale, n
    plain = transfer_cli(folder, tmp_path / "plain", "--set", "contacts.node=contacts.none")
    for vertex, span in ((top[0], [1, 2]), (middle[0], [4, 5])):
        P = np.stack([plain[n][vertex] for n in span])
        assert np.linalg.norm(P - P[0], axis=1).max() > 0.01 * scale  # unpinned, it moves


def test_a_single_pin_group_holds_its_vertex_exactly(scene):
    from ebdt.blender import core

    scene, source, target = build_scene()
    vertex = 8 * 12 + 3
    target.vertex_groups.new(name="ebdt_pin").add([vertex], 1.0, "REPLACE")
    options = core.TransferOptions(frame_start=1, frame_end=5, method="dt")
    report = core.transfer_objects(
        scene, bpy.context.evaluated_depsgraph_get(), source, target, options
    )
    P = np.stack([report.frames[n][vertex] for n in FRAMES])
    assert np.linalg.norm(P - P[0], axis=1).max() <= 1e-3 * size(report.frames[1])


def test_a_malformed_pin_group_is_named(scene):
    from ebdt.blender import core, gather, panel

    scene, source, target = build_scene()
    target.vertex_groups.new(name="ebdt_pin_late").add([0], 1.0, "REPLACE")
    options = core.TransferOptions(frame_start=1, frame_end=5, method="dt")
    with pytest.raises(gather.BlenderInputError, match=r"'ebdt_pin_late' of 'Target'.*12-30"):
        core.transfer_objects(scene, bpy.context.evaluated_depsgraph_get(), source, target, options)
    assert "ebdt_pin_late" in panel.pin_summary(target, "ebdt_pin")
