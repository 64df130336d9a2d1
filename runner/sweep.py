"""Parameter sweeps: the Cartesian product of ``--grid`` values, one shared cache, a table.

``ebdt sweep GRAPH --grid KEY=V1,V2 [--grid ...] --out DIR`` runs the graph once per
point of the grid, each point's outputs in ``DIR/points/NNN/``, and writes
``DIR/sweep.csv``: a ``point`` column, each swept KEY as given, one column per scalar
metric the graph produces (``node.name`` of every top-level number of a ``Metrics``
output), then ``seconds``. ``DIR/report/index.html`` compares the points.

A KEY is what ``--set`` takes (``NODE.node=VARIANT``, ``NODE.params.P=VALUE``); values
are split at top-level commas and read as YAML scalars. Every point's graph is loaded
and validated before any work, so a bad key or value is reported first, by its key.

All points share one cache: what they have in common upstream is computed once. The
first point runs alone (with the chosen backend parallel over its frames), so that its
results are there for the others; the other points then run in parallel on the chosen
backend (worker processes for loky, threading and fork alike, or a Dask cluster), each
sequentially inside, unless the first point was all cache hits (then they are read in
this process).

A point that fails (a node raises, or its files are refused) is kept as a row with its
``error`` (one line) and no metrics; the other points run, and are tabled and reported
all the same (``ebdt sweep`` then exits with status 1). Every path the sweep writes goes
through the write gate before any point runs (``plan``).
"""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import os
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ebdt.runner import write_gate
from ebdt.runner.cache import Cache
from ebdt.runner.errors import RunError
from ebdt.runner.graph import GraphError, load_graph
from ebdt.runner.outputs import check_graph
from ebdt.runner.scheduler import RunResult, dask_backend, run
from ebdt.runner.types import type_name
from ebdt.runner.write_gate import Target

METRIC_TYPES = ("Metrics",)
"""Port type names whose top-level numbers become the sweep's metric columns."""


@dataclass(frozen=True)
class Axis:
    """One ``--grid KEY=V1,V2``: the key as given, the values' texts and their values."""

    key: str
    texts: tuple[str, ...]
    values: tuple[Any, ...]


@dataclass
class Point:
    """One point of a sweep and, once it has run, what it gave."""

    number: int
    settings: dict[str, str]  # key -> value text
    out: Path
    metrics: dict[str, float] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    seconds: float = 0.0
    computed: int = 0
    cached: int = 0
    error: str = ""  # why the point failed (one line), or "" when it ran
    transient: set[str] = field(default_factory=set, repr=False)  # see RunResult.transient
    kept: set[str] = field(default_factory=set, repr=False)

    @property
    def overrides(self) -> list[str]:
        """The point's settings as ``--set`` strings."""
        return [f"{key}={text}" for key, text in self.settings.items()]


def parse_axis(text: str) -> Axis:
    """``KEY=V1,V2,...`` as an ``Axis``; ``GraphError`` naming the key when malformed.
    Values are read as ``--set`` reads them (``yaml12.parse_value``)."""
    from ebdt.runner.yaml12 import YamlError, parse_value

    key, sep, values = text.partition("=")
    key = key.strip()
    where = f"--grid {text}"
    if not sep or not key or "." not in key and key != "frames":
        raise GraphError(where, None, "expected KEY=V1,V2 with KEY as in --set (NODE.params.P)")
    texts = tuple(t.strip() for t in _split_top_level(values))
    if not texts or any(not t for t in texts):
        raise GraphError(where, None, f"{key}: expected comma-separated values, got {values!r}")
    parsed = []
    for item in texts:
        try:
            parsed.append(parse_value(item))
        except YamlError as error:
            shown = item if len(item) <= 40 else item[:37] + "..."
            raise GraphError(where, None, f"{key}: cannot read value {shown!r}: {error}") from None
    return Axis(key, texts, tuple(parsed))


def _split_top_level(text: str) -> list[str]:
    """Split at commas outside brackets and quotes: ``[1,2],3`` -> ``[1,2]``, ``3``."""
    parts: list[str] = []
    current: list[str] = []
    depth, quote = 0, ""
    for char in text:
        if quote:
            quote = "" if char == quote else quote
        elif char in "'\"":
            quote = char
        elif char in "[{":
            depth += 1
        elif char in "]}":
            depth -= 1
        elif char == "," and depth == 0:
            parts.append("".join(current))
            current = []
            continue
        current.append(char)
    parts.append("".join(current))
    return parts


