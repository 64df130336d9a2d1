"""Check inside Blender that an ebdt ``animation.glb`` imports as a shape-key animation.

Run (Blender's own Python, not the venv)::

    blender -b --python bench/glb_blender_check.py -- out/animation.glb [FRAME_INDEX FPS]

Prints the mesh size, the shape keys, the action's keys and interpolation, and saves the
evaluated vertex positions at frame index FRAME_INDEX (default 1) of an animation written
at FPS (default 24) to ``/tmp/blender_frame.npy`` in glTF axes (y up), so they can be
compared with the frame that was written::

    python -c "import numpy as np; from ebdt.nodes import io; \
        print(abs(np.load('/tmp/blender_frame.npy') - io.read_vertices('frame.obj')).max())"
"""

from __future__ import annotations

import sys

import bpy  # type: ignore[import-not-found]
import numpy as np

if not hasattr(np, "bool"):  # Debian's Blender 3.4 glTF add-on still uses np.bool
    np.bool = bool  # type: ignore[attr-defined]


def main() -> None:
    """Import the GLB named after ``--`` and report what Blender made of it."""
    args = sys.argv[sys.argv.index("--") + 1 :]
    path = args[0]
    index = int(args[1]) if len(args) > 1 else 1
    fps = float(args[2]) if len(args) > 2 else 24.0
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=path)
    obj = next(o for o in bpy.data.objects if o.type == "MESH")
    keys = obj.data.shape_keys
    print("vertices", len(obj.data.vertices), "polygons", len(obj.data.polygons))
    print("shape keys", len(keys.key_blocks) - 1, [k.name for k in keys.key_blocks[1:4]], "...")
    action = keys.animation_data.action
    curve = action.fcurves[0]
    print(
        "action",
        action.name,
        "frame range",
        tuple(action.frame_range),
        "curves",
        len(action.fcurves),
        "keys per curve",
        len(curve.keyframe_points),
        "interpolation",
        curve.keyframe_points[0].interpolation,
    )
    scene = bpy.context.scene
    scene.frame_set(round(index / fps * scene.render.fps))
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
    co = np.array([v.co[:] for v in mesh.vertices]) @ np.array(obj.matrix_world)[:3, :3].T
    np.save("/tmp/blender_frame.npy", np.stack([co[:, 0], co[:, 2], -co[:, 1]], axis=1))
    print(
        "saved /tmp/blender_frame.npy, frame index", index, "at Blender frame", scene.frame_current
    )


main()
