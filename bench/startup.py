"""Start-up figures: ``ebdt --help`` and fully cached ``ebdt run demo`` / ``ebdt transfer``.

    python bench/startup.py [--repeat 5] [--frames 24] [--no-bytecode]

Every figure is the minimum over ``--repeat`` fresh processes (the machine's other work
slows runs unevenly; the minimum is the cost itself). Python's bytecode is cached, as in
an installed copy: the processes write and read it in a temporary folder
(``PYTHONPYCACHEPREFIX``; the first, cold run fills it), whatever
``PYTHONDONTWRITEBYTECODE`` says; ``--no-bytecode`` measures every module compiled from
its source in every process instead. It prints, for each command:

- ``wall``: the whole command, from the console script's start to its exit;
- ``start+imports``: interpreter start and every import the command does, those its
  functions do lazily included (a graph's node modules are imported while it loads):
  the wall time of a bare ``python -c pass`` plus the import time the command adds to
  it, from ``python -X importtime`` (the sum of its outermost imports, less those of
  ``python -c pass``; importtime's own bookkeeping overstates it by a few percent);
- the heavy libraries (``HEAVY``) the command imported, from the same importtime log.

The cached commands run on a cache filled by one cold run first: ``ebdt run demo`` (the
synthetic creature, ``--frames`` frames) and ``ebdt transfer`` (plain deformation transfer
of the creature written to OBJ files), each into a fresh output folder every time, so
that every output file is copied out of the cache again. The last line is
``help_s=… run_start_s=… run_wall_s=… transfer_start_s=… transfer_wall_s=… PASS|FAIL``;
the target (issue #10 item 6) is ``ebdt --help`` and the start of both cached commands
(interpreter start and imports) ≤ 0.5 s each.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

TARGET = 0.5
"""Seconds: the most ``ebdt --help`` and a cached command may spend starting."""

HEAVY = ("scipy", "networkx", "joblib", "trimesh", "dask", "pxr", "bpy", "matplotlib", "yaml")
"""Libraries whose import a cached run should not need (or, for yaml, needs and pays)."""

_IMPORT_LINE = re.compile(r"^import time:\s+\d+ \|\s+(\d+) \| ( *)(\S+)\s*$")


@dataclass
class Figures:
    """The fastest of a command's repeats: wall seconds, start seconds, heavy imports."""

    wall: float = float("inf")
    start: float = float("inf")
    heavy: set[str] = field(default_factory=set)


def ebdt_command() -> list[str]:
    """The ``ebdt`` console script beside this interpreter (else the same entry point)."""
    script = Path(sys.executable).with_name("ebdt")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-c", "from ebdt.runner.cli import main; main()"]


def environment(bytecode: Path | None) -> None:
    """Let the processes started from here cache their bytecode in the folder
    ``bytecode`` (None: compile every module from its source in every process)."""
    if bytecode is None:
        os.environ["PYTHONDONTWRITEBYTECODE"] = "1"
        os.environ.pop("PYTHONPYCACHEPREFIX", None)
    else:
        os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
        os.environ["PYTHONPYCACHEPREFIX"] = str(bytecode)


def wall_seconds(command: list[str]) -> float:
    """Seconds of ``command`` in a fresh process (its output discarded)."""
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def import_log(arguments: list[str]) -> tuple[float, set[str]]:
    """(seconds of imports, top-level packages imported) of ``python -X importtime``
    running ``arguments`` (after ``python``), from its log on stderr."""
    command = [sys.executable, "-X", "importtime", *arguments]
    done = subprocess.run(command, check=True, capture_output=True, text=True)
    total, packages = 0, set()
    for line in done.stderr.splitlines():
        match = _IMPORT_LINE.match(line)
        if match is None:
            continue
        cumulative, indent, name = match.groups()
        packages.add(name.split(".")[0])
        if not indent:  # an outermost import: the nested ones are in its cumulative time
            total += int(cumulative)
    return total / 1e6, packages


