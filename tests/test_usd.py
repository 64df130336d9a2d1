"""USD stages in and out (``ebdt.nodes.io.usd``), and ``ebdt transfer`` with USD files.

Truths are read and built with ``pxr`` directly, never through the module under test:
the stage's prims, attributes, primvars and time samples as USD resolves them. USD points
are ``point3f[]`` (float32, as the schema has them), so a written frame is compared with
the frame rounded to float32 (``V.astype(np.float32)``): exactly, since that rounding is
what the writer is specified to do; results of two solver runs are compared to 1e-12 of
the mesh size (solver precision), and USD output against OBJ output to float32 precision
(a relative 2**-23 of the coordinates).
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from ebdt_tools import require_module

require_module("pxr", "usd")

from pxr import Sdf, Usd, UsdGeom, Vt  # noqa: E402
from test_cli_transfer import cli  # noqa: E402

from ebdt.nodes import io, synthetic  # noqa: E402
from ebdt.nodes.types import Mesh, MeshError, Surface  # noqa: E402
from ebdt.runner.types import Frames  # noqa: E402

F32 = 2.0**-23
"""Relative spacing of float32 numbers: two float32 roundings of one value differ by less."""


# --------------------------------------------------------------------------- meshes


def quad_grid(n: int = 4, missing_uvs: int = 0) -> Mesh:
    """An n x n grid of quads in the xy plane with UVs that have a seam (each quad's own
    UV corners along the middle column), the first ``missing_uvs`` corners without UV."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    V = np.stack([i.ravel() * 0.1, j.ravel() * 0.1 + 0.03, np.zeros(i.size)], axis=1)
    quads = [
        [a * (n + 1) + b, (a + 1) * (n + 1) + b, (a + 1) * (n + 1) + b + 1, a * (n + 1) + b + 1]
        for a in range(n)
        for b in range(n)
    ]
    corners = np.array(quads).ravel()
    uvs = np.concatenate([V[:, :2] / (0.1 * n), V[:, :2] / (0.1 * n) + [0.0, 0.5]])
    uv_corners = corners.copy()
    seam = np.repeat(np.arange(n * n) % n >= n // 2, 4)  # right half: the second UV copy
    uv_corners[seam] += len(V)
    uv_corners[:missing_uvs] = -1
    surface = Surface(np.full(n * n, 4), corners, uvs=uvs, uv_corners=uv_corners)
    return Mesh.from_surface(V, surface, "/somewhere/lion rest.obj")


def animation(mesh: Mesh, numbers: list[int]) -> dict[int, np.ndarray]:
    """Frames of ``mesh`` (float64, not float32 numbers): a bend growing with the frame."""
    V = mesh.vertices
    frames = {}
    for number in numbers:
        angle = 0.05 * number + 1 / 3
        z = np.sin(angle) * V[:, 0] ** 2 + 0.001 * number
        frames[number] = V + np.stack([0.0 * z, np.cos(angle) * z, z], axis=1)
    return frames


STAGES: list[Usd.Stage] = []
"""Stages opened by the tests, kept alive (a prim does not keep its stage)."""


def stage_mesh(path: Path, prim: str) -> UsdGeom.Mesh:
    """The mesh prim ``prim`` of the stage at ``path``, opened by pxr directly."""
    stage = Usd.Stage.Open(str(path))
    STAGES.append(stage)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(prim))
    assert mesh, f"no mesh {prim} in {path}"
    return mesh


def new_stage(path: Path) -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(path))
    return stage


def define_mesh(
    stage: Usd.Stage, prim: str, V: np.ndarray, counts: list[int], corners: list[int]
) -> UsdGeom.Mesh:
    mesh = UsdGeom.Mesh.Define(stage, prim)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(V, np.float32)))
    mesh.CreateFaceVertexCountsAttr(counts)
    mesh.CreateFaceVertexIndicesAttr(corners)
    return mesh


SQUARE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], dtype=float)


# --------------------------------------------------------------------------- writing


