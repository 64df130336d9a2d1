"""``render.segmentation``: near-rigid patches in distinct colours (cf. the seed's Fig. 4c)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np

from ebdt.nodes.types import Mesh, MeshError, Segmentation
from ebdt.runner.node import node
from ebdt.runner.types import OutputPath

if TYPE_CHECKING:  # matplotlib is imported when a picture is drawn: fast CLI start
    pass
from ebdt.nodes.render.layout import Panel, grid
from ebdt.nodes.render.raster import DEFAULT_VIEW, Up, View


def patch_colors(count: int) -> np.ndarray:
    """(count, 3) distinct RGB colours: tab20 (dark shades, then light), then golden-ratio hues."""
    import matplotlib as mpl

    tab20 = mpl.colormaps["tab20"]
    tab = tab20(np.arange(tab20.N))[:, :3]  # its 20 colours, RGB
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
    view: View = DEFAULT_VIEW,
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
        Panel(np.asarray(V, float), np.asarray(F), face_colors=colors, patch_labels=dense, view=v)
        for v in (view, view.turned(180))
    ]
    return grid(panels, 2, path, view=view, size=size, title=title)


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
