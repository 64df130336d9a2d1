"""The run report: one self-contained HTML page per run.

``ebdt run GRAPH --report DIR`` (and ``ebdt demo``, into ``<out>/report``) writes::

    DIR/index.html     graph picture, summary table, metrics, pictures
    DIR/graph.png      the DAG as ``ebdt show --png`` draws it, with each node's variant
                       and what this run did (computed / cached)
    DIR/images/*.png   copies of every PNG the run's sink nodes wrote

Every reference in the page is relative to ``DIR`` and every picture is copied into it,
so the folder can be moved or archived as is. The page is plain HTML with inline CSS;
metrics are the graph's node outputs whose port type is named in ``METRIC_TYPES``
(dicts): scalars as tables, per-frame lists as a table of min / mean / max with an
inline SVG plot, every value one click away (``<details>``). A few lines of inline script
only count the pictures that loaded (``data-images-loaded`` / ``data-images-total`` on
``<body>``) and outline the ones that did not. Each file is written atomically
(temporary file + rename).

The report knows no meshes: it sees port type names, dicts, lists, numbers and files.
"""

from __future__ import annotations

import datetime
import html
import math
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ebdt.runner.graph import Graph
from ebdt.runner.results import all_notes
from ebdt.runner.scheduler import NodeSummary, RunResult
from ebdt.runner.write_gate import atomic

METRIC_TYPES = ("Metrics",)
"""Port type names whose values are reported as metrics (dicts of figures)."""

PICTURE_SUFFIXES = (".png",)
"""Files written by sinks that the report shows (and copies)."""

STATE_COLOURS = {
    "computed": "#d9822b",
    "cached": "#3c9a5f",
    "partly cached": "#c9b22e",
    "no work": "#999999",
}
"""Edge colour of a node's box in the graph picture, by what this run did."""


# --------------------------------------------------------------------------------------
# What the run did


def node_state(summary: NodeSummary) -> str:
    """``computed`` / ``cached`` / ``partly cached`` / ``no work`` for one node's summary."""
    if summary.computed and summary.cached:
        return "partly cached"
    if summary.computed:
        return "computed"
    if summary.cached:
        return "cached"
    return "no work"


def written_files(result: RunResult) -> dict[str, list[str]]:
    """Sink node -> the files the run wrote (absolute paths, sorted)."""
    return {name: sorted(set(files)) for name, files in result.files.items() if files}


def metrics(result: RunResult) -> dict[str, Any]:
    """Every node output of a ``METRIC_TYPES`` port: ``node`` (or ``node.port``) -> value."""
    found: dict[str, Any] = {}
    for name, graph_node in result.graph.nodes.items():
        ports = graph_node.spec.outputs
        for port, spec in ports.items():
            if spec.type_name not in METRIC_TYPES:
                continue
            label = name if len(ports) == 1 else f"{name}.{port}"
            found[label] = result.value(name, port)
    return found


# --------------------------------------------------------------------------------------
# The graph picture