def test_write_usd_layout(tmp_path):
    mesh = quad_grid()
    numbers = [3, 4, 5, 7]
    frames = animation(mesh, numbers)
    path = io.write_usd(tmp_path / "anim.usd", Frames(frames), mesh, fps=30.0)
    assert path.read_bytes()[:8] == b"PXR-USDC"  # .usd is written binary (crate)
    stage = Usd.Stage.Open(str(path))
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert [str(p.GetPath()) for p in meshes] == ["/Root/lion_rest"]
    assert str(stage.GetDefaultPrim().GetPath()) == "/Root"
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 30.0 and stage.GetFramesPerSecond() == 30.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (3.0, 7.0)
    usd = UsdGeom.Mesh(meshes[0])
    surface = mesh.surface
    assert surface is not None
    assert list(usd.GetFaceVertexCountsAttr().Get()) == [4] * 16
    assert list(usd.GetFaceVertexIndicesAttr().Get()) == surface.corners.tolist()
    assert usd.GetSubdivisionSchemeAttr().Get() == "none"
    assert not usd.GetFaceVertexIndicesAttr().GetTimeSamples()
    st = UsdGeom.PrimvarsAPI(usd.GetPrim()).GetPrimvar("st")
    assert st.GetTypeName() == Sdf.ValueTypeNames.TexCoord2fArray
    assert st.GetInterpolation() == UsdGeom.Tokens.faceVarying
    assert list(st.GetIndices()) == surface.uv_corners.tolist()
    flat = np.asarray(st.ComputeFlattened())  # the UV of each corner, as USD resolves it
    assert np.array_equal(flat, surface.uvs[surface.uv_corners].astype(np.float32))
    points, extent = usd.GetPointsAttr(), usd.GetExtentAttr()
    assert points.GetTypeName() == Sdf.ValueTypeNames.Point3fArray  # the schema's float32
    assert list(points.GetTimeSamples()) == numbers
    assert list(extent.GetTimeSamples()) == numbers
    rest = np.asarray(points.Get(Usd.TimeCode.Default()))
    assert np.array_equal(rest, mesh.vertices.astype(np.float32))
    for number in numbers:
        sample = np.asarray(points.Get(number))
        assert sample.dtype == np.float32
        assert np.array_equal(sample, frames[number].astype(np.float32)), number
        box = np.asarray(extent.Get(number))
        assert np.array_equal(box, [sample.min(axis=0), sample.max(axis=0)]), number
        assert not np.array_equal(sample, rest)


