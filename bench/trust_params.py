"""Inputs that claim to be huge, for the parser of parameters: each case in a fresh
``ebdt`` process, its peak memory and seconds.

    python bench/trust_params.py [--memory-mb 2000] [--timeout 120]

Cases: a YAML alias bomb of 7 and 9 levels in a graph file (``ebdt validate``) and in a
``--set`` value, ``--set`` values nested 10 000 deep and containing themselves, and
``ebdt run`` of a 4-frame graph with ``--frames 0:50000000`` and
``--frames 0:10000000000``. Each case must end with its expected exit status (2: refused
in one line; 0: run) within ``TARGET_SECONDS`` of CPU time (user + system: on a shared,
loaded machine the wall time measures the others' work; it is printed too) and
``TARGET_MB`` of peak resident memory (``ru_maxrss``), both of that child alone, from
``os.wait4``. The whole process is measured: interpreter start, imports and the graph's
node plugins (about 0.8 s of CPU for ``ebdt validate demo``). Each child is limited to
``--memory-mb`` of address space and ``--timeout`` seconds, so that a regression fails
instead of taking the machine.

Prints one row per case (``case  exit  cpu_s  wall_s  peak_MB  held``) and a last line
``cases=N held=M PASS|FAIL``. ``bench/trust.py`` calls ``measure()`` for the rows.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

TARGET_SECONDS = 2.0
TARGET_MB = 200.0

SMALL_GRAPH = """\
nodes:
  creature:
    node: synthetic.creature
    params: {frames: 4, resolution: 1}
  correspondence:
    node: correspondence.identity
    inputs: {source: creature.source_ref, target: creature.target}
  transfer:
    node: transfer.sumner
    inputs:
      source_ref: creature.source_ref
      source: creature.source
      target: creature.target
      correspondence: correspondence.correspondence
outputs: {result: transfer}
"""


@dataclass
class Case:
    """One command: its name, ``ebdt`` arguments and the exit status it must end with."""

    name: str
    args: list[str]
    status: int


@dataclass
class Row:
    """What one case did: exit status (None: killed at the timeout), CPU and wall
    seconds, peak resident MB."""

    case: Case
    status: int | None
    cpu_seconds: float
    wall_seconds: float
    peak_mb: float
    stderr: str

    @property
    def held(self) -> bool:
        """Ended as expected within the targets."""
        return (
            self.status == self.case.status
            and self.cpu_seconds <= TARGET_SECONDS
            and self.peak_mb <= TARGET_MB
        )


def alias_bomb(levels: int, indent: str = "") -> str:
    """``levels`` anchored lists of nine aliases each of the one before (9**levels)."""
    lines = [f'{indent}a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels + 1):
        lines.append(f"{indent}a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def cases(folder: Path) -> list[Case]:
    """The cases, their files written into ``folder``."""
    (folder / "small.yaml").write_text(SMALL_GRAPH)
    found = []
    for levels in (7, 9):
        bomb = folder / f"bomb{levels}.yaml"
        bomb.write_text(
            "nodes:\n  c:\n    node: synthetic.creature\n    params:\n      x:\n"
            + alias_bomb(levels, " " * 8)
        )
        found.append(Case(f"yaml_bomb_{levels}_levels", ["validate", str(bomb)], 2))
    flow = "{" + alias_bomb(9).strip().replace("\n", ", ") + "}"
    value = ["validate", "demo", "--set"]
    found += [
        Case("set_alias_bomb_9_levels", [*value, f"weights.params.beta={flow}"], 2),
        Case("set_nested_10000", [*value, "weights.params.beta=" + "[" * 10_000], 2),
        Case("set_contains_itself", [*value, "weights.params.beta=&a [*a]"], 2),
    ]
    run = ["run", str(folder / "small.yaml"), "--no-cache", "--backend", "sequential", "-q"]
    found += [
        Case("frames_0_50000000", [*run, "--frames", "0:50000000"], 0),
        Case("frames_0_10000000000", [*run, "--frames", "0:10000000000"], 0),
    ]
    return found


def run_case(case: Case, cwd: Path, memory_mb: int, timeout: float) -> Row:
    """``case`` in a fresh ``python -m ebdt.runner.cli`` process limited to
    ``memory_mb`` of address space and ``timeout`` seconds."""

    def limit() -> None:
        size = memory_mb * 2**20
        resource.setrlimit(resource.RLIMIT_AS, (size, size))

    command = [sys.executable, "-m", "ebdt.runner.cli", *case.args]
    with tempfile.TemporaryFile("w+") as stderr:
        start = time.perf_counter()
        child = subprocess.Popen(
            command, cwd=cwd, stdout=subprocess.DEVNULL, stderr=stderr, preexec_fn=limit
        )
        status: int | None = None
        while True:
            pid, wait_status, usage = os.wait4(child.pid, os.WNOHANG)
            if pid:
                status = os.waitstatus_to_exitcode(wait_status)
                break
            if time.perf_counter() - start > timeout:
                child.kill()
                _, _, usage = os.wait4(child.pid, 0)
                break
            time.sleep(0.01)
        wall = time.perf_counter() - start
        child.returncode = status if status is not None else -9  # reaped: Popen must not wait
        stderr.seek(0)
        text = stderr.read()
    cpu = usage.ru_utime + usage.ru_stime
    return Row(case, status, cpu, wall, usage.ru_maxrss / 1024, text)  # ru_maxrss: KiB


def measure(memory_mb: int = 2000, timeout: float = 120) -> list[Row]:
    """Every case run once, each in a fresh process; the rows in case order."""
    with tempfile.TemporaryDirectory(prefix="ebdt-trust-params-") as name:
        folder = Path(name)
        return [run_case(case, folder, memory_mb, timeout) for case in cases(folder)]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--memory-mb", type=int, default=2000, help="address space per case")
    parser.add_argument("--timeout", type=float, default=120, help="seconds per case")
    args = parser.parse_args(argv)
    rows = measure(args.memory_mb, args.timeout)
    print(f"{'case':28} {'exit':>6} {'cpu_s':>6} {'wall_s':>6} {'peak_MB':>8}  held")
    for row in rows:
        shown = "killed" if row.status is None else str(row.status)
        print(
            f"{row.case.name:28} {shown:>6} {row.cpu_seconds:6.2f} {row.wall_seconds:6.2f} "
            f"{row.peak_mb:8.1f}  "
            f"{'yes' if row.held else 'NO'}"
        )
        if row.status != row.case.status:
            last = row.stderr.strip().splitlines()[-1:] or [""]
            print(f"    expected exit {row.case.status}: {last[0][:200]}")
    held = sum(row.held for row in rows)
    print(f"cases={len(rows)} held={held} {'PASS' if held == len(rows) else 'FAIL'}")
    return 0 if held == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
