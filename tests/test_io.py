"""File formats: exact round trips, checked against independent readers (trimesh, numpy,
struct, pygltflib), frame numbering, errors that name file and frame, laziness, atomicity."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pygltflib
import pytest
import trimesh

from ebdt.nodes import io
from ebdt.nodes.io import sequences
from ebdt.nodes.types import Mesh, MeshError
from ebdt.runner import node as node_api
from ebdt.runner.types import Frames


def _animation(frames: int = 4, seed: int = 0) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """A small closed mesh (octahedron) moving over ``frames`` frames, awkward float values."""
    rng = np.random.default_rng(seed)
    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    F = np.array(
        [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
    )
    # Frame numbers not starting at 0 and values that need all 17 digits.
    animation = {
        n: V * (1 + 0.1 * n) + rng.normal(scale=1 / 3, size=V.shape) for n in range(7, 7 + frames)
    }
    return animation, F


# ------------------------------------------------------------------ round trips


def test_obj_round_trip_is_exact_and_keeps_frame_numbers(tmp_path):
    frames, F = _animation()
    written = io.write_frames(frames, F, tmp_path, "obj")
    assert [p.name for p in written] == [f"frame_{n:03d}.obj" for n in frames]
    back = io.read_frames(str(tmp_path / "frame_*.obj"))
    assert back.numbers == list(frames)
    for n, V in frames.items():
        assert np.array_equal(back[n], V)
        # trimesh is an independent OBJ parser: same vertices, same triangles.
        loaded = trimesh.load(written[0 if n == 7 else n - 7], process=False, maintain_order=True)
        assert np.array_equal(loaded.vertices, V)
        assert np.array_equal(loaded.faces, F)


def test_ply_round_trip_is_exact(tmp_path):
    frames, F = _animation()
    written = io.write_frames(frames, F, tmp_path, "ply")
    assert [p.name for p in written] == [f"frame_{n:03d}.ply" for n in frames]
    for path, (n, V) in zip(written, frames.items(), strict=True):
        loaded = trimesh.load(path, process=False, maintain_order=True)
        assert np.array_equal(loaded.vertices, V)
        assert np.array_equal(loaded.faces, F)
        assert np.array_equal(io.read_frames([path])[n], V)


def test_npz_round_trip_is_exact_float64(tmp_path):
    frames, F = _animation()
    [path] = io.write_frames(frames, F, tmp_path, "npz")
    assert path == tmp_path / "frames.npz"
    with np.load(path) as archive:  # numpy itself is the independent reader
        assert archive["vertices"].dtype == np.float64
        assert np.array_equal(archive["vertices"], np.stack(list(frames.values())))
        assert archive["frames"].tolist() == list(frames)
        assert np.array_equal(archive["faces"], F)
    for lazy in (True, False):
        back = io.read_frames(path, lazy=lazy)
        assert back.numbers == list(frames)
        assert all(np.array_equal(back[n], V) for n, V in frames.items())
    assert np.array_equal(io.read_npz_faces(path), F)


def test_npz_written_by_others_compressed_and_without_frame_numbers(tmp_path):
    frames, _ = _animation(3)
    stack = np.stack(list(frames.values()))
    np.savez_compressed(tmp_path / "c.npz", vertices=stack)
    back = io.read_frames(tmp_path / "c.npz")
    assert back.numbers == [0, 1, 2]
    assert np.array_equal(back[2], stack[2])


def test_npz_with_a_damaged_array_header_is_a_mesh_error(tmp_path):
    """numpy parses a .npy header as a Python literal: an unbalanced one raises
    tokenize's TokenError, which must come out as an error naming the file."""
    frames, _ = _animation(2)
    path = tmp_path / "frames.npz"
    np.savez(path, vertices=np.stack(list(frames.values())))
    data = bytearray(path.read_bytes())
    start = data.index(b"{'descr'")
    end = data.index(b"}", start)
    data[end] = ord("(")  # {'descr': ... ( : the literal never closes
    path.write_bytes(bytes(data))
    with pytest.raises(MeshError, match="frames.npz"):
        io.read_frames(path)


