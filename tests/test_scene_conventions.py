"""Scene conventions, transforms and vertex groups of USD inputs and outputs.

Every stage is built here with ``pxr`` directly, from the synthetic creature (float32
coordinates, so OBJ and USD hold the same numbers), and every truth is independent of
ebdt's readers: a Z-up source is the Y-up one's points turned by the known +90 degrees
about X (what Blender's exporter does), a centimetre source the points times 100, a
moving source the points moved by a known translation per frame; a result is compared
with the result of the plain Y-up, metre, untransformed case to 1e-6 of the diagonal
(float32 storage; the solver itself agrees to 1e-12).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ebdt_tools import require_module

require_module("pxr", "usd")

from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt  # noqa: E402
from test_usd import run as transfer  # noqa: E402  (its `files` are keyed as `scene`)

from ebdt.nodes import io, synthetic  # noqa: E402
from ebdt.nodes.conventions import SceneConventions, frame_change, to_frame  # noqa: E402
from ebdt.nodes.io.usd_scene import (  # noqa: E402
    read_usd_vertex_groups,
    usd_marker_pairs,
    usd_pins,
)
from ebdt.nodes.types import Mesh  # noqa: E402

Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""+90 degrees about X: Blender's Y-up -> Z-up, (x, y, z) -> (x, -z, y)."""

TOLERANCE = 1e-6
"""Of the target's diagonal: float32 storage of points (the solver agrees to 1e-12)."""


DRIFT = 1e-3
"""A pinned vertex's spread over the shot, of the target's diagonal (as test_contacts)."""


def f32(V) -> np.ndarray:
    return np.asarray(V, np.float32).astype(np.float64)


