"""Pictures laid out as panels: one view direction and one scale for every panel.

matplotlib (Agg, no pyplot state) only lays the panels out and draws titles and colour
bars; each panel is rendered by ``raster.shade``. Every file is written atomically.
"""

from __future__ import annotations

import io as bytes_io
import math
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ebdt.nodes.io.files import atomic_write

if TYPE_CHECKING:  # matplotlib is imported when a picture is drawn: fast CLI start
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
from ebdt.nodes.render.raster import DEFAULT_VIEW, DPI, View, shade

# --------------------------------------------------------------------------- layout


@dataclass
class Panel:
    V: np.ndarray
    F: np.ndarray
    title: str = ""
    face_colors: np.ndarray | None = None
    vertex_values: np.ndarray | None = None
    patch_labels: np.ndarray | None = None
    group: Any = None  # panels of one group (a sheet row) share their vertical centre
    view: View | None = None


def screen_boxes(panels: Sequence[Panel], view: View) -> list[np.ndarray]:
    """Per panel (2, 2) [[xmin, ymin], [xmax, ymax]] of its projection."""
    boxes = []
    for panel in panels:
        P = np.asarray(panel.V, float) @ (panel.view or view).basis()[:2].T
        boxes.append(np.stack([P.min(axis=0), P.max(axis=0)]))
    return boxes


def framing(
    panels: Sequence[Panel], view: View, width: int, height: int, margin: float = 0.06
) -> tuple[float, list[np.ndarray]]:
    """One scale (pixels per unit) for all panels and each panel's centre.

    Each panel is centred horizontally on its own mesh; panels of one ``group`` (a row of
    a comparison sheet) share their vertical centre, so a crouch or a jump shows. The
    scale fits the widest panel and the tallest group.
    """
    boxes = screen_boxes(panels, view)
    keys = [p.group if p.group is not None else ("panel", i) for i, p in enumerate(panels)]
    vertical: dict[Any, tuple[float, float]] = {}
    for key, box in zip(keys, boxes, strict=True):
        low, high = vertical.get(key, (np.inf, -np.inf))
        vertical[key] = (min(low, box[0, 1]), max(high, box[1, 1]))
    span_x = max(float(box[1, 0] - box[0, 0]) for box in boxes)
    span_y = max(high - low for low, high in vertical.values())
    scale = min(
        width * (1 - 2 * margin) / max(span_x, 1e-12),
        height * (1 - 2 * margin) / max(span_y, 1e-12),
    )
    centers = [
        np.array([box[:, 0].mean(), sum(vertical[key]) / 2])
        for key, box in zip(keys, boxes, strict=True)
    ]
    return scale, centers


def _axes(figure: Figure, x: float, y: float, w: float, h: float) -> Any:
    """Axes at a pixel rectangle (x, y from the top-left corner)."""
    W, H = figure.get_size_inches() * DPI
    axes = figure.add_axes((x / W, 1 - (y + h) / H, w / W, h / H))
    axes.set_axis_off()
    return axes


def save(figure: Figure, path: str | Path) -> Path:
    buffer = bytes_io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI, facecolor="white")
    with atomic_write(path) as handle:
        handle.write(buffer.getvalue())
    return Path(path)


