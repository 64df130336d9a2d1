"""Planted contacts stay planted, pins hold, and the examples are key frames of the result.

The truths are built here, not by ebdt:

- a **re-rooted** creature animation (``bench/contacts.py``'s ``reroot``): per frame,
  the whole source is moved by minus the motion of one foot vertex during a span, so
  that vertex is exactly still there (and
  the rest of the shot keeps its motion, continuously). The target vertex that
  corresponds to it (the same index: the creature's characters share connectivity) must
  stay still over that span;
- the examples as the files they are: at its frame the result equals the example file's
  own vertices (parsed here with plain text splitting), translation included.

Seeds are drawn at random (printed in the assertion messages, ``CONTACTS_SEED`` fixes
them) from the variety creatures' seeds not used when choosing the thresholds (0-3).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io as text_io
import os
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from ebdt.blender.run import transfer_frames
from ebdt.nodes import io, synthetic
from ebdt.nodes.contacts import (
    Contact,
    PinError,
    contact_translations,
    hat_weights,
    read_pins,
    still_spans,
    vertex_map,
)
from ebdt.nodes.geometry import bbox_diagonal
from ebdt.nodes.types import Mesh
from ebdt.runner.cli import main as ebdt_main


def _bench() -> ModuleType:
    """``bench/contacts.py``: its re-rooting is the truth of these tests (plain numpy)."""
    path = Path(__file__).resolve().parents[1] / "bench" / "contacts.py"
    spec = importlib.util.spec_from_file_location("ebdt_bench_contacts", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


bench = _bench()
reroot, foot, drift = bench.reroot, bench.foot, bench.drift
DRIFT = 1e-3  # a planted vertex's drift over its span, fraction of the target's diagonal
KEY = 1e-6  # the result against the example at its frame, same scale
SEED = int(os.environ.get("CONTACTS_SEED", np.random.default_rng().integers(10_000)))
HELD_OUT = list(np.random.default_rng(SEED).choice(np.arange(100, 1000), 2, replace=False))


def creature(seed: int, frames: int = 20):
    return synthetic.creature(seed=seed, frames=frames, resolution=1, variety=seed > 0)


@pytest.mark.parametrize("seed", [0, *HELD_OUT])
def test_a_still_source_vertex_stays_still_on_the_target(seed) -> None:
    """Plain DT (graph dt): the foot still in the source is still on the target."""
    c = creature(seed)
    vertex, span = foot(c.source_ref), (3, 12)
    source = reroot({n: c.source[n] for n in c.source.numbers}, vertex, span)
    assert drift(source, vertex, span) < 1e-12  # the truth: still by construction
    diagonal = bbox_diagonal(c.target.vertices)
    on = transfer_frames(c.source_ref, source, c.target, backend="sequential")
    off = transfer_frames(
        c.source_ref,
        source,
        c.target,
        backend="sequential",
        settings=["contacts.node=contacts.none"],
    )
    assert drift(off, vertex, span) / diagonal > 2 * DRIFT, f"seed {SEED}/{seed}: no drift"
    worst = drift(on, vertex, span) / diagonal
    assert worst <= DRIFT, f"seed {SEED}/{seed}: drift {worst:.2e} of the diagonal"
    # outside the span the animation keeps its motion: no frame is moved far
    for n in on:
        moved = np.abs((on[n] - off[n]) - (on[n] - off[n]).mean(axis=0)).max() / diagonal
        assert moved < 1e-9, f"frame {n}: not a translation"


@pytest.mark.parametrize("seed", [0, HELD_OUT[0]])
def test_key_frames_are_exact_and_the_contact_holds_between(seed) -> None:
    """ebdt: examples that share the re-rooted foot; the result is each example at its
    frame and the foot is still over the whole span (key frames inside it)."""
    c = creature(seed)
    vertex = foot(c.source_ref)
    keys = sorted(c.key_frames)
    span = (max(keys[0] - 2, 0), min(keys[1] + 2, 19))
    source = reroot({n: c.source[n] for n in c.source.numbers}, vertex, span)
    truth = reroot({n: c.truth[n] for n in c.truth.numbers}, vertex, span)
    examples = {k: truth[k] for k in keys}
    diagonal = bbox_diagonal(c.target.vertices)
    out = transfer_frames(
        c.source_ref, source, c.target, method="ebdt", examples=examples, backend="sequential"
    )
    key_error = max(np.abs(out[k] - examples[k]).max() for k in keys) / diagonal
    assert key_error <= KEY, f"seed {SEED}/{seed}: key frames off by {key_error:.2e}"
    worst = drift(out, vertex, span) / diagonal
    assert worst <= DRIFT, f"seed {SEED}/{seed}: drift {worst:.2e} over {span}"


def ebdt(args: list[str]) -> int:
    """``ebdt ARGS`` in-process; its exit status."""
    try:
        ebdt_main([str(a) for a in args])
    except SystemExit as exit:
        return int(exit.code or 0)
    return 0


def obj_vertices(path: Path) -> np.ndarray:
    """The ``v`` lines of an OBJ file, parsed with plain text splitting."""
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.array(rows, dtype=np.float64)


def write_creature(folder: Path, frames: int) -> synthetic.Creature:
    """The creature as ``ebdt transfer`` input files in ``folder``: ``source_ref.obj``,
    ``source/s_NN.obj`` (one a frame) and ``target.obj``."""
    c = synthetic.creature(frames=frames, resolution=1)
    io.write_mesh(folder / "source_ref.obj", c.source_ref)
    io.write_mesh(folder / "target.obj", c.target)
    for n in c.source.numbers:
        io.write_obj(folder / "source" / f"s_{n:02d}.obj", c.source[n], c.source_ref.faces)
    return c


def transfer(folder: Path, out: Path, *more: str | Path, quiet: bool = True) -> int:
    """``ebdt transfer`` on ``write_creature``'s files; its exit status."""
    args = [
        "transfer", "--source-ref", folder / "source_ref.obj",
        "--source", folder / "source" / "s_*.obj", "--target", folder / "target.obj",
        "--out", out, "--no-cache", "--quiet", *more,
    ]  # fmt: skip
    if not quiet:
        return ebdt([str(a) for a in args])
    with (
        contextlib.redirect_stderr(text_io.StringIO()),
        contextlib.redirect_stdout(text_io.StringIO()),
    ):
        return ebdt([str(a) for a in args])


