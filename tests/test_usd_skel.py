"""Rigged (UsdSkel) USD sources baked to points per frame (``ebdt.nodes.io.usd_skel``).

Each stage is built here with ``pxr`` directly: a tube mesh of a few hundred vertices
bound to a three-joint skeleton whose ``SkelAnimation`` rotates the joints at several time
codes, two joint influences per vertex and a ``geomBindTransform``. Two truths, neither
through the module under test:

- the same stage baked beforehand by pxr (``UsdSkel.BakeSkinning`` into a copy of the
  file, whose points then have time samples, read as any animated stage);
- linear-blend skinning computed here with numpy from the animation's joint rotations and
  translations, the skeleton's bind transforms and the weights the test authored.

Skinned points are float32 (pxr skins in float32), so frames are compared to 1e-6 of the
tube's diagonal.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from ebdt_tools import require_module

require_module("pxr", "usd")

from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt  # noqa: E402
from test_cli_transfer import cli  # noqa: E402

from ebdt.nodes import io  # noqa: E402
from ebdt.nodes.io import usd_skel  # noqa: E402
from ebdt.nodes.io.usd import UsdError  # noqa: E402
from ebdt.nodes.types import Mesh  # noqa: E402

SEGMENTS, RINGS, LENGTH, RADIUS = 16, 20, 3.0, 0.3
JOINTS = ["a", "a/b", "a/b/c"]
JOINT_Z = [0.0, 1.0, 2.0]  # the joints' bind positions along z (skeleton space)
BIND_OFFSET = 0.1  # points are authored this far above their bind position (geomBind)
TIMES = [3, 4, 5, 6, 7]
AXES = [(0, 0, 1), (1, 0, 0), (0, 1, 0)]  # each joint's rotation axis
DEGREES = [10.0, 15.0, -20.0]  # each joint's rotation per time code after the first
TOLERANCE = 1e-6


def tube() -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) points of a tube along z (ring-major) and (F, 4) quads."""
    angles = 2 * np.pi * np.arange(SEGMENTS) / SEGMENTS
    z = np.linspace(0.0, LENGTH, RINGS)
    P = np.stack(
        [
            np.tile(RADIUS * np.cos(angles), RINGS),
            np.tile(RADIUS * np.sin(angles), RINGS),
            np.repeat(z, SEGMENTS),
        ],
        axis=1,
    )
    r, s = np.divmod(np.arange((RINGS - 1) * SEGMENTS), SEGMENTS)
    a, b = r * SEGMENTS + s, r * SEGMENTS + (s + 1) % SEGMENTS
    return P, np.stack([a, b, b + SEGMENTS, a + SEGMENTS], axis=1)


