"""Benchmark: the example-based pipeline at production sizes, time, memory and cache.

Runs ``graphs/ebdt.yaml`` (transfer -> segmentation -> features -> weights -> blend ->
reconstruct -> write) through ``ebdt.runner.run`` on files: the synthetic creature
(``split="center"``: 4 triangles per subdivided quad) with its source animation streamed
to a PC2 point cache one frame at a time (``creature(lazy=True)``: never all frames in
memory), the target reference and the examples as OBJ, the result written as PC2. Each run
is a fresh subprocess with a fresh cache; its peak memory is the largest sum of the
resident set sizes of the process and its worker processes (sampled with psutil every
0.1 s), and ``maxrss`` is the largest single process (``getrusage``). Only the graph run
is timed, not the writing of its input files.

For every size (14k and 56k faces; 231k with ``--large``) it runs the graph with
``--jobs 1`` and ``--jobs 2`` (``--repeat`` times, interleaved: the machine's other work
slows runs unevenly) and prints the segmentation's seconds, every per-frame node's
milliseconds per frame (one-time setup included) and their sum (the chain), the chain's
per-frame part alone (setup excluded: what parallelism over frames can divide; the
setups of transfer, blend and reconstruct run once, in the main process, serially: with
the default ``fork`` backend the processes that share the frames inherit them), the
whole run, peak
memory and the cache's bytes per node (against the bytes of the output frames' vertices,
float64); then the jobs 2 against 1 speed-up of the chain, of its per-frame part and of
the whole run, from the fastest (min) and the median runs. Then, at the largest size, two
runs on worker processes (``run(adaptive=False)``, so that both have the same
processes), of ``--frames`` and of ``--long`` frames, check that memory does not grow with
the animation (peak at the long run <= 1.3 x the short one), and last comes one summary
line.

    python bench/scale.py                       # 14k, 56k faces x 50 frames, 500-frame check
    python bench/scale.py --large               # also 231k faces (about 10 more minutes)
    python bench/scale.py --faces 14000 --frames 20 --long 0    # one size, no memory check
    python bench/scale.py --faces 56000 --long 0 --repeat 3     # jobs 1 vs 2, min / median
    python bench/scale.py --faces 231000 --long 500 --timeline rss.jsonl

For every size it also times, in the same invocation (the parent process, between the
runs), the yardstick of ``bench/chain.py``: a plain scipy deformation transfer of the same
creature and frame count, its factorization included (it is part of a DT run), then per
frame the gradients, the right-hand side and one back-substitution; and it prints the
whole run (``--jobs 1`` and the last jobs count, fastest) against it (issue #10 item 4:
<= 5x at 56k faces, goal 2x).

Targets: memory ratio <= 1.3 (issue #5); segmentation linear in the faces (issue #10
item 2: <= 4.5x from 14k to 56k faces, <= 3 s at 56k, <= 30 s at 231k); the per-frame chain
>= 1.6x faster with 2 jobs at >= 56k faces (item 3, checked on the minima of its
per-frame part, the factorizations and other one-time setups excluded; the figure with
them is printed beside it; on runs of ``--parallel-frames`` frames, 200 by default, of
their own: each per-frame node's fork, its serial first frame and the pages its
processes fault in after the fork cost about 25 ms, a tenth of the frames' time at 50
frames, so the 50-frame ratio is printed but not checked); per-frame
time linear in the faces (<= 1.5x the smallest size's scaled by faces); the cache <= 3x
the output frames' vertices, and <= 1.5 GB at 231k faces x 500 frames (item 5).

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
import statistics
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
SEGMENT_SCALING, SEGMENT_56K, SEGMENT_231K = 4.5, 3.0, 30.0  # issue #10 item 2
SIZES, LARGE = [14_000, 56_000], 231_000
PARALLEL_FACES, PARALLEL_TARGET = 56_000, 1.6  # issue #10 item 3: jobs 2 against jobs 1
PARALLEL_FRAMES = 200  # ... on a run of this many frames (a node's fork costs ~25 ms)
WHOLE_FACES, WHOLE_TARGET = 56_000, 5.0  # issue #10 item 4: whole run / yardstick
CACHE_TARGET, CACHE_LARGE_BYTES = 3.0, 1.5e9  # item 5: x the frames; 231k x 500 frames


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
    from ebdt.runner.cache import Cache
    from ebdt.runner.scheduler import run

    folder = Path(args.work)
    start = time.perf_counter()
    # the inputs in a folder of their own: the output folder may not lie inside theirs
    overrides = write_inputs(folder / "inputs", args.resolution, args.split, args.count)
    prepared = time.perf_counter() - start
    sets = [f"{k}={v}" for k, v in overrides.items()] + list(args.set)
    start = time.perf_counter()
    started = time.time()
    result = run(
        "ebdt",
        overrides=sets,
        cache=folder / "cache",
        out=folder / "out",
        progress=False,
        jobs=args.jobs,
        adaptive=not args.workers,
    )
    seconds = time.perf_counter() - start
    written = io.read_pc2(folder / "out" / "frames.pc2")
    if len(written) != args.count:
        raise SystemExit(f"wrote {len(written)} frames, expected {args.count}")
    nodes = {s.name: round(s.seconds, 3) for s in result.summary.values()}
    setups = {s.name: round(s.setup_seconds, 3) for s in result.summary.values() if s.per_frame}
    per_frame = [s.name for s in result.summary.values() if s.per_frame]
    info = Cache(folder / "cache").info()
    report = {
        "seconds": seconds,
        "prepare": prepared,
        "nodes": nodes,
        "setups": setups,
        "per_frame": per_frame,
        "started": started,
        "cache_bytes": info["bytes"],
        "cache_nodes": {n: r["bytes"] for n, r in info["nodes"].items()},
        "frame_bytes": int(written[written.numbers[0]].nbytes) * len(written),
    }
    print(json.dumps(report), flush=True)


# ---------------------------------------------------------------------------- parent


def measured(
    resolution: int,
    split: str,
    frames: int,
    jobs: int,
    extra: list[str],
    timeline_file: str | None = None,
    workers: bool = False,
) -> dict[str, Any]:
    """Run ``child`` in a fresh process; its time and peak memory (with its workers).

    ``workers``: per-frame nodes always on worker processes (``run(adaptive=False)``)."""
    with tempfile.TemporaryDirectory(prefix="ebdt-scale-") as work:
        command = [sys.executable, __file__, "--child", "--work", work]
        command += ["--resolution", str(resolution), "--split", split, "--count", str(frames)]
        command += ["--jobs", str(jobs)] + (["--workers"] if workers else [])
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
            line = {"frames": frames, "jobs": jobs, "report": report, "rss": timeline}
            handle.write(json.dumps(line) + "\n")
    report["peak_rss_mb"] = peak["total"] / 2**20
    report["largest_mb"] = peak["largest"] / 2**20
    report["processes"] = peak["processes"]
    report["maxrss_mb"] = usage.ru_maxrss / 1024  # kilobytes on Linux
    report["ms_per_frame"] = 1000 * report["seconds"] / frames
    report["frames"], report["jobs"], report["workers"] = frames, jobs, workers
    report["faces"] = faces_of(resolution, split)
    report["chain_ms"] = sum(1000 * report["nodes"][n] / frames for n in report["per_frame"])
    setups = report.get("setups", {})
    report["setup_s"] = sum(setups.get(n, 0.0) for n in report["per_frame"])
    report["frames_ms"] = report["chain_ms"] - 1000 * report["setup_s"] / frames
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


def mb(count: float) -> str:
    """Bytes as MB, one decimal."""
    return f"{count / 2**20:.1f} MB"


def describe(r: dict[str, Any]) -> str:
    """The lines printed for one run."""
    frames, nodes = r["frames"], r["nodes"]
    mode = " (workers)" if r["workers"] else ""
    per_frame = " ".join(f"{n} {1000 * nodes[n] / frames:.1f}" for n in r["per_frame"])
    whole = " ".join(f"{n} {v:.2f}" for n, v in nodes.items() if n not in r["per_frame"])
    cache = " ".join(
        f"{n} {mb(b)}" for n, b in sorted(r["cache_nodes"].items(), key=lambda item: -item[1])
    )
    return (
        f"  jobs={r['jobs']}{mode} frames={frames}: whole run {r['seconds']:.1f} s "
        f"({r['ms_per_frame']:.1f} ms/frame), "
        f"segmentation {nodes.get('segmentation', 0.0):.2f} s, per-frame chain "
        f"{r['chain_ms']:.1f} ms/frame ({r['frames_ms']:.1f} without its setups of "
        f"{r['setup_s']:.2f} s), peak_rss_mb={r['peak_rss_mb']:.0f} (largest process "
        f"{r['largest_mb']:.0f} MB of {r['processes']}, maxrss {r['maxrss_mb']:.0f} MB; inputs "
        f"written in {r['prepare']:.0f} s)\n"
        f"    ms per frame of the per-frame nodes (setup included): {per_frame}\n"
        f"    seconds of the whole nodes: {whole}\n"
        f"    cache {mb(r['cache_bytes'])} = {r['cache_bytes'] / r['frame_bytes']:.1f}x the "
        f"output frames' vertices ({mb(r['frame_bytes'])}): {cache}\n"
        f"    peak MB while each node ran, all processes/main: {r['by_node']}"
    )


def compare(
    one: list[dict[str, Any]], other: list[dict[str, Any]]
) -> dict[str, tuple[float, float]]:
    """How many times faster ``other``'s runs are than ``one``'s: (ratio of the minima,
    ratio of the medians) for the chain, its per-frame part and the whole run."""
    fields = {"chain": "chain_ms", "chain without setups": "frames_ms", "whole run": "seconds"}
    return {
        what: (
            min(r[field] for r in one) / max(min(r[field] for r in other), 1e-9),
            statistics.median(r[field] for r in one)
            / max(statistics.median(r[field] for r in other), 1e-9),
        )
        for what, field in fields.items()
    }


def print_speedups(
    faces: int, args: argparse.Namespace, frames: int, speedups: dict[str, tuple[float, float]]
) -> None:
    """The jobs N against jobs 1 ratios (min / median) of one size and frame count."""
    print(
        f"  jobs {args.jobs[-1]} against jobs {args.jobs[0]} at {faces} faces x {frames} "
        f"frames ({args.repeat} runs each; min / median):\n"
        + "\n".join(
            f"    {what}: {low:.2f}x / {middle:.2f}x faster"
            for what, (low, middle) in speedups.items()
        ),
        flush=True,
    )


def yardstick_seconds(resolution: int, split: str, frames: int) -> tuple[float, float]:
    """Seconds of ``bench/chain.py``'s plain scipy DT on the creature for ``frames``
    frames, one BLAS thread (as the runs' per-frame work): (total with its factorization,
    the factorization alone). The creature is built outside the timing."""
    sys.path.insert(0, str(Path(__file__).parent))
    import numpy as np
    from chain import Yardstick
    from threadpoolctl import threadpool_limits

    c = synthetic.creature(frames=frames, resolution=resolution, split=split, lazy=True)
    with threadpool_limits(limits=1):
        start = time.perf_counter()
        yardstick = Yardstick(c.source_ref, c.target)
        factorized = time.perf_counter() - start
        total = factorized
        for number in c.source.numbers:
            source = np.asarray(c.source[number])  # posed lazily: not timed
            start = time.perf_counter()
            yardstick.transfer(source)
            total += time.perf_counter() - start
    return total, factorized


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--faces", type=int, nargs="+", default=None, help=f"sizes (default {SIZES})"
    )
    parser.add_argument("--large", action="store_true", help=f"add {LARGE} faces (~10 min)")
    parser.add_argument("--frames", type=int, default=50, help="frames of each size's runs")
    parser.add_argument(
        "--long", type=int, default=500, help="frames of the memory check; 0 = no check"
    )
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2], help="jobs to compare")
    parser.add_argument(
        "--parallel-frames",
        type=int,
        default=PARALLEL_FRAMES,
        help="frames of the jobs 1 / 2 runs of item 3 at >= 56k faces (0 or --frames: those "
        f"of --frames; default {PARALLEL_FRAMES})",
    )
    parser.add_argument(
        "--repeat", type=int, default=1, help="runs of each jobs count, interleaved (min, median)"
    )
    parser.add_argument(
        "--workers", action="store_true", help="per-frame nodes always on worker processes"
    )
    parser.add_argument("--set", action="append", default=[], help="graph override")
    parser.add_argument("--timeline", help="append each run's RSS samples (JSON lines) here")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--work", help=argparse.SUPPRESS)
    parser.add_argument("--resolution", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--split", help=argparse.SUPPRESS)
    parser.add_argument("--count", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        args.jobs = args.jobs[0]
        child(args)
        return
    sizes = sorted(set(args.faces or SIZES + ([LARGE] if args.large else [])))
    load = os.getloadavg()[0]
    print(f"# {os.cpu_count()} cores, load average {load:.1f} (other work slows the figures)")
    if args.set:
        print("# overrides: " + " ".join(args.set))
    runs: dict[tuple[int, int], dict[str, Any]] = {}  # (faces, jobs) -> fastest report
    speedups: dict[int, dict[str, tuple[float, float]]] = {}  # faces -> (min, median) ratios
    yardsticks: dict[int, float] = {}  # faces -> the yardstick's seconds (factorization incl.)
    parallel: dict[int, tuple[int, dict[str, tuple[float, float]]]] = {}  # item 3's runs
    for faces in sizes:
        resolution, split = nearest_config(faces)
        print(f"faces={faces_of(resolution, split)} frames={args.frames}", flush=True)
        repeats: dict[int, list[dict[str, Any]]] = {jobs: [] for jobs in args.jobs}
        for _ in range(max(1, args.repeat)):
            for jobs in args.jobs:  # interleaved: load from other work hits both alike
                r = measured(
                    resolution, split, args.frames, jobs, args.set, args.timeline, args.workers
                )
                repeats[jobs].append(r)
                print(describe(r), flush=True)
        for jobs, reports in repeats.items():
            runs[(faces, jobs)] = min(reports, key=lambda r: r["chain_ms"])
        total, factorized = yardstick_seconds(resolution, split, args.frames)
        yardsticks[faces] = total
        whole = {j: min(r["seconds"] for r in repeats[j]) for j in args.jobs}
        print(
            f"  yardstick (plain scipy DT, bench/chain.py; its factorization of "
            f"{factorized:.2f} s included) for {args.frames} frames: {total:.2f} s; whole run "
            "(fastest) / yardstick: "
            + ", ".join(f"jobs {j} {whole[j]:.1f} s = {whole[j] / total:.2f}x" for j in args.jobs),
            flush=True,
        )
        if len(args.jobs) > 1:
            speedups[faces] = compare(repeats[args.jobs[0]], repeats[args.jobs[-1]])
            print_speedups(faces_of(resolution, split), args, args.frames, speedups[faces])
            parallel[faces] = (args.frames, speedups[faces])
            count = args.parallel_frames
            if faces >= PARALLEL_FACES and count and count != args.frames:
                longer: dict[int, list[dict[str, Any]]] = {jobs: [] for jobs in args.jobs}
                for _ in range(max(1, args.repeat)):
                    for jobs in (args.jobs[0], args.jobs[-1]):
                        r = measured(resolution, split, count, jobs, args.set, None, args.workers)
                        longer[jobs].append(r)
                        print(describe(r), flush=True)
                parallel[faces] = (count, compare(longer[args.jobs[0]], longer[args.jobs[-1]]))
                print_speedups(faces_of(resolution, split), args, count, parallel[faces][1])
    jobs = args.jobs[-1]
    first, last = runs[(sizes[0], args.jobs[0])], runs[(sizes[-1], args.jobs[0])]
    summary = [f"faces={'/'.join(str(runs[(f, jobs)]['faces']) for f in sizes)}"]
    checks = []
    segment = [runs[(f, jobs)]["nodes"].get("segmentation", 0.0) for f in sizes]
    summary.append("segmentation_s=" + "/".join(f"{v:.2f}" for v in segment))
    for f, value in zip(sizes, segment, strict=True):
        limit = {56_000: SEGMENT_56K, LARGE: SEGMENT_231K}.get(f)
        if limit is not None:
            checks.append(
                (f"segmentation at {f} faces {value:.2f} s <= {limit:.0f} s", value <= limit)
            )
    if 14_000 in sizes and 56_000 in sizes:
        ratio = segment[sizes.index(56_000)] / segment[sizes.index(14_000)]
        checks.append(
            (
                f"segmentation 56k / 14k faces = {ratio:.2f} <= {SEGMENT_SCALING}",
                ratio <= SEGMENT_SCALING,
            )
        )
    summary.append(
        "chain_ms_per_frame="
        + ",".join("/".join(f"{runs[(f, j)]['chain_ms']:.1f}" for f in sizes) for j in args.jobs)
        + f" (jobs {','.join(map(str, args.jobs))})"
    )
    if len(args.jobs) > 1:
        for what, label in (("chain", "speedup"), ("chain without setups", "frames_speedup")):
            summary.append(
                f"jobs{jobs}_{label}="
                + "/".join(f"{speedups[f][what][0]:.2f}" for f in sizes)
                + "(min)"
            )
        for f in sizes:
            if f >= PARALLEL_FACES:
                count, ratios_of = parallel[f]
                low = ratios_of["chain without setups"][0]
                whole = ratios_of["chain"][0]
                summary.append(f"jobs{jobs}_frames_speedup_{f // 1000}k_x_{count}={low:.2f}(min)")
                checks.append(
                    (
                        f"per-frame chain (its frames; {whole:.2f}x with its one-time setups) at "
                        f"{f} faces x {count} frames {low:.2f}x faster with jobs {jobs} "
                        f"(min of {args.repeat}) >= {PARALLEL_TARGET}",
                        low >= PARALLEL_TARGET,
                    )
                )
    ratios = [runs[(f, jobs)]["seconds"] / yardsticks[f] for f in sizes]
    summary.append(
        "whole_x_yardstick="
        + "/".join(f"{v:.2f}" for v in ratios)
        + f"(jobs {jobs}, factorization incl.)"
    )
    for f, value in zip(sizes, ratios, strict=True):
        if f == WHOLE_FACES:
            checks.append(
                (
                    f"whole run at {f} faces x {args.frames} frames = {value:.2f}x the yardstick "
                    f"(its factorization included; jobs {jobs}) <= {WHOLE_TARGET}",
                    value <= WHOLE_TARGET,
                )
            )
    cache_ratios = [runs[(f, jobs)]["cache_bytes"] / runs[(f, jobs)]["frame_bytes"] for f in sizes]
    summary.append("cache_x_frames=" + "/".join(f"{v:.1f}" for v in cache_ratios))
    for f, value in zip(sizes, cache_ratios, strict=True):
        checks.append(
            (
                f"cache at {f} faces = {value:.2f}x the frames' vertices <= {CACHE_TARGET}",
                value <= CACHE_TARGET,
            )
        )
        if f == LARGE and args.frames >= 500:
            size = runs[(f, jobs)]["cache_bytes"]
            checks.append(
                (
                    f"cache at {f} faces x {args.frames} frames {size / 1e9:.2f} GB "
                    f"<= {CACHE_LARGE_BYTES / 1e9:.1f} GB",
                    size <= CACHE_LARGE_BYTES,
                )
            )
    if len(sizes) > 1:
        expected = first["ms_per_frame"] * last["faces"] / first["faces"]
        time_ratio = last["ms_per_frame"] / expected
        checks.append(
            (
                f"time: {last['ms_per_frame']:.1f} ms/frame at {last['faces']} faces / "
                f"({first['ms_per_frame']:.1f} ms x {last['faces']}/{first['faces']} faces = "
                f"{expected:.1f}) = {time_ratio:.2f} <= {TIME_TARGET} (jobs {args.jobs[0]})",
                time_ratio <= TIME_TARGET,
            )
        )
        summary.append(f"time_ratio={time_ratio:.2f}")
    if args.long > 0:
        # both runs on worker processes: the scheduler would run the short one in-process
        # (workers do not pay for few frames) and the peaks would not compare
        resolution, split = nearest_config(sizes[-1])
        print(
            f"faces={faces_of(resolution, split)} frames={args.frames} and {args.long} "
            f"(memory check, jobs {jobs} on worker processes)",
            flush=True,
        )
        short, long = (
            measured(resolution, split, n, jobs, args.set, args.timeline, workers=True)
            for n in (args.frames, args.long)
        )
        print(describe(short), flush=True)
        print(describe(long), flush=True)
        mem_ratio = long["peak_rss_mb"] / short["peak_rss_mb"]
        checks.append(
            (
                f"memory: peak at {args.long} frames / at {args.frames} frames = {mem_ratio:.2f} "
                f"<= {MEM_TARGET} ({short['faces']} faces, jobs {jobs})",
                mem_ratio <= MEM_TARGET,
            )
        )
        summary.append(
            f"long_ms_per_frame={long['ms_per_frame']:.1f} peak_rss_mb={long['peak_rss_mb']:.0f} "
            f"mem_ratio={mem_ratio:.2f} long_cache_mb={long['cache_bytes'] / 2**20:.0f}"
        )
    for text, ok in checks:
        print(f"{verdict(ok)}: {text}")
    summary.append(f"checks={sum(ok for _, ok in checks)}/{len(checks)}")
    print(" ".join(summary))


if __name__ == "__main__":
    main()
