"""Invariants every ``io`` variant must pass, by role (``check_stage("io")``).

The truths are files written or read here by hand, independently of the readers and
writers under test:

- ``load_mesh``: an OBJ written line by line (``v x y z`` with round-trip precision,
  ``f a b c``) reads back as exactly its vertices and faces, in file order;
- ``load_frames``: numbered OBJ frames (``pose_003.obj``, ``pose_010.obj``) read back as
  those frame numbers and exactly those vertices;
- ``write``: every file a writer reports exists in the output folder, is not empty, and
  reads back (by suffix, with ``trimesh`` / ``json``) as the data it was given.

Readers get their file through their one required path parameter (or their ``InputGlob``
parameter); writers get a folder for a parameter named ``folder``, else a file whose
suffix follows what they write (``.json`` for metrics, ``.obj`` otherwise).
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

from ebdt.nodes.cases import creature_case, inputs_for, params_for
from ebdt.nodes.types import Mesh
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant
from ebdt.runner.types import Frames


def _write_obj(path: Path, V: np.ndarray, F: np.ndarray | None) -> None:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(V, float).tolist()]
    if F is not None:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(F).tolist()]
    path.write_text("\n".join(lines) + "\n")


def _read_vertices(path: Path) -> np.ndarray:
    """The (V, 3) vertices of a written mesh file, in the file's order."""
    import trimesh

    loaded = trimesh.load(path, process=False, maintain_order=True, force="mesh")
    assert isinstance(loaded, trimesh.Trimesh), f"{path.name} holds no mesh"
    return np.asarray(loaded.vertices)


@invariant("io", role="load_mesh")
def reads_a_mesh_as_written(spec: NodeSpec) -> None:
    """An OBJ written by hand: the same vertices (bit for bit) and faces, in file order."""
    target = creature_case().target
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "mesh.obj"
        _write_obj(path, target.vertices, target.faces)
        params = params_for(spec, Path(folder), {"InputFile": path})
        mesh = call(spec, {}, params)["out"]
    assert isinstance(mesh, Mesh), f"output is {type(mesh).__name__}, not Mesh"
    assert np.array_equal(mesh.vertices, target.vertices), "vertices differ from the file's"
    assert np.array_equal(mesh.faces, target.faces), "faces differ from the file's"


@invariant("io", role="load_frames")
def reads_numbered_frames_as_written(spec: NodeSpec) -> None:
    """OBJ frames named by their numbers: those numbers, those vertices (bit for bit)."""
    case = creature_case()
    written = {3: case.truth[3], 10: case.truth[5]}
    with tempfile.TemporaryDirectory() as folder:
        for number, V in written.items():
            _write_obj(Path(folder) / f"pose_{number:03d}.obj", V, case.target.faces)
        pattern = str(Path(folder) / "pose_*.obj")
        params = params_for(spec, Path(folder), {"InputGlob": pattern})
        frames = call(spec, {}, params)["out"]
        assert isinstance(frames, Frames), f"output is {type(frames).__name__}, not Frames"
        assert frames.numbers == [3, 10], f"frame numbers {frames.numbers}"
        for number, V in written.items():
            assert np.array_equal(frames[number], V), f"frame {number} differs from its file"


@invariant("io", role="write")
def writes_files_that_read_back(spec: NodeSpec) -> None:
    """Reported files exist in the output folder, are not empty, and hold the data."""
    case = creature_case()
    frames = case.truth.select(case.truth.numbers[:2])
    metrics = {"overall_mean": 0.25, "frames": [0, 1], "units": "test"}
    pool = {"frames": frames, "mesh": case.target, "metrics": metrics}
    types = {"Frames[Vertices]": frames, "Mesh": case.target, "Metrics": metrics}
    inputs = inputs_for(spec, pool, types)
    writes_metrics = any(v is metrics for v in inputs.values())
    expected = metrics if writes_metrics else None
    with tempfile.TemporaryDirectory() as folder:
        suffix = ".json" if writes_metrics else ".obj"
        out = call(spec, inputs, params_for(spec, Path(folder), {"suffix": suffix}))
        files = [Path(f) for f in out["files"]]
        assert files, "no file written"
        arrays = []
        for path in files:
            assert path.resolve().is_relative_to(Path(folder).resolve()), f"{path} is elsewhere"
            assert path.stat().st_size > 0, f"{path.name} is empty"
            if expected is not None:
                content = json.loads(path.read_text())
                assert content == expected, f"{path.name} holds {content}, not the metrics"
            else:
                arrays.append(_read_vertices(path))
    if expected is None:
        given = (
            [frames[n] for n in frames.numbers] if "frames" in inputs else [case.target.vertices]
        )
        assert len(arrays) == len(given), f"{len(arrays)} files for {len(given)} meshes"
        for k, (found, truth) in enumerate(zip(arrays, given, strict=True)):
            assert np.allclose(found, truth, atol=1e-12), f"file {k} holds other vertices"
