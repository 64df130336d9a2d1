"""Benchmark: a separate piece and loose vertices on the creature, against a known truth.

``ebdt.nodes.synthetic.pieces.pieced_creature`` puts a small icosphere (its own connected
component) on the head of both characters, carried by the head bone's known rigid motion
and turning in its own "socket" (``--spin`` degrees), and adds loose vertices (in no face)
to the target at known normal offsets from faces one bone moves rigidly. Per case (the
built-in creature, then the variety creatures ``variety: true`` of the given seeds):

- ``piece``: the piece's worst centroid error over the frames, % of the target's
  bounding-box diagonal, after removing the best translation of the main body (target
  <= 1 %), for both ways of placing a piece: ``ride`` (on the body it sits on; the
  default) and ``source`` (its paired source vertices' displacement);
- ``loose``: the loose vertices' worst error, % of the diagonal (target <= 2 %);
- ``overhead``: the extra setup time (assembly, factorization, the pieces' anchors) and
  time per frame of a plain deformation transfer with the piece and loose vertices, over
  the same creature without them (best of ``REPEATS``);
- ``ebdt``: the same piece and loose errors through ``ebdt transfer --method ebdt``
  (files, the packaged graph, examples = the truth at two key frames; ``ride`` and
  ``source`` + ``reconstruct.params.pieces=placement``).

The last line is the worst over every case, ``ride`` and ``source``.

    python bench/pieces.py                        # built-in + variety 1-3 and 100-101
    python bench/pieces.py --seeds 1 2 --frames 24 --no-ebdt
    python bench/pieces.py --markers              # also a marker correspondence (slow)
"""

from __future__ import annotations

import argparse
import contextlib
import io as text_io
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ebdt.nodes import io
from ebdt.nodes.synthetic import Creature, creature
from ebdt.nodes.synthetic.pieces import PiecedCreature, piece_errors, pieced_creature
from ebdt.nodes.transfer import DeformationTransfer, system
from ebdt.runner.cli import main as ebdt_main

REPEATS = 5
"""Timing repeats of a transfer (the best is kept)."""

OPTIONS = {"ride": [], "source": ["transfer.params.pieces=source"]}
"""Ways of placing a piece, and the graph overrides that choose them."""


def worst_errors(c: PiecedCreature, frames: Sequence[np.ndarray]) -> tuple[float, float]:
    """Worst piece centroid and loose vertex errors over frames, % of the diagonal."""
    per_frame = np.array([piece_errors(c, np.asarray(frames[i]), i) for i in range(len(c.truth))])
    piece, loose = 100 * per_frame.max(axis=0)
    return float(piece), float(loose)


def transfer_all(
    c: PiecedCreature | Creature, pairs: np.ndarray | None = None, pieces: str = "ride"
) -> tuple[list[np.ndarray], float, float]:
    """Every frame through ``DeformationTransfer``; the best of ``REPEATS`` setup seconds
    (assembly and factorization afresh each time) and seconds per frame."""
    setup = frame = np.inf
    for _ in range(REPEATS):
        system._SHARED.clear()
        start = time.perf_counter()
        transfer = DeformationTransfer(c.source_ref, c.target, pairs, pieces=pieces)
        middle = time.perf_counter()
        frames = [transfer.transfer(c.source[i]) for i in range(len(c.source))]
        setup = min(setup, middle - start)
        frame = min(frame, (time.perf_counter() - middle) / len(c.source))
    return frames, setup, frame


def marker_pairs(c: PiecedCreature) -> np.ndarray:
    """Triangle pairs from 40 body and a few piece markers (``correspondence.markers``)."""
    from ebdt.nodes.correspondence.fit import fit_source_to_target
    from ebdt.nodes.correspondence.pairing import triangle_correspondence
    from ebdt.nodes.types import Mesh

    chosen = np.concatenate([np.linspace(0, len(c.body) - 1, 40).astype(int), c.piece[::40]])
    fitted = fit_source_to_target(c.source_ref, c.target, np.column_stack([chosen, chosen]))
    return triangle_correspondence(Mesh(fitted, c.source_ref.faces), c.target)