def influences(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, 2) joint indices and weights (summing to 1) of the points at bind heights z."""
    w_b, w_c = np.clip(z - 0.5, 0, 1), np.clip(z - 1.5, 0, 1)
    W = np.stack([1 - w_b, w_b - w_c, w_c], axis=1)
    order = np.argsort(-W, axis=1, kind="stable")[:, :2]
    weights = np.take_along_axis(W, order, axis=1)
    return order, weights / weights.sum(axis=1, keepdims=True)


def rotation(joint: int, k: int) -> Gf.Rotation:
    return Gf.Rotation(Gf.Vec3d(*AXES[joint]), DEGREES[joint] * k)


def build_rig(
    path: Path,
    *,
    root_move: tuple[float, float, float] | None = (0.5, -0.25, 0.0),
    mesh_move: tuple[float, float, float] | None = None,
    animated: bool = True,
    weights: bool = True,
    skeleton: bool = True,
    animation: bool = True,
    skeleton_walk: tuple[float, float, float] | None = None,
) -> Path:
    """A rigged tube stage at ``path`` (see the module's notes): ``/Rig`` (SkelRoot,
    translated by ``root_move``), ``/Rig/Skel`` with ``/Rig/Skel/Anim``, ``/Rig/Tube``
    (translated by ``mesh_move``). The flags leave out parts a rig needs."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    stage.SetStartTimeCode(TIMES[0])
    stage.SetEndTimeCode(TIMES[-1])
    root = UsdSkel.Root.Define(stage, "/Rig")
    if root_move is not None:
        UsdGeom.Xformable(root).AddTranslateOp().Set(Gf.Vec3d(*root_move))
    skel = UsdSkel.Skeleton.Define(stage, "/Rig/Skel")
    if skeleton_walk is not None:  # the skeleton's own motion, at every other time code
        walk = UsdGeom.Xformable(skel).AddTranslateOp()
        for k, time in enumerate(TIMES[::2]):
            walk.Set(Gf.Vec3d(*(np.asarray(skeleton_walk) * k)), float(time))
    skel.CreateJointsAttr(JOINTS)
    bind = [Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 0, z)) for z in JOINT_Z]
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray(bind))
    local = [
        Gf.Vec3f(0, 0, z - parent) for z, parent in zip(JOINT_Z, [0.0] + JOINT_Z[:-1], strict=True)
    ]
    rest = [Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(t)) for t in local]
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray(rest))
    if animation:
        anim = UsdSkel.Animation.Define(stage, "/Rig/Skel/Anim")
        anim.CreateJointsAttr(JOINTS)
        anim.CreateTranslationsAttr(Vt.Vec3fArray(local))
        anim.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(JOINTS)))
        rotations = anim.CreateRotationsAttr()
        for k, time in enumerate(TIMES if animated else []):
            quats = [Gf.Quatf(rotation(j, k).GetQuat()) for j in range(len(JOINTS))]
            rotations.Set(Vt.QuatfArray(quats), float(time))
        if not animated:
            rotations.Set(Vt.QuatfArray([Gf.Quatf(1)] * len(JOINTS)))
        UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
            [anim.GetPath()]
        )
    mesh = UsdGeom.Mesh.Define(stage, "/Rig/Tube")
    if mesh_move is not None:
        mesh.AddTranslateOp().Set(Gf.Vec3d(*mesh_move))
    P, quads = tube()
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy((P + [0, 0, BIND_OFFSET]).astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(quads), 4, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(quads.ravel().astype(np.int32)))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    if skeleton:
        binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    if weights:
        index, weight = influences(P[:, 2])
        binding.CreateJointIndicesPrimvar(False, 2).Set(
            Vt.IntArray.FromNumpy(index.ravel().astype(np.int32))
        )
        binding.CreateJointWeightsPrimvar(False, 2).Set(
            Vt.FloatArray.FromNumpy(weight.ravel().astype(np.float32))
        )
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 0, -BIND_OFFSET)))
    stage.GetRootLayer().Save()
    return path


def baked_beforehand(rig: Path, out: Path) -> Path:
    """A copy of the stage at ``out`` whose rig pxr baked into points time samples."""
    shutil.copyfile(rig, out)
    stage = Usd.Stage.Open(str(out))
    root = UsdSkel.Root(stage.GetPrimAtPath("/Rig"))
    assert UsdSkel.BakeSkinning(root, Gf.Interval(TIMES[0], TIMES[-1]))
    stage.GetRootLayer().Save()
    assert UsdGeom.Mesh(stage.GetPrimAtPath("/Rig/Tube")).GetPointsAttr().GetTimeSamples()
    return out