def test_materials_and_groups_become_face_subsets(tmp_path):
    grid = quad_grid()
    P = len(grid.surface.counts)
    materials = np.arange(P) % 3 - 1  # -1: no material, then two materials in turn
    groups = (np.arange(P) >= P // 2).astype(np.int64)
    surface = Surface(
        grid.surface.counts,
        grid.surface.corners,
        uvs=grid.surface.uvs,
        uv_corners=grid.surface.uv_corners,
        materials=("Skin", "Eye.001"),
        polygon_materials=materials,
        groups=("body", "head"),
        polygon_groups=groups,
    )
    mesh = Mesh.from_surface(grid.vertices, surface, grid.name)
    path = io.write_usd(tmp_path / "anim.usd", animation(mesh, [1, 2]), mesh)
    usd_mesh = stage_mesh(path, "/Root/lion_rest")
    for family, names, values in (
        ("materialBind", ["Skin", "Eye_001"], materials),
        ("ebdtGroup", ["body", "head"], groups),
    ):
        subsets = UsdGeom.Subset.GetGeomSubsets(usd_mesh, UsdGeom.Tokens.face, family)
        assert sorted(s.GetPrim().GetName() for s in subsets) == sorted(names)
        for subset in subsets:
            index = names.index(subset.GetPrim().GetName())
            faces = np.array(subset.GetIndicesAttr().Get())
            assert np.array_equal(faces, np.flatnonzero(values == index))
        assert UsdGeom.Subset.GetFamilyType(usd_mesh, family) == UsdGeom.Tokens.nonOverlapping


def test_usda_text_and_usdc_by_suffix(tmp_path):
    mesh = quad_grid(2)
    frames = animation(mesh, [0, 1])
    text = io.write_usd(tmp_path / "a.usda", frames, mesh)
    assert text.read_text().startswith("#usda 1.0")
    crate = io.write_usd(tmp_path / "a.usdc", frames, mesh)
    assert crate.read_bytes()[:8] == b"PXR-USDC"
    for path in (text, crate):
        points = stage_mesh(path, "/Root/lion_rest").GetPointsAttr()
        assert np.array_equal(np.asarray(points.Get(1)), frames[1].astype(np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.usda", "a.usdc"]  # no temporary


def test_triangle_mesh_without_surface_and_write_mesh(tmp_path):
    creature = synthetic.creature(frames=2, resolution=1)
    target = Mesh(creature.target.vertices, creature.target.faces, "/data/target.obj")
    assert target.surface is None
    path = io.write_mesh(tmp_path / "target.usda", target)  # the mesh alone, no samples
    usd = stage_mesh(path, "/Root/target")
    assert list(usd.GetFaceVertexCountsAttr().Get()) == [3] * len(target.faces)
    assert np.array_equal(np.asarray(usd.GetFaceVertexIndicesAttr().Get()), target.faces.ravel())
    assert not UsdGeom.PrimvarsAPI(usd.GetPrim()).HasPrimvar("st")
    assert not usd.GetPointsAttr().GetTimeSamples()
    back = io.read_mesh(path)
    assert np.array_equal(back.faces, target.faces)
    assert np.array_equal(back.vertices, target.vertices.astype(np.float32))


def test_corners_without_uvs(tmp_path):
    mesh = quad_grid(missing_uvs=6)
    path = io.write_usd(tmp_path / "a.usd", animation(mesh, [0]), mesh)
    st = UsdGeom.PrimvarsAPI(stage_mesh(path, "/Root/lion_rest").GetPrim()).GetPrimvar("st")
    extra = st.GetUnauthoredValuesIndex()
    assert extra == len(mesh.surface.uvs)  # one (0, 0) value stands for "no UV"
    assert list(st.GetIndices())[:6] == [extra] * 6
    back = io.read_usd_mesh(path).surface
    assert back is not None
    assert np.array_equal(back.uv_corners, mesh.surface.uv_corners)
    assert np.array_equal(back.uvs[: len(mesh.surface.uvs)], mesh.surface.uvs.astype(np.float32))


def test_write_is_atomic_and_streams_errors(tmp_path):
    mesh = quad_grid(2)
    good = io.write_usd(tmp_path / "anim.usd", animation(mesh, [0, 1]), mesh)
    before = good.read_bytes()
    frames = animation(mesh, [0, 1, 2])
    frames[2] = frames[2].copy()
    frames[2][3, 1] = np.nan
    with pytest.raises(MeshError, match="frame 2: vertex 3 is not finite"):
        io.write_usd(good, frames, mesh)
    assert good.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["anim.usd"]  # no temporary left


def test_write_memory_stays_bounded(tmp_path):
    """200 frames of 60k points (144 MB of float32 samples), made lazily one at a time:
    the writer's peak memory grows by far less than the animation (a binary stage is saved
    every FLUSH_BYTES, and a saved crate file keeps its samples on disk)."""
    script = textwrap.dedent(
        """
        import resource, sys
        import numpy as np
        from ebdt.nodes import io
        from ebdt.nodes.types import Mesh
        from ebdt.runner.types import Frames
        import pxr.Usd
        n, count = 60_000, 200
        V = np.random.default_rng(0).random((n, 3))
        F = np.stack([np.arange(n - 2), np.arange(1, n - 1), np.arange(2, n)], axis=1)
        frames = Frames(loaders={k: (lambda k=k: V + 0.01 * k) for k in range(count)})
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        path = io.write_usd(sys.argv[1], frames, Mesh(V, F, "big.obj"))
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print((after - before) * 1024, n * 12 * count)
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path / "big.usd")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    growth, samples = map(int, out.split())
    assert os.path.getsize(tmp_path / "big.usd") > samples
    assert growth < samples / 3, (growth / 2**20, samples / 2**20)
    frames = io.read_usd_frames(tmp_path / "big.usd")
    assert frames.numbers == list(range(200))
    assert np.isclose(frames[199][0] - frames[0][0], 1.99, atol=1e-5).all()


# --------------------------------------------------------------------------- reading


def test_round_trip(tmp_path):
    mesh = quad_grid()
    frames = animation(mesh, [-2, 0, 10])
    path = io.write_usd(tmp_path / "anim.usda", frames, mesh)
    back = io.read_usd_frames(path, lazy=True)
    assert back.numbers == [-2, 0, 10]
    for number, V in frames.items():
        found = back[number]
        assert found.dtype == np.float64
        assert np.array_equal(found, V.astype(np.float32).astype(np.float64)), number
        assert np.abs(found - V).max() <= F32 * np.abs(V).max()
    again = pickle.loads(pickle.dumps(back))  # lazy frames cross processes
    assert np.array_equal(again[10], back[10])
    eager = io.read_usd_frames(path, lazy=False)
    assert np.array_equal(eager[0], back[0])
    reference = io.read_usd_mesh(path)
    assert reference.name == f"{path}:/Root/lion_rest"
    assert np.array_equal(reference.vertices, mesh.vertices.astype(np.float32))
    assert np.array_equal(reference.faces, mesh.faces)
    surface, written = reference.surface, mesh.surface
    assert surface is not None and written is not None
    assert np.array_equal(surface.counts, written.counts)
    assert np.array_equal(surface.corners, written.corners)
    assert np.array_equal(surface.uv_corners, written.uv_corners)
    assert np.array_equal(surface.uvs, written.uvs.astype(np.float32))
    # A mesh read from a stage is written back at its own prim path.
    out = io.write_usd(tmp_path / "out.usd", frames, reference)
    assert io.usd_meshes(out) == ["/Root/lion_rest"]
    # The frames' polygons are checked against a reference's faces.
    io.read_usd_frames(path, faces=mesh.faces)
    with pytest.raises(MeshError, match="face 0"):
        io.read_usd_frames(path, faces=mesh.faces[:, ::-1])


def test_reads_primvar_forms_and_left_handed(tmp_path):
    """st as vertex (not indexed), faceVarying (not indexed) and an indexed texCoord2f
    named otherwise; a leftHanded mesh's polygons reversed, first corner kept."""
    counts, corners = [4, 3], [0, 1, 2, 3, 1, 4, 2]
    per_point = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [2, 0]], dtype=float) / 2
    per_corner = per_point[corners]  # what every form must give at each corner
    path = tmp_path / "forms.usda"
    stage = new_stage(path)
    for name, form in (("/Vertex", "vertex"), ("/FaceVarying", "faceVarying"), ("/Other", "")):
        usd = define_mesh(stage, name, SQUARE, counts, corners)
        api = UsdGeom.PrimvarsAPI(usd.GetPrim())
        if form == "vertex":
            api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, form).Set(
                Vt.Vec2fArray.FromNumpy(per_point.astype(np.float32))
            )
        elif form == "faceVarying":
            api.CreatePrimvar("st", Sdf.ValueTypeNames.Float2Array, form).Set(
                Vt.Vec2fArray.FromNumpy(per_corner.astype(np.float32))
            )
        else:
            primvar = api.CreatePrimvar(
                "UVMap", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying
            )
            primvar.Set(Vt.Vec2fArray.FromNumpy(per_point.astype(np.float32)))
            primvar.SetIndices(Vt.IntArray(corners))
    left = define_mesh(stage, "/Left", SQUARE, counts, corners)
    left.CreateOrientationAttr(UsdGeom.Tokens.leftHanded)
    stage.Save()
    for name in ("/Vertex", "/FaceVarying", "/Other"):
        surface = io.read_usd_mesh(path, name).surface
        assert surface is not None and surface.has_uvs, name
        assert np.array_equal(surface.uvs[surface.uv_corners], per_corner), name
    left_mesh = io.read_usd_mesh(path, "/Left")
    assert left_mesh.surface is not None
    assert left_mesh.surface.corners.tolist() == [0, 3, 2, 1, 1, 2, 4]
    assert not left_mesh.surface.has_uvs


def test_time_sampled_constant_topology_is_accepted(tmp_path):
    """Houdini writes faceVertexCounts/Indices time-sampled even when they do not change."""
    path = tmp_path / "houdini.usda"
    stage = new_stage(path)
    usd = UsdGeom.Mesh.Define(stage, "/Cat")
    for time in (1.0, 2.0):
        usd.GetFaceVertexCountsAttr().Set([4, 3], time)
        usd.GetFaceVertexIndicesAttr().Set([0, 1, 2, 3, 1, 4, 2], time)
        usd.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy((SQUARE * time).astype(np.float32)), time)
    stage.Save()
    frames = io.read_usd_frames(path)
    assert frames.numbers == [1, 2]
    assert np.array_equal(frames[2], SQUARE * 2)
    mesh = io.read_usd_mesh(path)  # no default points: the earliest sample
    assert np.array_equal(mesh.vertices, SQUARE)
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    with pytest.raises(io.UsdTimeError, match="no default"):
        io.read_usd_mesh(path, rest_only=True)


