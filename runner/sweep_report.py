"""The comparison page of a sweep: ``DIR/report/index.html``.

- a table of the points (click a heading to sort by it), as ``sweep.csv``;
- for every metric and every swept key, a small plot of the metric against the key's
  values (inline SVG; points of the other keys' values side by side);
- the pictures each point wrote, side by side (copied to ``report/images/``), so the
  page keeps working when the folder is moved.
"""

from __future__ import annotations

import html
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ebdt.runner import write_gate
from ebdt.runner.sweep import Axis, Point, columns, rows

PICTURE_SUFFIXES = (".png",)

_STYLE = """
body{font:14px system-ui,sans-serif;margin:24px;color:#222}
table{border-collapse:collapse;margin:12px 0}
td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f3f3f3;cursor:pointer;position:sticky;top:0}
td.k{text-align:left}
.plots{display:flex;flex-wrap:wrap;gap:12px}
.plot{border:1px solid #ddd;padding:6px}
.legend{font-size:11px}
.pictures{display:flex;gap:8px;overflow-x:auto}
.pictures figure{margin:0}
.pictures img{max-width:360px;border:1px solid #ddd}
figcaption{font-size:12px;color:#555}
"""

_SORT = """
document.querySelectorAll('table.sortable th').forEach((th, column) => {
  th.addEventListener('click', () => {
    const body = th.closest('table').tBodies[0];
    const up = th.dataset.order !== 'up';
    th.dataset.order = up ? 'up' : 'down';
    const key = r => { const t = r.cells[column].dataset.v ?? r.cells[column].textContent;
                       const n = parseFloat(t); return isNaN(n) ? t : n; };
    [...body.rows].sort((a, b) => (key(a) > key(b) ? 1 : key(a) < key(b) ? -1 : 0) * (up ? 1 : -1))
      .forEach(r => body.appendChild(r));
  });
});
"""


def write_sweep_report(folder: Path, axes: Sequence[Axis], points: Sequence[Point]) -> Path:
    """Write ``folder/index.html`` (and ``folder/images/``); returns the page's path."""
    folder.mkdir(parents=True, exist_ok=True)
    table_rows = rows(axes, points)
    names = columns(axes, points)
    metrics = [n for n in names[1 + len(axes) :] if n not in ("seconds", "error")]
    failed = sum(1 for point in points if point.error)
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>ebdt sweep</title>",
        f"<style>{_STYLE}</style></head><body>",
        f"<h1>Sweep: {len(points)} points{f', {failed} failed' if failed else ''}</h1>",
        "<h2>Points</h2>",
        _table(names, table_rows, {a.key for a in axes}),
        "<h2>Metrics against the swept keys</h2><div class='plots'>",
        *(_plot(metric, axis, axes, table_rows) for metric in metrics for axis in axes),
        "</div>",
        "<h2>Pictures</h2>",
        _pictures(folder, points),
        f"<script>{_SORT}</script></body></html>",
    ]
    index = folder / "index.html"
    with write_gate.atomic(index) as handle:
        handle.write("\n".join(parts).encode("utf-8"))
    return index


def _table(names: Sequence[str], table: Sequence[dict[str, Any]], keys: set[str]) -> str:
    head = "".join(f"<th>{_e(n)}</th>" for n in names)
    body = []
    for row in table:
        cells = []
        for name in names:
            value = row.get(name, "")
            css = " class='k'" if name in keys else ""
            cells.append(f"<td{css} data-v='{_e(value)}'>{_e(_format(value))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return (
        f"<table class='sortable'><thead><tr>{head}</tr></thead>"
        f"<tbody>{''.join(body)}</tbody></table>"
    )