def plan(
    graph: str,
    axes: Sequence[Axis],
    overrides: Sequence[str],
    out: Path,
    *,
    overwrite: bool = False,
) -> list[Point]:
    """Every point of the grid, each graph loaded and validated (no work yet), and every
    path the sweep writes through the write gate: ``out`` (``sweep.csv``, ``report/``)
    and each point's outputs, against the inputs of every point's graph.

    Raises ``GraphError`` naming the grid key of the first point that does not load, or
    ``write_gate.WriteRefusedError`` naming the path that must not be written.
    """
    keys = [axis.key for axis in axes]
    if len(set(keys)) != len(keys):
        raise GraphError("--grid", None, "each key may be swept once")
    points = []
    inputs: set[Path] = set()
    combinations = itertools.product(*(axis.texts for axis in axes))
    for number, texts in enumerate(combinations):
        point = Point(number, dict(zip(keys, texts, strict=True)), out / "points" / f"{number:03d}")
        try:
            point_graph = load_graph(graph, [*overrides, *point.overrides], out=point.out)
        except GraphError as error:
            raise _name_the_key(error, point) from None
        inputs.update(write_gate.graph_inputs(point_graph.nodes.values()))
        check_graph(point_graph, overwrite=overwrite)
        points.append(point)
    own = [Target(out, "--out", folder=True), Target(out / "report", "--out", folder=True)]
    own += [Target(out / "sweep.csv", "--out"), Target(out / "report" / "index.html", "--out")]
    write_gate.check(own, sorted(inputs))
    return points


def _name_the_key(error: GraphError, point: Point) -> GraphError:
    """A point's graph error, said of the grid key that caused it when there is one."""
    for key, text in point.settings.items():
        if any(str(where.file) == f"--set {key}={text}" for where, _ in error.problems):
            message = next(m for w, m in error.problems if str(w.file) == f"--set {key}={text}")
            return GraphError(f"--grid {key}", None, f"value {text!r}: {message}")
    return error


def scalar_metrics(result: RunResult) -> dict[str, float]:
    """``{node.name: number}`` of the top-level numbers of every ``Metrics`` output."""
    found: dict[str, float] = {}
    for name, graph_node in result.graph.nodes.items():
        for port, spec in graph_node.spec.outputs.items():
            if type_name(spec.type) not in METRIC_TYPES:
                continue
            value = result.value(name, port)
            if not isinstance(value, Mapping):
                continue
            label = name if len(graph_node.spec.outputs) == 1 else f"{name}.{port}"
            for key, item in value.items():
                if isinstance(item, (int, float)) and not isinstance(item, bool):
                    found[f"{label}.{key}"] = float(item)
    return found


def run_point(
    graph: str,
    overrides: Sequence[str],
    point: Point,
    *,
    cache: str | None,
    backend: str,
    jobs: int | None,
    scheduler: str | None,
    frames: Sequence[int] | None,
    overwrite: bool = False,
) -> Point:
    """Run one point (in this process); returns it with its metrics, files and timing,
    or with its ``error`` when it failed (a node raised, or its files were refused)."""
    start = time.perf_counter()
    graph_value = load_graph(graph, [*overrides, *point.overrides], out=point.out)
    try:
        result = run(
            graph_value,
            cache=cache,
            frames=frames,
            backend=backend,
            jobs=jobs,
            scheduler=scheduler,
            progress=False,
            keep_all=True,  # values the graph does not keep may serve the other points
            overwrite=overwrite,
        )
    except (RunError, write_gate.WriteRefusedError) as error:
        point.seconds = time.perf_counter() - start
        point.error = _first_lines(str(error))
        summary = getattr(error, "summary", {})
        point.computed = sum(s.computed for s in summary.values())
        return point
    point.seconds = time.perf_counter() - start
    point.transient, point.kept = result.transient, result.kept
    point.metrics = scalar_metrics(result)
    point.files = sorted(f for files in result.files.values() for f in files)
    point.computed = sum(s.computed for s in result.summary.values())
    point.cached = sum(s.cached for s in result.summary.values())
    return point


def _first_lines(message: str) -> str:
    """A failure in one line: its first line and where it was raised."""
    lines = message.strip().splitlines() or [""]
    where = [line.strip() for line in lines[1:] if line.strip().startswith("raised at ")]
    return "; ".join([lines[0].strip(), *where[:1]])