def test_ebdt_transfer_gives_the_example_files_back_at_their_frames(tmp_path) -> None:
    """`ebdt transfer --method ebdt`: frame k's file holds example k's vertices, translation
    included (the examples here are the truth moved off the transfer's placement)."""
    data = tmp_path / "data"
    c = write_creature(data, 12)
    shift = np.array([0.3, -0.2, 0.1])  # a sculpt moved as a whole
    for k in c.key_frames:
        io.write_obj(data / "examples" / f"key_{k:02d}.obj", c.truth[k] + shift, c.target.faces)
    out = tmp_path / "out"
    assert transfer(data, out, "--examples", data / "examples") == 0
    diagonal = bbox_diagonal(c.target.vertices)
    for k in c.key_frames:
        example = obj_vertices(data / "examples" / f"key_{k:02d}.obj")
        result = obj_vertices(out / f"frame_{k:03d}.obj")
        error = np.abs(result - example).max() / diagonal
        assert error <= KEY, f"frame {k}: {error:.2e} of the diagonal off its example"


def test_pin_file_holds_target_vertices_over_their_frames(tmp_path) -> None:
    """`ebdt transfer --pin FILE` (plain DT): a moving hand vertex pinned over frames 2..5
    and a foot vertex over 7..9 stay where they are (one translation a frame holds one
    contact at a time exactly)."""
    data = tmp_path / "data"
    c = write_creature(data, 10)
    hand = int(np.argmax(c.source_ref.vertices[:, 0]))
    pins = data / "pins.txt"
    pins.write_text(f"# the hand, then a foot\n{hand} 2:5\n\n{foot(c.target)} 7:9  # late\n")
    out = tmp_path / "out"
    assert transfer(data, out, "--pin", pins) == 0
    frames = {n: obj_vertices(out / f"frame_{n:03d}.obj") for n in range(10)}
    diagonal = bbox_diagonal(c.target.vertices)
    for vertex, span in ((hand, (2, 5)), (foot(c.target), (7, 9))):
        assert drift(frames, vertex, span) / diagonal <= DRIFT, (vertex, span)
        assert drift(frames, vertex, (0, 9)) / diagonal > 0.01  # it moves outside its span


@pytest.mark.parametrize(
    "text, message",
    [
        ("12\nx 3\n", "pins.txt:2: expected a target vertex index"),
        ("12 3:a\n", "pins.txt:1: expected frames FIRST:LAST"),
        ("# ok\n12 5:3\n", "pins.txt:2: frames 5:3 end before they start"),
        ("99999\n", "pins.txt:1: vertex 99999 is not a target vertex"),
    ],
)
def test_pin_errors_name_the_file_and_line(tmp_path, capsys, text, message) -> None:
    data = tmp_path / "data"
    write_creature(data, 3)
    (data / "pins.txt").write_text(text)
    code = transfer(data, tmp_path / "out", "--pin", data / "pins.txt", quiet=False)
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()  # refused before any work


def test_read_pins_binary_file_names_the_line(tmp_path) -> None:
    path = tmp_path / "pins.txt"
    path.write_bytes(b"1\n2\n\xff\xfe\n")
    with pytest.raises(PinError, match=r"pins.txt:3: not text"):
        read_pins(path)


