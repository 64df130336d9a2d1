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

from . import gather
from .core import CORRESPONDENCE_ITEMS, EXAMPLE_SOURCE_ITEMS, OUTPUT_ITEMS, TransferOptions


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
    frame_start: IntProperty(name="Start", default=TransferOptions.frame_start)  # type: ignore[valid-type]
    frame_end: IntProperty(name="End", default=TransferOptions.frame_end)  # type: ignore[valid-type]
    frame_step: IntProperty(name="Step", default=TransferOptions.frame_step, min=1)  # type: ignore[valid-type]
    method: EnumProperty(  # type: ignore[valid-type]
        name="Method",
        items=[
            ("dt", "Deformation Transfer", "Sumner & Popovic 2004: no examples"),
            ("ebdt", "Example-Based", "Chu & Lin 2009: target examples at 2+ frames"),
            ("pyun", "Displacement Blending", "Pyun et al. 2003: target examples at 2+ frames"),
        ],
        default=TransferOptions.method,
    )
    reference: EnumProperty(  # type: ignore[valid-type]
        name="Source Reference",
        items=[
            ("BASE", "Base Mesh", "The source's undeformed mesh (bind pose / Basis key)"),
            ("FRAME", "Rest Frame", "The evaluated source at the rest frame"),
        ],
        default=TransferOptions.reference,
    )
    rest_frame: IntProperty(name="Rest Frame", default=TransferOptions.rest_frame)  # type: ignore[valid-type]
    object_motion: BoolProperty(  # type: ignore[valid-type]
        name="Object Motion",
        default=TransferOptions.object_motion,
        description="Include the source object's own transform, relative to the rest frame "
        "(Base Mesh: the first frame)",
    )
    correspondence: EnumProperty(  # type: ignore[valid-type]
        name="Correspondence",
        items=list(CORRESPONDENCE_ITEMS),
        default=TransferOptions.correspondence,
    )
    marker_prefix: StringProperty(  # type: ignore[valid-type]
        name="Marker Prefix", default=TransferOptions.marker_prefix
    )
    pin_group: StringProperty(  # type: ignore[valid-type]
        name="Pins",
        default=TransferOptions.pin_group,
        description="Target vertex group whose vertices stay still (<name>_<first>-<last>: "
        "over those frames only)",
    )
    example_source: EnumProperty(  # type: ignore[valid-type]
        name="Examples",
        items=list(EXAMPLE_SOURCE_ITEMS),
        default=TransferOptions.example_source,
    )
    example_prefix: StringProperty(  # type: ignore[valid-type]
        name="Example Prefix", default=TransferOptions.example_prefix
    )
    example_frames: StringProperty(  # type: ignore[valid-type]
        name="Example Frames", default="", description="e.g. 12, 30"
    )
    output: EnumProperty(  # type: ignore[valid-type]
        name="Output",
        items=list(OUTPUT_ITEMS),
        default=TransferOptions.output,
    )
    result_prefix: StringProperty(  # type: ignore[valid-type]
        name="Result Prefix", default=TransferOptions.result_prefix
    )
    cache_file: StringProperty(  # type: ignore[valid-type]
        name="PC2 File",
        default=TransferOptions.cache_file,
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
        default=TransferOptions.backend,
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