def draw_graph(
    graph: Graph,
    path: str | os.PathLike[str],
    summary: Mapping[str, NodeSummary] | None = None,
) -> Path:
    """Draw the DAG into a PNG: layers left to right in run order.

    Parameters
    ----------
    graph : the validated graph
    path : the PNG to write (atomically; its folder is created)
    summary : a run's node summaries; when given, each box also says what the run did
        (computed N / cached N) and its edge is coloured by ``STATE_COLOURS``

    Returns
    -------
    The written path. Boxes: per-frame nodes blue, whole nodes grey, sinks green.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import networkx as nx

    dag = graph.dag.copy()
    order = {name: k for k, name in enumerate(graph.nodes)}
    layers = [sorted(names, key=order.__getitem__) for names in nx.topological_generations(dag)]
    # One column per layer, nodes in graph order: the same picture in every process
    # (networkx's multipartite layout depends on the hash seed).
    positions = {
        name: (float(layer), (len(names) - 1) / 2 - row)
        for layer, names in enumerate(layers)
        for row, name in enumerate(names)
    }
    tallest = max((len(names) for names in layers), default=1)
    lines = 3 if summary is not None else 2
    figure, axes = plt.subplots(
        figsize=(max(6.0, 2.6 * len(layers)), max(3.0, (0.45 + 0.22 * lines) * tallest))
    )
    nx.draw_networkx_edges(
        dag,
        positions,
        ax=axes,
        edge_color="#999999",
        arrows=True,
        arrowsize=10,
        node_size=2200,
        connectionstyle="arc3,rad=0.05",
    )
    for name, (x, y) in positions.items():
        spec = graph.nodes[name].spec
        colour = "#d8f0d8" if spec.sink else "#dbe8f7" if spec.per_frame else "#eeeeee"
        label, edge, width = f"{name}\n{spec.name}", "#666666", 1.0
        if summary is not None and name in summary:
            state = node_state(summary[name])
            counts = summary[name]
            done = {
                "computed": f"computed {counts.computed}",
                "cached": f"cached {counts.cached}",
                "partly cached": f"computed {counts.computed}, cached {counts.cached}",
                "no work": "no frames",
            }[state]
            label += f"\n{done}"
            edge, width = STATE_COLOURS[state], 2.2
        axes.text(
            x,
            y,
            label,
            ha="center",
            va="center",
            fontsize=7,
            bbox={
                "boxstyle": "round,pad=0.4",
                "facecolor": colour,
                "edgecolor": edge,
                "linewidth": width,
            },
        )
    axes.set_axis_off()
    figure.tight_layout()
    path = Path(path)
    with atomic(path) as handle:
        figure.savefig(handle, format="png", dpi=120)
    plt.close(figure)
    return path


# --------------------------------------------------------------------------------------
# The page


def write_report(
    result: RunResult,
    folder: str | os.PathLike[str],
    *,
    title: str | None = None,
) -> Path:
    """Write the report of a finished run into ``folder``.

    Parameters
    ----------
    result : what ``ebdt.runner.scheduler.run`` returned
    folder : the report folder (created); ``index.html``, ``graph.png`` and
        ``images/`` inside it are replaced, nothing else is touched
    title : page title (default: the graph file's name)

    Returns
    -------
    The path of ``index.html``.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    graph = result.graph
    draw_graph(graph, folder / "graph.png")  # the same picture for every run of the graph
    pictures = _copy_pictures(written_files(result), folder / "images")
    title = title or f"ebdt run: {graph.path.name}"
    parts = [
        _HEAD.format(title=_e(title)),
        f"<h1>{_e(title)}</h1>",
        _about(result),
        "<h2>Graph</h2>",
        '<p class="legend">boxes: <span class="k pf">per-frame</span> '
        '<span class="k wh">whole</span> <span class="k sk">sink</span>; what each node did '
        "in this run is in the summary below</p>",
        '<a href="graph.png"><img class="graph" src="graph.png" alt="the graph: nodes and '
        'variants"></a>',
        "<h2>Summary</h2>",
        _summary_table(result.summary),
    ]
    found = metrics(result)
    if found:
        parts.append("<h2>Metrics</h2>")
        for label, value in found.items():
            variant = graph.nodes[label.split(".")[0]].spec.name
            parts.append(f'<h3>{_e(label)} <span class="variant">{_e(variant)}</span></h3>')
            parts.append(render_value(value))
    if pictures:
        parts.append("<h2>Pictures</h2>")
        for node_name, relative, original in pictures:
            parts.append(
                "<figure>"
                f'<img src="{_e(relative)}" alt="{_e(Path(original).name)}">'
                f"<figcaption>{_e(Path(original).name)} "
                f'<span class="variant">written by {_e(node_name)}</span></figcaption>'
                "</figure>"
            )
    parts.append(_TAIL)
    index = folder / "index.html"
    with atomic(index) as handle:
        handle.write("\n".join(parts).encode())
    return index


def _about(result: RunResult) -> str:
    graph = result.graph
    rows = [("graph", str(graph.path))]
    if graph.description:
        rows.append(("description", graph.description))
    if len(graph.files) > 1:
        rows.append(("from", " <- ".join(p.name for p in reversed(graph.files))))
    rows.append(("output folder", str(graph.out)))
    if graph.frames is not None:
        rows.append(("frames", str(graph.frames)))
    store = getattr(result.store, "folder", None)
    rows.append(("cache", str(store) if store is not None else "in memory (--no-cache)"))
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    rows.append(("written", when))
    body = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in rows)
    return f'<table class="about">{body}</table>'


