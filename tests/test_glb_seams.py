"""A GLB of a mesh with UV seams and unused vertices reads back as that mesh.

``write_glb`` splits the vertices at UV seams (glTF has one UV per vertex) and keeps the
split map in the primitive's ``extras``; ``read_glb_*`` gather the mesh's own vertices
back. The truths: the arrays the file was written from, the written file decoded by hand
(pygltflib for the JSON, ``np.frombuffer`` for the bytes), distinct (vertex, UV) pairs
counted with a Python set, a GLB that trimesh wrote, and the Khronos glTF validator
(npm ``gltf-validator``, run with node; skipped where it is not installed).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest
import trimesh
from ebdt_tools import gltf_validator as gltf_validator_here
from ebdt_tools import missing_tool

from ebdt.nodes import io
from ebdt.nodes.types import Mesh, MeshError, Surface
from ebdt.runner.types import Frames

V_COUNT = 17  # 15 grid vertices + 2 that no polygon uses
UNUSED = [3, 16]
NUMBERS = [4, 5, 9]  # frame numbers, not contiguous
EPS = np.finfo(np.float32).eps


def seam_mesh() -> Mesh:
    """A 4 x 2 grid of quads whose right half has UVs of its own (a seam down the middle
    column: 3 vertices with two UVs each), one corner without UV, its 15 vertices shuffled
    among 17, so that vertices 3 and 16 are used by no polygon."""
    x, y = np.meshgrid(np.arange(5.0), np.arange(3.0))
    grid = np.column_stack([x.ravel(), y.ravel(), np.zeros(15)])
    k = np.arange(2)[:, None] * 5 + np.arange(4)[None, :]
    quads = np.stack([k, k + 1, k + 6, k + 5], axis=-1).reshape(-1, 4)
    uvs = np.vstack([grid[:, :2] / [4, 2], grid[:, :2] / [4, 2] + [0.5, 0]])
    right = (quads % 5).min(axis=1) >= 2
    uv_corners = np.where(right[:, None], quads + 15, quads).ravel()
    uv_corners[5] = -1  # a corner without UV: 0 0
    rng = np.random.default_rng(7)
    label = rng.permutation(np.setdiff1d(np.arange(V_COUNT), UNUSED))  # grid vertex -> vertex
    V = np.empty((V_COUNT, 3))
    V[label] = grid
    V[UNUSED] = [[9.0, 9.0, 9.0], [-9.0, 0.5, 1.0]]
    surface = Surface(np.full(len(quads), 4), label[quads.ravel()], uvs, uv_corners)
    return Mesh.from_surface(V, surface, "seams")


def seam_frames(mesh: Mesh) -> dict[int, np.ndarray]:
    rng = np.random.default_rng(3)
    return {n: mesh.vertices + rng.normal(scale=0.3, size=mesh.vertices.shape) for n in NUMBERS}


@pytest.fixture
def written(tmp_path) -> tuple[Path, Mesh, dict[int, np.ndarray]]:
    mesh = seam_mesh()
    frames = seam_frames(mesh)
    [path] = io.write_frames(Frames(frames), mesh.faces, tmp_path, "glb", mesh=mesh)
    return path, mesh, frames


def decode(gltf: pygltflib.GLTF2, index: int) -> np.ndarray:
    """Accessor ``index`` of a GLB decoded by hand (tightly packed views, as ebdt writes)."""
    accessor = gltf.accessors[index]
    view = gltf.bufferViews[accessor.bufferView]
    dtype = {pygltflib.FLOAT: "<f4", pygltflib.UNSIGNED_INT: "<u4"}[accessor.componentType]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[accessor.type]
    assert view.byteStride is None and not accessor.byteOffset
    data = gltf.binary_blob()[view.byteOffset : view.byteOffset + view.byteLength]
    values = np.frombuffer(data, dtype)
    return values if width == 1 else values.reshape(accessor.count, width)


def close(read: np.ndarray, truth: np.ndarray) -> None:
    """Equal up to float32 rounding (positions and displacements are stored as float32)."""
    assert read.shape == truth.shape
    np.testing.assert_allclose(read, truth, rtol=0, atol=4 * EPS * np.abs(truth).max())


# ------------------------------------------------------------------ read back


def test_seams_and_unused_vertices_read_back_as_the_mesh(written):
    path, mesh, frames = written
    back = io.read_frames(path)  # the generic reader takes .glb
    assert list(back) == NUMBERS
    for n in NUMBERS:
        close(back[n], frames[n])  # 17 vertices in their order, the unused ones included
    base, targets = io.read_glb_animation(path)
    close(base, frames[NUMBERS[0]])  # the base: the first frame
    for target, n in zip(targets, NUMBERS, strict=True):
        close(target, frames[n])
    assert np.array_equal(io.read_glb_faces(path), mesh.faces)
    assert np.array_equal(io.read_glb_faces(path), mesh.surface.triangles())


def test_given_base_reads_back(tmp_path):
    mesh = seam_mesh()
    frames = seam_frames(mesh)
    reference = mesh.vertices * 0.5
    [path] = io.write_frames(Frames(frames), mesh.faces, tmp_path, "glb", mesh=mesh, base=reference)
    base, targets = io.read_glb_animation(path)
    close(base, reference)
    close(targets[2], frames[NUMBERS[2]])


# ------------------------------------------------------------------ the file itself


def test_split_map_is_an_accessor_named_in_the_primitive_extras(written):
    path, mesh, frames = written
    gltf = pygltflib.GLTF2.load_binary(str(path))
    [primitive] = gltf.meshes[0].primitives
    assert set(primitive.extras) == {"ebdt_source_vertex", "ebdt_vertex_count"}
    index = primitive.extras["ebdt_source_vertex"]
    assert primitive.extras["ebdt_vertex_count"] == V_COUNT
    accessor = gltf.accessors[index]
    assert (accessor.componentType, accessor.type) == (pygltflib.UNSIGNED_INT, "SCALAR")
    view = gltf.bufferViews[accessor.bufferView]
    assert view.target is None and view.byteOffset % 4 == 0  # not a vertex attribute
    others = [primitive.attributes.POSITION, primitive.attributes.TEXCOORD_0, primitive.indices]
    others += [t["POSITION"] for t in primitive.targets]
    others += [s.input for s in gltf.animations[0].samplers]
    others += [s.output for s in gltf.animations[0].samplers]
    assert index not in others

    source = decode(gltf, index).astype(np.int64)
    position = decode(gltf, primitive.attributes.POSITION)
    indices = decode(gltf, primitive.indices).reshape(-1, 3)
    uv = decode(gltf, primitive.attributes.TEXCOORD_0)
    # one glTF vertex per distinct (vertex, UV) of the corners, one per unused vertex
    surface = mesh.surface
    corner_uv = np.zeros((len(surface.corners), 2))
    has = surface.uv_corners >= 0
    corner_uv[has] = surface.uvs[surface.uv_corners[has]]
    pairs = {(int(v), *map(float, t)) for v, t in zip(surface.corners, corner_uv, strict=True)}
    assert len(source) == accessor.count == len(position) == len(pairs) + len(UNUSED) == 20
    assert sorted(set(source.tolist())) == list(range(V_COUNT))
    copies = np.flatnonzero(np.isin(source, UNUSED))  # the unused vertices' glTF vertices
    assert len(copies) == len(UNUSED) and not np.isin(copies, indices).any()
    # every glTF vertex copies its source vertex: base and every morph target
    base = frames[NUMBERS[0]]
    assert np.array_equal(position, base.astype(np.float32)[source])
    for target, n in zip(primitive.targets, NUMBERS, strict=True):
        close((position + decode(gltf, target["POSITION"])).astype(np.float64), frames[n][source])
    assert np.array_equal(source[indices], mesh.faces)
    flipped = np.column_stack([corner_uv[:, 0], 1 - corner_uv[:, 1]]).astype(np.float32)
    assert np.array_equal(uv[indices], flipped[surface.triangle_corners()])


def test_split_vertices_keeps_every_vertex():
    mesh = seam_mesh()
    vertex, uv, triangles = io.split_vertices(mesh.surface, V_COUNT)
    assert np.all(np.diff(vertex) >= 0)
    assert np.array_equal(np.unique(vertex), np.arange(V_COUNT))
    assert np.array_equal(vertex[triangles], mesh.faces)
    assert np.array_equal(uv[np.searchsorted(vertex, UNUSED)], np.zeros((2, 2)))
    with pytest.raises(MeshError, match="outside 0 .. 14"):
        io.split_vertices(mesh.surface, 15)


# ------------------------------------------------------------------ GLBs without the map


def test_glb_of_another_tool_reads_as_written(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5], [1, 1, 0.5]], float)
    F = np.array([[0, 1, 2], [1, 4, 2]])  # vertex 3: no face
    path = tmp_path / "trimesh.glb"
    path.write_bytes(trimesh.Trimesh(V, F, process=False).export(file_type="glb"))
    assert "ebdt_source_vertex" not in pygltflib.GLTF2.load_binary(str(path)).to_json()
    base, targets = io.read_glb_animation(path)
    assert np.array_equal(base, V.astype(np.float32)) and targets == []
    assert np.array_equal(io.read_glb_faces(path), F)
    assert len(io.read_glb_frames(path)) == 0


def test_glb_without_the_extras_reads_its_gltf_vertices(written, tmp_path):
    """The same file with the extras removed: the split vertices, as before the map."""
    path, mesh, frames = written
    gltf = pygltflib.GLTF2.load_binary(str(path))
    primitive = gltf.meshes[0].primitives[0]
    primitive.extras = {}
    stripped = tmp_path / "stripped.glb"
    gltf.save_binary(str(stripped))
    position = decode(gltf, primitive.attributes.POSITION)  # float32, + in float32
    base, targets = io.read_glb_animation(stripped)
    assert np.array_equal(base, position) and len(base) == 20
    for target, t in zip(targets, primitive.targets, strict=True):
        assert np.array_equal(target, (position + decode(gltf, t["POSITION"])).astype(np.float64))
    assert np.array_equal(
        io.read_glb_faces(stripped), decode(gltf, primitive.indices).reshape(-1, 3)
    )


@pytest.mark.parametrize(
    ("extras", "message"),
    [
        ({"ebdt_vertex_count": 18}, "does not copy each of the 18 vertices"),
        ({"ebdt_vertex_count": 16}, "does not copy each of the 16 vertices"),
        ({"ebdt_vertex_count": None}, "is no vertex count"),
        ({"ebdt_source_vertex": 999}, "names no accessor"),
        ({"ebdt_source_vertex": 0}, "unsigned SCALAR expected"),  # POSITION: float VEC3
    ],
)
def test_a_split_map_that_does_not_fit_is_refused(written, tmp_path, extras, message):
    path, _, _ = written
    gltf = pygltflib.GLTF2.load_binary(str(path))
    gltf.meshes[0].primitives[0].extras.update(extras)
    broken = tmp_path / "broken.glb"
    gltf.save_binary(str(broken))
    for read in (io.read_glb_frames, io.read_glb_animation, io.read_glb_faces):
        with pytest.raises(MeshError, match=message):
            read(broken)


# ------------------------------------------------------------------ Khronos validator

VALIDATE_JS = """
const fs = require("fs");
const validator = require("gltf-validator");
const bytes = new Uint8Array(fs.readFileSync(process.argv[1]));
validator.validateBytes(bytes, {maxIssues: 0, writeTimestamp: false})
  .then((report) => process.stdout.write(JSON.stringify(report)))
  .catch((error) => { process.stderr.write(String(error)); process.exit(2); });
