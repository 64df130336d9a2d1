"""PNG pictures of meshes, rendered headless: comparison sheets, error heat maps, patches.

The renderer is a small vectorized z-buffer rasterizer (orthographic camera, per-pixel
barycentric interpolation of vertex normals, two lights + ambient + a soft highlight,
2x2 supersampling, outlines at silhouettes, depth jumps and patch boundaries); matplotlib
(Agg, no pyplot state) only lays the panels out and draws titles and colour bars. Every
panel of one picture shares one view direction and one scale, so sizes and motions
compare across panels.

Functions: ``render_meshes``, ``comparison_sheet``, ``error_heatmap``,
``segmentation_picture``; nodes ``render.comparison``, ``render.comparison_truth``,
``render.error_heatmap``, ``render.segmentation``. Every file is written atomically.
"""

from __future__ import annotations

import io as bytes_io
import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np

from ebdt.nodes.geometry import bbox_diagonal, face_normals
from ebdt.nodes.io import atomic_write
from ebdt.nodes.types import Mesh, MeshError, Segmentation, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames, OutputPath

if TYPE_CHECKING:  # matplotlib is imported when a picture is drawn: fast CLI start
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

ERROR_UNITS = "vertex error (fraction of bbox diagonal)"
CLAY = (0.74, 0.74, 0.78)
BACKGROUND = (1.0, 1.0, 1.0)
DPI = 100
_SUPERSAMPLE = 2
_CANDIDATE_BUDGET = 4_000_000  # pixels tested per rasterizer chunk (bounds memory)

Up = Literal["y", "z"]


@dataclass(frozen=True)
class View:
    """An orthographic camera direction.

    Attributes
    ----------
    azimuth : degrees around the up axis; 0 looks at the front, i.e. from +z for y-up
        (the OBJ / glTF habit of characters facing +z), from +y for z-up
    elevation : degrees above the horizon
    up : the world axis that points up on screen, "y" (OBJ, glTF) or "z" (Blender,
        ebdt's synthetic creature)
    """

    azimuth: float = 35.0
    elevation: float = 15.0
    up: Up = "y"

    def basis(self) -> np.ndarray:
        """(3, 3) rows: screen right, screen up, toward the viewer (world units)."""
        if self.up not in ("y", "z"):
            raise ValueError(f"up must be 'y' or 'z', got {self.up!r}")
        up = np.array([0.0, 1.0, 0.0]) if self.up == "y" else np.array([0.0, 0.0, 1.0])
        front = np.array([0.0, 0.0, 1.0]) if self.up == "y" else np.array([0.0, 1.0, 0.0])
        right = np.cross(up, front)
        a, e = math.radians(self.azimuth), math.radians(self.elevation)
        toward = math.cos(e) * (math.cos(a) * front + math.sin(a) * right) + math.sin(e) * up
        screen_x = np.cross(up, toward)
        screen_x /= np.linalg.norm(screen_x)
        return np.stack([screen_x, np.cross(toward, screen_x), toward])

    def turned(self, degrees: float) -> View:
        """The same camera moved ``degrees`` further around the up axis."""
        return View(self.azimuth + degrees, self.elevation, self.up)


# --------------------------------------------------------------------------- rasterizer