def through_cli(c: PiecedCreature, overrides: list[str]) -> list[np.ndarray]:
    """``ebdt transfer --method ebdt`` on files of the case; the result's frames."""
    with tempfile.TemporaryDirectory() as tmp:
        folder, out = Path(tmp) / "in", Path(tmp) / "out"  # --out not beside the inputs
        io.write_mesh(folder / "source_ref.obj", c.source_ref)
        io.write_mesh(folder / "target.obj", c.target)
        for i in range(len(c.source)):
            io.write_obj(folder / "src" / f"f_{i:03d}.obj", c.source[i], c.source_ref.faces)
        n = len(c.source)
        for i in (n // 4, (3 * n) // 4):
            io.write_obj(folder / "examples" / f"key_{i:03d}.obj", c.truth[i], c.target.faces)
        sets = [a for o in overrides for a in ("--set", o)]
        args = [
            "transfer", "--method", "ebdt", "--source-ref", "source_ref.obj",
            "--source", "src/f_*.obj", "--target", "target.obj", "--examples", "examples",
            "--format", "npz", "--out", str(out), "--no-cache", "--backend", "sequential", "-q",
            *sets,
        ]  # fmt: skip
        err = text_io.StringIO()
        quiet = contextlib.redirect_stdout(text_io.StringIO())
        with contextlib.chdir(folder), contextlib.redirect_stderr(err), quiet:
            try:
                ebdt_main(args)
            except SystemExit as exit:
                if exit.code:
                    raise SystemExit(f"ebdt {' '.join(args)}:\n{err.getvalue()}") from None
        frames = io.read_frames(str(out / "frames.npz"), lazy=False)
        return [np.asarray(frames[i]) for i in sorted(frames)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3, 100, 101])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--loose", type=int, default=20)
    parser.add_argument("--spin", type=float, default=35.0)
    parser.add_argument("--no-ebdt", action="store_true", help="skip the ebdt runs")
    parser.add_argument("--markers", action="store_true", help="also markers (built-in)")
    args = parser.parse_args()
    cases = [("built-in", False, 0)] + [(f"variety {s}", True, s) for s in args.seeds]
    worst: dict[str, list[float]] = {o: [0.0, 0.0] for o in OPTIONS}
    print(
        f"{'case':<12} {'path':<13} {'piece % (ride / source)':>24} "
        f"{'loose % (ride / source)':>24}  overhead vs the creature alone (best of {REPEATS})"
    )
    for label, variety, seed in cases:
        c = pieced_creature(
            seed=seed, variety=variety, frames=args.frames, loose=args.loose, spin=args.spin
        )
        plain = creature(seed=seed, variety=variety, frames=args.frames)
        _, plain_setup, plain_frame = transfer_all(plain)
        runs: dict[str, dict[str, tuple[float, float]]] = {
            "dt identity": {},
            "dt markers": {},
            "ebdt": {},
        }
        pairs = marker_pairs(c) if args.markers and not variety else None
        for option in OPTIONS:
            frames, setup, frame = transfer_all(c, pieces=option)
            if option == "ride":
                overhead = (
                    f"setup {1e3 * (setup - plain_setup):+.0f} ms of {1e3 * plain_setup:.0f}, "
                    f"frame {1e3 * (frame - plain_frame):+.1f} ms of {1e3 * plain_frame:.1f}"
                )
            runs["dt identity"][option] = worst_errors(c, frames)
            if pairs is not None:
                runs["dt markers"][option] = worst_errors(c, transfer_all(c, pairs, option)[0])
            if not args.no_ebdt:
                overrides = OPTIONS[option] + (
                    ["reconstruct.params.pieces=placement"] if option == "source" else []
                )
                runs["ebdt"][option] = worst_errors(c, through_cli(c, overrides))
        for path, result in runs.items():
            if not result:
                continue
            for option, (piece, loose) in result.items():
                worst[option][0] = max(worst[option][0], piece)
                worst[option][1] = max(worst[option][1], loose)
            print(
                f"{label:<12} {path:<13} "
                f"{result['ride'][0]:>11.3f} / {result['source'][0]:<10.3f} "
                f"{result['ride'][1]:>11.3f} / {result['source'][1]:<10.3f}"
                + (f"  {overhead}" if path == "dt identity" else "")
            )
    print(
        f"worst: ride piece={worst['ride'][0]:.3f}% loose={worst['ride'][1]:.3f}%  "
        f"source piece={worst['source'][0]:.3f}% loose={worst['source'][1]:.3f}%"
    )


if __name__ == "__main__":
    main()