def numpy_skinning(k: int, root_move) -> np.ndarray:
    """(V, 3) linear-blend skinning of the tube at the k-th time code, in world space,
    computed here with column-vector 4x4 matrices: joint j's skeleton-space transform is
    the chain of its ancestors' (translate @ rotate); skinned = sum_j w_j J_j(t) B_j^-1 G p;
    then from the skeleton's space into the world (the root move; the mesh's own move
    does not move its skin, which is in the skeleton's space)."""

    def translate(v) -> np.ndarray:
        M = np.eye(4)
        M[:3, 3] = v
        return M

    def rotate(joint: int) -> np.ndarray:
        axis, angle = np.asarray(AXES[joint], float), np.radians(DEGREES[joint] * k)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        M = np.eye(4)
        M[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K  # Rodrigues
        return M

    world = np.eye(4)
    skinning = []
    for j, z in enumerate(JOINT_Z):
        parent_z = JOINT_Z[j - 1] if j else 0.0
        world = world @ translate([0, 0, z - parent_z]) @ rotate(j)
        skinning.append(world @ np.linalg.inv(translate([0, 0, z])))
    P, _ = tube()
    authored = (P + [0, 0, BIND_OFFSET]).astype(np.float32).astype(np.float64)
    bound = authored - [0, 0, BIND_OFFSET]  # the geomBindTransform
    index, weight = influences(P[:, 2])
    H = np.concatenate([bound, np.ones((len(bound), 1))], axis=1)
    S = np.stack(skinning)  # (J, 4, 4)
    moved = np.einsum("vk,vkij,vj->vi", weight, S[index], H)[:, :3]
    return moved + (np.asarray(root_move) if root_move is not None else 0.0)


def diagonal() -> float:
    P, _ = tube()
    return float(np.linalg.norm(np.ptp(P, axis=0)))


@pytest.mark.parametrize(
    "root_move, mesh_move",
    [(None, None), ((0.5, -0.25, 0.0), None), ((0.5, -0.25, 0.0), (0.2, 0.0, 0.3))],
)
def test_rig_equals_the_stage_baked_beforehand(tmp_path, root_move, mesh_move):
    """The bar: read_usd_frames of the rig gives the frames of the same stage baked by
    pxr beforehand, and those of the numpy skinning, numbered by the time codes."""
    rig = build_rig(tmp_path / "rig.usda", root_move=root_move, mesh_move=mesh_move)
    baked = baked_beforehand(rig, tmp_path / "baked.usda")
    frames = io.read_usd_frames(rig)
    expected = io.read_usd_frames(baked)
    assert list(frames) == TIMES == list(expected)
    size = diagonal()
    for k, number in enumerate(TIMES):
        V = frames[number]
        assert V.shape == (SEGMENTS * RINGS, 3) and V.dtype == np.float64
        assert np.abs(V - expected[number]).max() <= TOLERANCE * size, number
        truth = numpy_skinning(k, root_move)
        assert np.abs(V - truth).max() <= TOLERANCE * size, number
    assert np.abs(frames[TIMES[-1]] - frames[TIMES[0]]).max() > 0.5  # it moves
    rest = io.read_usd_mesh(rig).vertices  # the reference: the points as authored, moved
    authored = (tube()[0] + [0, 0, BIND_OFFSET]).astype(np.float32).astype(np.float64)
    world = authored + sum(np.asarray(m) for m in (root_move, mesh_move) if m is not None)
    assert np.abs(rest - world).max() <= 1e-12 * size


def test_bake_skinned_points_and_is_skinned(tmp_path):
    rig = build_rig(tmp_path / "rig.usda")
    stage = Usd.Stage.Open(str(rig))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Rig/Tube"))
    assert usd_skel.is_skinned(mesh)
    points = usd_skel.bake_skinned_points(stage, mesh, [float(t) for t in TIMES[::-1]])
    assert points.shape == (len(TIMES), SEGMENTS * RINGS, 3) and points.dtype == np.float64
    frames = io.read_usd_frames(rig, lazy=False)  # in the world: moved by the root's move
    for k, number in enumerate(TIMES[::-1]):
        world = points[k] + [0.5, -0.25, 0.0]
        assert np.abs(world - frames[number]).max() <= 1e-12 * diagonal(), number
    still = tmp_path / "still.usda"
    io.write_usd(still, None, io.read_usd_mesh(rig))
    plain = Usd.Stage.Open(str(still))
    assert not usd_skel.is_skinned(UsdGeom.Mesh(plain.GetPrimAtPath("/Rig/Tube")))
    with pytest.raises(UsdError, match=r"no time samples .*USD export: turn Animation on"):
        io.read_usd_frames(still)  # a still mesh: the setting that writes its motion


def test_frames_cross_processes(tmp_path):
    """Lazy frames of a rig pickle (the stage is opened again on first use)."""
    import pickle

    rig = build_rig(tmp_path / "rig.usda")
    frames = io.read_usd_frames(rig)
    copy = pickle.loads(pickle.dumps(frames))  # noqa: S301 (the test's own data)
    assert np.array_equal(copy[TIMES[2]], frames[TIMES[2]])


@pytest.mark.parametrize(
    "flags, words",
    [
        ({"skeleton": False}, "skel:skeleton names no Skeleton"),
        ({"weights": False}, "no joint weights"),
        ({"animation": False}, "has no SkelAnimation"),
        ({"animated": False}, "has no time samples"),
    ],
)
def test_rigs_that_cannot_be_baked(tmp_path, flags, words):
    """One line naming the file, the prim and the exporter settings that fix it."""
    rig = build_rig(tmp_path / "rig.usda", **flags)
    with pytest.raises(UsdError) as error:
        io.read_usd_frames(rig)
    message = str(error.value)
    assert words in message and f"{rig}:/Rig/Tube" in message, message
    assert "Armatures" in message and "Animation" in message and "\n" not in message


# --------------------------------------------------------------------------- ebdt transfer


def transfer_frames(inputs: Path, source: Path | str, out: Path) -> dict[int, np.ndarray]:
    """The frames of ``ebdt transfer --method dt --source SOURCE --target target.obj`` run
    in ``inputs`` into ``out`` (its cache beside it), by time code."""
    status, stdout, err = cli(
        "transfer", "--method", "dt", "--source", source, "--target", "target.obj",
        "--out", out, "--cache", out.with_suffix(".cache"), "--backend", "sequential",
        "-q", cwd=inputs,
    )  # fmt: skip
    assert status == 0, (stdout, err)
    return {n: io.read_obj_vertices(out / f"frame_{n:03d}.obj") for n in TIMES}


def test_transfer_of_a_rig_equals_that_of_its_baked_points(tmp_path):
    """``ebdt transfer --source rigged.usda --target target.obj`` end to end: the frames
    equal the transfer of the stage baked beforehand (the existing path for time-sampled
    points) to 1e-9, and they move. No transforms: pxr's baked float32 values are the
    reader's exactly, so both runs get the same numbers."""
    inputs, results = tmp_path / "inputs", tmp_path / "results"  # outputs not beside inputs
    inputs.mkdir()
    rig = build_rig(inputs / "rig.usda", root_move=None)
    baked = baked_beforehand(rig, inputs / "baked.usda")
    for number in TIMES:
        assert np.array_equal(io.read_usd_frames(rig)[number], io.read_usd_frames(baked)[number])
    P, quads = tube()
    reshaped = P * [1.5, 0.8, 0.7] + [0.0, 0.0, 0.2] + 0.05 * np.sin(P[:, [2, 0, 1]])
    target = io.read_usd_mesh(rig)
    io.write_mesh(inputs / "target.obj", Mesh.from_surface(reshaped, target.surface, "target.obj"))

    found = transfer_frames(inputs, rig, results / "rig-out")
    expected = transfer_frames(inputs, baked, results / "baked-out")
    size = float(np.linalg.norm(np.ptp(reshaped, axis=0)))
    for number in TIMES:
        assert np.abs(found[number] - expected[number]).max() <= 1e-9 * size, number
    assert np.abs(found[TIMES[-1]] - found[TIMES[0]]).max() > 0.1 * size


def test_blend_shapes_with_the_joints(tmp_path):
    """Blend shapes (Blender's Shape Keys, exported with the armature) are applied by
    pxr's UsdSkel before the joints, as ``UsdSkel.BakeSkinning`` does."""
    rig = build_rig(tmp_path / "rig.usda")
    stage = Usd.Stage.Open(str(rig))
    mesh = stage.GetPrimAtPath("/Rig/Tube")
    shape = UsdSkel.BlendShape.Define(stage, "/Rig/Tube/Bulge")
    P, _ = tube()
    top = np.flatnonzero(P[:, 2] > 2.0)
    bulge = np.column_stack([P[top, 0], P[top, 1], np.zeros(len(top))]) * 0.5
    shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(bulge.astype(np.float32)))
    shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(top.astype(np.int32)))
    binding = UsdSkel.BindingAPI(mesh)
    binding.CreateBlendShapesAttr(["bulge"])
    binding.CreateBlendShapeTargetsRel().SetTargets([shape.GetPath()])
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Rig/Skel/Anim"))
    anim.CreateBlendShapesAttr(["bulge"])
    weights = anim.CreateBlendShapeWeightsAttr()
    for k, time in enumerate(TIMES):
        weights.Set(Vt.FloatArray([0.25 * k]), float(time))
    stage.GetRootLayer().Save()
    baked = io.read_usd_frames(baked_beforehand(rig, tmp_path / "baked.usda"))
    frames = io.read_usd_frames(rig)
    size = diagonal()
    for k, number in enumerate(TIMES):
        assert np.abs(frames[number] - baked[number]).max() <= TOLERANCE * size, number
        joints_only = numpy_skinning(k, (0.5, -0.25, 0.0))
        moved = np.abs(frames[number] - joints_only).max()
        if k:  # the bulge is there, rotated with the joints
            assert moved > 0.02 * k, (number, moved)
        else:  # weight 0
            assert moved <= TOLERANCE * size, (number, moved)


