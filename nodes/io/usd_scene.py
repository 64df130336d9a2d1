"""What a USD stage says about the scene around a mesh: its conventions (up axis, units,
frame rate), the mesh's transforms, its vertex groups (markers, pins), and the look a
written result keeps (UV sets, material bindings).

``pxr`` is passed in or imported on use, as in ``usd``.

Transforms
----------
ebdt works in world space: a mesh's points are read with its local-to-world transform
(``UsdGeom.Xformable.ComputeLocalToWorldTransform``; at each frame's time code for an
animation, so a source's root motion is in its frames; at the earliest time for a rest
mesh). A result written onto a USD target keeps the target's prim path and transforms:
each prim of the path gets its local transform as one ``xformOp:transform`` (time-sampled
if the target's is), and the points are the world result taken back through the inverse
of the target's local-to-world at each frame. The stage opened alone, or laid over the
artist's stage, puts the result where the transfer computed it.

Vertex groups
-------------
Blender writes a vertex group as a float primvar of vertex interpolation named after the
group (``primvars:ebdt_marker_nose``, weights 0..1). ``read_usd_vertex_groups`` reads
them; a group's marker is its vertex of largest weight (``usd_marker_pairs``), its pins
the vertices of weight > 0.5 (``usd_pins``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ebdt.nodes.conventions import SceneConventions

MARKER_PREFIX = "ebdt_marker_"
"""Vertex groups whose names start so are markers: ``ebdt_marker_<name>`` on both meshes
make one pair."""

PIN_GROUP = "ebdt_pin"
"""The target's vertex group of pinned vertices."""

BLENDER_ANIMATION = "USD export: turn Animation on (Blender), or write time samples"
"""The exporter setting that writes points or transforms per frame, as messages say it."""


def _pxr() -> Any:
    from ebdt.nodes.io.usd import _pxr as pxr  # usd imports this module

    return pxr()


# --------------------------------------------------------------------------- conventions


def stage_conventions(stage: Any) -> SceneConventions:
    """The ``SceneConventions`` of a stage: ``upAxis`` (Y or Z; USD's fallback Y),
    ``metersPerUnit`` (USD's fallback 0.01) and ``timeCodesPerSecond`` (fallback 24)."""
    UsdGeom = _pxr().UsdGeom
    axis = str(UsdGeom.GetStageUpAxis(stage)).lower()
    return SceneConventions(
        "z" if axis == "z" else "y",
        float(UsdGeom.GetStageMetersPerUnit(stage)),
        float(stage.GetTimeCodesPerSecond()),
    )


def set_stage_conventions(stage: Any, conventions: SceneConventions, fps: float) -> None:
    """Author ``upAxis``, ``metersPerUnit``, ``timeCodesPerSecond`` and
    ``framesPerSecond`` (``fps``) on a stage."""
    UsdGeom = _pxr().UsdGeom
    axis = UsdGeom.Tokens.z if conventions.up_axis == "z" else UsdGeom.Tokens.y
    UsdGeom.SetStageUpAxis(stage, axis)
    UsdGeom.SetStageMetersPerUnit(stage, float(conventions.meters_per_unit))
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))


# --------------------------------------------------------------------------- transforms


def world_matrix(prim: Any, time: float | None = None) -> np.ndarray:
    """(4, 4) float64 local-to-world transform of ``prim`` at time code ``time`` (None:
    the earliest time), in USD's row-vector layout: world = [p, 1] @ M."""
    Usd, UsdGeom = _pxr().Usd, _pxr().UsdGeom
    code = Usd.TimeCode.EarliestTime() if time is None else Usd.TimeCode(float(time))
    return np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(code), dtype=np.float64)


