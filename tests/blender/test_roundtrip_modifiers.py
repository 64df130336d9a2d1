"""The add-on on objects whose modifiers change the vertex count (a Subdivision Surface on
the source and on the target), in real Blender (``bpy``).

ebdt reads both base meshes (the modifier off while it evaluates), keys the result onto
the target's base mesh, and says so; the modifiers are back on after, and act on top of
the result. The truth: the same scene without the Subdivision Surface modifiers.
"""

from __future__ import annotations

import numpy as np
from ebdt_tools import require_module
from test_blender_addon import FRAMES, OFFSET_Z, build_scene, evaluated, size

bpy = require_module("bpy", "blender")  # Blender as a Python module: CPython 3.11 only

FLOAT32 = 2e-6  # what Blender shows (float32) against the float64 result, same scale


def transfer(subdivide: bool):
    """The marker scene transferred with shape keys (with or without a Subdivision Surface
    on both objects): (report, target)."""
    from ebdt.blender import core

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene, source, target = build_scene(markers=True)
    if subdivide:
        for obj in (source, target):
            obj.modifiers.new("Smooth", "SUBSURF").levels = 1
    options = core.TransferOptions(frame_start=1, frame_end=5, method="dt")
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return core.transfer_objects(scene, depsgraph, source, target, options), target


def test_subdivided_objects_transfer_on_their_base_meshes(scene):
    plain, _ = transfer(subdivide=False)
    report, target = transfer(subdivide=True)
    count = len(target.data.vertices)
    for n in FRAMES:  # the same result as without the modifiers, on the base mesh
        assert report.frames[n].shape == (count, 3)
        assert np.abs(report.frames[n] - plain.frames[n]).max() <= 1e-9 * size(plain.frames[n])
    # the artist is told, with the counts
    data = target.data  # one subdivision: a vertex per vertex, edge and face
    subdivided = len(data.vertices) + len(data.edges) + len(data.polygons)
    text = str(report)
    assert f"'Target' has a Subdivision Surface modifier 'Smooth' ({count} → {subdivided} " in text
    assert "'Source' has a Subdivision Surface modifier 'Smooth'" in text
    assert "still applies on top of the result" in text
    # the modifiers are back on, after the result (shape keys act first)
    smooth = target.modifiers["Smooth"]
    assert smooth.show_viewport
    assert len(evaluated(target, 3)) == subdivided  # subdivided on top of the result
    smooth.show_viewport = False
    for n in FRAMES:
        shown = evaluated(target, n) - (0.0, 0.0, OFFSET_Z)  # the Displace acts on top
        assert np.abs(shown - report.frames[n]).max() <= FLOAT32 * size(shown), n