def mesh_stage(
    path: Path,
    prim: str,
    rest: np.ndarray,
    faces: np.ndarray,
    frames: dict[int, np.ndarray] | None = None,
    *,
    up: str = "Y",
    meters: float = 1.0,
    fps: float = 24.0,
) -> Usd.Stage:
    """A stage holding one triangle mesh at ``prim`` (ancestors Xforms), rest points and
    per-frame samples as given, with the given conventions; saved, returned open."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, meters)
    stage.SetTimeCodesPerSecond(fps)
    for ancestor in Sdf.Path(prim).GetPrefixes()[:-1]:
        UsdGeom.Xform.Define(stage, ancestor)
    mesh = UsdGeom.Mesh.Define(stage, prim)
    mesh.CreateFaceVertexCountsAttr([3] * len(faces))
    mesh.CreateFaceVertexIndicesAttr(faces.ravel().tolist())
    points = mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(rest.astype(np.float32)))
    for number, V in (frames or {}).items():
        points.Set(Vt.Vec3fArray.FromNumpy(V.astype(np.float32)), float(number))
    stage.GetRootLayer().Save()
    return stage


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scene")
    creature = synthetic.creature(frames=4, resolution=1)
    faces = creature.source_ref.faces
    rest = f32(creature.source_ref.vertices)
    frames = {n: f32(creature.source[n]) for n in creature.source}
    target = Mesh(f32(creature.target.vertices), creature.target.faces, "lion.obj")
    io.write_mesh(folder / "source_ref.obj", Mesh(rest, faces, "cat.obj"))
    for number, V in frames.items():
        io.write_obj(folder / "source" / f"frame_{number:03d}.obj", V, faces)
    io.write_mesh(folder / "target.obj", target)
    mesh_stage(folder / "source-y.usda", "/Cat", rest, faces, frames)
    results = tmp_path_factory.mktemp("scene-results")
    size = float(np.linalg.norm(np.ptp(target.vertices, axis=0)))
    return {
        "folder": folder,
        "results": results,
        "faces": faces,
        "rest": rest,
        "frames": frames,
        "target": target,
        "size": size,
    }


def obj_result(folder: Path, numbers) -> dict[int, np.ndarray]:
    return {n: io.read_obj_vertices(folder / f"frame_{n:03d}.obj") for n in numbers}


@pytest.fixture(scope="module")
def plain(scene):
    """The result of the Y-up, metre, untransformed USD source onto the OBJ target."""
    out = transfer(scene, "plain", "--source", "source-y.usda", "--target", "target.obj")
    return obj_result(out, sorted(scene["frames"]))


def same(scene, found, expected, scale: float = 1.0) -> None:
    assert sorted(found) == sorted(expected)
    for number in expected:
        error = np.abs(found[number] - expected[number]).max()
        assert error <= TOLERANCE * scene["size"] * scale, (number, error)


# --------------------------------------------------------------------------- conventions


def test_frame_change_is_blenders_rotation_and_the_units():
    """Z-up -> Y-up undoes +90 degrees about X; centimetres -> metres scales by 0.01."""
    z_up, y_up = SceneConventions("z"), SceneConventions("y")
    P = np.array([[1.0, 2.0, 3.0], [-4.0, 5.0, 0.5]])
    assert np.array_equal(to_frame(P @ Y_TO_Z.T, z_up, y_up), P)
    assert np.array_equal(to_frame(P, y_up, z_up), P @ Y_TO_Z.T)
    centimetres = SceneConventions("y", 0.01)
    assert np.allclose(to_frame(P * 100, centimetres, y_up), P, rtol=1e-15)
    assert np.allclose(frame_change(SceneConventions("z", 0.01), y_up), Y_TO_Z.T * 0.01)
    with pytest.raises(ValueError, match="up axis"):
        SceneConventions("x")  # type: ignore[arg-type]


def test_z_up_source_gives_the_y_up_result(scene, plain):
    """A Z-up source (Blender's default USD export) onto a Y-up OBJ target: the result of
    the same source Y-up. On a code that ignores upAxis the arm bends the wrong way."""
    turned = {n: V @ Y_TO_Z.T for n, V in scene["frames"].items()}
    mesh_stage(scene["folder"] / "source-z.usda", "/Cat", scene["rest"] @ Y_TO_Z.T,
               scene["faces"], turned, up="Z")  # fmt: skip
    out = transfer(scene, "z-up", "--source", "source-z.usda", "--target", "target.obj")
    same(scene, obj_result(out, sorted(scene["frames"])), plain)


def test_centimetre_source_gives_the_same_shape(scene, plain):
    """Units scale nothing: a source in centimetres (metersPerUnit 0.01, points x100)
    gives the metre source's result on a metre target."""
    scaled = {n: V * 100 for n, V in scene["frames"].items()}
    mesh_stage(scene["folder"] / "source-cm.usda", "/Cat", scene["rest"] * 100,
               scene["faces"], scaled, meters=0.01)  # fmt: skip
    out = transfer(scene, "cm", "--source", "source-cm.usda", "--target", "target.obj")
    same(scene, obj_result(out, sorted(scene["frames"])), plain)


def test_obj_up_axis_option(scene, plain):
    """--up-axis z: the OBJ source frames are Z-up (turned here by +90 degrees about X)."""
    folder = scene["folder"] / "z-obj"
    io.write_mesh(folder / "ref.obj", Mesh(scene["rest"] @ Y_TO_Z.T, scene["faces"]))
    for number, V in scene["frames"].items():
        io.write_obj(folder / f"frame_{number:03d}.obj", V @ Y_TO_Z.T, scene["faces"])
    io.write_mesh(folder / "target.obj", scene["target"].with_vertices(
        scene["target"].vertices @ Y_TO_Z.T))  # fmt: skip
    out = transfer(scene, "z-obj", "--source-ref", "z-obj/ref.obj", "--source",
                   "z-obj/frame_*.obj", "--target", "z-obj/target.obj",
                   "--up-axis", "z")  # fmt: skip
    found = obj_result(out, sorted(scene["frames"]))
    same(scene, {n: V @ Y_TO_Z for n, V in found.items()}, plain)  # back to Y-up


def test_a_usd_targets_conventions_and_prim_come_back(scene, plain):
    """A Z-up, centimetre, 30 fps target at /World/Lion/Body: --format usd writes a stage
    with its upAxis, metersPerUnit, timeCodesPerSecond and prim path, holding the Y-up
    metre result turned Z-up and in centimetres."""
    target = scene["target"]
    mesh_stage(scene["folder"] / "lion-z-cm.usda", "/World/Lion/Body",
               target.vertices @ Y_TO_Z.T * 100, target.faces, up="Z", meters=0.01,
               fps=30.0)  # fmt: skip
    out = transfer(scene, "z-cm-target", "--source", "source-y.usda", "--target",
                   "lion-z-cm.usda", "--format", "usd")  # fmt: skip
    stage = Usd.Stage.Open(str(out / "animation.usd"))
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    assert stage.GetTimeCodesPerSecond() == 30.0
    points = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Lion/Body")).GetPointsAttr()
    assert list(points.GetTimeSamples()) == sorted(plain)
    found = {n: np.asarray(points.Get(n), np.float64) for n in plain}
    same(scene, found, {n: V @ Y_TO_Z.T * 100 for n, V in plain.items()}, scale=100)
    fps = transfer(scene, "fps-option", "--source", "source-y.usda", "--target",
                   "lion-z-cm.usda", "--format", "usd", "--fps", "25")  # fmt: skip
    assert Usd.Stage.Open(str(fps / "animation.usd")).GetTimeCodesPerSecond() == 25.0
    obj = transfer(
        scene, "z-cm-obj", "--source", "source-y.usda", "--target", "lion-z-cm.usda"
    )  # fmt: skip  (an OBJ output is Y-up, in the target's units)
    same(scene, obj_result(obj, sorted(plain)), {n: V * 100 for n, V in plain.items()}, 100)


# --------------------------------------------------------------------------- transforms

MOVE = {n: np.array([0.25 * i, 0.0, -0.1 * i]) for i, n in enumerate([0, 1, 2, 3])}


def add_transform(stage: Usd.Stage, prim: str, matrices: dict[float | None, np.ndarray]):
    """A ``xformOp:transform`` on ``prim``: its default (None) or samples (time codes)."""
    op = UsdGeom.Xformable(stage.GetPrimAtPath(prim)).AddTransformOp()
    for time, M in matrices.items():
        code = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
        op.Set(Gf.Matrix4d(M.tolist()), code)
    stage.GetRootLayer().Save()


def rigid(angle: float, shift) -> np.ndarray:
    """(4, 4) row-vector matrix: a turn of ``angle`` about Y, then ``shift``."""
    c, s = np.cos(angle), np.sin(angle)
    M = np.eye(4)
    M[:3, :3] = [[c, 0, -s], [0, 1, 0], [s, 0, c]]
    M[3, :3] = shift
    return M


def test_static_transform_of_source_and_target(scene, plain):
    """A source whose points are authored in a turned, moved parent's space transfers as
    the world points (points @ M); a target under a transform is written at its prim with
    its transform, its points in its own space, so the composed world points are the
    untransformed target's result."""
    M = rigid(0.7, [1.5, -0.25, 2.0])
    inverse = np.linalg.inv(M)

    def local(V):
        return f32(V @ inverse[:3, :3] + inverse[3, :3])

    frames = {n: local(V) for n, V in scene["frames"].items()}
    stage = mesh_stage(scene["folder"] / "source-xf.usda", "/Rig/Cat", local(scene["rest"]),
                       scene["faces"], frames)  # fmt: skip
    add_transform(stage, "/Rig", {None: M})
    # the truth: the world points of this very stage, as a plain Y-up stage
    world = {n: f32(V @ M[:3, :3] + M[3, :3]) for n, V in frames.items()}
    mesh_stage(scene["folder"] / "source-xf-world.usda", "/Cat",
               f32(local(scene["rest"]) @ M[:3, :3] + M[3, :3]), scene["faces"], world)  # fmt: skip
    expected = obj_result(transfer(scene, "xf-world", "--source", "source-xf-world.usda",
                                   "--target", "target.obj"), sorted(world))  # fmt: skip
    found = obj_result(transfer(scene, "xf", "--source", "source-xf.usda", "--target",
                                "target.obj"), sorted(world))  # fmt: skip
    same(scene, found, expected)
    T = rigid(-0.4, [0.0, 3.0, -1.0])
    T_inverse = np.linalg.inv(T)
    target = scene["target"]
    stage = mesh_stage(scene["folder"] / "lion-xf.usda", "/World/Lion", target.vertices @
                       T_inverse[:3, :3] + T_inverse[3, :3], target.faces)  # fmt: skip
    add_transform(stage, "/World", {None: T})
    out = transfer(scene, "xf-target", "--source", "source-y.usda", "--target", "lion-xf.usda",
                   "--format", "usd")  # fmt: skip
    written = Usd.Stage.Open(str(out / "animation.usd"))
    prim = written.GetPrimAtPath("/World/Lion")
    points = UsdGeom.Mesh(prim).GetPointsAttr()
    composed = {}
    for n in plain:
        W = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(n))
        composed[n] = np.asarray(points.Get(n), np.float64) @ W[:3, :3] + W[3, :3]
    same(scene, composed, plain, scale=4)  # float32 points a few units from the origin