def test_pc2_matches_the_standard_layout_and_round_trips_float32(tmp_path):
    frames, F = _animation()
    [path] = io.write_frames(frames, F, tmp_path, "pc2")
    data = path.read_bytes()
    magic, version, points, start, rate, samples = struct.unpack("<12siiffi", data[:32])
    assert (magic, version, points, start, rate, samples) == (b"POINTCACHE2\0", 1, 6, 7.0, 1.0, 4)
    stored = np.frombuffer(data[32:], "<f4").reshape(4, 6, 3)
    expected = np.stack(list(frames.values())).astype(np.float32)
    assert np.array_equal(stored, expected)
    back = io.read_frames(path)
    assert back.numbers == list(frames)
    assert all(np.array_equal(back[n], V.astype(np.float32)) for n, V in frames.items())


def test_pc2_needs_evenly_spaced_frames(tmp_path):
    frames, F = _animation()
    del frames[8]
    with pytest.raises(ValueError, match="evenly spaced"):
        io.write_frames(frames, F, tmp_path, "pc2")
    assert list(tmp_path.iterdir()) == []


def _accessor(gltf: pygltflib.GLTF2, index: int) -> np.ndarray:
    """Decode a tightly packed float accessor straight from the GLB bytes."""
    accessor = gltf.accessors[index]
    view = gltf.bufferViews[accessor.bufferView]
    width = {"SCALAR": 1, "VEC3": 3}[accessor.type]
    start = view.byteOffset + accessor.byteOffset
    assert view.byteOffset % 4 == 0 and accessor.byteOffset % 4 == 0
    return np.frombuffer(
        gltf.binary_blob(), "<f4", count=accessor.count * width, offset=start
    ).reshape(accessor.count, width)


@pytest.mark.parametrize("interpolation", ["STEP", "LINEAR"])
def test_glb_morph_animation(tmp_path, interpolation):
    frames, F = _animation(5)
    fps = 12.0
    [path] = io.write_frames(frames, F, tmp_path, "glb", fps=fps, interpolation=interpolation)
    assert path == tmp_path / "animation.glb"

    scene = trimesh.load(path)  # an independent glTF reader sees the base mesh
    [mesh] = scene.geometry.values()
    first = frames[7]
    assert np.allclose(mesh.vertices, first, atol=1e-6)
    assert len(mesh.faces) == len(F)

    gltf = pygltflib.GLTF2.load_binary(str(path))
    assert gltf.asset.version == "2.0"
    primitive = gltf.meshes[0].primitives[0]
    assert len(primitive.targets) == len(frames)
    base = _accessor(gltf, primitive.attributes.POSITION)
    for k, V in enumerate(frames.values()):
        index = primitive.targets[k]["POSITION"]
        accessor = gltf.accessors[index]
        displacement = _accessor(gltf, index)
        # glTF requires min/max on POSITION accessors, morph targets included.
        assert np.allclose(accessor.min, displacement.min(axis=0))
        assert np.allclose(accessor.max, displacement.max(axis=0))
        np.testing.assert_allclose(base + displacement, V, rtol=0, atol=4 * np.finfo("f4").eps)

    [animation] = gltf.animations
    [sampler] = animation.samplers
    assert sampler.interpolation == interpolation
    assert animation.channels[0].target.path == "weights"
    times = _accessor(gltf, sampler.input)[:, 0]
    # frame n at time n / fps exactly (float32), a last key one frame after the last
    numbers = np.array([*frames, max(frames) + 1])
    assert np.array_equal(times, (numbers / fps).astype(np.float32))
    weights = _accessor(gltf, sampler.output).reshape(len(times), len(frames))
    assert np.array_equal(weights[: len(frames)], np.eye(len(frames)))  # key k shows target k
    assert gltf.meshes[0].extras["targetNames"][0] == "frame_007"

    base64, targets = io.read_glb_animation(path)
    assert len(targets) == len(frames)
    for target, V in zip(targets, frames.values(), strict=True):
        np.testing.assert_allclose(target, V, rtol=0, atol=4 * np.finfo("f4").eps)
    assert np.array_equal(io.read_glb_faces(path), F)


