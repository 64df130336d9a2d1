"""``correspondence.markers``: fit the source onto the target from markers, then pair.

Sumner & Popović 2004 §5: ``fit_source_to_target`` (``fit``) deforms the source reference
towards the target with the markers pinned (released for the last ``RELEASE`` steps);
``triangle_correspondence`` (``pairing``) pairs triangles with close centroids and
compatible normals, both ways.
"""

from __future__ import annotations

import time
from typing import Annotated, Any

from ebdt.nodes.correspondence.fit import (
    ALIGN,
    W_CLOSEST,
    W_SMOOTH_RELEASED,
    fit_source_to_target,
    fit_weights,
)
from ebdt.nodes.correspondence.marker_files import read_markers
from ebdt.nodes.correspondence.pairing import (
    MARKERS_THRESHOLD,
    fit_report,
    triangle_correspondence,
)
from ebdt.nodes.types import Correspondence, Mesh
from ebdt.runner.node import node
from ebdt.runner.types import InputFile


@node(
    "correspondence.markers", version=3, outputs={"correspondence": Correspondence, "fitted": Mesh}
)
def correspondence_markers(
    source: Mesh,
    target: Mesh,
    *,
    markers: Annotated[InputFile, "marker file: 'source target' vertex pairs per line"],
    index_base: Annotated[int, "0 if the marker file's indices are 0-based, 1 if 1-based"] = 0,
    weights: Annotated[
        dict[str, float] | None,
        "{smooth: w_S, identity: w_I, smooth_released: w_S once the markers are released}; "
        "default {smooth: 1, identity: 3, smooth_released: 100}",
    ] = None,
    schedule: Annotated[
        list[float] | None, "w_C per fitting step; default [0, 1, 20, 300, 5000, 5000]"
    ] = None,
    threshold: Annotated[
        float, "triangle pairing radius, in mean target edge lengths"
    ] = MARKERS_THRESHOLD,
    align: Annotated[
        str, "pre-align the source to the markers: 'rigid', 'similarity' or 'none'"
    ] = ALIGN,
) -> dict[str, Any]:
    """Triangle correspondence from markers: fit the source onto the target, then pair.

    Sumner & Popović 2004 §5: the source reference is deformed towards the target with the
    markers pinned (released for the last ``RELEASE`` steps; ``fit_source_to_target``),
    then triangles with close centroids and compatible normals are paired both ways
    (``triangle_correspondence``).
    """
    pairs_in = read_markers(markers, len(source.vertices), len(target.vertices), index_base)
    w_smooth, w_identity = fit_weights(weights)
    start = time.perf_counter()
    fitted_V = fit_source_to_target(
        source,
        target,
        pairs_in,
        w_smooth=w_smooth,
        w_identity=w_identity,
        w_closest=W_CLOSEST if schedule is None else tuple(schedule),
        align=align,
        w_smooth_released=float((weights or {}).get("smooth_released", W_SMOOTH_RELEASED)),
    )
    fitted = Mesh(fitted_V, source.faces, f"{source.name} fitted to {target.name}")
    pairs = triangle_correspondence(fitted, target, threshold)
    return {
        "correspondence": Correspondence(
            pairs,
            "correspondence.markers",
            fit_report(fitted, target, pairs, pairs_in, time.perf_counter() - start),
        ),
        "fitted": fitted,
    }
