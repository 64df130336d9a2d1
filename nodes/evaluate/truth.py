"""``evaluate.truth``: per-frame vertex error against a ground truth.

Distances are relative to the reference mesh's bounding-box diagonal, after removing the
best translation (the free translation of deformation transfer), so figures compare
across meshes. Frames are read one at a time (they may be lazy).
"""

from __future__ import annotations

from typing import TypedDict

import numpy as np

from ebdt.nodes.geometry import (
    bbox_diagonal,
    require_vertices,
)
from ebdt.nodes.types import Mesh, Metrics, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames

UNITS = "fraction of the reference bounding-box diagonal"


# --------------------------------------------------------------------------- truth


def truth_error(
    result_V: np.ndarray, truth_V: np.ndarray, reference_V: np.ndarray
) -> tuple[float, float]:
    """Mean and max vertex error after removing the best translation.

    Parameters
    ----------
    result_V, truth_V : (V, 3) float64
        Computed and true vertex positions (same connectivity).
    reference_V : (V', 3) float64
        Vertices of the reference mesh whose bounding-box diagonal is the unit.

    Returns
    -------
    mean, max : float
        Of ||(r_i − t_i) − d̄||, d̄ = mean_i (r_i − t_i) the least-squares translation
        (centroid difference), divided by bbox diagonal(reference_V).
    """
    result_V = np.asarray(result_V, dtype=np.float64)
    truth_V = np.asarray(truth_V, dtype=np.float64)
    if result_V.shape != truth_V.shape:
        raise ValueError(f"result {result_V.shape} and truth {truth_V.shape} differ in shape")
    difference = result_V - truth_V
    difference -= difference.mean(axis=0)  # best translation = centroid difference
    error = np.linalg.norm(difference, axis=1) / bbox_diagonal(reference_V)
    return float(error.mean()), float(error.max())


class FrameErrors(TypedDict):
    """``errors_over_frames``: the compared frames and, per frame, the mean and max error."""

    frames: list[int]
    mean: list[float]
    max: list[float]


def errors_over_frames(
    result: Frames[Vertices], truth: Frames[Vertices], reference: Mesh, what: str
) -> FrameErrors:
    numbers = [n for n in result if n in truth]
    if not numbers:
        raise ValueError(
            f"no frame has both a result and a {what}: result frames {list(result)}, "
            f"{what} frames {list(truth)}"
        )
    count = len(reference.vertices)
    means: list[float] = []
    maxima: list[float] = []
    for n in numbers:  # one frame at a time: Frames may be lazy
        r = require_vertices(result[n], count, f"result frame {n}")
        t = require_vertices(truth[n], count, f"{what} frame {n}")
        mean, maximum = truth_error(r, t, reference.vertices)
        means.append(mean)
        maxima.append(maximum)
    return {"frames": numbers, "mean": means, "max": maxima}


@node("evaluate.truth", version=1)
def evaluate_truth(result: Frames[Vertices], truth: Frames[Vertices], reference: Mesh) -> Metrics:
    """Per-frame mean/max vertex error against ground truth, relative to the bbox diagonal.

    The best translation (centroid difference) is removed per frame; frames present in
    both ``result`` and ``truth`` are compared.
    """
    per_frame = errors_over_frames(result, truth, reference, "truth")
    return {
        **per_frame,
        "overall_mean": float(np.mean(per_frame["mean"])),
        "overall_max": float(np.max(per_frame["max"])),
        "units": UNITS,
    }
