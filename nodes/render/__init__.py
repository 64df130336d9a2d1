"""Stage ``render``: PNG pictures of meshes, rendered headless.

Contract: a family (each picture takes its own data) whose members all take the target
mesh and write one PNG::

    target: Mesh, ...  ->  files: list[str]   (whole, sink)

Every panel of one picture shares one view direction and one scale, so sizes and motions
compare across panels. Variants, one module each: ``render.comparison``
(``comparison``: source / plain transfer / example-based / truth), ``render.error_heatmap``
(``error_heatmap``) and ``render.segmentation`` (``segmentation``: the patches). The
renderer is ``raster`` (z-buffer, shading) and ``layout`` (panels, titles, colour bars);
the invariants are in ``checks``.
"""

from ebdt.nodes.render.comparison import comparison_sheet, render_comparison
from ebdt.nodes.render.error_heatmap import error_heatmap, render_error_heatmap, vertex_errors
from ebdt.nodes.render.layout import Panel, grid, render_meshes
from ebdt.nodes.render.raster import (
    BACKGROUND,
    CLAY,
    DPI,
    ERROR_UNITS,
    Up,
    View,
    rasterize,
    shade,
    vertex_normals,
)
from ebdt.nodes.render.segmentation import patch_colors, render_segmentation, segmentation_picture
from ebdt.nodes.types import Mesh
from ebdt.runner.stages import stage

STAGE = stage(
    "render",
    inputs={"target": Mesh},
    outputs={"files": list[str]},
    sink=True,
    open=True,
    doc="PNG pictures of meshes",
    checks="ebdt.nodes.render.checks",
)

__all__ = [
    "BACKGROUND",
    "CLAY",
    "DPI",
    "ERROR_UNITS",
    "STAGE",
    "Panel",
    "Up",
    "View",
    "comparison_sheet",
    "error_heatmap",
    "grid",
    "patch_colors",
    "rasterize",
    "render_comparison",
    "render_error_heatmap",
    "render_meshes",
    "render_segmentation",
    "segmentation_picture",
    "shade",
    "vertex_errors",
    "vertex_normals",
]
