"""Benchmark: bounded memory at scale, the example-based pipeline on a long, dense animation.

Runs ``graphs/ebdt.yaml`` (transfer -> segmentation -> features -> weights -> blend ->
reconstruct -> write) through ``ebdt.runner.run`` on files: the synthetic creature
(``split="center"``: 4 triangles per subdivided quad) with its source animation streamed
to a PC2 point cache one frame at a time (``creature(lazy=True)``: never all frames in
memory), the target reference and the examples as OBJ, the result written as PC2. Each run
is a fresh subprocess with a fresh cache; its peak memory is the largest sum of the
resident set sizes of the process and its worker processes (sampled with psutil every
0.1 s), and ``maxrss`` is the largest single process (``getrusage``). Only the graph run
is timed, not the writing of its input files.

    python bench/scale.py                         # 231k faces, 50 and 500 frames (+ 7k ref)
    python bench/scale.py --faces 30000 --frames 20 100
    python bench/scale.py --only long --timeline rss.jsonl   # one run, RSS samples kept

Targets (issue #5 item 5): peak memory at the longest run <= 1.3 x the shortest; ms per
frame within 1.5x of the small (~10k-face) mesh's figure scaled linearly by faces. The
default size is the issue's: the creature nearest 200k faces is 231,424 faces (115,714
vertices); the reference is the standard 7,232-face creature. The whole bench takes 8-12
minutes on 2 cores (the 500-frame run about 6-8 of them, plus 1.5 to write its inputs).

The graph runs with its own defaults (``--set`` changes them). Segmentation's rigid steps
fit at most ``segmentation.params.rigid_poses`` (24) evenly spaced poses, so their
per-face moments do not grow with the animation either.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import psutil

from ebdt.nodes import io, synthetic

# (resolution, split) -> faces: 7232 * 4^(resolution - 2), twice that with "center".
CONFIGS = [(r, s) for r in range(1, 6) for s in synthetic.SPLITS]
MEM_TARGET, TIME_TARGET = 1.3, 1.5


def faces_of(resolution: int, split: str) -> int:
    """Face count of the creature at ``resolution`` with ``split``."""
    return 7232 * 4**resolution // 16 * (2 if split == "center" else 1)


def nearest_config(faces: int) -> tuple[int, str]:
    """The (resolution, split) whose face count is nearest ``faces`` (in ratio)."""
    return min(CONFIGS, key=lambda c: abs(math.log(faces_of(*c) / faces)))


# ---------------------------------------------------------------------------- child


def write_inputs(folder: Path, resolution: int, split: str, frames: int) -> dict[str, str]:
    """Write the creature's files; returns the graph's --set overrides for them."""
    c = synthetic.creature(frames=frames, resolution=resolution, split=split, lazy=True)
    io.write_mesh(folder / "source_ref.obj", c.source_ref)
    io.write_mesh(folder / "target.obj", c.target)
    for k in c.key_frames:  # the examples: the target's truth at the key frames
        io.write_obj(folder / "examples" / f"frame_{k:04d}.obj", c.examples[k], c.target.faces)
    io.write_pc2(folder / "source.pc2", c.source)  # posed and written one frame at a time
    return {
        "load_source_ref.params.path": str(folder / "source_ref.obj"),
        "load_source.params.pattern": str(folder / "source.pc2"),
        "load_target.params.path": str(folder / "target.obj"),
        "load_examples.params.pattern": str(folder / "examples" / "frame_*.obj"),
        "write.params.format": "pc2",
    }


def child(args: argparse.Namespace) -> None:
    """One measured run (in its own process); prints one JSON line."""
    from ebdt.runner.scheduler import run

    folder = Path(args.work)
    start = time.perf_counter()
    overrides = write_inputs(folder, args.resolution, args.split, args.count)
    prepared = time.perf_counter() - start
    sets = [f"{k}={v}" for k, v in overrides.items()] + list(args.set)
    start = time.perf_counter()
    started = time.time()
    result = run("ebdt", overrides=sets, cache=folder / "cache", out=folder / "out", progress=False)
    seconds = time.perf_counter() - start
    written = io.read_pc2(folder / "out" / "frames.pc2")
    if len(written) != args.count:
        raise SystemExit(f"wrote {len(written)} frames, expected {args.count}")
    nodes = {s.name: round(s.seconds, 2) for s in result.summary.values()}
    report = {"seconds": seconds, "prepare": prepared, "nodes": nodes, "started": started}
    print(json.dumps(report), flush=True)


# ---------------------------------------------------------------------------- parent


def measured(
    resolution: int, split: str, frames: int, extra: list[str], timeline_file: str | None = None
) -> dict[str, Any]:
    """Run ``child`` in a fresh process; its time and peak memory (with its workers)."""
    with tempfile.TemporaryDirectory(prefix="ebdt-scale-") as work:
        command = [sys.executable, __file__, "--child", "--work", work]
        command += ["--resolution", str(resolution), "--split", split, "--count", str(frames)]
        for text in extra:
            command += ["--set", text]
        process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
        peak = {"total": 0, "largest": 0, "processes": 0}
        timeline: list[tuple[float, list[int]]] = []  # (time.time(), RSS of each process)
        done = threading.Event()

        def sample() -> None:
            root = psutil.Process(process.pid)
            while not done.is_set():
                with contextlib.suppress(psutil.Error):
                    sizes = []
                    for p in [root, *root.children(recursive=True)]:
                        with contextlib.suppress(psutil.Error):
                            sizes.append(p.memory_info().rss)
                    peak["total"] = max(peak["total"], sum(sizes))
                    peak["largest"] = max(peak["largest"], max(sizes, default=0))
                    peak["processes"] = max(peak["processes"], len(sizes))
                    timeline.append((round(time.time(), 2), sizes))
                done.wait(0.1)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        output = process.stdout.read()
        # wait4: this child's own rusage (its largest process, workers included once reaped)
        _, status, usage = os.wait4(process.pid, 0)
        process.returncode = os.waitstatus_to_exitcode(status)
        done.set()
        sampler.join()
        if process.returncode != 0:
            raise SystemExit(f"run failed ({process.returncode}): {' '.join(command)}")
    report = json.loads(output.strip().splitlines()[-1])
    report["by_node"] = peaks_by_node(report, timeline)
    if timeline_file:
        with open(timeline_file, "a") as handle:
            handle.write(json.dumps({"frames": frames, "report": report, "rss": timeline}) + "\n")
    report["peak_rss_mb"] = peak["total"] / 2**20
    report["largest_mb"] = peak["largest"] / 2**20
    report["processes"] = peak["processes"]
    report["maxrss_mb"] = usage.ru_maxrss / 1024  # kilobytes on Linux
    report["ms_per_frame"] = 1000 * report["seconds"] / frames
    return report


def peaks_by_node(report: dict[str, Any], timeline: list[tuple[float, list[int]]]) -> str:
    """``node total/main`` peak MB while each node ran (nodes run one after the other)."""
    starts, clock = [], report["started"]
    for name, seconds in report["nodes"].items():
        starts.append((name, clock))
        clock += seconds
    peaks: dict[str, tuple[int, int]] = {}
    for stamp, sizes in timeline:
        running = [name for name, start in starts if start <= stamp]
        if running and sizes:
            total, main = peaks.get(running[-1], (0, 0))
            peaks[running[-1]] = (max(total, sum(sizes)), max(main, sizes[0]))
    return " ".join(f"{n} {t / 2**20:.0f}/{m / 2**20:.0f}" for n, (t, m) in peaks.items())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--faces", type=int, default=200_000, help="about this many faces")
    parser.add_argument("--frames", type=int, nargs=2, default=[50, 500], metavar=("SHORT", "LONG"))
    parser.add_argument("--small-faces", type=int, default=10_000, help="the reference mesh")
    parser.add_argument("--set", action="append", default=[], help="graph override")
    parser.add_argument("--timeline", help="append each run's RSS samples (JSON lines) here")
    parser.add_argument("--only", choices=["small", "short", "long"], help="one run only")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--work", help=argparse.SUPPRESS)
    parser.add_argument("--resolution", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--split", help=argparse.SUPPRESS)
    parser.add_argument("--count", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args)
        return
    short, long = args.frames
    load = os.getloadavg()[0]
    print(f"# {os.cpu_count()} cores, load average {load:.1f} (other work slows the figures)")
    if args.set:
        print("# overrides: " + " ".join(args.set))
    runs = {}
    for label, faces, frames in (
        ("small", args.small_faces, short),
        ("short", args.faces, short),
        ("long", args.faces, long),
    ):
        if args.only not in (None, label):
            continue
        resolution, split = nearest_config(faces)
        r = measured(resolution, split, frames, args.set, args.timeline)
        r["faces"] = faces_of(resolution, split)
        runs[label] = r
        print(
            f"faces={r['faces']} frames={frames} ms_per_frame={r['ms_per_frame']:.1f} "
            f"peak_rss_mb={r['peak_rss_mb']:.0f} (largest process {r['largest_mb']:.0f} MB of "
            f"{r['processes']}, maxrss {r['maxrss_mb']:.0f} MB; inputs written in "
            f"{r['prepare']:.0f} s)\n  node seconds: "
            + " ".join(f"{n} {v}" for n, v in r["nodes"].items())
            + f"\n  peak MB while each node ran, all processes/main: {r['by_node']}",
            flush=True,
        )
    if args.only:
        return
    small, big = runs["small"], runs["long"]
    mem_ratio = big["peak_rss_mb"] / runs["short"]["peak_rss_mb"]
    expected = small["ms_per_frame"] * big["faces"] / small["faces"]
    time_ratio = big["ms_per_frame"] / expected
    print(
        f"memory: peak at {long} frames / at {short} frames = {mem_ratio:.2f} "
        f"(target <= {MEM_TARGET}): {'PASS' if mem_ratio <= MEM_TARGET else 'FAIL'}"
    )
    print(
        f"time: {big['ms_per_frame']:.1f} ms/frame / ({small['ms_per_frame']:.1f} ms x "
        f"{big['faces']}/{small['faces']} faces = {expected:.1f}) = {time_ratio:.2f} "
        f"(target <= {TIME_TARGET}): {'PASS' if time_ratio <= TIME_TARGET else 'FAIL'}"
    )
    print(
        f"faces={big['faces']} frames={long} ms_per_frame={big['ms_per_frame']:.1f} "
        f"peak_rss_mb={big['peak_rss_mb']:.0f} mem_ratio={mem_ratio:.2f} "
        f"time_ratio={time_ratio:.2f}"
    )


if __name__ == "__main__":
    main()
