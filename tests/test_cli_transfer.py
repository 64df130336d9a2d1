"""`ebdt transfer` end to end on the synthetic creature written to OBJ files.

Truth is the creature's own target animation (``Creature.truth``), measured here with
plain numpy; the source frames are numbered 10..17 (not 0..7) and the examples have names
without numbers, so that numbering and explicit ``--example N=PATH`` are both exercised.
"""

from __future__ import annotations

import contextlib
import io as text_io
import json
from pathlib import Path

import numpy as np
import pytest

from ebdt.app import cli as cli_module
from ebdt.nodes import io, synthetic
from ebdt.runner.cli import main as ebdt_main
from ebdt.runner.graph import GraphError

FRAMES = 8
OFFSET = 10  # source frame n of the creature is written as frame OFFSET + n
EBDT_GRAPH = Path(__file__).resolve().parents[1] / "graphs" / "ebdt.yaml"


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """The creature as files: source reference, source frames, target, examples, truth."""
    folder = tmp_path_factory.mktemp("creature")
    results = tmp_path_factory.mktemp("results")  # outputs never go beside the inputs
    creature = synthetic.creature(frames=FRAMES, resolution=1)
    io.write_mesh(folder / "source_ref.obj", creature.source_ref)
    io.write_mesh(folder / "target.obj", creature.target)
    for n in creature.source:
        io.write_obj(
            folder / "source" / f"walk_{OFFSET + n:02d}.obj",
            creature.source[n],
            creature.source_ref.faces,
        )
    examples = {}
    for index, n in enumerate(creature.examples):  # any names: pose-a.obj, pose-b.obj, ...
        path = folder / f"pose-{'abcdefgh'[index]}.obj"
        io.write_obj(path, creature.examples[n], creature.target.faces)
        examples[OFFSET + n] = path
    assert len(examples) >= 2
    numbered = folder / "numbered"  # the same examples, named by their frames
    for number, path in examples.items():
        (numbered).mkdir(exist_ok=True)
        (numbered / f"key_{number:02d}.obj").write_bytes(path.read_bytes())
    small = folder / "small.obj"  # a mesh with another vertex count than the target
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
    io.write_obj(small, V, np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]))
    truth = {OFFSET + n: creature.truth[n] for n in creature.truth}
    return {
        "folder": folder,
        "results": results,
        "cache": results / "cache",
        "examples": examples,
        "numbered": numbered,
        "small": small,
        "truth": truth,
        "target": creature.target,
        "target_count": len(creature.target.vertices),
    }


def cli(*args: str | Path, cwd: Path) -> tuple[int, str, str]:
    """``ebdt ARGS`` in-process: (exit status, stdout, stderr)."""
    out, err = text_io.StringIO(), text_io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), contextlib.chdir(cwd):
        try:
            ebdt_main([str(a) for a in args])
            status = 0
        except SystemExit as exit:
            status = exit.code if isinstance(exit.code, int) else 1
    return status, out.getvalue(), err.getvalue()


def base(data, out: str) -> list[str]:
    return [
        "--source-ref", "source_ref.obj",
        "--source", "source/walk_*.obj",
        "--target", "target.obj",
        "--out", str(data["results"] / out),
        "--cache", str(data["cache"]),
        "--backend", "sequential",
        "-q",
    ]  # fmt: skip


def example_args(examples: dict[int, Path]) -> list[str]:
    return [a for n, p in examples.items() for a in ("--example", f"{n}={p.name}")]


def truth_error(folder: Path, truth: dict[int, np.ndarray], target_V: np.ndarray) -> float:
    """Mean vertex error over all frames after removing each frame's mean offset, relative
    to the target's bounding-box diagonal (computed here, independently of the package)."""
    diagonal = np.linalg.norm(target_V.max(axis=0) - target_V.min(axis=0))
    errors = []
    for number, true_V in truth.items():
        V = io.read_obj_vertices(folder / f"frame_{number:03d}.obj")
        offset = V - true_V
        errors.append(np.linalg.norm(offset - offset.mean(axis=0), axis=1).mean() / diagonal)
    return float(np.mean(errors))


# ------------------------------------------------------------------ the three methods