def rasterize(
    X: np.ndarray, depth: np.ndarray, F: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Z-buffer rasterization of triangles.

    Parameters
    ----------
    X : (V, 2) float pixel coordinates (column, row); pixel (r, c) has its centre at
        (c + 0.5, r + 0.5), rows go down
    depth : (V,) float, larger = nearer the viewer
    F : (F, 3) int triangles
    width, height : image size in pixels

    Returns
    -------
    face : (height, width) int64, the visible face per pixel, -1 for background
    bary : (height, width, 3) float64 barycentric coordinates of the pixel centre in it
    z : (height, width) float64 depth of the visible surface (-inf for background)
    """
    T = X[F]  # (F, 3, 2)
    Z = depth[F]
    A, B, C = T[:, 0], T[:, 1], T[:, 2]
    area2 = (B[:, 0] - A[:, 0]) * (C[:, 1] - A[:, 1]) - (B[:, 1] - A[:, 1]) * (C[:, 0] - A[:, 0])
    lo, hi = T.min(axis=1), T.max(axis=1)
    c0 = np.maximum(np.ceil(lo[:, 0] - 0.5), 0).astype(np.int64)
    c1 = np.minimum(np.floor(hi[:, 0] - 0.5), width - 1).astype(np.int64)
    r0 = np.maximum(np.ceil(lo[:, 1] - 0.5), 0).astype(np.int64)
    r1 = np.minimum(np.floor(hi[:, 1] - 0.5), height - 1).astype(np.int64)
    w, h = c1 - c0 + 1, r1 - r0 + 1
    live = np.flatnonzero((w > 0) & (h > 0) & (np.abs(area2) > 1e-12))
    # Barycentric weights of B and C as affine functions of the pixel centre (px, py).
    inv = 1.0 / area2[live]
    coef_b = np.stack([(C[live, 1] - A[live, 1]) * inv, -(C[live, 0] - A[live, 0]) * inv], axis=1)
    coef_c = np.stack([-(B[live, 1] - A[live, 1]) * inv, (B[live, 0] - A[live, 0]) * inv], axis=1)
    counts = (w * h)[live]
    ends = np.cumsum(counts)
    chunk_starts = np.searchsorted(
        ends, np.arange(0, ends[-1] if len(ends) else 0, _CANDIDATE_BUDGET)
    )
    bounds = np.unique(np.append(chunk_starts, len(live)))
    kept: list[tuple[np.ndarray, ...]] = []
    for first, last in zip(bounds[:-1], bounds[1:], strict=True):
        sel = np.arange(first, last)
        n = counts[sel]
        t = np.repeat(sel, n)  # index into live
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        faces = live[t]
        col = c0[faces] + k % w[faces]
        row = r0[faces] + k // w[faces]
        px = col + 0.5 - A[faces, 0]
        py = row + 0.5 - A[faces, 1]
        wb = coef_b[t, 0] * px + coef_b[t, 1] * py
        wc = coef_c[t, 0] * px + coef_c[t, 1] * py
        wa = 1.0 - wb - wc
        inside = (wa >= -1e-9) & (wb >= -1e-9) & (wc >= -1e-9)
        faces, wa, wb, wc = faces[inside], wa[inside], wb[inside], wc[inside]
        z = wa * Z[faces, 0] + wb * Z[faces, 1] + wc * Z[faces, 2]
        kept.append((row[inside] * width + col[inside], z, faces, wb, wc))
    face = np.full(width * height, -1, np.int64)
    bary = np.zeros((width * height, 3))
    zbuf = np.full(width * height, -np.inf)
    if kept:
        pixel, z, faces, wb, wc = (np.concatenate(parts) for parts in zip(*kept, strict=True))
        order = np.lexsort((-z, pixel))  # by pixel, nearest first
        first = np.ones(len(order), bool)
        first[1:] = pixel[order][1:] != pixel[order][:-1]
        win = order[first]
        face[pixel[win]] = faces[win]
        bary[pixel[win]] = np.stack([1.0 - wb[win] - wc[win], wb[win], wc[win]], axis=1)
        zbuf[pixel[win]] = z[win]
    return face.reshape(height, width), bary.reshape(height, width, 3), zbuf.reshape(height, width)


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (V, 3); isolated vertices get (0, 0, 1)."""
    n = face_normals(V, F) * _double_areas(V, F)[:, None]
    sums = np.zeros_like(V, dtype=np.float64)
    np.add.at(sums, F, n[:, None, :])
    length = np.linalg.norm(sums, axis=1, keepdims=True)
    return np.where(length > 0, sums / np.where(length > 0, length, 1), [0.0, 0.0, 1.0])


def _double_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)