def test_glb_base_may_be_the_reference(tmp_path):
    frames, F = _animation(3)
    reference = frames[7] * 0.5
    [path] = io.write_frames(frames, F, tmp_path, "glb", base=reference)
    base, targets = io.read_glb_animation(path)
    np.testing.assert_allclose(base, reference, atol=1e-6)
    np.testing.assert_allclose(targets[2], frames[9], atol=1e-6)


def test_read_mesh_keeps_vertex_order_and_triangulates(tmp_path):
    path = tmp_path / "quad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n")
    mesh = io.read_mesh(path)
    assert np.array_equal(mesh.vertices, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    assert mesh.faces.shape == (2, 3)
    assert mesh.name == str(path)
    off = tmp_path / "tri.off"
    off.write_text("OFF\n3 1 0\n0 0 0\n2 0 0\n0 3 0\n3 0 1 2\n")
    assert np.array_equal(io.read_mesh(off).vertices, [[0, 0, 0], [2, 0, 0], [0, 3, 0]])


def test_write_mesh_round_trip(tmp_path):
    frames, F = _animation(1)
    mesh = Mesh(frames[7], F, "octahedron")
    for suffix in (".obj", ".ply", ".off"):
        io.write_mesh(tmp_path / f"m{suffix}", mesh)
        back = io.read_mesh(tmp_path / f"m{suffix}")
        assert np.allclose(back.vertices, mesh.vertices, rtol=0, atol=1e-7)
        assert np.array_equal(back.faces, F)


def test_write_mesh_gltf_is_one_file(tmp_path):
    frames, F = _animation(1)
    mesh = Mesh(frames[7], F, "octahedron")
    for suffix in (".gltf", ".glb"):  # float32 positions; .gltf embeds its buffers
        io.write_mesh(tmp_path / f"m{suffix}", mesh)
        back = io.read_mesh(tmp_path / f"m{suffix}")
        assert np.allclose(back.vertices, mesh.vertices, rtol=1e-6, atol=1e-6)
        assert np.array_equal(back.faces, F)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.glb", "m.gltf"]


def test_obj_vertex_parser_accepts_w_colours_crlf_and_comments(tmp_path):
    path = tmp_path / "odd.obj"
    path.write_bytes(b"# c\r\nv 1 2 3 1.0\r\nvt 0 0\r\nv\t4 5 6 0.1 0.2 0.3\r\n\r\nv -7e-3 8 9")
    assert np.array_equal(io.read_obj_vertices(path), [[1, 2, 3], [4, 5, 6], [-7e-3, 8, 9]])


# ------------------------------------------------------------------ frame numbers


@pytest.mark.parametrize(
    ("name", "number"),
    [("frame_012.obj", 12), ("cat-03.obj", 3), ("lion-reference07.ply", 7), ("a1_b22.off", 22)],
)
def test_frame_number_is_the_last_integer_of_the_stem(name, number):
    assert io.frame_number(Path("x2") / name) == number


def test_frame_number_errors_name_the_files(tmp_path):
    with pytest.raises(io.FrameNameError, match="cat-reference.obj"):
        io.frame_number("poses/cat-reference.obj")
    with pytest.raises(io.FrameNameError, match=r"frame_1\.obj.*frame_001\.obj.*frame 1"):
        io.frame_numbers(["frame_1.obj", "frame_001.obj"])


# ------------------------------------------------------------------ errors


def test_vertex_count_mismatch_names_file_and_frame(tmp_path):
    frames, F = _animation(3)
    io.write_frames(frames, F, tmp_path, "obj")
    (tmp_path / "frame_008.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    lazy = io.read_frames(str(tmp_path / "*.obj"))
    assert np.array_equal(lazy[9], frames[9])
    with pytest.raises(MeshError, match=r"frame_008\.obj \(frame 8\) has 3 vertices.*frame 7"):
        lazy[8]
    with pytest.raises(MeshError, match=r"frame_008\.obj \(frame 8\)"):
        io.read_frames(str(tmp_path / "*.obj"), lazy=False)


def test_missing_files_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothere.obj"):
        io.read_mesh(tmp_path / "nothere.obj")
    with pytest.raises(FileNotFoundError, match=r"frame_\*\.obj"):
        io.read_frames(str(tmp_path / "frame_*.obj"))
    with pytest.raises(FileNotFoundError, match="frame_002.obj"):
        io.read_frames([tmp_path / "frame_002.obj"])


def test_bad_meshes_are_named(tmp_path):
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing\n")
    with pytest.raises(MeshError, match="empty.obj"):
        io.read_mesh(empty)
    points = tmp_path / "points.obj"
    points.write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(MeshError, match="points.obj has no triangles"):
        io.read_mesh(points)
    bad = tmp_path / "bad1.obj"
    bad.write_text("v 0 0 0\nv 1 0 zero\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"bad1.obj line 2"):
        io.read_frames([bad], lazy=False)
    short = tmp_path / "short.obj"
    short.write_text("v 0 0 0\nv 1 0\n")
    with pytest.raises(MeshError, match=r"short.obj line 2"):
        io.read_obj_vertices(short)
    with pytest.raises(MeshError, match="not a PC2"):
        (tmp_path / "x.pc2").write_bytes(b"garbage" * 10)
        io.read_frames(tmp_path / "x.pc2")


def test_writer_rejects_bad_frames_naming_them(tmp_path):
    frames, F = _animation(3)
    frames[8] = frames[8][:-1]
    with pytest.raises(MeshError, match="frame 8 has 5 vertices"):
        io.write_frames(frames, F, tmp_path, "npz")
    with pytest.raises(ValueError, match="unknown format 'fbx'"):
        io.write_frames(frames, F, tmp_path, "fbx")


# ------------------------------------------------------------------ laziness, atomicity


def test_lazy_frames_read_only_what_is_accessed(tmp_path, monkeypatch):
    frames, F = _animation(4)
    io.write_frames(frames, F, tmp_path, "obj")
    reads: list[str] = []
    original = io.read_vertices
    monkeypatch.setattr(  # the reader that frame sequences use
        sequences, "read_vertices", lambda p: reads.append(Path(p).name) or original(p)
    )
    lazy = io.read_frames(str(tmp_path / "*.obj"))
    assert reads == [] and len(lazy) == 4 and lazy.numbers == [7, 8, 9, 10]
    assert np.array_equal(lazy[9], frames[9])
    assert sorted(set(reads)) == ["frame_007.obj", "frame_009.obj"]  # the frame + the count
    reads.clear()
    io.read_frames(str(tmp_path / "*.obj"), lazy=False)
    assert sorted(set(reads)) == [f"frame_{n:03d}.obj" for n in frames]


def test_lazy_point_caches_read_one_frame(tmp_path, monkeypatch):
    frames, F = _animation(4)
    pc2 = io.write_frames(frames, F, tmp_path, "pc2")[0]
    npz = io.write_frames(frames, F, tmp_path, "npz")[0]
    calls: list[int] = []
    original = np.fromfile
    monkeypatch.setattr(
        np, "fromfile", lambda *a, **k: calls.append(k["count"]) or original(*a, **k)
    )
    for path in (pc2, npz):
        calls.clear()
        lazy = io.read_frames(path)
        assert calls == []
        assert np.allclose(lazy[10], frames[10], atol=1e-6)
        assert calls == [6 * 3]  # one frame's values, not the whole file


def test_lazy_frames_pickle(tmp_path):
    import pickle

    frames, F = _animation(2)
    io.write_frames(frames, F, tmp_path, "obj")
    lazy = pickle.loads(pickle.dumps(io.read_frames(str(tmp_path / "*.obj"))))
    assert np.array_equal(lazy[8], frames[8])


def test_failure_mid_write_leaves_no_partial_file(tmp_path):
    frames, F = _animation(4)

    def broken() -> np.ndarray:
        raise KeyboardInterrupt  # Ctrl-C while frame 9 is being produced

    source = Frames({7: frames[7], 8: frames[8]}, loaders={9: broken, 10: lambda: frames[10]})
    with pytest.raises(KeyboardInterrupt):
        io.write_frames(source, F, tmp_path / "pc2", "pc2")  # streams into one file
    assert list((tmp_path / "pc2").iterdir()) == []
    with pytest.raises(KeyboardInterrupt):
        io.write_frames(source, F, tmp_path / "obj", "obj")
    names = sorted(p.name for p in (tmp_path / "obj").iterdir())
    assert names == ["frame_007.obj", "frame_008.obj"]  # complete files only, no temporaries
    assert np.array_equal(io.read_frames(str(tmp_path / "obj" / "*.obj"))[8], frames[8])


def test_atomic_write_keeps_the_old_file_on_error(tmp_path):
    target = tmp_path / "metrics.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), io.atomic_write(target) as handle:
        handle.write(b"half of the new con")
        raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


# ------------------------------------------------------------------ nodes


def test_nodes_are_registered_with_their_ports():
    load_frames = node_api.get("io.load_frames")
    assert list(load_frames.params) == ["pattern", "files", "prim", "up_axis", "meters_per_unit"]
    assert load_frames.outputs["out"].type_name == "Frames[Vertices]"
    write = node_api.get("io.write_frames")
    assert write.sink and list(write.inputs) == ["frames", "mesh"]
    assert write.inputs["frames"].type_name == "Frames[Vertices]"
    assert {"folder", "format", "fps", "up_axis"} <= set(write.params)
    assert node_api.get("io.load_mesh").outputs["out"].type_name == "Mesh"
    assert node_api.get("io.write_metrics").sink


def test_write_nodes(tmp_path):
    frames, F = _animation(3)
    mesh = Mesh(frames[7], F, "octahedron")
    out = io.write_frames_node(Frames(frames), mesh, folder=str(tmp_path), format="glb", fps=24.0)
    assert out == {"files": [str(tmp_path / "animation.glb")]}
    loaded = io.load_frames(pattern=str(tmp_path / "animation.glb"))
    assert loaded.numbers == [7, 8, 9]
    with pytest.raises(MeshError, match="frame 7"):
        io.write_frames_node(Frames(frames), Mesh(frames[7][:5], F[:1]), folder=str(tmp_path))
    metrics = {"mean": np.float64(0.25), "per_frame": np.arange(3), "nested": {"max": 1}}
    [path] = io.write_metrics_node(metrics, path=str(tmp_path / "m.json"))["files"]
    assert json.loads(Path(path).read_text()) == {
        "mean": 0.25,
        "per_frame": [0, 1, 2],
        "nested": {"max": 1},
    }


# ------------------------------------------------------------------ shared data


def test_sumner_cat_frames_match_the_file_text(sumner):
    folder = sumner / "cat-poses"
    reference = io.read_mesh(folder / "cat-reference.obj")
    assert reference.vertices.shape == (7207, 3) and reference.faces.shape == (14410, 3)
    frames = io.read_frames(str(folder / "cat-0*.obj"))
    assert frames.numbers == list(range(1, 10))
    V = frames[1]
    assert V.shape == (7207, 3)
    # The first 'v' line of cat-01.obj, copied from the file by hand.
    assert np.array_equal(V[0], [0.014956, 0.002568, -0.129692])
    assert np.array_equal(V, io.read_mesh(folder / "cat-01.obj").vertices)