def grid(
    panels: Sequence[Panel],
    columns: int,
    path: str | Path,
    *,
    view: View,
    panel_size: tuple[int, int] | None = None,
    size: tuple[int, int] | None = None,
    row_labels: Sequence[str] = (),
    column_titles: Sequence[str] = (),
    title: str = "",
    colorbar: tuple[str, Normalize, str] | None = None,
) -> Path:
    """Lay panels out on a grid (row-major), render each at its pixel size, save PNG.

    Either ``panel_size`` (pixels per panel; the picture grows around them) or ``size``
    (the exact PNG size; panels share what the margins leave) is given.
    """
    from matplotlib.figure import Figure

    rows = math.ceil(len(panels) / columns)
    row_labels = [textwrap.fill(label, 14) for label in row_labels]
    width, height, pw, ph, left, top = _page(
        panels, rows, columns, row_labels, column_titles, title, colorbar, panel_size, size
    )
    figure = Figure(figsize=(width / DPI, height / DPI), dpi=DPI, facecolor="white")
    if title:
        figure.text(0.5, 1 - 17 / height, title, ha="center", va="center", fontsize=13)
    scale, centers = framing(panels, view, pw, ph)
    for index, (panel, center) in enumerate(zip(panels, centers, strict=True)):
        r, c = divmod(index, columns)
        axes = _axes(figure, left + c * pw, top + r * ph, pw, ph)
        image = shade(
            panel.V,
            panel.F,
            width=pw,
            height=ph,
            view=panel.view or view,
            scale=scale,
            center=center,
            face_colors=panel.face_colors,
            vertex_values=panel.vertex_values,
            cmap=colorbar[2] if colorbar else "viridis",
            norm=colorbar[1] if colorbar else None,
            patch_labels=panel.patch_labels,
        )
        axes.imshow(image, interpolation="nearest", extent=(0, pw, ph, 0))
        axes.set_xlim(0, pw)
        axes.set_ylim(ph, 0)
        heading = panel.title or (column_titles[c] if r == 0 and c < len(column_titles) else "")
        if heading:
            axes.set_title(heading, fontsize=10, pad=4)
    for r, label in enumerate(row_labels):
        y = 1 - (top + (r + 0.5) * ph) / height
        figure.text((left - 12) / width, y, label, ha="right", va="center", fontsize=11)
    if colorbar:
        box = ((left + columns * pw + 14) / width, top, 16 / width, rows * ph, height)
        _colorbar(figure, colorbar, box)
    return save(figure, path)


# --------------------------------------------------------------------------- pictures


def _page(
    panels: Sequence[Panel],
    rows: int,
    columns: int,
    row_labels: Sequence[str],
    column_titles: Sequence[str],
    title: str,
    colorbar: tuple[str, Normalize, str] | None,
    panel_size: tuple[int, int] | None,
    size: tuple[int, int] | None,
) -> tuple[int, int, int, int, int, int]:
    """Picture and panel sizes and the grid's top-left corner, all in pixels:
    (width, height, panel width, panel height, left, top)."""
    longest = max((len(line) for label in row_labels for line in label.split("\n")), default=0)
    left = 8 * longest + 30 if row_labels else 8  # ~8 px per character at 11 pt
    top = (34 if title else 6) + (24 if column_titles or any(p.title for p in panels) else 0)
    right, bottom = (110 if colorbar else 8), 8
    if size is None:
        pw, ph = panel_size or (320, 320)
        return left + columns * pw + right, top + rows * ph + bottom, pw, ph, left, top
    width, height = size
    pw = (width - left - right) // columns
    ph = (height - top - bottom) // rows
    if pw < 16 or ph < 16:
        raise ValueError(f"picture size {size} is too small for {rows} x {columns} panels")
    left += (width - left - right - columns * pw) // 2
    top += (height - top - bottom - rows * ph) // 2
    return width, height, pw, ph, left, top


def _colorbar(
    figure: Figure, colorbar: tuple[str, Normalize, str], box: tuple[float, int, float, int, int]
) -> None:
    """A vertical colour bar right of the grid: ``box`` = (x as a fraction of the width,
    grid top px, bar width as a fraction, grid height px, picture height px)."""
    import matplotlib as mpl

    label, norm, cmap = colorbar
    x, top, bar_width, grid_height, height = box
    bar_height = 0.75 * grid_height
    axes = figure.add_axes(
        (x, 1 - (top + (grid_height + bar_height) / 2) / height, bar_width, bar_height / height)
    )
    bar = figure.colorbar(mpl.cm.ScalarMappable(norm=norm, cmap=cmap), cax=axes)
    bar.set_label(label, fontsize=9)
    bar.ax.tick_params(labelsize=8)


def render_meshes(
    panels: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray | None]],
    path: str | Path,
    view: View = DEFAULT_VIEW,
    size: tuple[int, int] | None = None,
    *,
    columns: int | None = None,
    title: str = "",
) -> Path:
    """Meshes side by side, one view direction and one scale for all.

    Parameters
    ----------
    panels : (title, V (V, 3), F (F, 3), face_colors (F, 3) RGB in [0, 1] or None)
    path : output PNG
    view : camera direction
    size : (width, height) of the PNG in pixels; default 320 x 320 per panel
    columns : panels per row (default all in one row)
    title : picture title

    Returns
    -------
    The written path. Each panel is centred on its own mesh.
    """
    if not panels:
        raise ValueError("render_meshes needs at least one panel")
    items = [
        Panel(np.asarray(V, float), np.asarray(F), name, colors) for name, V, F, colors in panels
    ]
    return grid(items, columns or len(panels), path, view=view, size=size, title=title)