def _plot(metric: str, axis: Axis, axes: Sequence[Axis], table: Sequence[dict[str, Any]]) -> str:
    """An SVG of ``metric`` against ``axis``'s values (in grid order, as categories when
    they are not all numbers); one series per combination of the other keys."""
    width, height, margin, left = 300, 170, 34, 64
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in axis.values)
    xs = sorted(set(axis.values)) if numeric else list(dict.fromkeys(axis.values))
    ys = [row[metric] for row in table if isinstance(row.get(metric), (int, float))]
    if not ys:
        return ""
    low, high = min(ys), max(ys)
    span = high - low or abs(high) or 1.0

    def sx(value: Any) -> float:
        if numeric and len(xs) > 1:
            t = (value - xs[0]) / (xs[-1] - xs[0])
        else:
            t = xs.index(value) / max(1, len(xs) - 1) if len(xs) > 1 else 0.5
        return left + t * (width - left - margin)

    def sy(value: float) -> float:
        return height - margin - (value - low) / span * (height - 2 * margin)

    others = [a.key for a in axes if a.key != axis.key]
    series: dict[tuple[Any, ...], list[tuple[float, float]]] = {}
    for row in table:
        if isinstance(row.get(metric), (int, float)):
            label = tuple(str(row[k]) for k in others)
            series.setdefault(label, []).append((sx(row[axis.key]), sy(row[metric])))
    colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]
    shapes = []
    for index, (label, xy) in enumerate(series.items()):
        colour = colours[index % len(colours)]
        xy.sort()
        path = " ".join(f"{x:.1f},{y:.1f}" for x, y in xy)
        title = ", ".join(f"{k}={v}" for k, v in zip(others, label, strict=True))
        shapes.append(f"<polyline points='{path}' fill='none' stroke='{colour}'/>")
        shapes += [
            f"<circle cx='{x:.1f}' cy='{y:.1f}' r='3' fill='{colour}'><title>{_e(title)}"
            "</title></circle>"
            for x, y in xy
        ]
    anchors = ["start"] + ["middle"] * (len(xs) - 2) + ["end"] if len(xs) > 1 else ["middle"]
    ticks = "".join(
        f"<text x='{sx(v):.1f}' y='{height - margin + 14}' font-size='10' "
        f"text-anchor='{anchor}'>{_e(_format(v))}</text>"
        for v, anchor in zip(xs, anchors, strict=True)
    )
    legend = "".join(
        f"<div style='color:{colours[i % len(colours)]}'>&#9679; "
        f"{_e(', '.join(f'{k}={v}' for k, v in zip(others, label, strict=True)))}</div>"
        for i, label in enumerate(series)
        if others
    )
    return (
        f"<div class='plot'><svg width='{width}' height='{height}' role='img'>"
        f"<text x='4' y='12' font-size='11'>{_e(metric)}</text>"
        f"<text x='4' y='{sy(high) + 4:.1f}' font-size='9'>{_e(_format(high))}</text>"
        f"<text x='4' y='{sy(low) + 4:.1f}' font-size='9'>{_e(_format(low))}</text>"
        f"<line x1='{left}' y1='{height - margin}' x2='{width - margin}' "
        f"y2='{height - margin}' stroke='#999'/>{ticks}{''.join(shapes)}"
        f"<text x='{width / 2}' y='{height - 4}' font-size='10' text-anchor='middle'>"
        f"{_e(axis.key)}</text></svg><div class='legend'>{legend}</div></div>"
    )


def _pictures(folder: Path, points: Sequence[Point]) -> str:
    """One row per picture name, one column per point (copies under ``images/``)."""
    images = folder / "images"
    by_name: dict[str, dict[int, str]] = {}
    for point in points:
        for file in point.files:
            path = Path(file)
            if path.suffix.lower() not in PICTURE_SUFFIXES or not path.is_file():
                continue
            name = (
                path.relative_to(point.out).as_posix()
                if path.is_relative_to(point.out)
                else path.name
            )
            copy = images / f"{point.number:03d}" / name
            copy.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, copy)
            by_name.setdefault(name, {})[point.number] = copy.relative_to(folder).as_posix()
    if not by_name:
        return "<p>No pictures.</p>"
    sections = []
    for name, copies in sorted(by_name.items()):
        figures = "".join(
            f"<figure><img src='{_e(src)}' alt='{_e(name)} of point {number}'>"
            f"<figcaption>point {number}: {_e(_settings(points[number]))}</figcaption></figure>"
            for number, src in sorted(copies.items())
        )
        sections.append(f"<h3>{_e(name)}</h3><div class='pictures'>{figures}</div>")
    return "".join(sections)


def _settings(point: Point) -> str:
    return ", ".join(f"{k}={v}" for k, v in point.settings.items())


def _format(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)