# --------------------------------------------------------------------------- errors


def test_no_mesh(tmp_path):
    path = tmp_path / "empty.usda"
    stage = new_stage(path)
    UsdGeom.Xform.Define(stage, "/World")
    stage.Save()
    with pytest.raises(io.UsdPrimError, match=r"empty\.usda: no mesh .*/World \(Xform\)"):
        io.read_usd_mesh(path)
    broken = tmp_path / "broken.usda"
    broken.write_text("#usda 1.0\ndef Mesh {{{\n")
    with pytest.raises(io.UsdError, match=r"cannot read USD file .*broken\.usda"):
        io.read_usd_mesh(broken)
    with pytest.raises(FileNotFoundError, match="missing.usd"):
        io.read_usd_frames(tmp_path / "missing.usd")


@pytest.fixture
def two_meshes(tmp_path) -> Path:
    path = tmp_path / "two.usda"
    stage = new_stage(path)
    UsdGeom.Xform.Define(stage, "/World")
    for name in ("/World/Cat", "/World/Lion"):
        define_mesh(stage, name, SQUARE, [4, 3], [0, 1, 2, 3, 1, 4, 2])
    stage.Save()
    return path


def test_several_meshes_and_prim_errors(two_meshes):
    path = two_meshes
    message = r"two\.usda holds 2 meshes: /World/Cat, /World/Lion; pick one with prim=PATH"
    with pytest.raises(io.UsdPrimError, match=message):
        io.read_usd_mesh(path)
    assert io.read_usd_mesh(path, "/World/Lion").name == f"{path}:/World/Lion"
    with pytest.raises(io.UsdPrimError, match=r"two\.usda: no prim /World/Dog .*/World/Cat"):
        io.read_usd_mesh(path, "/World/Dog")
    with pytest.raises(io.UsdPrimError, match=r"two\.usda: /World is a Xform, not a Mesh"):
        io.read_usd_mesh(path, "/World")
    with pytest.raises(io.UsdPrimError, match="not an absolute prim path"):
        io.read_usd_mesh(path, "World/Cat")
    obj = io.write_obj(path.with_name("frame_001.obj"), SQUARE, [[0, 1, 2]])
    with pytest.raises(ValueError, match="only a USD stage has prims"):
        io.read_frames(obj, prim="/World/Cat")
    with pytest.raises(MeshError, match="only a USD stage has prims"):
        io.read_mesh(obj, prim="/World/Cat")


