"""The add-on's panel: 3D view sidebar (N), tab "ebdt"."""

from __future__ import annotations

from typing import Any

import bpy


class EBDT_PT_transfer(bpy.types.Panel):  # noqa: N801 (Blender's class naming)
    """Source, target, frames, method, examples and output of ``ebdt.transfer``."""

    bl_label = "Animation Transfer"
    bl_idname = "EBDT_PT_transfer"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ebdt"

    def draw(self, context: Any) -> None:
        settings = context.scene.ebdt
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        column = layout.column()
        column.prop(settings, "source")
        column.prop(settings, "target")
        column.prop(settings, "use_scene_range")
        if not settings.use_scene_range:
            row = column.row(align=True)
            row.prop(settings, "frame_start")
            row.prop(settings, "frame_end")
            row.prop(settings, "frame_step")
        column.prop(settings, "reference")
        if settings.reference == "FRAME":
            column.prop(settings, "rest_frame")
        column.prop(settings, "object_motion")
        column.prop(settings, "correspondence")
        if settings.correspondence != "IDENTITY":
            column.prop(settings, "marker_prefix")
        column.prop(settings, "pin_group")
        column.label(text=pin_summary(settings.target, settings.pin_group), icon="PINNED")
        column.prop(settings, "method")
        if settings.method != "dt":
            column.prop(settings, "example_source")
            if settings.example_source == "SHAPE_KEYS":
                column.prop(settings, "example_prefix")
            else:
                column.prop(settings, "example_frames")
        column.prop(settings, "output")
        if settings.output == "MESH_CACHE":
            column.prop(settings, "cache_file")
        column.prop(settings, "result_prefix")
        advanced = layout.column(heading="Runner")
        advanced.prop(settings, "backend")
        advanced.prop(settings, "jobs")
        advanced.prop(settings, "cache_folder")
        row = layout.row()
        row.scale_y = 1.4
        row.operator("ebdt.transfer", icon="ARMATURE_DATA")
        layout.operator("ebdt.clear_results", icon="X")


def pin_summary(target: Any, name: str) -> str:
    """The panel's pin indicator: the target's pin groups, by name (drawn on every redraw,
    so it reads the groups' names, not their vertices)."""
    from . import gather

    if target is None or target.type != "MESH":
        return "Pins: no target"
    try:
        groups = gather.pin_groups(target, name)
    except gather.BlenderInputError as error:
        return f"Pins: {error}"
    if not groups:
        return f"Pins: none (no vertex group {name!r})"
    return f"Pins: {', '.join(sorted(groups))}"


CLASSES = (EBDT_PT_transfer,)