def test_vertex_map_recovers_a_vertex_permutation() -> None:
    """A target that is the source with its vertices renumbered: the identity face pairs
    give back the permutation (truth: the permutation itself)."""
    c = synthetic.creature(frames=2, resolution=1)
    rng = np.random.default_rng(SEED)
    perm = rng.permutation(len(c.source_ref.vertices))  # target vertex i = source perm[i]
    inverse = np.argsort(perm)
    target = Mesh(c.source_ref.vertices[perm] * 1.3, inverse[c.source_ref.faces])
    pairs = np.stack([np.arange(len(target.faces))] * 2, axis=1)
    np.testing.assert_array_equal(vertex_map(c.source_ref, target, pairs), perm)


def test_still_spans_finds_the_constructed_stills() -> None:
    rng = np.random.default_rng(SEED)
    P = np.cumsum(rng.normal(0, 0.1, (30, 4, 3)), axis=0)  # 4 wandering vertices
    P[5:15, 1] = P[5, 1]  # vertex 1 still over 5..14
    P[20:, 3] = P[20, 3] + rng.normal(0, 1e-5, (10, 3))  # vertex 3 nearly, over 20..29
    spans = still_spans(P, diagonal=1.0, tolerance=1e-3, min_frames=4)
    assert spans == [(1, 5, 14), (3, 20, 29)]


def test_translations_hold_a_contact_without_pops() -> None:
    """A vertex moving on a parabola is held over 10..19 exactly; the correction's second
    differences stay small (no pop at the span's ends) and it is 0 at a fixed frame."""
    t = np.arange(40.0)
    Y = np.zeros((40, 1, 3))
    Y[:, 0, 0] = 0.01 * (t - 15) ** 2
    d = contact_translations(Y, [Contact(0, np.arange(10, 20))], fixed=[35])
    held = Y[10:20, 0] + d[10:20]
    assert np.abs(held - held[0]).max() < 1e-4 * np.abs(Y[:, 0, 0]).max()
    assert np.abs(d[35]).max() == 0.0
    assert np.abs(np.diff(d[:, 0], 2)).max() <= 0.05  # the motion's own is 0.02


def test_hat_weights_interpolate_the_key_frames() -> None:
    W = hat_weights([0, 2, 4, 7, 10], [2, 7])
    np.testing.assert_allclose(W, np.array([[1, 0], [1, 0], [0.6, 0.4], [0, 1], [0, 1]]))


def test_each_piece_takes_its_examples_offset_between_key_frames() -> None:
    """A target of two pieces (the creature and a copy beside it) and a loose vertex,
    whose result is the truth with each piece moved by its own constant: with the examples
    (the truth at the key frames) and no weights, every frame comes back to the truth
    exactly (the time weights sum to 1), each piece by its own translation."""
    from ebdt.nodes.contacts import place
    from ebdt.runner.types import Frames

    c = synthetic.creature(frames=10, resolution=1)
    V0, F = c.target.vertices, c.target.faces
    n = len(V0)
    apart = np.array([5.0, 0.0, 0.0])
    target = Mesh(np.vstack([V0, V0 + apart, [[0.0, 0.0, 9.0]]]), np.vstack([F, F + n]))
    truth = {
        k: np.vstack([c.truth[k], c.truth[k] + apart, [[0.0, 0.0, 9.0]]]) for k in c.truth.numbers
    }
    shift = np.zeros((2 * n + 1, 3))
    shift[:n], shift[n : 2 * n], shift[-1] = [0.3, 0, 0], [0, -0.7, 0.2], [1.0, 1.0, 1.0]
    result = Frames({k: truth[k] + shift for k in truth})
    examples = Frames({k: truth[k] for k in c.key_frames})
    out, keys = place(target, result, [], examples)
    assert keys == sorted(c.key_frames)
    diagonal = bbox_diagonal(target.vertices)
    worst = max(np.abs(out[k] - truth[k]).max() for k in truth) / diagonal
    assert worst < 1e-12, worst


def test_a_pin_over_a_detected_contact_holds_and_the_solve_is_well_posed():
    """A detected contact whose every frame an explicit pin overrides drops out; the pin
    holds its vertex exactly still; permuting nothing but round-off gives the same answer
    (the free direction of the solve is fixed, not left to a vanishing term)."""
    rng = np.random.default_rng(7)
    Y = np.cumsum(rng.normal(size=(12, 5, 3)), axis=0)  # a wandering 5-vertex "mesh"
    frames = np.arange(12)
    contacts = [Contact(0, frames, 50.0, detected=True), Contact(3, frames)]
    d = contact_translations(Y, contacts)
    moved = Y[:, 3] + d
    assert np.abs(moved - moved[0]).max() <= 1e-6 * np.ptp(Y)
    again = contact_translations(Y * (1 + 1e-15), contacts)
    assert np.abs(again - d).max() <= 1e-9 * np.ptp(Y)