"""


@pytest.fixture(scope="module")
def gltf_validator():
    """Validate a GLB with the Khronos glTF validator: path -> its report (a dict).

    Needs node and the npm package ``gltf-validator`` (``npm install -g gltf-validator``,
    or a ``node_modules`` folder on $NODE_PATH); skips without them (``missing_tool``).
    """
    found = gltf_validator_here()
    if isinstance(found, str):
        missing_tool("gltf-validator", found)
    node, env = found

    def validate(path: Path) -> dict:
        run = subprocess.run(
            [node, "-e", VALIDATE_JS, str(path)],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert run.returncode == 0, run.stderr
        return json.loads(run.stdout)

    return validate


def test_khronos_validator_accepts_the_split_glb(written, gltf_validator):
    path, _, _ = written
    issues = gltf_validator(path)["issues"]
    assert (issues["numErrors"], issues["numWarnings"]) == (0, 0), issues["messages"]
    gltf = pygltflib.GLTF2.load_binary(str(path))
    index = gltf.meshes[0].primitives[0].extras["ebdt_source_vertex"]
    # infos only: the map (named in extras alone) and the UVs (no texture) may look unused
    expected = {
        f"/accessors/{index}",
        "/meshes/0/primitives/0/attributes/TEXCOORD_0",
    }
    assert {m["code"] for m in issues["messages"]} == {"UNUSED_OBJECT"}
    assert {m["pointer"] for m in issues["messages"]} == expected


def test_khronos_validator_accepts_the_glb_without_uvs(tmp_path, gltf_validator):
    mesh = seam_mesh()
    [path] = io.write_frames(Frames(seam_frames(mesh)), mesh.faces, tmp_path, "glb")
    issues = gltf_validator(path)["issues"]
    assert issues["numErrors"] == issues["numWarnings"] == issues["numInfos"] == 0, issues