def _lines(labels: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels whose label differs from a right or lower neighbour's."""
    edge = np.zeros(labels.shape, bool)
    edge[:, :-1] |= labels[:, 1:] != labels[:, :-1]
    edge[:-1, :] |= labels[1:, :] != labels[:-1, :]
    return edge


def shade(
    V: np.ndarray,
    F: np.ndarray,
    *,
    width: int,
    height: int,
    view: View,
    scale: float,
    center: np.ndarray,
    face_colors: np.ndarray | None = None,
    vertex_values: np.ndarray | None = None,
    cmap: str = "viridis",
    norm: Normalize | None = None,
    patch_labels: np.ndarray | None = None,
) -> np.ndarray:
    """Render one mesh into an RGB image (antialiased by 2x2 supersampling).

    Parameters
    ----------
    V : (V, 3) vertex positions, F : (F, 3) triangles
    width, height : output size in pixels
    view : camera direction
    scale : pixels per world unit (the same for every panel of a picture)
    center : (2,) screen-plane point (in ``view.basis()`` x, y) at the image centre
    face_colors : (F, 3) RGB in [0, 1] per face; default a neutral clay
    vertex_values : (V,) scalars, interpolated per pixel and mapped by ``cmap``/``norm``
    patch_labels : (F,) int; boundaries between different labels are drawn as lines

    Returns
    -------
    (height, width, 3) float64 RGB in [0, 1] on a white background.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    ss = _SUPERSAMPLE
    W, H = width * ss, height * ss
    basis = view.basis()
    P = V @ basis.T  # (x right, y up, depth toward viewer)
    X = np.stack(
        [(P[:, 0] - center[0]) * scale * ss + W / 2, (center[1] - P[:, 1]) * scale * ss + H / 2],
        axis=1,
    )
    face, bary, z = rasterize(X, P[:, 2], F, W, H)
    hit = face >= 0
    f, b = face[hit], bary[hit]

    normals = vertex_normals(V, F) @ basis.T  # camera space
    n = np.einsum("pk,pkj->pj", b, normals[F[f]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    n *= np.where(n[:, 2:3] < 0, -1.0, 1.0)  # two-sided: back faces seen through holes
    key = np.array([-0.45, 0.55, 0.70])
    key /= np.linalg.norm(key)
    fill = np.array([0.65, -0.10, 0.75])
    fill /= np.linalg.norm(fill)
    halfway = key + [0.0, 0.0, 1.0]
    halfway /= np.linalg.norm(halfway)
    key_light, fill_light = np.clip(n @ key, 0, None), np.clip(n @ fill, 0, None)
    diffuse = 0.25 + 0.62 * key_light + 0.22 * fill_light
    specular = 0.18 * np.clip(n @ halfway, 0, None) ** 36

    if vertex_values is not None:
        values = np.einsum("pk,pk->p", b, np.asarray(vertex_values, float)[F[f]])
        import matplotlib as mpl
        from matplotlib.colors import Normalize

        colormap = mpl.colormaps[cmap]
        base = colormap((norm or Normalize())(values))[:, :3]
        diffuse = 0.55 + 0.4 * key_light + 0.12 * fill_light  # flatter: data colours readable
        specular = specular * 0.5
    elif face_colors is not None:
        base = np.asarray(face_colors, float)[f, :3]
    else:
        base = np.broadcast_to(CLAY, (len(f), 3))
    image = np.empty((H, W, 3))
    image[:] = BACKGROUND
    image[hit] = np.clip(base * diffuse[:, None] + specular[:, None], 0, 1)

    # Outlines: silhouette and depth jumps (a limb in front of the body), patch borders.
    extent = max(float(np.ptp(P[:, 2])), 1e-12)
    zfill = np.where(hit, z, z[hit].min() - extent if hit.any() else 0)
    jump = np.zeros((H, W), bool)
    jump[:, :-1] |= np.abs(np.diff(zfill, axis=1)) > 0.04 * extent
    jump[:-1, :] |= np.abs(np.diff(zfill, axis=0)) > 0.04 * extent
    image[jump | _lines(hit)] *= 0.35
    if patch_labels is not None:
        labels = np.where(hit, np.asarray(patch_labels)[np.maximum(face, 0)], -1)
        image[_lines(labels) & hit] *= 0.25
    return image.reshape(height, ss, width, ss, 3).mean(axis=(1, 3))


# --------------------------------------------------------------------------- layout


@dataclass
class _Panel:
    V: np.ndarray
    F: np.ndarray
    title: str = ""
    face_colors: np.ndarray | None = None
    vertex_values: np.ndarray | None = None
    patch_labels: np.ndarray | None = None
    group: Any = None  # panels of one group (a sheet row) share their vertical centre
    view: View | None = None


def _screen_boxes(panels: Sequence[_Panel], view: View) -> list[np.ndarray]:
    """Per panel (2, 2) [[xmin, ymin], [xmax, ymax]] of its projection."""
    boxes = []
    for panel in panels:
        P = np.asarray(panel.V, float) @ (panel.view or view).basis()[:2].T
        boxes.append(np.stack([P.min(axis=0), P.max(axis=0)]))
    return boxes


def _framing(
    panels: Sequence[_Panel], view: View, width: int, height: int, margin: float = 0.06
) -> tuple[float, list[np.ndarray]]:
    """One scale (pixels per unit) for all panels and each panel's centre.

    Each panel is centred horizontally on its own mesh; panels of one ``group`` (a row of
    a comparison sheet) share their vertical centre, so a crouch or a jump shows. The
    scale fits the widest panel and the tallest group.
    """
    boxes = _screen_boxes(panels, view)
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


def _save(figure: Figure, path: str | Path) -> Path:
    buffer = bytes_io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI, facecolor="white")
    with atomic_write(path) as handle:
        handle.write(buffer.getvalue())
    return Path(path)


def _grid(
    panels: Sequence[_Panel],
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
    import matplotlib as mpl
    from matplotlib.figure import Figure

    rows = math.ceil(len(panels) / columns)
    row_labels = [textwrap.fill(label, 14) for label in row_labels]
    longest = max((len(line) for label in row_labels for line in label.split("\n")), default=0)
    left = 8 * longest + 30 if row_labels else 8  # ~8 px per character at 11 pt
    top = (34 if title else 6) + (24 if column_titles or any(p.title for p in panels) else 0)
    right, bottom = (110 if colorbar else 8), 8
    if size is not None:
        width, height = size
        pw = (width - left - right) // columns
        ph = (height - top - bottom) // rows
        if pw < 16 or ph < 16:
            raise ValueError(f"picture size {size} is too small for {rows} x {columns} panels")
        left += (width - left - right - columns * pw) // 2
        top += (height - top - bottom - rows * ph) // 2
    else:
        pw, ph = panel_size or (320, 320)
        width, height = left + columns * pw + right, top + rows * ph + bottom
    figure = Figure(figsize=(width / DPI, height / DPI), dpi=DPI, facecolor="white")
    if title:
        figure.text(0.5, 1 - 17 / height, title, ha="center", va="center", fontsize=13)
    scale, centers = _framing(panels, view, pw, ph)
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
        label, norm, cmap = colorbar
        bar_height = 0.75 * rows * ph
        axes = figure.add_axes(
            (
                (left + columns * pw + 14) / width,
                1 - (top + (rows * ph + bar_height) / 2) / height,
                16 / width,
                bar_height / height,
            )
        )
        bar = figure.colorbar(mpl.cm.ScalarMappable(norm=norm, cmap=cmap), cax=axes)
        bar.set_label(label, fontsize=9)
        bar.ax.tick_params(labelsize=8)
    return _save(figure, path)


# --------------------------------------------------------------------------- pictures


def render_meshes(
    panels: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray | None]],
    path: str | Path,
    view: View = View(),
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
        _Panel(np.asarray(V, float), np.asarray(F), name, colors) for name, V, F, colors in panels
    ]
    return _grid(items, columns or len(panels), path, view=view, size=size, title=title)


def comparison_sheet(
    frames: Sequence[int],
    rows: Mapping[str, Mapping[int, np.ndarray] | Sequence[np.ndarray]],
    faces_per_row: Mapping[str, np.ndarray] | Sequence[np.ndarray],
    path: str | Path,
    view: View = View(),
    panel_size: tuple[int, int] = (220, 220),
    title: str = "",
) -> Path:
    """A grid: one column per chosen frame, one row per animation (source, DT, ...).

    Parameters
    ----------
    frames : the frame numbers to show (columns)
    rows : label -> frames (a ``Frames`` / mapping frame number -> (V, 3), or a list
        aligned with ``frames``), e.g. {"source": ..., "deformation transfer": ...,
        "example-based": ..., "truth": ...}
    faces_per_row : label -> (F, 3) triangles of that row's mesh (or a list in row order);
        rows may have different meshes (cat vs lion)
    path : output PNG
    view : camera direction, the same for all panels
    panel_size : (width, height) pixels per panel
    title : picture title

    Returns
    -------
    The written path. One scale for the whole sheet; each row is centred on the union of
    its frames, so motion along a row shows. A frame a row lacks is left blank.
    """
    labels = list(rows)
    if not isinstance(faces_per_row, Mapping):
        faces_per_row = dict(zip(labels, faces_per_row, strict=True))
    panels: list[_Panel] = []
    for label in labels:
        values = rows[label]
        F = np.asarray(faces_per_row[label])
        for k, number in enumerate(frames):
            if isinstance(values, Mapping):
                V = values.get(number)
            else:
                V = values[k] if k < len(values) else None
            if V is None:
                panels.append(_Panel(np.zeros((0, 3)), np.zeros((0, 3), np.int64), group=label))
            else:
                panels.append(_Panel(np.asarray(V, float), F, group=label))
    drawn = [p for p in panels if len(p.V)]
    if not drawn:
        raise ValueError("comparison_sheet: no row has any of the chosen frames")
    for panel in panels:  # a blank borrows a point of its row so framing stays defined
        if not len(panel.V):
            same_row = [p for p in drawn if p.group == panel.group] or drawn
            panel.V = same_row[0].V[:1]
    return _grid(
        panels,
        len(frames),
        path,
        view=view,
        panel_size=panel_size,
        row_labels=labels,
        column_titles=[f"frame {n}" for n in frames],
        title=title,
    )


def error_heatmap(
    V: np.ndarray,
    F: np.ndarray,
    error: np.ndarray,
    path: str | Path,
    view: View = View(),
    size: tuple[int, int] = (760, 400),
    *,
    vmax: float | None = None,
    title: str = "",
    cmap: str = "YlOrRd",
) -> Path:
    """A mesh coloured by per-vertex error, from the front and from behind, with a colour bar.

    Parameters
    ----------
    V : (V, 3) positions, F : (F, 3) triangles
    error : (V,) error per vertex, as a fraction of the bounding-box diagonal
    path : output PNG
    view : camera direction of the first panel (the second is turned 180 degrees)
    size : (width, height) of the PNG in pixels
    vmax : top of the colour scale (default the largest error)
    title : picture title
    cmap : matplotlib colour map

    Returns
    -------
    The written path.
    """
    error = np.asarray(error, float)
    if error.shape != (len(V),):
        raise MeshError(f"error must have one value per vertex ({len(V)}), got {error.shape}")
    from matplotlib.colors import Normalize

    top = float(vmax if vmax is not None else max(error.max(), 1e-12))
    norm = Normalize(0.0, top)
    panels = [
        _Panel(np.asarray(V, float), np.asarray(F), vertex_values=error, view=v)
        for v in (view, view.turned(180))
    ]
    colorbar = (ERROR_UNITS, norm, cmap)
    return _grid(panels, 2, path, view=view, size=size, title=title, colorbar=colorbar)


def patch_colors(count: int) -> np.ndarray:
    """(count, 3) distinct RGB colours: tab20 (dark shades, then light), then golden-ratio hues."""
    import matplotlib as mpl
    from matplotlib.colors import to_rgb

    tab = np.array([to_rgb(c) for c in mpl.colormaps["tab20"].colors])
    palette = np.vstack([tab[0::2], tab[1::2]])
    if count <= len(palette):
        return palette[:count]
    hues = (np.arange(count - len(palette)) * 0.618033988749895) % 1.0
    values = 0.75 + 0.2 * (np.arange(len(hues)) % 2)
    hsv = np.stack([hues, np.full_like(hues, 0.55), values], axis=1)
    return np.vstack([palette, mpl.colors.hsv_to_rgb(hsv)])


def segmentation_picture(
    V: np.ndarray,
    F: np.ndarray,
    labels: np.ndarray,
    path: str | Path,
    view: View = View(),
    size: tuple[int, int] = (700, 380),
    *,
    title: str = "",
) -> Path:
    """Near-rigid patches in distinct colours with their borders, front and back (cf. seed Fig. 4c).

    Parameters
    ----------
    V : (V, 3) positions, F : (F, 3) triangles
    labels : (F,) int patch of each face, 0..P-1
    path : output PNG
    view : camera direction of the first panel (the second is turned 180 degrees)
    size : (width, height) of the PNG in pixels
    title : picture title (default "P patches")

    Returns
    -------
    The written path.
    """
    labels = np.asarray(labels, np.int64)
    if labels.shape != (len(F),):
        raise MeshError(f"labels must have one value per face ({len(F)}), got {labels.shape}")
    _, dense = np.unique(labels, return_inverse=True)
    colors = patch_colors(int(dense.max()) + 1)[dense]
    count = int(dense.max()) + 1
    title = title or f"{count} patch{'es' if count != 1 else ''}"
    panels = [
        _Panel(np.asarray(V, float), np.asarray(F), face_colors=colors, patch_labels=dense, view=v)
        for v in (view, view.turned(180))
    ]
    return _grid(panels, 2, path, view=view, size=size, title=title)


# --------------------------------------------------------------------------- nodes


def vertex_errors(result_V: np.ndarray, truth_V: np.ndarray, reference_V: np.ndarray) -> np.ndarray:
    """Per-vertex error after removing the best translation, / reference bbox diagonal.

    Parameters
    ----------
    result_V, truth_V : (V, 3) computed and true positions
    reference_V : (V', 3) positions whose bounding-box diagonal is the unit

    Returns
    -------
    (V,) float64 ``||(r_i - t_i) - mean(r - t)|| / diag`` (the per-vertex values whose
    mean and max ``evaluate.truth`` reports).
    """
    difference = np.asarray(result_V, float) - np.asarray(truth_V, float)
    if difference.ndim != 2 or difference.shape[1] != 3:
        raise MeshError(f"result and truth must be [V,3] alike, got {difference.shape}")
    difference -= difference.mean(axis=0)
    return np.linalg.norm(difference, axis=1) / bbox_diagonal(reference_V)


def _pick_frames(numbers: Sequence[int], chosen: Sequence[int] | None, columns: int) -> list[int]:
    if chosen:
        missing = [n for n in chosen if n not in numbers]
        if missing:
            raise KeyError(f"frames {missing} are not in the animation (frames {list(numbers)})")
        return list(chosen)
    picks = np.unique(np.linspace(0, len(numbers) - 1, min(columns, len(numbers))).round())
    return [numbers[int(i)] for i in picks]


def _comparison(
    rows: dict[str, tuple[Frames[np.ndarray], np.ndarray]],
    path: str,
    frames: list[int] | None,
    columns: int,
    view: View,
) -> dict[str, list[str]]:
    numbers = list(rows["example-based"][0])
    chosen = _pick_frames(numbers, frames, columns)
    written = comparison_sheet(
        chosen,
        {
            label: {n: values[n] for n in chosen if n in values}
            for label, (values, _) in rows.items()
        },
        {label: F for label, (_, F) in rows.items()},
        path,
        view=view,
    )
    return {"files": [str(written)]}


_FRAMES_DOC = "frame numbers to show (default: `columns` evenly spaced frames)"


@node("render.comparison", version=2, sink=True, outputs={"files": list[str]})
def render_comparison(
    source: Frames[Vertices],
    source_mesh: Mesh,
    transferred: Frames[Vertices],
    result: Frames[Vertices],
    target: Mesh,
    truth: Frames[Vertices] | None = None,
    *,
    path: Annotated[OutputPath, "output PNG"],
    frames: Annotated[list[int] | None, _FRAMES_DOC] = None,
    columns: Annotated[int, "number of frames shown when `frames` is not given"] = 5,
    azimuth: Annotated[float, "camera degrees around the up axis (0 = front)"] = 35.0,
    elevation: Annotated[float, "camera degrees above the horizon"] = 15.0,
    up: Annotated[Up, "world up axis: y or z"] = "y",
) -> dict[str, list[str]]:
    """PNG: source, plain transfer, example-based result (and truth, if wired) side by side."""
    rows = {
        "source": (source, source_mesh.faces),
        "deformation transfer": (transferred, target.faces),
        "example-based": (result, target.faces),
    }
    if truth is not None:
        rows["truth"] = (truth, target.faces)
    return _comparison(rows, path, frames, columns, View(azimuth, elevation, up))


@node("render.error_heatmap", version=1, sink=True, outputs={"files": list[str]})
def render_error_heatmap(
    result: Frames[Vertices],
    truth: Frames[Vertices],
    target: Mesh,
    *,
    path: Annotated[OutputPath, "output PNG"],
    frame: Annotated[
        int | None, "frame to show (default: the one with the largest mean error)"
    ] = None,
    vmax: Annotated[float | None, "top of the colour scale (default: the largest error)"] = None,
    azimuth: Annotated[float, "camera degrees around the up axis (0 = front)"] = 35.0,
    elevation: Annotated[float, "camera degrees above the horizon"] = 15.0,
    up: Annotated[Up, "world up axis: y or z"] = "y",
) -> dict[str, list[str]]:
    """PNG: the result at one frame coloured by its distance to the truth (bbox-diagonal units)."""
    common = [n for n in result if n in truth]
    if not common:
        raise KeyError(f"result ({result!r}) and truth ({truth!r}) share no frame")
    if frame is None:
        frame = max(
            common, key=lambda n: vertex_errors(result[n], truth[n], target.vertices).mean()
        )
    elif frame not in common:
        raise KeyError(f"frame {frame} is not in both result and truth (frames {common})")
    V = result[frame]
    error = vertex_errors(V, truth[frame], target.vertices)
    title = f"frame {frame}: mean {error.mean():.4f}, max {error.max():.4f}"
    written = error_heatmap(
        V, target.faces, error, path, View(azimuth, elevation, up), vmax=vmax, title=title
    )
    return {"files": [str(written)]}


@node("render.segmentation", version=1, sink=True, outputs={"files": list[str]})
def render_segmentation(
    target: Mesh,
    segmentation: Segmentation,
    *,
    path: Annotated[OutputPath, "output PNG"],
    azimuth: Annotated[float, "camera degrees around the up axis (0 = front)"] = 35.0,
    elevation: Annotated[float, "camera degrees above the horizon"] = 15.0,
    up: Annotated[Up, "world up axis: y or z"] = "y",
) -> dict[str, list[str]]:
    """PNG: the target's near-rigid patches in distinct colours (cf. the seed's Fig. 4c)."""
    written = segmentation_picture(
        target.vertices, target.faces, segmentation.labels, path, View(azimuth, elevation, up)
    )
    return {"files": [str(written)]}