def transformed(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """(V, 3) points through a (4, 4) row-vector transform (``world_matrix``); the points
    themselves when it is the identity."""
    if np.array_equal(matrix, np.eye(4)):
        return points
    return points @ matrix[:3, :3] + matrix[3, :3]


def transform_times(prim: Any) -> list[float]:
    """The time codes at which the transform of ``prim`` or of an ancestor is sampled."""
    UsdGeom = _pxr().UsdGeom
    times: set[float] = set()
    while prim and prim.IsValid() and not prim.IsPseudoRoot():
        if prim.IsA(UsdGeom.Xformable):
            times.update(UsdGeom.Xformable(prim).GetTimeSamples())
        prim = prim.GetParent()
    return sorted(times)


def write_transforms(source_prim: Any, stage: Any, path: Any) -> None:
    """Give each prim of ``path`` in ``stage`` (an ``Xform`` ancestor, or the mesh) the
    local transform of the prim at that path in ``source_prim``'s stage, as one
    ``xformOp:transform`` (at each time sample when it is animated); prims that have no
    transform get none."""
    Usd, UsdGeom, Gf = _pxr().Usd, _pxr().UsdGeom, _pxr().Gf
    source_stage = source_prim.GetStage()
    for prefix in path.GetPrefixes():
        source = source_stage.GetPrimAtPath(prefix)
        if not (source and source.IsA(UsdGeom.Xformable)):
            continue
        xformable = UsdGeom.Xformable(source)
        if not xformable.GetOrderedXformOps():
            continue
        operation = UsdGeom.Xformable(stage.GetPrimAtPath(prefix)).AddTransformOp()
        times = xformable.GetTimeSamples()
        for time in times or [None]:
            code = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
            matrix = Gf.Matrix4d(xformable.GetLocalTransformation(code))
            operation.Set(matrix, code)


# --------------------------------------------------------------------------- look


_TEXCOORD_TYPES = ("texCoord2f[]", "texCoord2d[]", "texCoord2h[]")


def copy_look(source_mesh: Any, mesh: Any) -> list[str]:
    """Copy onto ``mesh`` (a ``UsdGeom.Mesh`` being written) what the artist's target
    ``source_mesh`` shades with: every ``texCoord2`` primvar (values, indices,
    interpolation), the ``GeomSubset``s (faces, family), the ``material:binding``
    relationships of the mesh and of its subsets (targets unchanged: paths in the artist's
    stage), and a copy of each bound ``Material`` prim (so that the stage opened alone
    shades too). Returns the names of the primvars copied."""
    pxr = _pxr()
    Usd, UsdGeom, UsdShade, Sdf = pxr.Usd, pxr.UsdGeom, pxr.UsdShade, pxr.Sdf
    names: list[str] = []
    target_api = UsdGeom.PrimvarsAPI(mesh.GetPrim())
    for primvar in UsdGeom.PrimvarsAPI(source_mesh.GetPrim()).GetPrimvarsWithValues():
        if str(primvar.GetTypeName()) not in _TEXCOORD_TYPES:
            continue
        copy = target_api.CreatePrimvar(
            primvar.GetPrimvarName(), primvar.GetTypeName(), primvar.GetInterpolation()
        )
        samples = primvar.GetAttr().GetTimeSamples()
        copy.Set(primvar.Get(Usd.TimeCode(samples[0]) if samples else Usd.TimeCode.Default()))
        if primvar.IsIndexed():
            copy.SetIndices(primvar.GetIndices())
            copy.SetUnauthoredValuesIndex(primvar.GetUnauthoredValuesIndex())
        names.append(str(primvar.GetPrimvarName()))
    bound: set[Any] = set()
    pairs = [(source_mesh.GetPrim(), mesh.GetPrim())]
    families: set[str] = set()
    for subset in UsdGeom.Subset.GetAllGeomSubsets(source_mesh):
        family = str(subset.GetFamilyNameAttr().Get() or "")
        new = UsdGeom.Subset.CreateGeomSubset(
            mesh,
            subset.GetPrim().GetName(),
            subset.GetElementTypeAttr().Get(),
            subset.GetIndicesAttr().Get(),
            family,
        )
        pairs.append((subset.GetPrim(), new.GetPrim()))
        families.add(family)
    for family in sorted(families - {""}):
        kind = UsdGeom.Subset.GetFamilyType(source_mesh, family)
        UsdGeom.Subset.SetFamilyType(mesh, family, kind)
    for source, prim in pairs:
        for relationship in source.GetRelationships():
            if not relationship.GetName().startswith("material:binding"):
                continue
            targets = relationship.GetTargets()
            prim.CreateRelationship(relationship.GetName()).SetTargets(targets)
            bound.update(targets)
        if source.HasAPI(UsdShade.MaterialBindingAPI):
            UsdShade.MaterialBindingAPI.Apply(prim)
    layer = mesh.GetPrim().GetStage().GetRootLayer()
    for material in sorted(bound, key=str):
        _copy_prim(source_mesh.GetPrim().GetStage(), material, layer, Sdf)
    return names


def _copy_prim(stage: Any, path: Any, layer: Any, Sdf: Any) -> None:
    """Copy the spec of the prim at ``path`` from the strongest layer of ``stage`` that
    has one into ``layer`` (unless ``layer`` has it already)."""
    if layer.GetPrimAtPath(path):
        return
    for source in stage.GetLayerStack():
        if source.GetPrimAtPath(path):
            Sdf.CreatePrimInLayer(layer, path.GetParentPath())
            Sdf.CopySpec(source, path, layer, path)
            return


# --------------------------------------------------------------------------- groups


def read_usd_vertex_groups(path: Any, prim: str | None = None) -> dict[str, np.ndarray]:
    """The vertex groups of a USD mesh, as Blender writes them: each float primvar of
    vertex (or varying) interpolation with one value per point.

    Parameters
    ----------
    path : a ``.usd`` / ``.usda`` / ``.usdc`` file
    prim : the mesh prim's path (None: the stage's only mesh)

    Returns
    -------
    group name (the primvar's name, e.g. ``ebdt_marker_nose``, ``ebdt_pin``) -> (V,)
    float64 weights, in stage order.
    """
    from pathlib import Path

    from ebdt.nodes.io.usd import _open_mesh

    pxr = _pxr()
    Usd, Sdf = pxr.Usd, pxr.Sdf
    stage, usd_mesh, where = _open_mesh(Path(path), prim)
    count = len(usd_mesh.GetPointsAttr().Get(Usd.TimeCode.EarliestTime()) or [])
    kinds = (Sdf.ValueTypeNames.FloatArray, Sdf.ValueTypeNames.DoubleArray)
    groups: dict[str, np.ndarray] = {}
    for primvar in pxr.UsdGeom.PrimvarsAPI(usd_mesh.GetPrim()).GetPrimvarsWithValues():
        if primvar.GetTypeName() not in kinds:
            continue
        if primvar.GetInterpolation() not in ("vertex", "varying"):
            continue
        weights = np.asarray(primvar.ComputeFlattened(Usd.TimeCode.EarliestTime()), np.float64)
        if len(weights) == count:
            groups[str(primvar.GetPrimvarName())] = weights
    del stage
    return groups


def marker_vertices(groups: dict[str, np.ndarray]) -> dict[str, int]:
    """Marker name -> its vertex (the one of largest weight) of each ``ebdt_marker_<name>``
    group with some weight above 0."""
    return {
        name[len(MARKER_PREFIX) :]: int(np.argmax(weights))
        for name, weights in groups.items()
        if name.startswith(MARKER_PREFIX) and len(weights) and weights.max() > 0
    }


def usd_marker_pairs(
    source: dict[str, np.ndarray], target: dict[str, np.ndarray]
) -> tuple[np.ndarray, list[str]]:
    """((M, 2) int64 (source vertex, target vertex) pairs, their names) of the markers
    named on both meshes' vertex groups (``read_usd_vertex_groups``), in name order."""
    mine, theirs = marker_vertices(source), marker_vertices(target)
    names = sorted(set(mine) & set(theirs))
    pairs = np.array([[mine[n], theirs[n]] for n in names], dtype=np.int64).reshape(-1, 2)
    return pairs, names


def usd_pins(groups: dict[str, np.ndarray]) -> np.ndarray:
    """(P,) int64 vertices of the ``ebdt_pin`` group with weight > 0.5 (none without it):
    the target's pinned vertices, for a contacts stage."""
    weights = groups.get(PIN_GROUP)
    if weights is None:
        return np.empty(0, np.int64)
    return np.flatnonzero(weights > 0.5).astype(np.int64)
