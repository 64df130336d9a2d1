"""ebdt for Blender: transfer a mesh animation from a source object onto a target object.

The 3D view's sidebar (N) gets an "ebdt" tab: choose the source (any animated mesh:
shape keys, armature, modifiers), the target, the frames and the method, and press
*Transfer Animation*. The result comes back onto the target as keyframed shape keys or a
Mesh Cache modifier; the target's mesh, UVs, materials and modifiers stay. Install and
conventions: docs/blender.md.

Modules: ``gather`` (scene -> meshes, frames, markers, examples), ``run`` (the graph of
``ebdt transfer``, in-process; no ``bpy``), ``apply`` (results -> shape keys / Mesh
Cache), ``core`` (the three together: ``transfer_objects``), ``properties``,
``operators``, ``panel`` (the UI), ``package`` (builds the installable zip).

Importing this package (and ``run``, ``gather``, ``package``) needs no ``bpy``; the other
modules and ``register()`` do.
"""

from __future__ import annotations

from typing import Any

bl_info = {
    "name": "ebdt: example-based deformation transfer",
    "author": "ebdt",
    "version": (0, 1, 0),
    "blender": (4, 2, 0),
    "location": "3D View > Sidebar > ebdt",
    "description": "Retarget a mesh animation onto another mesh (Sumner & Popovic 2004, "
    "Chu & Lin 2009)",
    "category": "Animation",
}


def _classes() -> tuple[Any, ...]:
    from . import operators, panel, properties

    return (*properties.CLASSES, *operators.CLASSES, *panel.CLASSES)


def register() -> None:
    """Register the settings (``bpy.types.Scene.ebdt``), the operators and the panel."""
    import bpy

    from . import properties

    for cls in _classes():
        bpy.utils.register_class(cls)
    bpy.types.Scene.ebdt = bpy.props.PointerProperty(type=properties.EBDT_PG_settings)


def unregister() -> None:
    """Undo ``register()``."""
    import bpy

    if hasattr(bpy.types.Scene, "ebdt"):
        del bpy.types.Scene.ebdt
    for cls in reversed(_classes()):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