def test_root_motion_moves_the_target(scene):
    """A source whose points stand still but whose prim walks (an animated transform, its
    root motion): every frame's result is the target moved by the walk, scaled by the
    ratio of the bounding-box diagonals (transfer.sumner's centroid anchor)."""
    rest = scene["rest"]
    ratio = scene["size"] / np.linalg.norm(np.ptp(rest, axis=0))
    stage = mesh_stage(scene["folder"] / "walk.usda", "/Cat", rest, scene["faces"])
    add_transform(stage, "/Cat", {float(n): rigid(0.0, t) for n, t in MOVE.items()})
    out = transfer(scene, "walk", "--source", "walk.usda", "--target", "target.obj")
    found = obj_result(out, sorted(MOVE))
    target = scene["target"].vertices
    same(scene, found, {n: target + ratio * t for n, t in MOVE.items()})


def test_animated_target_transform_is_undone_per_frame(scene, plain):
    """A target prim whose transform is animated: each written frame is in the prim's
    space at that time code, so the composed world points are the result."""
    target = scene["target"]
    stage = mesh_stage(scene["folder"] / "lion-walk.usda", "/Lion", target.vertices,
                       target.faces)  # fmt: skip
    add_transform(stage, "/Lion", {float(n): rigid(0.1 * n, t) for n, t in MOVE.items()})
    out = transfer(scene, "walk-target", "--source", "source-y.usda", "--target",
                   "lion-walk.usda", "--format", "usd")  # fmt: skip
    written = Usd.Stage.Open(str(out / "animation.usd"))
    prim = written.GetPrimAtPath("/Lion")
    assert sorted(UsdGeom.Xformable(prim).GetTimeSamples()) == sorted(MOVE)
    composed = {}
    for n in plain:
        W = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(n))
        V = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(n), np.float64)
        composed[n] = V @ W[:3, :3] + W[3, :3]
    # the rest is read at the earliest transform (frame 0's): the result is placed there
    M0 = rigid(0.0, MOVE[0])
    same(scene, composed, {n: V @ M0[:3, :3] + M0[3, :3] for n, V in plain.items()}, 4)


