"""Rigged USD sources: a UsdSkel-skinned mesh baked to points per frame by pxr's UsdSkel.

Blender (Armatures on, its default), Maya and Houdini write a character's rig as UsdSkel: a
``Skeleton`` with a ``SkelAnimation`` and, on the mesh, joint indices and weights and a
``geomBindTransform``. The mesh's points then have no time samples. ``read_usd_frames``
bakes such a mesh here: pxr skins it (``UsdSkel.Cache`` -> ``SkinningQuery``,
``SkeletonQuery.ComputeSkinningTransforms``, ``ComputeSkinnedPoints``; blend shapes with
``UsdSkel.BlendShapeQuery``), ebdt does no skinning of its own.

Conventions
-----------
- **Frames are the animation's time codes**: the union of the time samples of the
  ``SkelAnimation`` (joint transforms and blend-shape weights) and of the mesh's skinning
  inputs (``SkinningQuery.GetTimeSamples``), kept as their numbers.
- **Points in the mesh's own space**, as for time-sampled points (``usd.py``): UsdSkel
  skins into the skeleton's space (``geomBindTransform`` included), then this module
  maps that into the mesh prim's space with ``skeleton local-to-world(t) @ inverse(mesh
  local-to-world(t))``. The result is what ``UsdSkel.BakeSkinning`` writes into the
  points of the same stage (tested), so a rig read here and its stage baked beforehand
  give the same frames: ``SkinnedPoints`` then applies the mesh's local-to-world and the
  change of scene conventions exactly as ``usd.UsdPoints`` does for authored points.
- **The rest pose** stays the points' authored value (the bind pose, in the mesh's space).
- **Rigid skinning** (constant joint influences, a prop held by a joint) is baked into
  the points too, where ``BakeSkinning`` moves the prim's transform instead: the same
  points in the world, seen from the mesh's own (unbaked) space (tested).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ebdt.nodes.io.files import PathLike
from ebdt.nodes.io.usd import UsdError, UsdPoints, _pxr
from ebdt.nodes.types import MeshError

USD_RIG_SETTINGS = (
    "USD export: keep Armatures on and turn Animation on (ebdt bakes UsdSkel), or turn "
    "Armatures off with Animation on to write the deformed points per frame "
    "(Blender: export_armatures, export_animation)"
)
"""The exporter settings that give ebdt a rig it bakes (or points it reads), as every
refusal of a rig names them (Blender 5.0's ``wm.usd_export`` option labels and names)."""

SKIN_SETTINGS = (
    "ebdt does not evaluate glTF / FBX skins; send the deformed points instead: the ebdt "
    "Blender add-on, a USD export (Animation on, Armatures on: ebdt bakes UsdSkel), or an "
    "OBJ sequence (OBJ export: Export Animation on, export_animation)"
)
"""What a refusal of a skinned glTF / FBX source says to do (Blender 5.0's labels)."""

SKINNED_SUFFIXES = (".fbx", ".gltf", ".dae")
"""Files with skins that ebdt reads no frames from: their refusal names ``SKIN_SETTINGS``."""


class UsdSkelError(UsdError):
    """A skinned mesh that pxr cannot bake (no skeleton, no joint weights, no animation);
    the message names the prim and the exporter setting that fixes it."""


def is_skinned(usd_mesh: Any) -> bool:
    """True when the ``UsdGeom.Mesh`` is bound to a rig: ``SkelBindingAPI`` applied, a
    (possibly inherited) ``skel:skeleton``, or authored ``primvars:skel:joint*``."""
    UsdSkel = _usd_skel()
    prim = usd_mesh.GetPrim()
    binding = UsdSkel.BindingAPI(prim)
    if prim.HasAPI(UsdSkel.BindingAPI) or binding.GetInheritedSkeleton():
        return True
    return any(
        prim.GetAttribute(name).HasAuthoredValue()
        for name in ("primvars:skel:jointIndices", "primvars:skel:jointWeights")
    )


def _usd_skel() -> Any:
    _pxr()  # the import error that names usd-core
    from pxr import UsdSkel

    return UsdSkel


class Skinning:
    """pxr's skinning of one mesh prim, its queries built once; ``points(time)`` bakes.

    Raises ``UsdSkelError`` (naming ``where`` and ``USD_RIG_SETTINGS``) when the rig cannot
    be baked: no ``SkelRoot`` above the mesh, no ``Skeleton`` bound, no ``SkelAnimation``
    or one without time samples, no joint weights (and no blend shapes).
    """

    def __init__(self, stage: Any, usd_mesh: Any, where: str) -> None:
        pxr = _pxr()
        UsdSkel, Usd = _usd_skel(), pxr.Usd
        self.where, self.mesh = where, usd_mesh
        prim = usd_mesh.GetPrim()
        root = UsdSkel.Root.Find(prim)
        if not root:
            self._refuse("the mesh is bound to a skeleton but is under no SkelRoot")
        self.cache = UsdSkel.Cache()
        self.cache.Populate(root, Usd.TraverseInstanceProxies())
        skeleton = UsdSkel.BindingAPI(prim).GetInheritedSkeleton()
        if not skeleton:
            self._refuse("the mesh has skinning data but its skel:skeleton names no Skeleton")
        self.skeleton = skeleton
        self.skel_query = self.cache.GetSkelQuery(skeleton)
        self.query = self.cache.GetSkinningQuery(prim)
        if not (self.skel_query and self.query):
            self._refuse(f"the mesh cannot be skinned by its skeleton {skeleton.GetPath()}")
        blend_shapes = self.query.HasBlendShapes()
        if not (self.query.HasJointInfluences() or blend_shapes):
            self._refuse(
                "the mesh has no joint weights (primvars:skel:jointIndices / jointWeights) "
                "and no blend shapes"
            )
        self.anim = self.skel_query.GetAnimQuery()
        if not self.anim:
            self._refuse(f"its skeleton {skeleton.GetPath()} has no SkelAnimation (no motion)")
        self.blend = UsdSkel.BindingAPI(prim) if blend_shapes else None
        rest = usd_mesh.GetPointsAttr().Get(Usd.TimeCode.Default())
        if rest is None:
            self._refuse("the rigged mesh has no rest points (no default value of points)")
        self.rest = np.asarray(rest, dtype=np.float32).reshape(-1, 3)

    def _refuse(self, what: str) -> Any:
        raise UsdSkelError(f"{self.where}: {what}; {USD_RIG_SETTINGS}")

    def times(self) -> list[float]:
        """The time codes of the animation, ascending (``UsdSkelError`` without any): of
        the joints, the blend-shape weights, the skinning inputs and the transforms of the
        skeleton, the mesh and their ancestors (which move the skin in the mesh's space)."""
        UsdGeom = _pxr().UsdGeom
        times = set(self.anim.GetJointTransformTimeSamples())
        times |= set(self.anim.GetBlendShapeWeightTimeSamples())
        times |= set(self.query.GetTimeSamples())
        for prim in (self.skeleton.GetPrim(), self.mesh.GetPrim()):
            while prim and not prim.IsPseudoRoot():
                if prim.IsA(UsdGeom.Xformable):
                    times |= set(UsdGeom.Xformable(prim).GetTimeSamples())
                prim = prim.GetParent()
        if not times:
            animation = self.anim.GetPrim().GetPath()
            self._refuse(f"its SkelAnimation {animation} has no time samples (no motion)")
        return sorted(times)

    def points(self, time: float) -> np.ndarray:
        """(V, 3) float64 skinned points at time code ``time``, in the mesh's own space
        (pxr skins in float32: the values are float32 ones mapped in float64)."""
        pxr = _pxr()
        Vt, UsdGeom = pxr.Vt, pxr.UsdGeom
        points = Vt.Vec3fArray.FromNumpy(self.rest)
        if self.blend is not None:
            self._blend_shapes(points, time)
        if self.query.HasJointInfluences():
            transforms = self.skel_query.ComputeSkinningTransforms(time)
            if not self.query.ComputeSkinnedPoints(transforms, points, time):
                self._refuse(f"pxr's UsdSkel could not skin the mesh at time code {time:g}")
        V = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        xforms = UsdGeom.XformCache(time)
        skeleton = np.asarray(xforms.GetLocalToWorldTransform(self.skeleton.GetPrim()))
        mesh = np.asarray(xforms.GetLocalToWorldTransform(self.mesh.GetPrim()))
        M = skeleton @ np.linalg.inv(mesh)  # row vectors, as Gf: p' = p @ M
        return V @ M[:3, :3] + M[3, :3]

    def _blend_shapes(self, points: Any, time: float) -> None:
        """Apply the blend shapes at ``time`` to ``points`` (Vt.Vec3fArray) in place."""
        UsdSkel = _usd_skel()
        query = UsdSkel.BlendShapeQuery(self.blend)
        weights = self.anim.ComputeBlendShapeWeights(time)
        mapper = self.query.GetBlendShapeMapper()
        if mapper is not None and weights is not None:
            weights = mapper.Remap(weights)
        sub_weights, shapes, sub_shapes = query.ComputeSubShapeWeights(weights)
        query.ComputeDeformedPoints(
            sub_weights,
            shapes,
            sub_shapes,
            query.ComputeBlendShapePointIndices(),
            query.ComputeSubShapePointOffsets(),
            points,
        )


def bake_skinned_points(stage: Any, usd_mesh: Any, times: list[float]) -> np.ndarray:
    """(T, V, 3) float64 points of a skinned ``UsdGeom.Mesh`` at each time code of
    ``times``, baked by pxr's UsdSkel in the mesh's own space (see the module's notes);
    ``UsdSkelError`` when the rig cannot be baked."""
    skinning = Skinning(stage, usd_mesh, f"{stage.GetRootLayer().identifier}:{usd_mesh.GetPath()}")
    V = len(skinning.rest)
    return np.stack([skinning.points(t) for t in times]) if times else np.empty((0, V, 3))


def skinned_times(stage: Any, usd_mesh: Any, where: str) -> list[float]:
    """The time codes of a skinned mesh's animation (``Skinning.times``): the frames
    ``read_usd_frames`` reads; ``UsdSkelError`` names the prim and the fix otherwise."""
    return Skinning(stage, usd_mesh, where).times()


class SkinnedPoints(UsdPoints):
    """The baked frames of one skinned mesh; ``load(number, time)`` skins frame ``number``
    in the mesh's own space, then applies its world transform and ``change`` as
    ``usd.UsdPoints`` does for authored points (picklable, the stage opened again in each
    process)."""

    def _open(self, stage: Any, usd_mesh: Any) -> Skinning:
        return Skinning(stage, usd_mesh, f"{self.path}:{self.prim}")

    def _local(self, source: Any, code: float) -> np.ndarray:
        points: np.ndarray = source.points(code)
        return points


def refuse_skinned_gltf(gltf: Any, path: PathLike) -> None:
    """``MeshError`` (naming the node, the skin and ``SKIN_SETTINGS``) when a glTF document
    (``pygltflib.GLTF2``) holds a skinned mesh: its motion is in the joints, which ebdt does
    not evaluate, not in the morph targets ``read_glb_frames`` reads."""
    for index, node in enumerate(gltf.nodes or []):
        if node.skin is not None and node.mesh is not None:
            name = f"{node.name!r} (node {index})" if node.name else f"node {index}"
            raise MeshError(f"{path}: {name} is a skinned mesh (skin {node.skin}); {SKIN_SETTINGS}")


def skin_hint(path: PathLike) -> str:
    """ "; " + ``SKIN_SETTINGS`` for a file of a skinning format (``SKINNED_SUFFIXES``),
    else "": the tail of the refusal of a frame source ebdt cannot read."""
    return f"; {SKIN_SETTINGS}" if Path(path).suffix.lower() in SKINNED_SUFFIXES else ""