def test_transfer_refuses_a_rig_without_motion_in_one_line(tmp_path):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    build_rig(inputs / "rig.usda", animated=False)
    io.write_mesh(inputs / "target.obj", io.read_usd_mesh(inputs / "rig.usda"))
    status, out, err = cli(
        "transfer", "--source", "rig.usda", "--target", "target.obj",
        "--out", tmp_path / "out", cwd=inputs,
    )  # fmt: skip
    assert status == 2, (out, err)
    assert len(err.strip().splitlines()) == 1, err
    assert "/Rig/Tube" in err and "export_animation" in err, err
    assert not (tmp_path / "out").exists()


def test_skeleton_motion_moves_the_skin(tmp_path):
    """A skeleton whose own transform moves (root motion on the Skeleton prim, sampled at
    fewer time codes than the joints): the frames still equal the stage baked by pxr."""
    rig = build_rig(tmp_path / "rig.usda", skeleton_walk=(0.0, 0.4, 0.1), mesh_move=(0.1, 0, 0))
    baked = io.read_usd_frames(baked_beforehand(rig, tmp_path / "baked.usda"))
    frames = io.read_usd_frames(rig)
    assert list(frames) == TIMES == list(baked)
    for k, number in enumerate(TIMES):
        assert np.abs(frames[number] - baked[number]).max() <= TOLERANCE * diagonal(), number
        still = numpy_skinning(k, None)
        if k:  # the walk moves the skin in the mesh's space
            assert np.abs(frames[number] - still).max() > 0.1