def test_no_time_samples(two_meshes):
    with pytest.raises(io.UsdTimeError, match=r"two\.usda:/World/Cat: .*no time samples"):
        io.read_usd_frames(two_meshes, "/World/Cat")


def test_topology_that_changes(tmp_path):
    path = tmp_path / "changes.usda"
    stage = new_stage(path)
    usd = define_mesh(stage, "/Cat", SQUARE, [4, 3], [0, 1, 2, 3, 1, 4, 2])
    usd.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(SQUARE.astype(np.float32)), 1.0)
    usd.GetFaceVertexIndicesAttr().Set([0, 1, 2, 3, 1, 4, 2], 1.0)
    usd.GetFaceVertexIndicesAttr().Set([0, 1, 2, 3, 2, 4, 1], 5.0)
    stage.Save()
    with pytest.raises(io.UsdTopologyError, match=r"changes.usda:/Cat: .*changes at time code 5"):
        io.read_usd_frames(path)


def test_point_count_that_changes(tmp_path):
    path = tmp_path / "grows.usda"
    stage = new_stage(path)
    usd = define_mesh(stage, "/Cat", SQUARE, [4, 3], [0, 1, 2, 3, 1, 4, 2])
    usd.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(SQUARE.astype(np.float32)), 1.0)
    grown = np.concatenate([SQUARE, [[3.0, 0, 0]]]).astype(np.float32)
    usd.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(grown), 2.0)
    stage.Save()
    frames = io.read_usd_frames(path)  # lazy: found when the frame is read
    assert np.array_equal(frames[1], SQUARE)
    with pytest.raises(io.UsdTopologyError, match=r"grows.usda:/Cat: time code 2 has 6 points"):
        frames[2]
    with pytest.raises(io.UsdTopologyError, match="time code 2"):
        io.read_usd_frames(path, lazy=False)


