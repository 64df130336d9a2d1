"""``render.error_heatmap``: a result coloured by its per-vertex distance to the truth."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np

from ebdt.nodes.geometry import bbox_diagonal
from ebdt.nodes.types import Mesh, MeshError, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames, OutputPath

if TYPE_CHECKING:  # matplotlib is imported when a picture is drawn: fast CLI start
    pass
from ebdt.nodes.render.layout import Panel, grid
from ebdt.nodes.render.raster import DEFAULT_VIEW, ERROR_UNITS, Up, View


def error_heatmap(
    V: np.ndarray,
    F: np.ndarray,
    error: np.ndarray,
    path: str | Path,
    view: View = DEFAULT_VIEW,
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
        Panel(np.asarray(V, float), np.asarray(F), vertex_values=error, view=v)
        for v in (view, view.turned(180))
    ]
    colorbar = (ERROR_UNITS, norm, cmap)
    return grid(panels, 2, path, view=view, size=size, title=title, colorbar=colorbar)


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
