"""Memoization figures on the demo pipeline: cold run, identical rerun, one-parameter change.

    python bench/cache.py [--frames 24] [--backend loky] [--jobs 2]

Prints the seconds of each run, the nodes each one computed, the same cold/warm pair
through the command line (``ebdt run demo`` in a fresh process: what a user waits for,
interpreter start and imports included), and as its last line
``cold_s=… warm_s=… warm_ratio=… changed_s=… cli_cold_s=… cli_warm_s=… cli_ratio=…``;
the issue's target is warm_ratio ≤ 0.10.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ebdt.runner import run


def timed_run(overrides: list[str], cache: Path, out: Path, backend: str, jobs: int):
    """Run the demo graph; return (seconds, nodes that computed anything)."""
    start = time.perf_counter()
    result = run(
        "demo",
        overrides=overrides,
        cache=cache,
        out=out,
        backend=backend,
        jobs=jobs,
        progress=False,
    )
    seconds = time.perf_counter() - start
    rows = result.summary_json()["nodes"]
    return seconds, sorted(name for name, row in rows.items() if row["computed"])


def timed_cli(arguments: list[str]) -> float:
    """Seconds of one ``ebdt`` command in a fresh Python process."""
    start = time.perf_counter()
    command = [sys.executable, "-m", "ebdt.runner.cli", *arguments]
    subprocess.run(command, check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--backend", default="loky")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    base = [f"creature.params.frames={args.frames}"]
    with tempfile.TemporaryDirectory() as folder:
        cache, out = Path(folder) / "cache", Path(folder) / "out"
        cold, cold_nodes = timed_run(base, cache, out, args.backend, args.jobs)
        warm, warm_nodes = timed_run(base, cache, out, args.backend, args.jobs)
        changed, changed_nodes = timed_run(
            [*base, "weights.params.beta=2"], cache, out, args.backend, args.jobs
        )
        cli = [
            "run",
            "demo",
            "--quiet",
            "--cache",
            f"{folder}/cli-cache",
            "--out",
            f"{folder}/cli-out",
            "--set",
            base[0],
            "--backend",
            args.backend,
            "--jobs",
            str(args.jobs),
        ]
        cli_cold, cli_warm = timed_cli(cli), timed_cli(cli)
    print(f"cold run        {cold:7.2f} s  computed {len(cold_nodes)} nodes")
    print(f"identical rerun {warm:7.2f} s  computed {warm_nodes or 'nothing'}")
    print(f"beta changed    {changed:7.2f} s  computed {', '.join(changed_nodes)}")
    print(f"command line    {cli_cold:7.2f} s cold, {cli_warm:.2f} s warm (fresh processes)")
    print(
        f"cold_s={cold:.2f} warm_s={warm:.2f} warm_ratio={warm / cold:.3f} "
        f"changed_s={changed:.2f} cli_cold_s={cli_cold:.2f} cli_warm_s={cli_warm:.2f} "
        f"cli_ratio={cli_warm / cli_cold:.3f}"
    )


if __name__ == "__main__":
    main()