def measure(arguments: list[str], repeat: int, fresh: Path | None, bare: float) -> Figures:
    """Figures of ``ebdt ARGUMENTS``; ``fresh`` (an output folder) is removed before each
    run, so that the cached outputs are copied out every time."""
    entry = "import sys; from ebdt.runner.cli import main; sys.argv[0] = 'ebdt'; main()"
    bare_imports, _ = import_log(["-c", "pass"])
    figures = Figures()
    for _ in range(repeat):
        if fresh is not None:
            shutil.rmtree(fresh, ignore_errors=True)
        figures.wall = min(figures.wall, wall_seconds([*ebdt_command(), *arguments]))
        if fresh is not None:
            shutil.rmtree(fresh, ignore_errors=True)
        imports, packages = import_log(["-c", entry, *arguments])
        figures.start = min(figures.start, bare + max(imports - bare_imports, 0.0))
        figures.heavy |= packages & set(HEAVY)
    return figures


def write_transfer_inputs(folder: Path, frames: int) -> list[str]:
    """The creature as OBJ files in ``folder``; the ``ebdt transfer`` options naming them."""
    from ebdt.nodes import io, synthetic

    creature = synthetic.creature(frames=frames)
    io.write_mesh(folder / "source_ref.obj", creature.source_ref)
    io.write_mesh(folder / "target.obj", creature.target)
    for n in creature.source:
        io.write_obj(folder / f"frame_{n:03d}.obj", creature.source[n], creature.source_ref.faces)
    return [
        "--source-ref",
        str(folder / "source_ref.obj"),
        "--source",
        str(folder / "frame_*.obj"),
        "--target",
        str(folder / "target.obj"),
    ]


def show(label: str, figures: Figures) -> None:
    """One line of figures."""
    heavy = ", ".join(sorted(figures.heavy)) or "none"
    print(
        f"{label:<18} wall {figures.wall:5.2f} s  start+imports {figures.start:5.2f} s  "
        f"heavy imports: {heavy}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="fresh processes per figure")
    parser.add_argument("--frames", type=int, default=24, help="frames of the cached runs")
    parser.add_argument(
        "--no-bytecode", action="store_true", help="compile every module in every process"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        environment(None if args.no_bytecode else folder / "bytecode")
        mode = "compiled in every process" if args.no_bytecode else "bytecode cached"
        print(f"# {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}, {mode}")
        cache = ["--cache", str(folder / "cache"), "--quiet"]
        run = ["run", "demo", "--set", f"creature.params.frames={args.frames}", *cache]
        subprocess.run([*ebdt_command(), *run, "--out", str(folder / "cold")], check=True)
        bare = min(wall_seconds([sys.executable, "-c", "pass"]) for _ in range(args.repeat))
        print(f"python -c pass     wall {bare:5.2f} s")
        help_figures = measure(["--help"], args.repeat, None, bare)
        show("ebdt --help", help_figures)
        run_figures = measure(
            [*run, "--out", str(folder / "out")], args.repeat, folder / "out", bare
        )
        show("cached run demo", run_figures)
        (folder / "inputs").mkdir()
        transfer = ["transfer", *write_transfer_inputs(folder / "inputs", args.frames), *cache]
        cold = [*transfer, "--out", str(folder / "cold-transfer")]
        subprocess.run([*ebdt_command(), *cold], check=True, stdout=subprocess.DEVNULL)
        transfer_figures = measure(
            [*transfer, "--out", str(folder / "transfer")], args.repeat, folder / "transfer", bare
        )
        show("cached transfer", transfer_figures)
    starts = (help_figures.wall, run_figures.start, transfer_figures.start)
    verdict = "PASS" if max(starts) <= TARGET else "FAIL"
    print(
        f"help_s={help_figures.wall:.2f} run_start_s={run_figures.start:.2f} "
        f"run_wall_s={run_figures.wall:.2f} transfer_start_s={transfer_figures.start:.2f} "
        f"transfer_wall_s={transfer_figures.wall:.2f} target_s={TARGET} {verdict}"
    )


if __name__ == "__main__":
    main()