def test_transfer_dt_ebdt_pyun_with_source_frame_numbers(data):
    folder, truth = data["folder"], data["truth"]
    status, _, err = cli("transfer", "--method", "dt", *base(data, "out-dt"), cwd=folder)
    assert status == 0, err
    status, _, err = cli(
        "transfer", *base(data, "out-ebdt"), *example_args(data["examples"]), cwd=folder
    )  # --method defaults to ebdt when examples are given
    assert status == 0, err
    status, _, err = cli(
        "transfer",
        "--method",
        "pyun",
        *base(data, "out-pyun"),
        "--examples",
        str(data["numbered"]),  # a folder
        cwd=folder,
    )
    assert status == 0, err
    expected = [".ebdt-outputs.json"] + [f"frame_{n:03d}.obj" for n in sorted(truth)]
    for method in ("dt", "ebdt", "pyun"):
        written = sorted(p.name for p in (data["results"] / f"out-{method}").iterdir())
        assert written == expected, method
    target_V = data["target"].vertices
    dt = truth_error(data["results"] / "out-dt", truth, target_V)
    ebdt = truth_error(data["results"] / "out-ebdt", truth, target_V)
    assert ebdt < dt, (ebdt, dt)
    # At a key frame the example-based results are the example itself (up to placement).
    for method in ("ebdt", "pyun"):
        for number, path in data["examples"].items():
            V = io.read_obj_vertices(data["results"] / f"out-{method}" / f"frame_{number:03d}.obj")
            offset = V - io.read_obj_vertices(path)
            assert np.abs(offset - offset.mean(axis=0)).max() < 1e-6, (method, number)


def test_transfer_format_npz(data):
    folder = data["folder"]
    args = [*base(data, "out-npz"), "--format", "npz"]
    args += ["--examples", str(data["numbered"] / "key_*.obj")]  # a glob
    status, _, err = cli("transfer", *args, cwd=folder)
    assert status == 0, err
    frames = io.read_frames(data["results"] / "out-npz" / "frames.npz", lazy=False)
    assert frames.numbers == sorted(data["truth"])


# ------------------------------------------------------------------ checked before running


def check_refused(data, *args: str, names: tuple[str, ...]) -> str:
    status, out, err = cli("transfer", *args, cwd=data["folder"])
    assert status == 2, (out, err)
    assert len(err.strip().splitlines()) == 1, err
    for name in names:
        assert name in err, (name, err)
    assert not (data["results"] / "refused").exists()  # nothing ran
    return err


def test_too_few_examples(data):
    (number, path), *_ = data["examples"].items()
    for method in ("ebdt", "pyun"):
        one = ["--example", f"{number}={path.name}"]
        err = check_refused(
            data, "--method", method, *base(data, "refused"), *one, names=(path.name, "at least 2")
        )
        assert f"frame {number}" in err
    check_refused(data, "--method", "pyun", *base(data, "refused"), names=("at least 2",))


def test_example_frame_not_in_source(data):
    examples = dict(data["examples"])
    name = examples.pop(max(examples)).name
    args = [*example_args(examples), "--example", f"99={name}"]
    check_refused(
        data,
        *base(data, "refused"),
        *args,
        names=(name, "frame 99", f"{OFFSET}..{OFFSET + FRAMES - 1}"),
    )


def test_example_frame_not_selected(data):
    first = min(data["examples"])
    args = [*example_args(data["examples"]), "--frames", f"{first + 1}:{first + 2}"]
    name = data["examples"][first].name
    check_refused(data, *base(data, "refused"), *args, names=(name, f"frame {first}", "--frames"))


def test_example_vertex_count_differs(data):
    examples = dict(data["examples"])
    number = max(examples)
    examples[number] = data["small"]
    check_refused(
        data,
        *base(data, "refused"),
        *example_args(examples),
        names=("small.obj", f"frame {number}", "4 vertices", str(data["target_count"])),
    )


def test_examples_refused_with_dt(data):
    args = [*base(data, "refused"), "--examples", str(data["numbered"] / "key_*.obj")]
    check_refused(data, "--method", "dt", *args, names=("--method dt", "ignore"))


def test_example_file_problems(data):
    examples = example_args(data["examples"])
    check_refused(
        data, *base(data, "refused"), *examples[:2], "--example", "3=gone.obj", names=("gone.obj",)
    )
    check_refused(
        data, *base(data, "refused"), "--examples", "pose-*.obj", names=("pose-a.obj", "--example")
    )
    check_refused(data, *base(data, "refused"), "--example", "x=pose-a.obj", names=("N=PATH",))
    check_refused(
        data,
        *base(data, "refused"),
        "--examples",
        str(data["folder"]),
        names=("pose-a.obj", "--example"),
    )
    empty = data["folder"] / "empty"
    empty.mkdir(exist_ok=True)
    check_refused(data, *base(data, "refused"), "--examples", str(empty), names=("empty", "no "))
    check_refused(
        data,
        *base(data, "refused"),
        *examples,
        "--examples",
        "pose-*.obj",
        names=("not both",),
    )


