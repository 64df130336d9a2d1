"""USD stages in and out: one ``UsdGeom.Mesh`` whose ``points`` are time-sampled per frame.

Houdini (Solaris), Maya (mayaUSD), Blender and Omniverse read and write USD. ebdt reads a
mesh prim of a stage as a ``Mesh`` (its polygons and ``st`` UVs as a ``Surface``), the
time samples of its points as an animation, and writes an animation as one stage.
``pxr`` (the ``usd-core`` package, ``pip install ebdt[usd]``) is imported only when a USD
file is read or written.

Conventions
-----------
- **Frames are time codes.** Frame ``n`` is the time sample at time code ``n``; written
  stages have ``timeCodesPerSecond = framesPerSecond = fps`` and start / end time codes
  at the first / last frame. A time code within ``TIME_TOLERANCE`` of an integer is that
  integer; any other is refused (``UsdTimeError``): retime the stage first.
- **World space.** Points are read with the prim's local-to-world transform (at each
  frame's time code; a rest mesh at the earliest time), so a source's root motion is in
  its frames. A result written onto a USD target gets the target's transforms and its
  points in the target prim's own space (``usd_scene``), so it stands where the target
  stands, opened alone or laid over the artist's stage.
- **Scene conventions.** A stage's ``upAxis``, ``metersPerUnit`` and
  ``timeCodesPerSecond`` are read as the mesh's ``conventions`` and written from them.
- **Precision.** ``points`` are ``point3f[]`` (float32) as the schema has them; ebdt
  computes in float64, so a written frame is each coordinate rounded to the nearest
  float32 (relative error <= 2**-24), and reading gives those float32 values exactly
  (as float64).
- **The rest pose** is the ``points``' default (non-time-sampled) value. A mesh read from
  a stage whose points have only time samples is the earliest sample (a stage written
  by ``write_usd`` always has the default: the target's rest vertices).
- **Layout written.** ``/Root`` (an ``Xform``, the stage's defaultPrim) holding the mesh
  ``/Root/<name>`` (``name`` from the file name of the target, as a valid identifier);
  a target read from USD is written at its own prim path instead, so the stage can be
  sublayered over the artist's one, with its polygons, UV sets and material bindings.
  ``upAxis``, ``metersPerUnit`` (always authored: without it USD assumes centimetres) and
  ``timeCodesPerSecond`` are the target's (Y-up metres 24 fps when it says nothing),
  ``subdivisionScheme`` "none" (the polygons are the surface; USD's fallback would
  subdivide them), ``orientation`` rightHanded (OBJ's counter-clockwise winding) unless a
  USD target's own polygons say otherwise.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ebdt.nodes.conventions import SceneConventions, frame_change
from ebdt.nodes.io.files import (
    PathLike,
    as_frames,
    atomic_path,
    frame_access,
    frame_vertices,
    triangle_surface,
)
from ebdt.nodes.io.usd_scene import (
    BLENDER_ANIMATION,
    copy_look,
    set_stage_conventions,
    stage_conventions,
    transform_times,
    transformed,
    world_matrix,
    write_transforms,
)
from ebdt.nodes.types import Mesh, MeshError, Surface, require_finite
from ebdt.runner.types import Frames

USD_SUFFIXES = (".usd", ".usda", ".usdc")
"""Suffixes of USD stages: ``.usd`` and ``.usdc`` are written binary (crate), ``.usda`` text."""

TIME_TOLERANCE = 1e-6
"""How far from an integer a time code may be and still be that frame number."""

FLUSH_BYTES = 32 * 2**20
"""``write_usd`` saves a binary stage whenever this many bytes of samples are unsaved: a
saved crate file keeps its samples on disk, so memory stays bounded however many frames."""

PRIM_OPTION = "prim=PATH (ebdt transfer: --source-prim / --target-prim)"
"""How a caller picks one mesh of a stage, as error messages say it."""


class UsdError(MeshError):
    """A USD stage cannot give the mesh or animation asked of it (the message names the
    file and the prim)."""


class UsdPrimError(UsdError):
    """No mesh in the stage, several and no prim path given, or the prim path names no
    prim or not a mesh."""


class UsdTimeError(UsdError):
    """The points have no time samples (for an animation), or a time code is not an
    integer frame number."""


class UsdTopologyError(UsdError):
    """The mesh changes over time: time-sampled polygons that differ, or a time sample of
    the points with another point count."""


def _pxr() -> Any:
    """The ``pxr`` package, imported on first use (a fast CLI start without USD)."""
    try:
        import pxr
        from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt  # noqa: F401  (submodules of pxr)
    except ImportError as error:
        raise ImportError(
            f"USD files need usd-core ({error}): pip install 'ebdt[usd]' (or usd-core)"
        ) from None
    return pxr


# --------------------------------------------------------------------------- writing


def write_usd(
    path: PathLike,
    frames: Mapping[int, np.ndarray] | Sequence[np.ndarray] | np.ndarray | None,
    mesh: Mesh,
    fps: float | None = None,
    *,
    conventions: SceneConventions | None = None,
) -> Path:
    """Write an animation of ``mesh`` as one USD stage: one mesh, points sampled per frame.

    Parameters
    ----------
    path : destination ``.usd`` / ``.usdc`` (binary crate) or ``.usda`` (text) file
    frames : frame number -> (V, 3) positions (lazy ``Frames`` are read one frame at a
        time), or a sequence / (N, V, 3) array (frames 0..N-1); None writes the mesh alone
        (no time samples)
    mesh : the target: its polygons (``mesh.surface``, else its triangles), UVs and rest
        vertices (V, 3), which are the points' default value; a target read from USD
        (``mesh.name`` = ``file.usd:/prim``) is written at its prim path, with its
        polygons, transforms, UV sets and material bindings (``usd_scene``), and the
        frames (world space) through the inverse of its local-to-world
    fps : frames per second: ``timeCodesPerSecond`` and ``framesPerSecond`` of the stage
        (None: the conventions', else 24)
    conventions : the stage's ``upAxis`` and ``metersPerUnit`` (the frame the vertices are
        in); None: ``mesh.conventions``, else Y-up metres

    Returns
    -------
    The written path.

    Raises
    ------
    ValueError : an unknown suffix, or ``fps`` not positive.
    MeshError : a frame that is not (V, 3) finite positions (names the frame).

    Notes
    -----
    Frame ``n`` is the time sample at time code ``n`` of ``points`` and ``extent``
    (float32, see the module's notes). The UVs are the ``st`` primvar (``texCoord2f[]``,
    faceVarying, indexed by the corners' UV indices); corners without a UV point at an
    extra (0, 0) value named by ``unauthoredValuesIndex``. The file's materials and groups
    are face subsets (``_write_subsets``). Written to a temporary file
    in the destination folder (with the destination's suffix: it picks the format) and
    renamed over ``path``. A binary stage is saved every ``FLUSH_BYTES`` of samples, which
    bounds memory; a ``.usda`` text stage is held whole until written.
    """
    pxr = _pxr()
    Sdf, Usd, UsdGeom, Vt = pxr.Sdf, pxr.Usd, pxr.UsdGeom, pxr.Vt
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in USD_SUFFIXES:
        raise ValueError(f"cannot write {path}: not a USD suffix ({', '.join(USD_SUFFIXES)})")
    conventions = conventions or mesh.conventions or SceneConventions()
    fps = fps or conventions.fps or 24.0
    if not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"fps must be positive, got {fps}")
    numbers, get = frame_access(frames) if frames is not None else ([], None)
    surface = mesh.surface or triangle_surface(mesh.faces)
    prim_path = _output_prim(mesh.name)
    artist = _artist_mesh(mesh.name, prim_path)  # held: it keeps the artist's stage
    local = _LocalSpace(artist[1].GetPrim() if artist else None)

    with atomic_path(path, suffix=path.suffix) as temporary_path:  # it picks the format
        temporary = str(temporary_path)
        # `.usd` is crate unless USD_DEFAULT_FILE_FORMAT says otherwise: say it here.
        arguments = {"format": "usdc"} if suffix == ".usd" else {}
        layer = Sdf.Layer.CreateNew(temporary, arguments)
        if layer is None:
            raise OSError(f"cannot create a USD layer at {temporary}")
        crate = suffix != ".usda"
        stage = Usd.Stage.Open(layer)
        set_stage_conventions(stage, conventions, fps)
        if numbers:
            stage.SetStartTimeCode(float(numbers[0]))
            stage.SetEndTimeCode(float(numbers[-1]))
        for ancestor in prim_path.GetPrefixes()[:-1]:  # of the artist's types (Scope...)
            kind = artist[0].GetPrimAtPath(ancestor).GetTypeName() if artist else ""
            stage.DefinePrim(ancestor, kind or "Xform")
        stage.SetDefaultPrim(stage.GetPrimAtPath(prim_path.GetPrefixes()[0]))
        usd_mesh = UsdGeom.Mesh.Define(stage, prim_path)
        if artist is not None:  # its polygons as authored: its primvars index them
            _write_artist_mesh(artist[1], usd_mesh, stage, prim_path)
        else:
            usd_mesh.CreateFaceVertexCountsAttr(
                Vt.IntArray.FromNumpy(surface.counts.astype(np.int32))
            )
            usd_mesh.CreateFaceVertexIndicesAttr(
                Vt.IntArray.FromNumpy(surface.corners.astype(np.int32))
            )
            usd_mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
            if surface.has_uvs:
                _write_st(usd_mesh, surface, pxr)
            _write_subsets(usd_mesh, surface, pxr)
        usd_mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        points = usd_mesh.CreatePointsAttr()
        extent = usd_mesh.CreateExtentAttr()
        rest = local.points(mesh.vertices, None).astype(np.float32)
        points.Set(Vt.Vec3fArray.FromNumpy(rest))
        extent.Set(_extent(rest, Vt))
        layer.Save()
        unsaved = 0
        for number in numbers:
            assert get is not None
            V = frame_vertices(get(number), number, len(mesh.vertices))
            V = local.points(V, number).astype(np.float32)
            time = Usd.TimeCode(float(number))
            points.Set(Vt.Vec3fArray.FromNumpy(V), time)
            extent.Set(_extent(V, Vt), time)
            unsaved += V.nbytes
            if crate and unsaved >= FLUSH_BYTES:
                layer.Save()
                unsaved = 0
        layer.Save()
        del points, extent, usd_mesh, stage, layer  # release the layer before the rename
    return path


class _LocalSpace:
    """World points -> the local space of the artist's target prim (the inverse of its
    local-to-world, at each frame's time code when it is animated); the points themselves
    without a target prim."""

    def __init__(self, prim: Any) -> None:
        self.prim = prim
        self.animated = bool(prim is not None and transform_times(prim))
        self.rest = None if prim is None else np.linalg.inv(world_matrix(prim))

    def points(self, V: np.ndarray, number: int | None) -> np.ndarray:
        """(V, 3) world points of frame ``number`` (None: the rest) in the prim's space."""
        if self.rest is None:
            return V
        if self.animated and number is not None:
            return transformed(V, np.linalg.inv(world_matrix(self.prim, number)))
        return transformed(V, self.rest)


def _artist_mesh(name: str, prim_path: Any) -> tuple[Any, Any] | None:
    """(stage, ``UsdGeom.Mesh``) of the target a mesh was read from (``name`` =
    ``file.usd:/prim``, see ``read_usd_mesh``) when that file still holds that mesh."""
    found = re.fullmatch(r"(.*\.usd[ac]?):/.*", name, flags=re.IGNORECASE)
    if not found or not Path(found.group(1)).is_file():
        return None
    stage = _open_stage(Path(found.group(1)))
    prim = stage.GetPrimAtPath(prim_path)
    if not (prim and prim.IsA(_pxr().UsdGeom.Mesh)):
        return None
    return stage, _pxr().UsdGeom.Mesh(prim)


def _write_artist_mesh(artist: Any, usd_mesh: Any, stage: Any, prim_path: Any) -> None:
    """The artist's polygons (counts, indices, orientation as authored), transforms, UV
    sets and material bindings on the mesh being written (``usd_scene``)."""
    Usd = _pxr().Usd
    for name in ("faceVertexCounts", "faceVertexIndices", "orientation"):
        attribute = artist.GetPrim().GetAttribute(name)
        samples = attribute.GetTimeSamples()
        value = attribute.Get(Usd.TimeCode(samples[0]) if samples else Usd.TimeCode.Default())
        if value is not None:
            usd_mesh.GetPrim().GetAttribute(name).Set(value)
    write_transforms(artist.GetPrim(), stage, prim_path)
    copy_look(artist, usd_mesh)


def _extent(V: np.ndarray, Vt: Any) -> Any:
    """The ``extent`` value of float32 points (V, 3): [[min x y z], [max x y z]]."""
    if len(V) == 0:
        return Vt.Vec3fArray.FromNumpy(np.zeros((2, 3), np.float32))
    return Vt.Vec3fArray.FromNumpy(np.stack([V.min(axis=0), V.max(axis=0)]))


def _write_st(usd_mesh: Any, surface: Surface, pxr: Any) -> None:
    """The ``st`` primvar: faceVarying, indexed by the corners' UV indices."""
    UsdGeom, Sdf, Vt = pxr.UsdGeom, pxr.Sdf, pxr.Vt
    primvar = UsdGeom.PrimvarsAPI(usd_mesh.GetPrim()).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying
    )
    uvs, indices = surface.uvs, surface.uv_corners
    missing = indices < 0
    if missing.any():  # an extra (0, 0) value stands for "no UV" (unauthoredValuesIndex)
        uvs = np.concatenate([uvs, np.zeros((1, 2))])
        indices = np.where(missing, len(uvs) - 1, indices)
        primvar.SetUnauthoredValuesIndex(len(uvs) - 1)
    primvar.Set(Vt.Vec2fArray.FromNumpy(uvs.astype(np.float32)))
    primvar.SetIndices(Vt.IntArray.FromNumpy(indices.astype(np.int32)))


SUBSET_FAMILIES = {"materials": "materialBind", "groups": "ebdtGroup"}
"""The ``familyName`` of the face subsets written for the file's materials (the family
``UsdShade`` binds materials to) and for its groups."""


def _write_subsets(usd_mesh: Any, surface: Surface, pxr: Any) -> None:
    """The file's materials and groups as ``UsdGeom.Subset`` prims of faces under the mesh
    (one per name that some polygon uses, named after it; family ``SUBSET_FAMILIES``,
    ``nonOverlapping``: a polygon has one material and one group), so that a DCC can bind
    its materials to the same polygons."""
    UsdGeom, Tf, Vt = pxr.UsdGeom, pxr.Tf, pxr.Vt
    for kind, names, values in (
        ("materials", surface.materials, surface.polygon_materials),
        ("groups", surface.groups, surface.polygon_groups),
    ):
        if values.size == 0 or not (values >= 0).any():
            continue
        family = SUBSET_FAMILIES[kind]
        taken: set[str] = set()
        for index in np.unique(values[values >= 0]):
            name = Tf.MakeValidIdentifier(names[index] or kind)
            while name in taken:  # two names that make the same identifier
                name += "_"
            taken.add(name)
            faces = np.flatnonzero(values == index).astype(np.int32)
            UsdGeom.Subset.CreateGeomSubset(
                usd_mesh, name, UsdGeom.Tokens.face, Vt.IntArray.FromNumpy(faces), family
            )
        UsdGeom.Subset.SetFamilyType(usd_mesh, family, UsdGeom.Tokens.nonOverlapping)


def _output_prim(name: str) -> Any:
    """The ``Sdf.Path`` of the written mesh: the prim a USD mesh was read from
    (``name`` = ``file.usd:/prim/path``, see ``read_usd_mesh``), else ``/Root/<stem>``."""
    pxr = _pxr()
    Sdf, Tf = pxr.Sdf, pxr.Tf
    found = re.fullmatch(r".*\.usd[ac]?:(/.*)", name, flags=re.IGNORECASE)
    if found and Sdf.Path.IsValidPathString(found.group(1)):
        prim = Sdf.Path(found.group(1))
        if prim.IsAbsolutePath() and prim.IsPrimPath():
            return prim
    stem = Path(name).stem if name else ""
    return Sdf.Path("/Root").AppendChild(Tf.MakeValidIdentifier(stem or "mesh"))


# --------------------------------------------------------------------------- reading

_OPENED: dict[str, tuple[int, int, int]] = {}
"""File -> (inode, mtime, size) when this process last opened it: a layer already in
USD's registry is reloaded when its file has changed (e.g. rewritten by ``write_usd``)."""


def _open_stage(path: Path) -> Any:
    """The stage of ``path``, read from the file as it is now."""
    pxr = _pxr()
    if not path.is_file():
        raise FileNotFoundError(f"USD file not found: {path}")
    if path.suffix.lower() not in USD_SUFFIXES:
        raise UsdError(f"cannot read {path}: not a USD suffix ({', '.join(USD_SUFFIXES)})")
    resolved = str(path.resolve())
    stat = os.stat(resolved)
    signature = (stat.st_ino, stat.st_mtime_ns, stat.st_size)
    try:
        layer = pxr.Sdf.Layer.Find(resolved)
        if layer is not None and _OPENED.get(resolved) != signature:
            layer.Reload(force=True)
        elif layer is None:
            layer = pxr.Sdf.Layer.FindOrOpen(resolved)
        if layer is None:
            raise UsdError(f"cannot read USD file {path}")
        _OPENED[resolved] = signature
        return pxr.Usd.Stage.Open(layer)
    except pxr.Tf.ErrorException as error:
        message = " ".join(str(error).split())
        raise UsdError(f"cannot read USD file {path}: {message}") from None


def usd_meshes(path: PathLike) -> list[str]:
    """The paths of the mesh prims of a stage (``UsdGeom.Mesh``, active and defined), in
    stage order."""
    stage = _open_stage(Path(path))
    return [str(p.GetPath()) for p in stage.Traverse() if p.IsA(_pxr().UsdGeom.Mesh)]


def _listing(prims: list[str], limit: int = 8) -> str:
    shown = ", ".join(prims[:limit])
    return shown + (f", ... ({len(prims)} in all)" if len(prims) > limit else "")


def _open_mesh(path: Path, prim: str | None) -> tuple[Any, Any, str]:
    """(stage, its mesh ``prim`` (``_find_mesh``), "file:/prim/path" for messages)."""
    stage = _open_stage(path)
    usd_mesh = _find_mesh(stage, path, prim)
    return stage, usd_mesh, f"{path}:{usd_mesh.GetPath()}"


def _find_mesh(stage: Any, path: Path, prim: str | None) -> Any:
    """The ``UsdGeom.Mesh`` at ``prim``, or the stage's only mesh; ``UsdPrimError`` else."""
    UsdGeom, Sdf = _pxr().UsdGeom, _pxr().Sdf
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    names = [str(p.GetPath()) for p in meshes]
    if prim is None:
        if not meshes:
            found = [f"{p.GetPath()} ({p.GetTypeName() or 'no type'})" for p in stage.Traverse()]
            holds = f"prims: {_listing(found)}" if found else "no prims"
            raise UsdPrimError(f"{path}: no mesh (UsdGeom.Mesh) in the stage ({holds})")
        if len(meshes) > 1:
            raise UsdPrimError(
                f"{path} holds {len(meshes)} meshes: {_listing(names)}; pick one with {PRIM_OPTION}"
            )
        return UsdGeom.Mesh(meshes[0])
    if not Sdf.Path.IsValidPathString(prim) or not Sdf.Path(prim).IsAbsolutePath():
        raise UsdPrimError(f"{path}: prim {prim!r} is not an absolute prim path (/Root/mesh)")
    found_prim = stage.GetPrimAtPath(prim)
    meshes_text = f"meshes: {_listing(names)}" if names else "it holds no mesh"
    if not found_prim.IsValid():
        raise UsdPrimError(f"{path}: no prim {prim} in the stage ({meshes_text})")
    if not found_prim.IsA(UsdGeom.Mesh):
        kind = found_prim.GetTypeName() or "typeless prim"
        raise UsdPrimError(f"{path}: {prim} is a {kind}, not a Mesh ({meshes_text})")
    return UsdGeom.Mesh(found_prim)


def _constant(attribute: Any, where: str, what: str) -> np.ndarray:
    """An int array attribute that must not change over time: its default value, or its
    time samples if all equal (Houdini writes constant topology time-sampled)."""
    Usd = _pxr().Usd
    samples = attribute.GetTimeSamples()
    value = attribute.Get(Usd.TimeCode.Default())
    if value is None and samples:
        value = attribute.Get(Usd.TimeCode(samples[0]))
    if value is None:
        raise UsdError(f"{where}: no {what}")
    values = np.asarray(value, dtype=np.int64).ravel()
    for time in samples:
        other = np.asarray(attribute.Get(Usd.TimeCode(time)), dtype=np.int64).ravel()
        if not np.array_equal(other, values):
            raise UsdTopologyError(
                f"{where}: {what} changes at time code {_time_text(time)} (the mesh "
                "must keep one topology: frames share the reference's polygons)"
            )
    return values


def _time_text(time: float) -> str:
    return str(int(time)) if float(time).is_integer() else repr(float(time))


def _topology(usd_mesh: Any, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(counts, corners) of the mesh's polygons, right-handed (a leftHanded mesh's
    polygons reversed, first corner kept)."""
    counts = _constant(usd_mesh.GetFaceVertexCountsAttr(), where, "faceVertexCounts")
    corners = _constant(usd_mesh.GetFaceVertexIndicesAttr(), where, "faceVertexIndices")
    if int(counts.sum()) != len(corners) or (counts < 3).any():
        raise UsdError(
            f"{where}: {len(counts)} polygons of {int(counts.sum())} corners (each >= 3), "
            f"but {len(corners)} faceVertexIndices"
        )
    return counts, corners


def _reversal(counts: np.ndarray) -> np.ndarray:
    """(C,) corner order that reverses each polygon keeping its first corner:
    (c0 c1 .. cn) -> (c0 cn .. c1)."""
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    polygon = np.repeat(np.arange(len(counts)), counts)
    k = np.arange(int(counts.sum())) - starts[polygon]  # 0..n-1 within the polygon
    return np.where(k == 0, starts[polygon], starts[polygon] + counts[polygon] - k)


def _st(
    usd_mesh: Any, counts: np.ndarray, corners: np.ndarray, V_count: int, where: str
) -> tuple[np.ndarray, np.ndarray] | None:
    """(uvs (T, 2), uv_corners (C,)) of the ``st`` primvar (else the first texCoord2
    primvar), for faceVarying, vertex / varying, uniform or constant interpolation, indexed
    or not; None when the mesh has none."""
    UsdGeom, Usd, Sdf = _pxr().UsdGeom, _pxr().Usd, _pxr().Sdf
    api = UsdGeom.PrimvarsAPI(usd_mesh.GetPrim())
    primvar = api.GetPrimvar("st")
    if not (primvar and primvar.HasValue()):
        names = Sdf.ValueTypeNames
        kinds = (names.TexCoord2fArray, names.TexCoord2dArray, names.TexCoord2hArray)
        texture = [p for p in api.GetPrimvarsWithValues() if p.GetTypeName() in kinds]
        if not texture:
            return None
        primvar = texture[0]
    name = primvar.GetPrimvarName()
    values = primvar.Get(Usd.TimeCode.Default())
    if values is None:  # only time-sampled UVs: the earliest
        samples = primvar.GetAttr().GetTimeSamples()
        values = primvar.Get(Usd.TimeCode(samples[0])) if samples else None
    if values is None:
        return None
    uvs = np.asarray(values, dtype=np.float64).reshape(-1, 2)
    interpolation = primvar.GetInterpolation()
    C = len(corners)
    element = {  # the primvar element of each corner
        "faceVarying": np.arange(C),
        "vertex": corners,
        "varying": corners,
        "uniform": np.repeat(np.arange(len(counts)), counts),
        "constant": np.zeros(C, np.int64),
    }.get(interpolation)
    if element is None:
        raise UsdError(f"{where}: primvar {name} has interpolation {interpolation!r}")
    elements = {"faceVarying": C, "vertex": V_count, "varying": V_count}.get(
        interpolation, len(counts) if interpolation == "uniform" else 1
    )
    indices = primvar.GetIndices()
    if primvar.IsIndexed() and indices is not None and len(indices):
        index = np.asarray(indices, dtype=np.int64)
        if len(index) != elements:
            raise UsdError(
                f"{where}: primvar {name} ({interpolation}) has {len(index)} indices, "
                f"expected {elements}"
            )
        uv_corners = index[element]
        unauthored = primvar.GetUnauthoredValuesIndex()
        if unauthored >= 0:
            uv_corners = np.where(uv_corners == unauthored, -1, uv_corners)
    else:
        if len(uvs) != elements:
            raise UsdError(
                f"{where}: primvar {name} ({interpolation}) has {len(uvs)} values, "
                f"expected {elements}"
            )
        uv_corners = element
    if uv_corners.size and (uv_corners.max() >= len(uvs) or uv_corners.min() < -1):
        raise UsdError(f"{where}: primvar {name} indexes outside its {len(uvs)} values")
    return uvs, uv_corners


def read_usd_mesh(path: PathLike, prim: str | None = None, *, rest_only: bool = False) -> Mesh:
    """Read a mesh prim of a USD stage: its rest points, polygons and ``st`` UVs.

    Parameters
    ----------
    path : a ``.usd`` / ``.usda`` / ``.usdc`` file
    prim : absolute path of the mesh prim (``/World/Lion``); None: the stage's only mesh
    rest_only : refuse points that have only time samples (``UsdTimeError``) instead of
        taking the earliest sample

    Returns
    -------
    Mesh: vertices (V, 3) float64 = the points' default value (the earliest time sample
    if they have only time samples), in world space (the local-to-world at the earliest
    time applied); ``conventions`` = the stage's;
    faces = the fan triangulation of the polygons; ``surface`` = the polygons (``counts``,
    ``corners``) and UVs (``uvs``, ``uv_corners``) of the ``st`` primvar; name =
    ``"<path>:<prim path>"``. A leftHanded mesh's polygons are reversed (first corner
    kept), so faces always wind counter-clockwise.

    Raises
    ------
    FileNotFoundError : no such file.
    UsdPrimError : no mesh, several and no ``prim``, ``prim`` not found or not a mesh.
    UsdTopologyError : polygons that change over time.
    UsdTimeError : ``rest_only`` and the points have no default value.
    UsdError : no points, or malformed polygons / UVs (the message names file and prim).
    """
    stage, usd_mesh, where = _open_mesh(Path(path), prim)  # held: a prim does not hold it
    return _mesh(usd_mesh, where, rest_only)


def _mesh(usd_mesh: Any, where: str, rest_only: bool) -> Mesh:
    """The ``Mesh`` of a ``UsdGeom.Mesh`` (see ``read_usd_mesh``), its stage held by the
    caller; the one place that decides the rest points and the winding."""
    Usd = _pxr().Usd
    prim = usd_mesh.GetPrim()
    points = usd_mesh.GetPointsAttr()
    value = points.Get(Usd.TimeCode.Default())
    if value is None:
        samples = points.GetTimeSamples()
        if samples and rest_only:
            raise UsdTimeError(
                f"{where}: the points have no default (rest) value, only time samples "
                f"({_time_text(samples[0])}..{_time_text(samples[-1])})"
            )
        if samples:
            value = points.Get(Usd.TimeCode(samples[0]))
    if value is None:
        raise UsdError(f"{where}: the mesh has no points")
    V = transformed(np.asarray(value, dtype=np.float64).reshape(-1, 3), world_matrix(prim))
    require_finite(V, where)
    counts, corners = _topology(usd_mesh, where)
    st = _st(usd_mesh, counts, corners, len(V), where)
    order = None
    if usd_mesh.GetOrientationAttr().Get() == "leftHanded":
        order = _reversal(counts)
        corners = corners[order]
    uvs, uv_corners = st if st is not None else (np.empty((0, 2)), np.empty(0, np.int64))
    if st is not None and order is not None:
        uv_corners = uv_corners[order]
    try:
        surface = Surface(counts, corners, uvs=uvs, uv_corners=uv_corners)
        conventions = stage_conventions(prim.GetStage())
        return Mesh(V, surface.triangles(), where, surface, conventions)
    except MeshError as error:
        raise UsdError(f"{where}: {error}") from None


class UsdPoints:
    """The time samples of one mesh's points; ``load(number)`` reads frame ``number``, in
    world space (the prim's local-to-world at that time code applied), then through
    ``change`` (a (3, 3) change of frame, ``conventions.frame_change``) if given.

    Picklable (the stage is opened again in each process, on first use), so lazy
    ``Frames`` built on it cross processes. Subclasses (``usd_skel.SkinnedPoints``) change
    where the points in the prim's own space come from (``_open``, ``_local``).
    """

    def __init__(self, path: Path, prim: str, count: int, change: np.ndarray | None = None) -> None:
        self.path, self.prim, self.count, self.change = path, prim, count, change
        self._source: Any = None

    def __getstate__(self) -> dict[str, Any]:
        return {"path": self.path, "prim": self.prim, "count": self.count, "change": self.change}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state, _source=None)

    def _open(self, stage: Any, usd_mesh: Any) -> Any:
        """What ``_local`` reads from, built once per process: the points attribute."""
        return usd_mesh.GetPointsAttr()

    def _local(self, source: Any, code: float) -> np.ndarray:
        """(V, 3) float64 points at time code ``code`` in the prim's own space."""
        return np.asarray(source.Get(_pxr().Usd.TimeCode(code)), dtype=np.float64).reshape(-1, 3)

    def load(self, number: int, time: float | None = None) -> np.ndarray:
        """(V, 3) float64 points of frame ``number``, the sample at time code ``time``
        (default ``number``: the stored sample's own time, so that a time code within
        ``TIME_TOLERANCE`` of a whole frame is read as written, not interpolated);
        ``UsdTopologyError`` names the time code when their count is not the reference's."""
        if self._source is None:
            stage = _open_stage(self.path)  # held with the source: it keeps the stage
            usd_mesh = _find_mesh(stage, self.path, self.prim)
            self._source = (stage, usd_mesh.GetPrim(), self._open(stage, usd_mesh))
        where = f"{self.path}:{self.prim}"
        code = float(number if time is None else time)
        V = self._local(self._source[2], code)
        if len(V) != self.count:
            raise UsdTopologyError(
                f"{where}: time code {number} has {len(V)} points, but the mesh has "
                f"{self.count}: frames must share one connectivity"
            )
        require_finite(V, f"{where} (time code {number})")
        V = transformed(V, world_matrix(self._source[1], code))
        return V if self.change is None else V @ self.change.T


def read_usd_frames(
    path: PathLike,
    prim: str | None = None,
    lazy: bool = True,
    faces: np.ndarray | None = None,
    into: SceneConventions | None = None,
) -> Frames[np.ndarray]:
    """Read the animation of a mesh prim: the time samples of its points and transforms.

    Parameters
    ----------
    path : a ``.usd`` / ``.usda`` / ``.usdc`` file
    prim : absolute path of the mesh prim; None: the stage's only mesh
    lazy : read each frame on access (and not keep it)
    faces : (F, 3) int64, optional: the reference's faces, which the mesh's fan-triangulated
        polygons must be (``MeshError`` names the first face that differs)
    into : the conventions to bring the frames into (``conventions.to_frame`` from the
        stage's ``upAxis`` and ``metersPerUnit``); None: the stage's own

    Returns
    -------
    Frames numbered by the time codes of the samples of the points and of the transforms
    of the prim and its ancestors (the root motion), values (V, 3) float64 in world space
    (the local-to-world at each time code applied to the stored float32 points). A
    UsdSkel-skinned mesh is baked per frame by pxr (``usd_skel``: its animation's times
    and those of the transforms), its skinned points in the prim's own space, then moved
    to the world alike.

    Raises
    ------
    FileNotFoundError : no such file.
    UsdPrimError : no mesh, several and no ``prim``, ``prim`` not found or not a mesh.
    UsdTimeError : nothing is time-sampled, or a time code is not an integer (within
        ``TIME_TOLERANCE``); the message names the exporter setting.
    UsdTopologyError : polygons that change over time, or a sample with another point
        count than the default points (the earliest sample without them; raised when the
        frame is read).
    """
    from ebdt.nodes.io import usd_skel  # it imports this module
    from ebdt.nodes.io.meshes import check_faces  # meshes imports this module

    path = Path(path)
    stage, usd_mesh, where = _open_mesh(path, prim)  # the stage kept: a prim does not
    prim_path = str(usd_mesh.GetPath())  # keep its stage alive
    points = usd_mesh.GetPointsAttr()
    own = list(points.GetTimeSamples())
    skinned = not own and usd_skel.is_skinned(usd_mesh)  # a rig: baked by pxr's UsdSkel
    if skinned:
        own = usd_skel.skinned_times(stage, usd_mesh, where)
    samples = sorted(set(own) | set(transform_times(usd_mesh.GetPrim())))
    if not samples:
        raise UsdTimeError(
            f"{where}: the points and transforms have no time samples (a still "
            f"mesh, not an animation; read it with io.load_mesh); {BLENDER_ANIMATION}"
        )
    numbers: list[int] = []  # the frame of each sample (its time code, rounded)
    for time in samples:
        number = round(time)
        if abs(time - number) > TIME_TOLERANCE:
            raise UsdTimeError(
                f"{where}: time code {time!r} is not an integer (frame numbers are the "
                "time codes of the samples; retime the stage to whole frames: in Blender, "
                "Output properties > Frame Step 1)"
            )
        if numbers and int(number) == numbers[-1]:
            raise UsdTimeError(f"{where}: time codes {numbers[-1]} and {time!r} are one frame")
        numbers.append(int(number))
    mesh = _mesh(usd_mesh, where, rest_only=False)  # the reference read_usd_mesh gives
    if faces is not None:
        check_faces(where, mesh.faces, faces, "the reference")
    change = None if into is None else frame_change(mesh.conventions or SceneConventions(), into)
    if change is not None and np.array_equal(change, np.eye(3)):
        change = None
    kind = usd_skel.SkinnedPoints if skinned else UsdPoints
    store = kind(path, prim_path, len(mesh.vertices), change)
    return as_frames(
        {n: partial(store.load, n, t) for n, t in zip(numbers, samples, strict=True)}, lazy
    )
