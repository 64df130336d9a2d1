"""The add-on's settings: one ``EBDT_PG_settings`` per scene (``scene.ebdt``)."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from . import apply, gather
from .core import TransferOptions


def _is_mesh(_: Any, obj: Any) -> bool:
    """Pointer poll: only mesh objects can be a source or a target."""
    return bool(obj.type == "MESH")


class EBDT_PG_settings(bpy.types.PropertyGroup):  # noqa: N801 (Blender's class naming)
    """What the ``ebdt.transfer`` operator transfers, from where, and how."""

    source: PointerProperty(  # type: ignore[valid-type]
        name="Source", type=bpy.types.Object, poll=_is_mesh, description="Animated source mesh"
    )
    target: PointerProperty(  # type: ignore[valid-type]
        name="Target", type=bpy.types.Object, poll=_is_mesh, description="Mesh to animate"
    )
    use_scene_range: BoolProperty(  # type: ignore[valid-type]
        name="Scene Range", default=True, description="Transfer the scene's frame range"
    )
    frame_start: IntProperty(name="Start", default=1)  # type: ignore[valid-type]
    frame_end: IntProperty(name="End", default=250)  # type: ignore[valid-type]
    frame_step: IntProperty(name="Step", default=1, min=1)  # type: ignore[valid-type]
    method: EnumProperty(  # type: ignore[valid-type]
        name="Method",
        items=[
            ("dt", "Deformation Transfer", "Sumner & Popovic 2004: no examples"),
            ("ebdt", "Example-Based", "Chu & Lin 2009: target examples at 2+ frames"),
            ("pyun", "Displacement Blending", "Pyun et al. 2003: target examples at 2+ frames"),
        ],
        default="dt",
    )
    reference: EnumProperty(  # type: ignore[valid-type]
        name="Source Reference",
        items=[
            ("BASE", "Base Mesh", "The source's undeformed mesh (bind pose / Basis key)"),
            ("FRAME", "Rest Frame", "The evaluated source at the rest frame"),
        ],
        default="BASE",
    )
    rest_frame: IntProperty(name="Rest Frame", default=0)  # type: ignore[valid-type]
    object_motion: BoolProperty(  # type: ignore[valid-type]
        name="Object Motion",
        default=False,
        description="Include the source object's own transform, relative to the rest frame "
        "(Base Mesh: the first frame)",
    )
    correspondence: EnumProperty(  # type: ignore[valid-type]
        name="Correspondence",
        items=[
            ("AUTO", "Auto", "Markers if marker vertex groups exist, else same connectivity"),
            ("IDENTITY", "Same Connectivity", "Source and target share vertices and faces"),
            ("MARKERS", "Markers", "Vertex groups <prefix><name>, one vertex each, on both"),
        ],
        default="AUTO",
    )
    marker_prefix: StringProperty(  # type: ignore[valid-type]
        name="Marker Prefix", default=gather.MARKER_PREFIX
    )
    example_source: EnumProperty(  # type: ignore[valid-type]
        name="Examples",
        items=[
            ("SHAPE_KEYS", "Shape Keys", "Target shape keys <prefix><N>: the pose at frame N"),
            ("FRAMES", "Frames", "The evaluated target at the example frames"),
        ],
        default="SHAPE_KEYS",
    )
    example_prefix: StringProperty(  # type: ignore[valid-type]
        name="Example Prefix", default=gather.EXAMPLE_PREFIX
    )
    example_frames: StringProperty(  # type: ignore[valid-type]
        name="Example Frames", default="", description="e.g. 12, 30"
    )
    output: EnumProperty(  # type: ignore[valid-type]
        name="Output",
        items=[
            ("SHAPE_KEYS", "Shape Keys", "One shape key per frame, keyframed on its frame"),
            ("MESH_CACHE", "Mesh Cache", "A PC2 point cache read by a Mesh Cache modifier"),
        ],
        default="SHAPE_KEYS",
    )
    result_prefix: StringProperty(  # type: ignore[valid-type]
        name="Result Prefix", default=apply.RESULT_PREFIX
    )
    cache_file: StringProperty(  # type: ignore[valid-type]
        name="PC2 File",
        default="//ebdt/{target}.pc2",
        subtype="FILE_PATH",
        description="Point cache to write; {target} is the target's name, // the .blend's folder",
    )
    backend: EnumProperty(  # type: ignore[valid-type]
        name="Backend",
        items=[
            ("threading", "Threads", "Frames on threads of Blender's process"),
            ("sequential", "Sequential", "One frame after the other"),
            ("loky", "Processes", "Worker processes of Blender's Python"),
        ],
        default="threading",
    )
    jobs: IntProperty(  # type: ignore[valid-type]
        name="Jobs", default=0, min=0, description="Workers (0: one per CPU)"
    )
    cache_folder: StringProperty(  # type: ignore[valid-type]
        name="Cache Folder",
        default="",
        subtype="DIR_PATH",
        description="ebdt's cache (reruns reuse unchanged stages); empty: in memory",
    )


def options(settings: Any, scene: Any) -> TransferOptions:
    """The ``TransferOptions`` of a scene's ``EBDT_PG_settings``.

    Parameters
    ----------
    settings : ``scene.ebdt``
    scene : the scene (its frame range when ``use_scene_range``)
    """
    given = {
        f.name: getattr(settings, f.name)
        for f in fields(TransferOptions)
        if f.name in settings.bl_rna.properties
    }  # the settings are named as the options; these differ in form:
    if settings.use_scene_range:
        given.update(
            frame_start=scene.frame_start, frame_end=scene.frame_end, frame_step=scene.frame_step
        )
    folder = settings.cache_folder
    given.update(
        example_frames=gather.parse_frames(settings.example_frames),
        jobs=settings.jobs or None,
        cache_folder=bpy.path.abspath(folder) if folder else "",
    )
    return TransferOptions(**given)


CLASSES = (EBDT_PG_settings,)