def test_rigid_skinning_equals_the_baked_transform(tmp_path):
    """Constant joint influences (a prop held by one joint): pxr bakes them into the
    mesh's transform, not its points; ebdt's frames are the rest points moved by that
    baked transform into the world."""
    rig = build_rig(tmp_path / "rig.usda", weights=False, mesh_move=(0.1, 0, 0))
    stage = Usd.Stage.Open(str(rig))
    binding = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Rig/Tube"))
    binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([1]))
    binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
    stage.GetRootLayer().Save()
    baked_path = tmp_path / "baked.usda"
    shutil.copyfile(rig, baked_path)
    baked = Usd.Stage.Open(str(baked_path))
    assert UsdSkel.BakeSkinning(UsdSkel.Root(baked.GetPrimAtPath("/Rig")), Gf.Interval(3, 7))
    frames = io.read_usd_frames(rig)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Rig/Tube"))
    rest = np.asarray(mesh.GetPointsAttr().Get(), np.float64)  # in the mesh's own space
    for number in TIMES:
        moved = UsdGeom.XformCache(number).GetLocalToWorldTransform(
            baked.GetPrimAtPath("/Rig/Tube")
        )
        M = np.array(moved)
        truth = rest @ M[:3, :3] + M[3, :3]
        assert np.abs(frames[number] - truth).max() <= TOLERANCE * diagonal(), number
    assert np.abs(frames[TIMES[-1]] - rest).max() > 1.0


def test_z_up_rig_onto_a_y_up_target_gives_the_y_up_rigs_result(tmp_path):
    """A Z-up rig (Blender's default) onto a Y-up OBJ target: the result of the same rig in
    a Y-up stage, turned there by its SkelRoot's own transform (-90 degrees about X, what
    the scene conventions do to the Z-up points), to 1e-6 of the target's diagonal."""
    inputs, results = tmp_path / "inputs", tmp_path / "results"
    inputs.mkdir()
    rig_z = build_rig(inputs / "rig-z.usda")
    rig_y = inputs / "rig-y.usda"
    shutil.copyfile(rig_z, rig_y)
    stage = Usd.Stage.Open(str(rig_y))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    root = UsdGeom.Xformable(stage.GetPrimAtPath("/Rig"))
    moves = root.GetOrderedXformOps()
    turn = root.AddRotateXOp(opSuffix="up")
    turn.Set(-90.0)
    root.SetXformOpOrder([turn, *moves])  # the turn outermost: about the world's origin
    stage.GetRootLayer().Save()
    z_to_y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # (x, z, -y)
    P, _ = tube()
    reshaped = (P * [1.5, 0.8, 0.7] + 0.05 * np.sin(P[:, [2, 0, 1]])) @ z_to_y.T
    surface = io.read_usd_mesh(rig_z).surface
    io.write_mesh(inputs / "target.obj", Mesh.from_surface(reshaped, surface, "target.obj"))
    assert (
        np.abs(io.read_usd_mesh(rig_y).vertices @ z_to_y - io.read_usd_mesh(rig_z).vertices).max()
        <= TOLERANCE * diagonal()
    )  # fmt: skip (the Y-up rig is the Z-up one)

    found = transfer_frames(inputs, "rig-z.usda", results / "rig-z")
    expected = transfer_frames(inputs, "rig-y.usda", results / "rig-y")
    size = float(np.linalg.norm(np.ptp(reshaped, axis=0)))
    for number in TIMES:
        assert np.abs(found[number] - expected[number]).max() <= TOLERANCE * size, number
    assert np.abs(found[TIMES[-1]] - found[TIMES[0]]).max() > 0.1 * size  # it moves
