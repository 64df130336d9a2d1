"""Stage ``correspondence``: triangle pairs between the source and the target.

Contract (every variant)::

    source: Mesh, target: Mesh  ->  correspondence: Correspondence   (whole)

A correspondence is a list of (source face, target face) pairs; deformation transfer
applies the gradient of each paired source face to its target face. Variants may output
more (the markers' ``fitted`` source).

Variants, one module each:

- ``correspondence.identity`` (``identity``): face i pairs with face i (one connectivity);
- ``correspondence.markers`` (``markers``; Sumner & Popović 2004 §5): fit the source onto
  the target from marker vertices (``fit``), then pair close, compatible triangles
  (``pairing``);
- ``correspondence.trimesh_nricp`` (``trimesh_nricp``): the same pairing on trimesh's fit,
  a baseline.

Shared: ``pairs`` (identity pairs, validation), ``marker_files``, ``surface`` (closest
compatible points); the invariants are in ``checks``.
"""

from typing import TYPE_CHECKING

from ebdt.nodes.correspondence.identity import correspondence_identity
from ebdt.nodes.correspondence.pairs import CorrespondenceError, check_pairs, identity_pairs
from ebdt.nodes.types import Correspondence, Mesh
from ebdt.runner.stages import stage

if TYPE_CHECKING:  # imported on first use (``__getattr__``): scipy.spatial is slow to load
    from ebdt.nodes.correspondence.fit import (
        ALIGN,
        ALIGNMENTS,
        RELEASE,
        W_CLOSEST,
        W_IDENTITY,
        W_SMOOTH,
        W_SMOOTH_RELEASED,
        align_to_markers,
        fit_source_to_target,
        fit_weights,
    )
    from ebdt.nodes.correspondence.marker_files import (
        MIN_MARKERS,
        MarkerError,
        read_markers,
        require_markers,
    )
    from ebdt.nodes.correspondence.markers import correspondence_markers
    from ebdt.nodes.correspondence.pairing import (
        MARKERS_THRESHOLD,
        THRESHOLD,
        fit_report,
        triangle_correspondence,
    )
    from ebdt.nodes.correspondence.surface import (
        CANDIDATES,
        TargetSurface,
        closest_points_on_triangles,
        vertex_normals,
    )
    from ebdt.nodes.correspondence.trimesh_nricp import (
        correspondence_trimesh_nricp,
        fit_with_trimesh,
    )

_LAZY = {
    "fit": "ALIGN ALIGNMENTS RELEASE W_CLOSEST W_IDENTITY W_SMOOTH W_SMOOTH_RELEASED "
    "align_to_markers fit_source_to_target fit_weights",
    "marker_files": "MIN_MARKERS MarkerError read_markers require_markers",
    "markers": "correspondence_markers",
    "pairing": "MARKERS_THRESHOLD THRESHOLD fit_report triangle_correspondence",
    "surface": "CANDIDATES TargetSurface closest_points_on_triangles vertex_normals",
    "trimesh_nricp": "correspondence_trimesh_nricp fit_with_trimesh",
}
_LAZY_NAMES = {name: module for module, names in _LAZY.items() for name in names.split()}


def __getattr__(name: str) -> object:
    """The names of the marker-fitting modules, imported when first used (a graph with
    ``correspondence.identity`` never loads scipy.spatial)."""
    module = _LAZY_NAMES.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


STAGE = stage(
    "correspondence",
    inputs={"source": Mesh, "target": Mesh},
    outputs={"correspondence": Correspondence},
    doc="(source face, target face) pairs for deformation transfer",
    checks="ebdt.nodes.correspondence.checks",
)

__all__ = [
    "ALIGN",
    "ALIGNMENTS",
    "CANDIDATES",
    "MIN_MARKERS",
    "RELEASE",
    "STAGE",
    "MARKERS_THRESHOLD",
    "THRESHOLD",
    "W_CLOSEST",
    "W_IDENTITY",
    "W_SMOOTH",
    "W_SMOOTH_RELEASED",
    "CorrespondenceError",
    "MarkerError",
    "TargetSurface",
    "align_to_markers",
    "check_pairs",
    "closest_points_on_triangles",
    "correspondence_identity",
    "correspondence_markers",
    "correspondence_trimesh_nricp",
    "fit_report",
    "fit_source_to_target",
    "fit_weights",
    "fit_with_trimesh",
    "identity_pairs",
    "read_markers",
    "require_markers",
    "triangle_correspondence",
    "vertex_normals",
]