def test_non_integer_time_code(tmp_path):
    path = tmp_path / "subframes.usda"
    stage = new_stage(path)
    usd = define_mesh(stage, "/Cat", SQUARE, [4, 3], [0, 1, 2, 3, 1, 4, 2])
    for time in (1.0, 1.5):
        usd.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(SQUARE.astype(np.float32)), time)
    stage.Save()
    with pytest.raises(io.UsdTimeError, match=r"subframes.usda:/Cat: time code 1.5 is not an"):
        io.read_usd_frames(path)


def test_a_time_code_next_to_a_frame_is_read_as_written(tmp_path):
    """A sample at 2 + 5e-7 (within TIME_TOLERANCE) is frame 2, read at its own time:
    its points exactly, not a blend with the sample before it."""
    path = tmp_path / "nearly.usda"
    stage = new_stage(path)
    usd = define_mesh(stage, "/Cat", SQUARE, [4, 3], [0, 1, 2, 3, 1, 4, 2])
    usd.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(SQUARE.astype(np.float32)), 1.0)
    moved = (SQUARE + 100.0).astype(np.float32)
    usd.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(moved), 2.0 + 5e-7)
    stage.Save()
    frames = io.read_usd_frames(path)
    assert list(frames) == [1, 2]
    assert np.array_equal(frames[2], moved.astype(np.float64))