def test_options_become_overrides(data, monkeypatch):
    """--markers, --format, --example map onto the packaged graph's parameters."""
    seen = {}

    def fake_load_graph(name, overrides, out=None):
        seen.update(name=name, overrides=list(overrides))
        raise GraphError("stop", None, "captured")

    monkeypatch.setattr(cli_module, "load_graph", fake_load_graph)
    folder = data["folder"]
    (folder / "m.txt").write_text("0 0\n")
    args = [*base(data, "res"), *example_args(data["examples"]), "--markers", "m.txt"]
    status, _, err = cli("transfer", *args, "--format", "glb", cwd=folder)
    assert status == 2 and "captured" in err
    assert seen["name"] == "ebdt"
    overrides = seen["overrides"]
    assert f'load_target.params.path="{folder / "target.obj"}"' in overrides
    assert "correspondence.node=correspondence.markers" in overrides
    assert f'correspondence.params.markers="{folder / "m.txt"}"' in overrides
    assert 'write.params.format="glb"' in overrides
    (files,) = [o for o in overrides if o.startswith("load_examples.params.files=")]
    import yaml

    mapping = yaml.safe_load(files.split("=", 1)[1])
    assert mapping == {n: str(p) for n, p in data["examples"].items()}


# ------------------------------------------------------------------ one stage swapped


def test_swapping_blend_recomputes_blend_and_descendants_only(data, tmp_path):
    """`ebdt run graphs/ebdt.yaml` with the paths set by --set, examples as an explicit
    mapping (io.load_frames files=): swapping the blend variant recomputes blend and
    what depends on it; editing an example file's bytes recomputes from its loader on."""
    folder = data["folder"]
    examples = {}
    for number, path in data["examples"].items():  # copies: this test edits one
        examples[number] = tmp_path / f"example {number}.obj"
        examples[number].write_bytes(path.read_bytes())
    files = ", ".join(f"{n}: {json.dumps(str(p))}" for n, p in examples.items())
    common = [
        "run",
        str(EBDT_GRAPH),
        "--set", f"load_source_ref.params.path={folder / 'source_ref.obj'}",
        "--set", f"load_source.params.pattern={folder / 'source' / 'walk_*.obj'}",
        "--set", f"load_target.params.path={folder / 'target.obj'}",
        "--set", f"load_examples.params.files={{{files}}}",
        "--out", str(data["results"] / "swap-out"),
        "--cache", str(tmp_path / "cache"),
        "--backend", "sequential",
        "-q",
    ]  # fmt: skip

    def run(name: str, *more: str) -> dict[str, dict[str, float]]:
        summary = tmp_path / f"{name}.json"
        status, _, err = cli(*common, *more, "--summary-json", summary, cwd=tmp_path)
        assert status == 0, err
        return json.loads(summary.read_text())["nodes"]

    first = run("first")
    assert all(s["computed"] > 0 for s in first.values())
    second = run("second", "--set", "blend.node=blend.linear")
    # graphs/ebdt.yaml: reconstruct reads blend, contacts reads reconstruct, write reads
    # contacts; nothing else does, but what blend reads and the graph does not keep (cache:
    # recompute) is computed again for it: transfer's frames (from the source frames). The
    # examples (cache: memory) come back cached: the result's key frames are the examples
    # bit for bit, and the cache is content-addressed (identical values share one entry).
    recomputed = {n for n, s in second.items() if s["computed"] > 0}
    assert recomputed == {"blend", "reconstruct", "contacts", "write"} | {
        "transfer",
        "load_source",
    }
    assert set(second) == set(first)
    # Same names, other bytes: the explicit files are hashed by content.
    number = max(examples)
    V = io.read_obj_vertices(examples[number])
    io.write_obj(examples[number], V * 1.01, data["target"].faces)
    third = run("third", "--set", "blend.node=blend.linear")
    assert third["load_examples"]["computed"] == 1
    assert third["segmentation"]["computed"] == 0 and third["blend"]["computed"] > 0


def test_transfer_format_glb_plays_the_written_frames(data):
    import pygltflib
    import trimesh

    folder = data["folder"]
    for name, fmt in (("out-obj", "obj"), ("out-glb", "glb")):
        args = ["--method", "dt", *base(data, name), "--format", fmt, "--fps", "12"]
        status, _, err = cli("transfer", *args, cwd=folder)
        assert status == 0, err
    glb = data["results"] / "out-glb" / "animation.glb"
    numbers = sorted(data["truth"])
    _, targets = io.read_glb_animation(glb)
    assert len(targets) == len(numbers)  # one morph target per frame
    for number, morphed in zip(numbers, targets, strict=True):
        written = io.read_obj_vertices(data["results"] / "out-obj" / f"frame_{number:03d}.obj")
        scale = np.abs(written).max()
        assert np.abs(morphed - written).max() <= 4 * np.finfo(np.float32).eps * scale
    gltf = pygltflib.GLTF2.load_binary(str(glb))
    times = gltf.accessors[gltf.animations[0].samplers[0].input]
    assert times.max[0] == pytest.approx(len(numbers) / 12)  # the animation's length
    loaded = trimesh.load(glb, force="mesh", process=False)
    assert len(loaded.faces) == len(data["target"].faces)
