"""The add-on's operators: ``ebdt.transfer``, ``ebdt.clear_results``."""

from __future__ import annotations

from typing import Any

import bpy

from ebdt.runner.errors import GraphError, RunError

from . import apply, core, properties

ERRORS = (ValueError, OSError, GraphError, RunError)
"""What an operator reports in Blender's status bar instead of a traceback: bad inputs
(``BlenderInputError``, ``MarkerError``, ``MeshError``, ...), files, graphs and runs."""


class EBDT_OT_transfer(bpy.types.Operator):  # noqa: N801 (Blender's class naming)
    """Transfer the source's animation onto the target (ebdt)"""

    bl_idname = "ebdt.transfer"
    bl_label = "Transfer Animation"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context: Any) -> bool:
        settings = context.scene.ebdt
        return settings.source is not None and settings.target is not None

    def execute(self, context: Any) -> set[str]:
        scene = context.scene
        settings = scene.ebdt
        if context.mode != "OBJECT":  # edit-mode changes would be lost, or overwrite keys
            bpy.ops.object.mode_set(mode="OBJECT")
        try:
            report = core.transfer_objects(
                scene,
                context.evaluated_depsgraph_get(),
                settings.source,
                settings.target,
                properties.options(settings, scene),
            )
        except ERRORS as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        self.report({"INFO"}, str(report))
        return {"FINISHED"}


class EBDT_OT_clear_results(bpy.types.Operator):  # noqa: N801
    """Remove the target's transferred shape keys and Mesh Cache modifier"""

    bl_idname = "ebdt.clear_results"
    bl_label = "Clear Results"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context: Any) -> bool:
        return context.scene.ebdt.target is not None

    def execute(self, context: Any) -> set[str]:
        settings = context.scene.ebdt
        removed = apply.clear_results(settings.target, settings.result_prefix)
        self.report({"INFO"}, f"ebdt: removed {removed} results from {settings.target.name!r}")
        return {"FINISHED"}


CLASSES = (EBDT_OT_transfer, EBDT_OT_clear_results)
