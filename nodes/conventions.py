"""Scene conventions: which axis is up, how long a unit is, how many frames a second.

A USD stage says all three (``upAxis``, ``metersPerUnit``, ``timeCodesPerSecond``); an
OBJ, PLY or PC2 file says none, and is taken as every DCC exports it: Y-up, metres
(``ebdt transfer --up-axis`` / ``--meters-per-unit`` say otherwise). ebdt computes a
transfer in the target's frame: the source is brought into it (``to_frame``) before
anything else, and the result is written with the target's conventions.

Units scale nothing in the deformation (deformation gradients are unitless): a source in
centimetres onto a target in metres gives the same shape, its translation scaled by
0.01. Frame rates change no frame numbers (frame ``n`` stays frame ``n``): ``fps`` is
what a written stage or GLB says.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, TypeAlias

import numpy as np

UpAxis: TypeAlias = Literal["y", "z"]

UP_AXES: tuple[UpAxis, ...] = ("y", "z")

_Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""(x, y, z) -> (x, z, -y): a Z-up scene turned Y-up, -90 degrees about X (the inverse of
the +90 degrees about X with which Blender's USD and glTF exporters turn Y-up into Z-up)."""


@dataclass(frozen=True)
class SceneConventions:
    """The frame a mesh's vertices are in.

    Attributes
    ----------
    up_axis : "y" or "z" (USD ``upAxis``, lower case)
    meters_per_unit : metres in one unit of the vertices (USD ``metersPerUnit``; 0.01:
        centimetres)
    fps : frames per second (USD ``timeCodesPerSecond``); None: the file says nothing
    """

    up_axis: UpAxis = "y"
    meters_per_unit: float = 1.0
    fps: float | None = None

    def __post_init__(self) -> None:
        if self.up_axis not in UP_AXES:
            raise ValueError(f"up axis must be one of {UP_AXES}, got {self.up_axis!r}")
        if not (np.isfinite(self.meters_per_unit) and self.meters_per_unit > 0):
            raise ValueError(f"meters per unit must be positive, got {self.meters_per_unit}")
        if self.fps is not None and not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps must be positive, got {self.fps}")


DEFAULT = SceneConventions()
"""Y-up, metres, no frame rate: an OBJ, PLY or PC2 file with nothing said."""


def frame_change(source: SceneConventions, target: SceneConventions) -> np.ndarray:
    """The (3, 3) matrix ``M`` that takes points in ``source``'s frame to ``target``'s
    (``points @ M.T``): the up axis turned, then the length scaled by
    ``source.meters_per_unit / target.meters_per_unit``."""
    rotation = np.eye(3)
    if source.up_axis != target.up_axis:
        rotation = _Z_UP_TO_Y_UP if source.up_axis == "z" else _Z_UP_TO_Y_UP.T
    return rotation * (source.meters_per_unit / target.meters_per_unit)


def to_frame(points: np.ndarray, source: SceneConventions, target: SceneConventions) -> np.ndarray:
    """(V, 3) points in ``source``'s frame -> (V, 3) float64 in ``target``'s (unchanged,
    not copied, when both frames are the same)."""
    if source.up_axis == target.up_axis and source.meters_per_unit == target.meters_per_unit:
        return points
    return np.asarray(points, dtype=np.float64) @ frame_change(source, target).T