def test_pxr_is_imported_only_for_usd_files():
    script = (
        "import sys\n"
        "from ebdt.runner import cli\n"
        "import ebdt.nodes.io, ebdt.app.cli\n"
        "try:\n    cli.main(['transfer', '--help'])\nexcept SystemExit:\n    pass\n"
        "assert 'pxr' not in sys.modules, 'pxr imported'\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "--source-prim" in result.stdout and "usd" in result.stdout


# --------------------------------------------------------------------------- ebdt transfer


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The creature with float32 coordinates (so OBJ and USD hold the same numbers): OBJ
    source reference, frames 10..15 and target; the same source as a USD stage with a
    second mesh beside it; the target in a stage with a second mesh; a stage whose
    points have only time samples."""
    folder = tmp_path_factory.mktemp("usd-creature")
    creature = synthetic.creature(frames=6, resolution=1)

    def f32(V):
        return np.asarray(V, np.float32).astype(np.float64)

    faces = creature.source_ref.faces
    reference = Mesh(f32(creature.source_ref.vertices), faces, "cat.obj")
    target = Mesh(f32(creature.target.vertices), creature.target.faces, "lion.obj")
    frames = {10 + n: f32(creature.source[n]) for n in creature.source}
    io.write_mesh(folder / "source_ref.obj", reference)
    for number, V in frames.items():
        io.write_obj(folder / "source" / f"frame_{number:03d}.obj", V, faces)
    io.write_mesh(folder / "target.obj", target)
    io.write_usd(folder / "source.usd", frames, reference, fps=24)
    stage = Usd.Stage.Open(str(folder / "source.usd"))
    define_mesh(stage, "/Root/Prop", SQUARE, [4, 3], [0, 1, 2, 3, 1, 4, 2])
    stage.GetRootLayer().Save()
    io.write_usd(folder / "target.usda", None, Mesh(target.vertices, target.faces, "t.usd:/W/L"))
    stage = Usd.Stage.Open(str(folder / "target.usda"))
    define_mesh(stage, "/W/Other", SQUARE, [4, 3], [0, 1, 2, 3, 1, 4, 2])
    stage.GetRootLayer().Save()
    samples_only = Usd.Stage.CreateNew(str(folder / "samples-only.usda"))
    usd = define_mesh(samples_only, "/Cat", reference.vertices, [3] * len(faces), faces.ravel())
    usd.GetPointsAttr().Block()  # no default points
    for number, V in frames.items():
        usd.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(V.astype(np.float32)), float(number))
    samples_only.Save()
    results = tmp_path_factory.mktemp("usd-results")  # outputs never go beside the inputs
    return {"folder": folder, "results": results, "frames": frames, "target": target}


def run(files, name: str, *args: str) -> Path:
    out = files["results"] / name
    status, stdout, err = cli(
        "transfer", "--method", "dt", *args, "--out", out, "--cache", out.with_suffix(".cache"),
        "--backend", "sequential", "-q", cwd=files["folder"],
    )  # fmt: skip
    assert status == 0, (stdout, err)
    return out


def obj_frames(folder: Path, numbers) -> dict[int, np.ndarray]:
    return {n: io.read_obj_vertices(folder / f"frame_{n:03d}.obj") for n in numbers}


def test_usd_source_gives_the_obj_result(files):
    """The bar: the same frames as OBJ files or as a USD stage (its rest points the source
    reference, --source-ref left out; --source-prim picks the mesh) transfer alike."""
    numbers = sorted(files["frames"])
    obj = run(files, "obj", "--source-ref", "source_ref.obj", "--source", "source/frame_*.obj",
              "--target", "target.obj")  # fmt: skip
    usd = run(files, "usd-source", "--source", "source.usd", "--source-prim", "/Root/cat",
              "--target", "target.obj")  # fmt: skip
    expected, found = obj_frames(obj, numbers), obj_frames(usd, numbers)
    size = np.linalg.norm(np.ptp(files["target"].vertices, axis=0))
    for number in numbers:
        assert np.abs(found[number] - expected[number]).max() <= 1e-12 * size, number
        assert not np.allclose(found[number], files["target"].vertices)


def test_format_usd_with_a_usd_target(files):
    """--format usd: one stage, one time sample per frame, equal to the OBJ output to
    float32; the target's own prim (picked by --target-prim) is where the result goes."""
    numbers = sorted(files["frames"])
    obj = run(files, "obj-2", "--source-ref", "source_ref.obj", "--source", "source/frame_*.obj",
              "--target", "target.obj")  # fmt: skip
    out = run(files, "format-usd", "--source-ref", "source_ref.obj", "--source",
              "source/frame_*.obj", "--target", "target.usda", "--target-prim", "/W/L",
              "--format", "usd", "--fps", "30")  # fmt: skip
    assert sorted(p.name for p in out.iterdir()) == [".ebdt-outputs.json", "animation.usd"]
    usd = stage_mesh(out / "animation.usd", "/W/L")
    assert usd.GetPrim().GetStage().GetTimeCodesPerSecond() == 30.0
    points = usd.GetPointsAttr()
    assert list(points.GetTimeSamples()) == numbers
    expected = obj_frames(obj, numbers)
    for number in numbers:
        sample = np.asarray(points.Get(number)).astype(np.float64)
        scale = np.abs(expected[number]).max()
        assert np.abs(sample - expected[number]).max() <= F32 * scale, number
    rest = np.asarray(points.Get(Usd.TimeCode.Default()))
    assert np.array_equal(rest, files["target"].vertices.astype(np.float32))


def refused(files, *args: str) -> str:
    status, out, err = cli("transfer", *args, "--out", files["results"] / "refused",
                           cwd=files["folder"])  # fmt: skip
    assert status == 2, (out, err)
    assert len(err.strip().splitlines()) == 1, err
    assert not (files["results"] / "refused").exists()
    return err


def test_transfer_refusals(files):
    err = refused(files, "--source", "source/frame_*.obj", "--target", "target.obj")
    assert "--source-ref S0 is required" in err
    err = refused(files, "--source", "source.usd", "--target", "target.obj")
    assert "/Root/Prop" in err and "/Root/cat" in err and "--source-prim PATH" in err
    err = refused(files, "--source", "samples-only.usda", "--target", "target.obj")
    assert "no default (rest) value" in err and "--source-ref" in err
    err = refused(
        files, "--source", "source.usd", "--source-prim", "/Root/cat", "--target", "target.usda"
    )
    assert "/W/L" in err and "/W/Other" in err and "--target-prim PATH" in err
    err = refused(
        files, "--source-ref", "source_ref.obj", "--source", "source/frame_*.obj",
        "--target", "target.obj", "--target-prim", "/W/L",
    )  # fmt: skip
    assert "--target-prim" in err
    err = refused(files, "--source", "source.usd", "--source-prim", "/Nope", "--target", "t.obj")
    assert "no prim /Nope" in err