def sweep(
    graph: str,
    grid: Sequence[str],
    out: str | os.PathLike[str],
    *,
    overrides: Sequence[str] = (),
    cache: str | None = ".ebdt-cache",
    backend: str = "loky",
    jobs: int | None = None,
    scheduler: str | None = None,
    frames: Sequence[int] | None = None,
    overwrite: bool = False,
) -> list[Point]:
    """Run every point of ``grid`` (``KEY=V1,V2`` strings); write ``sweep.csv`` in ``out``.

    Returns the points with their metrics, in grid order. A point that fails is kept
    with its ``error`` (a row of the table); the others run all the same.
    """
    import joblib

    folder = Path(out).resolve()
    axes = [parse_axis(text) for text in grid]
    points = plan(graph, axes, overrides, folder, overwrite=overwrite)
    options: dict[str, Any] = dict(
        cache=cache, scheduler=scheduler, frames=frames, overwrite=overwrite
    )
    first = run_point(graph, overrides, points[0], backend=backend, jobs=jobs, **options)
    rest = points[1:]
    workers = max(1, jobs or joblib.cpu_count())
    # When the first point computed nothing, the others are most likely cached too: then
    # starting worker processes would cost more than reading the cache in this one.
    parallel_points = first.computed > 0 and backend != "sequential" and workers > 1
    if rest and parallel_points and cache is not None:
        with _points_backend(backend, scheduler, workers) as (name, n_jobs):
            parallel = joblib.Parallel(n_jobs=n_jobs, backend=name)
            rest = parallel(
                joblib.delayed(run_point)(
                    graph, overrides, p, backend="sequential", jobs=1, **options
                )
                for p in rest
            )
    else:
        rest = [run_point(graph, overrides, p, backend=backend, jobs=jobs, **options) for p in rest]
    done = [first, *rest]
    if cache is not None:
        drop_unkept(Cache(cache), done)
    write_table(folder / "sweep.csv", axes, done)
    return done


def drop_unkept(cache: Cache, points: Sequence[Point]) -> None:
    """Remove what no point's policies keep, once every point has run.

    Points run with ``keep_all``: a value one point does not keep (``cache: recompute``,
    ``memory``) and another reads, transfer's frames for every blend setting, is computed
    once and stays there until the sweep ends, instead of a finished point deleting it
    under one still reading it."""
    kept = set().union(*(p.kept for p in points))
    cache.drop(set().union(*(p.transient for p in points)) - kept, keep=kept)  # once no run
    # holds the folder (another run sharing it may still read them)


@contextlib.contextmanager
def _points_backend(
    backend: str, scheduler: str | None, workers: int
) -> Iterator[tuple[str | None, int]]:
    """(joblib backend name, n_jobs) to run points on; a Dask cluster while inside.

    Points are whole graph runs, mostly Python (scheduling, keys, the nodes' own code):
    with the ``threading`` and ``fork`` backends they run on worker processes (loky) all
    the same: threads would hold one GIL, two points would compute a node they share
    twice, and a whole point is long enough to repay a worker's start-up."""
    if backend == "dask":
        with dask_backend(scheduler, workers):
            yield None, -1
    else:
        yield ("loky" if backend in ("threading", "fork") else backend), workers


def columns(axes: Sequence[Axis], points: Sequence[Point]) -> list[str]:
    """The table's columns: point, each key, each metric (first seen first), seconds,
    and ``error`` when a point failed."""
    metrics = list(dict.fromkeys(m for p in points for m in p.metrics))
    failed = ["error"] if any(p.error for p in points) else []
    return ["point", *(axis.key for axis in axes), *metrics, "seconds", *failed]


def rows(axes: Sequence[Axis], points: Sequence[Point]) -> list[dict[str, Any]]:
    """One dict per point, by column (values as numbers where they are numbers)."""
    table = []
    for point in points:
        row: dict[str, Any] = {"point": point.number}
        for axis in axes:
            text = point.settings[axis.key]
            row[axis.key] = axis.values[axis.texts.index(text)]
        row.update(point.metrics)
        row["seconds"] = round(point.seconds, 4)
        if point.error:
            row["error"] = point.error
        table.append(row)
    return table


def write_table(path: Path, axes: Sequence[Axis], points: Sequence[Point]) -> None:
    """Write ``sweep.csv`` atomically (temporary file, then rename)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(
        buffer, fieldnames=columns(axes, points), restval="", lineterminator="\n"
    )
    writer.writeheader()
    for row in rows(axes, points):
        writer.writerow({k: _cell(v) for k, v in row.items()})
    with write_gate.atomic(path) as handle:
        handle.write(buffer.getvalue().encode())


def _cell(value: Any) -> Any:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return yaml.safe_dump(value, default_flow_style=True).strip()
    return value
