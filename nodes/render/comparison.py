"""``render.comparison``: source, plain transfer, example-based result (and truth) side by side."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np

from ebdt.nodes.types import Mesh, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames, OutputPath

if TYPE_CHECKING:  # matplotlib is imported when a picture is drawn: fast CLI start
    pass
from ebdt.nodes.render.layout import Panel, grid
from ebdt.nodes.render.raster import DEFAULT_VIEW, Up, View


def comparison_sheet(
    frames: Sequence[int],
    rows: Mapping[str, Mapping[int, np.ndarray] | Sequence[np.ndarray]],
    faces_per_row: Mapping[str, np.ndarray] | Sequence[np.ndarray],
    path: str | Path,
    view: View = DEFAULT_VIEW,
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
    panels: list[Panel] = []
    for label in labels:
        values = rows[label]
        F = np.asarray(faces_per_row[label])
        for k, number in enumerate(frames):
            if isinstance(values, Mapping):
                V = values.get(number)
            else:
                V = values[k] if k < len(values) else None
            if V is None:
                panels.append(Panel(np.zeros((0, 3)), np.zeros((0, 3), np.int64), group=label))
            else:
                panels.append(Panel(np.asarray(V, float), F, group=label))
    drawn = [p for p in panels if len(p.V)]
    if not drawn:
        raise ValueError("comparison_sheet: no row has any of the chosen frames")
    for panel in panels:  # a blank borrows a point of its row so framing stays defined
        if not len(panel.V):
            same_row = [p for p in drawn if p.group == panel.group] or drawn
            panel.V = same_row[0].V[:1]
    return grid(
        panels,
        len(frames),
        path,
        view=view,
        panel_size=panel_size,
        row_labels=labels,
        column_titles=[f"frame {n}" for n in frames],
        title=title,
    )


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