def _summary_table(summary: Mapping[str, NodeSummary]) -> str:
    head = (
        "<tr><th>node</th><th>variant</th><th>kind</th><th>state</th><th>computed</th>"
        "<th>cached</th><th>seconds</th><th>why</th></tr>"
    )
    rows = []
    for s in summary.values():
        state = node_state(s)
        rows.append(
            f'<tr><td>{_e(s.name)}</td><td class="variant">{_e(s.variant)}</td>'
            f"<td>{'per-frame' if s.per_frame else 'whole'}</td>"
            f'<td><span class="st" style="border-color:{STATE_COLOURS[state]}">{state}'
            f'</span></td><td class="n">{s.computed}</td><td class="n">{s.cached}</td>'
            f'<td class="n">{s.seconds:.2f}</td><td class="why">{_e(s.why)}</td></tr>'
        )
    total = sum(s.seconds for s in summary.values())
    computed = sum(s.computed for s in summary.values())
    cached = sum(s.cached for s in summary.values())
    rows.append(
        f'<tr class="total"><td>{len(summary)} nodes</td><td></td><td></td><td></td>'
        f'<td class="n">{computed}</td><td class="n">{cached}</td>'
        f'<td class="n">{total:.2f}</td><td></td></tr>'
    )
    notes = "".join(f"<li>{_e(text)}</li>" for text in all_notes(summary))
    notes_list = f'<ul class="notes">{notes}</ul>' if notes else ""
    return f'<table class="summary">{head}{"".join(rows)}</table>{notes_list}'


# --------------------------------------------------------------------------------------
# Metrics as HTML


def render_value(value: Any) -> str:
    """A metrics value as HTML: a dict becomes tables (scalars; per-frame series with a
    plot; nested dicts recursively), anything else its formatted text."""
    if not isinstance(value, Mapping):
        return f"<p>{_e(_format(value))}</p>"
    frames = value.get("frames")
    if not _numbers(frames):
        frames = None
    scalars, series, nested, other = [], [], [], []
    for key, item in value.items():
        if key == "frames" and frames is not None:
            continue
        if isinstance(item, Mapping):
            nested.append((key, item))
        elif _numbers(item) and len(item) > 1 and (frames is None or len(item) == len(frames)):
            series.append((key, item))
        elif isinstance(item, (list, tuple)):
            other.append((key, item))
        else:
            scalars.append((key, item))
    parts = []
    if scalars or other:
        body = "".join(
            f"<tr><th>{_e(str(k))}</th><td>{_e(_format(v))}</td></tr>"
            for k, v in [*scalars, *other]
        )
        parts.append(f'<table class="scalars">{body}</table>')
    if series:
        parts.append(_series_table(series, list(frames) if frames is not None else None))
    for key, item in nested:
        parts.append(f'<div class="nested"><h4>{_e(str(key))}</h4>{render_value(item)}</div>')
    return "\n".join(parts) or "<p>(empty)</p>"


def _series_table(series: list[tuple[Any, Sequence[float]]], frames: list[int] | None) -> str:
    head = (
        "<tr><th>per frame</th><th>plot</th><th>min</th><th>mean</th><th>max</th>"
        "<th>values</th></tr>"
    )
    rows = []
    for key, values in series:
        numbers = [float(v) for v in values]
        x = frames if frames is not None else list(range(len(numbers)))
        finite = [v for v in numbers if math.isfinite(v)]
        low = min(finite) if finite else math.nan
        high = max(finite) if finite else math.nan
        mean = sum(finite) / len(finite) if finite else math.nan
        cells = "".join(f"<td>{_e(str(f))}</td>" for f in x)
        values_row = "".join(f"<td>{_format(v)}</td>" for v in numbers)
        detail = (
            f"<details><summary>{len(numbers)} frames</summary>"
            f'<table class="values"><tr><th>frame</th>{cells}</tr>'
            f"<tr><th>{_e(str(key))}</th>{values_row}</tr></table></details>"
        )
        rows.append(
            f"<tr><th>{_e(str(key))}</th><td>{sparkline(x, numbers)}</td>"
            f'<td class="n">{_format(low)}</td><td class="n">{_format(mean)}</td>'
            f'<td class="n">{_format(high)}</td><td>{detail}</td></tr>'
        )
    return f'<table class="series">{head}{"".join(rows)}</table>'