# --------------------------------------------------------------------------- markers


def add_groups(stage: Usd.Stage, prim: str, groups: dict[str, list[int]], count: int) -> None:
    """Blender's vertex groups: float primvars of vertex interpolation, weights 0/1."""
    api = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(prim))
    for name, vertices in groups.items():
        weights = np.zeros(count, np.float32)
        weights[vertices] = 1.0
        weights[vertices[0]] = 1.0
        primvar = api.CreatePrimvar(name, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        primvar.Set(Vt.FloatArray.FromNumpy(weights))
    stage.GetRootLayer().Save()


def test_vertex_groups_markers_and_pins(tmp_path):
    V = np.eye(3)
    stage = mesh_stage(tmp_path / "m.usda", "/M", V, np.array([[0, 1, 2]]))
    add_groups(stage, "/M", {"ebdt_marker_nose": [2], "ebdt_pin": [0, 1], "other": [1]}, 3)
    api = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/M"))  # a half weight: the largest wins
    api.GetPrimvar("ebdt_marker_nose").Set(Vt.FloatArray([0.2, 0.5, 0.9]))
    stage.GetRootLayer().Save()
    groups = read_usd_vertex_groups(tmp_path / "m.usda")
    assert sorted(groups) == ["ebdt_marker_nose", "ebdt_pin", "other"]
    assert usd_pins(groups).tolist() == [0, 1]
    pairs, names = usd_marker_pairs(groups, {"ebdt_marker_nose": np.array([0, 1.0, 0])})
    assert pairs.tolist() == [[2, 1]] and names == ["nose"]


def test_markers_from_primvars_equal_the_marker_file(scene):
    """USD source and target carrying ebdt_marker_<name> groups need no --markers: the
    result equals the one with the same pairs in a marker file."""
    rest, target = scene["rest"], scene["target"]
    picks = {"a": (0, 0), "b": (5, 7), "c": (12, 12), "d": (20, 18), "e": (30, 31)}
    source = mesh_stage(scene["folder"] / "marked-cat.usda", "/Cat", rest, scene["faces"],
                        scene["frames"])  # fmt: skip
    add_groups(source, "/Cat", {f"ebdt_marker_{k}": [s] for k, (s, _) in picks.items()},
               len(rest))  # fmt: skip
    lion = mesh_stage(scene["folder"] / "marked-lion.usda", "/Lion", target.vertices,
                      target.faces)  # fmt: skip
    add_groups(lion, "/Lion", {f"ebdt_marker_{k}": [t] for k, (_, t) in picks.items()},
               len(target.vertices))  # fmt: skip
    (scene["folder"] / "picks.txt").write_text("".join(f"{s} {t}\n" for s, t in picks.values()))
    numbers = sorted(scene["frames"])
    scene_markers = obj_result(transfer(scene, "scene-markers", "--source", "marked-cat.usda",
                                        "--target", "marked-lion.usda"), numbers)  # fmt: skip
    file_markers = obj_result(transfer(scene, "file-markers", "--source", "marked-cat.usda",
                                       "--target", "marked-lion.usda", "--markers", "picks.txt"),
                              numbers)  # fmt: skip
    for n in numbers:
        assert np.array_equal(scene_markers[n], file_markers[n]), n
    identity = obj_result(transfer(scene, "no-markers", "--source", "source-y.usda", "--target",
                                   "target.obj"), numbers)  # fmt: skip
    assert any(not np.allclose(scene_markers[n], identity[n]) for n in numbers)


def test_pins_from_the_targets_ebdt_pin_group(scene, plain):
    """A USD target with an ``ebdt_pin`` vertex group: its vertex stays still over the
    shot (the contacts stage gets the group's pins) where it moves without the group;
    ``--pin FILE`` replaces the group (its vertex is then still, the group's moves).
    Still: within test_contacts' DRIFT (1e-3 of the diagonal; the contacts solve is
    smooth over the shot; measured 2e-6)."""
    target, numbers = scene["target"], sorted(scene["frames"])
    travel = np.ptp(np.stack([plain[n] for n in numbers]), axis=0).max(axis=1)  # (V,)
    pinned, other = (int(v) for v in np.argsort(-travel)[:2])
    assert travel[pinned] > 0.05 * scene["size"]  # it moves in the unpinned result
    lion = mesh_stage(scene["folder"] / "pinned-lion.usda", "/Lion", target.vertices,
                      target.faces)  # fmt: skip
    add_groups(lion, "/Lion", {"ebdt_pin": [pinned]}, len(target.vertices))

    def spread(found: dict[int, np.ndarray], vertex: int) -> float:
        return float(np.ptp(np.stack([found[n][vertex] for n in numbers]), axis=0).max())

    found = obj_result(transfer(scene, "usd-pins", "--source", "source-y.usda", "--target",
                                "pinned-lion.usda"), numbers)  # fmt: skip
    assert spread(found, pinned) <= DRIFT * scene["size"]
    (scene["folder"] / "pins.txt").write_text(f"{other}\n")
    chosen = obj_result(transfer(scene, "file-pins", "--source", "source-y.usda", "--target",
                                 "pinned-lion.usda", "--pin", "pins.txt"), numbers)  # fmt: skip
    assert spread(chosen, other) <= DRIFT * scene["size"]
    assert spread(chosen, pinned) > 0.01 * scene["size"]  # the group's pin is not used


# --------------------------------------------------------------------------- look, layering


def test_uv_sets_bindings_and_layering_over_the_artists_stage(scene, plain):
    """The artist's target has two UV sets (st faceVarying indexed, uv2 vertex), a
    material bound to the mesh and another to a face subset. --format usd keeps them all;
    the documented sublayer recipe composes the animated points at the target's prim with
    the artist's materials still bound."""
    target = scene["target"]
    path = scene["folder"] / "artist.usda"
    stage = mesh_stage(path, "/World/Lion", target.vertices, target.faces)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Lion"))
    api = UsdGeom.PrimvarsAPI(mesh)
    corners = 3 * len(target.faces)
    st = api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
    st.Set(Vt.Vec2fArray.FromNumpy(np.array([[0, 0], [1, 0], [0, 1]], np.float32)))
    st.SetIndices(Vt.IntArray.FromNumpy((np.arange(corners) % 3).astype(np.int32)))
    uv2 = api.CreatePrimvar("uv2", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
    uv2.Set(Vt.Vec2fArray.FromNumpy(target.vertices[:, :2].astype(np.float32)))
    clay = UsdShade.Material.Define(stage, "/World/Looks/Clay")
    eyes = UsdShade.Material.Define(stage, "/World/Looks/Eyes")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(clay)
    subset = UsdGeom.Subset.CreateGeomSubset(mesh, "eyes", "face", Vt.IntArray([0, 1, 2]),
                                             "materialBind")  # fmt: skip
    UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(eyes)
    stage.GetRootLayer().Save()
    out = transfer(scene, "artist", "--source", "source-y.usda", "--target", "artist.usda",
                   "--format", "usd")  # fmt: skip
    alone = Usd.Stage.Open(str(out / "animation.usd"))
    written = UsdGeom.PrimvarsAPI(alone.GetPrimAtPath("/World/Lion"))
    assert np.array_equal(written.GetPrimvar("st").ComputeFlattened(), st.ComputeFlattened())
    assert written.GetPrimvar("uv2").GetInterpolation() == "vertex"
    assert np.array_equal(np.asarray(written.GetPrimvar("uv2").Get()), np.asarray(uv2.Get()))
    bound = UsdShade.MaterialBindingAPI(alone.GetPrimAtPath("/World/Lion"))
    assert bound.ComputeBoundMaterial()[0].GetPath() == "/World/Looks/Clay"
    eyes_bound = UsdShade.MaterialBindingAPI(alone.GetPrimAtPath("/World/Lion/eyes"))
    assert eyes_bound.ComputeBoundMaterial()[0].GetPath() == "/World/Looks/Eyes"
    # the README's recipe: a shot layer whose sublayers are the result over the artist's
    shot = scene["results"] / "shot.usda"
    shot.write_text(f"#usda 1.0\n(\n    subLayers = [@{out / 'animation.usd'}@, @{path}@]\n)\n")
    composed = Usd.Stage.Open(str(shot))
    prim = composed.GetPrimAtPath("/World/Lion")
    points = UsdGeom.Mesh(prim).GetPointsAttr()
    for n in plain:
        found = np.asarray(points.Get(n), np.float64)
        assert np.abs(found - plain[n]).max() <= TOLERANCE * scene["size"], n
    material = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()[0]
    assert material.GetPath() == "/World/Looks/Clay"
    assert composed.GetPrimAtPath("/World/Looks/Eyes").IsA(UsdShade.Material)


# --------------------------------------------------------------------------- refusals


def test_refusals_name_the_exporter_setting(tmp_path):
    """A still stage, and a skinned one that pxr cannot bake (no SkelRoot), are refused with
    the USD export setting that fixes them (the rig's refusal is usd_skel's)."""
    faces = np.array([[0, 1, 2]])
    mesh_stage(tmp_path / "still.usda", "/M", np.eye(3), faces)
    with pytest.raises(io.UsdTimeError, match="USD export: turn Animation on"):
        io.read_usd_frames(tmp_path / "still.usda")
    stage = mesh_stage(tmp_path / "skinned.usda", "/Rig/M", np.eye(3), faces)
    UsdSkel.Skeleton.Define(stage, "/Rig/Skel")
    binding = UsdSkel.BindingAPI.Apply(stage.GetPrimAtPath("/Rig/M"))
    binding.CreateSkeletonRel().SetTargets(["/Rig/Skel"])
    stage.GetRootLayer().Save()
    with pytest.raises(io.UsdError, match="under no SkelRoot.*USD export: keep Armatures on"):
        io.read_usd_frames(tmp_path / "skinned.usda")
