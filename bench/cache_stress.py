"""Runs sharing one cache folder hold: mixed ``ebdt transfer`` runs at once, repeated.

Each round starts ``--runs`` runs (methods dt, ebdt, pyun, ebdt, ... in turn) at the same
time on one fresh cache folder and waits for them; a run holds when it exits 0. Prints
the count held and, for every run that failed, its last line of error:

    python bench/cache_stress.py                 # 4 runs at once, 10 rounds
    python bench/cache_stress.py --rounds 2 --runs 4 --data FOLDER

``--data`` is a folder with ``source_ref.obj``, ``source/frame_*.obj``, ``target.obj`` and
``examples/``; without it the synthetic creature (8 frames) is written to a temporary one.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

METHODS = ("dt", "ebdt", "pyun", "ebdt")


def write_creature(folder: Path, frames: int = 8, examples: list[int] | None = None) -> Path:
    """The synthetic creature (``frames`` frames, examples at the given frames or its
    default ones) as the files ``--data`` names; returns ``folder``."""
    from ebdt.nodes import io, synthetic

    c = synthetic.creature(frames=frames, resolution=1, examples=examples)
    io.write_mesh(folder / "source_ref.obj", c.source_ref)
    io.write_mesh(folder / "target.obj", c.target)
    for n in c.source:
        io.write_obj(folder / "source" / f"frame_{n:03d}.obj", c.source[n], c.source_ref.faces)
    for n in c.examples:
        io.write_obj(folder / "examples" / f"frame_{n:03d}.obj", c.examples[n], c.target.faces)
    return folder


def command(data: Path, method: str, out: Path, cache: Path) -> list[str]:
    """The ``ebdt transfer`` command line of one run."""
    args = [sys.executable, "-m", "ebdt.runner.cli", "transfer"]
    args += ["--source-ref", str(data / "source_ref.obj"), "--target", str(data / "target.obj")]
    args += ["--source", str(data / "source" / "frame_*.obj"), "--method", method]
    args += ["--out", str(out), "--cache", str(cache)]
    return args if method == "dt" else [*args, "--examples", str(data / "examples")]


def stress(data: Path, work: Path, rounds: int, runs: int) -> tuple[int, list[str]]:
    """(runs that held, one line per run that failed) over ``rounds`` rounds of ``runs``
    runs at once, each round on a fresh cache folder under ``work``."""
    held, failures = 0, []
    for round_ in range(rounds):
        cache = work / f"cache-{round_}"
        started = []
        for index in range(runs):
            method = METHODS[index % len(METHODS)]
            out = work / f"out-{round_}-{index}"
            started.append(
                (
                    method,
                    subprocess.Popen(
                        command(data, method, out, cache),
                        stdout=subprocess.DEVNULL,
                        stderr=subprocess.PIPE,
                        text=True,
                    ),
                )
            )
        for method, process in started:
            _, err = process.communicate(timeout=600)
            if process.returncode == 0:
                held += 1
            else:
                lines = err.strip().splitlines() or ["(no message)"]
                last = next((x for x in lines if x.startswith("error")), lines[-1])
                failures.append(f"round {round_} {method}: exit {process.returncode}: {last}")
    return held, failures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--runs", type=int, default=4)
    parser.add_argument("--data", type=Path, help="input folder (default: the creature)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="ebdt-stress-") as temporary:
        work = Path(temporary)
        data = args.data or write_creature(work / "data")
        start = time.perf_counter()
        held, failures = stress(data, work, args.rounds, args.runs)
        seconds = time.perf_counter() - start
    total = args.rounds * args.runs
    print(
        f"held {held} of {total} runs ({args.runs} at once on one folder, {args.rounds} rounds, "
        f"{seconds:.0f} s)"
    )
    for line in failures:
        print(f"  {line}")
    raise SystemExit(0 if held == total else 1)


if __name__ == "__main__":
    main()