def sparkline(x: Sequence[float], y: Sequence[float], width: int = 180, height: int = 36) -> str:
    """An inline SVG line plot of ``y`` over ``x`` (non-finite values are left out)."""
    points = [
        (float(a), float(b))
        for a, b in zip(x, y, strict=True)
        if math.isfinite(float(a)) and math.isfinite(float(b))
    ]
    if not points:
        return ""
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    pad = 3.0

    def sx(v: float) -> float:
        return pad + (width - 2 * pad) * ((v - x0) / (x1 - x0) if x1 > x0 else 0.5)

    def sy(v: float) -> float:
        return height - pad - (height - 2 * pad) * ((v - y0) / (y1 - y0) if y1 > y0 else 0.5)

    line = " ".join(f"{sx(a):.1f},{sy(b):.1f}" for a, b in points)
    dots = "".join(f'<circle cx="{sx(a):.1f}" cy="{sy(b):.1f}" r="1.6"/>' for a, b in points)
    return (
        f'<svg class="plot" width="{width}" height="{height}" viewBox="0 0 {width} {height}" '
        f'xmlns="http://www.w3.org/2000/svg" role="img">'
        f"<title>{_format(y0)} .. {_format(y1)}</title>"
        f'<polyline points="{line}" fill="none" stroke="#3465a4" stroke-width="1.3"/>'
        f'<g fill="#3465a4">{dots}</g></svg>'
    )


def _numbers(value: Any) -> bool:
    return (
        isinstance(value, (list, tuple))
        and bool(value)
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )


def _format(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_format(v) for v in value) + "]"
    if hasattr(value, "tolist"):  # numpy scalars and small arrays
        return _format(value.tolist())
    return str(value)


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


# --------------------------------------------------------------------------------------
# Files


def _copy_pictures(files: Mapping[str, list[str]], folder: Path) -> list[tuple[str, str, str]]:
    """Copy the sinks' pictures into ``folder``: (node, path relative to the report, original)."""
    copied: list[tuple[str, str, str]] = []
    used: set[str] = set()
    for node_name, paths in files.items():
        for original in paths:
            if Path(original).suffix.lower() not in PICTURE_SUFFIXES:
                continue
            stem, suffix = Path(original).stem, Path(original).suffix.lower()
            name, count = f"{stem}{suffix}", 1
            while name in used:
                count += 1
                name = f"{stem}-{count}{suffix}"
            used.add(name)
            with atomic(folder / name) as handle, open(original, "rb") as source:
                shutil.copyfileobj(source, handle)
            copied.append((node_name, f"{folder.name}/{name}", original))
    return copied


_HEAD = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ font: 14px/1.4 system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px;
  padding: 0 1em; color: #222; }}
h1 {{ font-size: 1.5em; }} h2 {{ margin-top: 1.6em; border-bottom: 1px solid #ccc; }}
h3 {{ margin-bottom: .3em; }} h4 {{ margin: .6em 0 .2em; }}
table {{ border-collapse: collapse; margin: .4em 0; }}
th, td {{ padding: 2px 8px; border-bottom: 1px solid #eee; text-align: left;
  vertical-align: middle; }}
td.n {{ text-align: right; font-variant-numeric: tabular-nums; }}
tr.total td {{ font-weight: bold; border-top: 1px solid #999; }}
.variant {{ color: #666; font-family: ui-monospace, monospace; font-size: .9em;
  font-weight: normal; }}
.why {{ color: #666; font-size: .85em; }}
.st {{ border: 2px solid; border-radius: 4px; padding: 0 4px; font-size: .85em; }}
.k {{ border: 1px solid #666; border-radius: 4px; padding: 0 4px; font-size: .85em; }}
.pf {{ background: #dbe8f7; }} .wh {{ background: #eeeeee; }} .sk {{ background: #d8f0d8; }}
img {{ max-width: 100%; }} img.graph {{ border: 1px solid #ddd; }}
img.broken {{ outline: 3px solid #c00; min-width: 4em; min-height: 2em; }}
figure {{ display: inline-block; margin: .5em; vertical-align: top; max-width: 100%; }}
figcaption {{ font-size: .9em; }}
table.values td, table.values th {{ font-size: .8em; padding: 1px 4px; }}
details summary {{ cursor: pointer; color: #3465a4; }}
.nested {{ margin-left: 1.5em; }}
</style>
</head>
<body>"""

_TAIL = """<script>
window.addEventListener("load", function () {
  var images = Array.prototype.slice.call(document.images), loaded = 0;
  images.forEach(function (img) {
    if (img.complete && img.naturalWidth > 0) { loaded += 1; } else { img.className += " broken"; }
  });
  document.body.setAttribute("data-images-total", String(images.length));
  document.body.setAttribute("data-images-loaded", String(loaded));
});
</script>
</body>
</html>
"""


__all__ = [
    "METRIC_TYPES",
    "draw_graph",
    "metrics",
    "node_state",
    "render_value",
    "sparkline",
    "write_report",
    "written_files",
]
