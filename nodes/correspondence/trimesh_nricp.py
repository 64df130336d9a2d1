"""``correspondence.trimesh_nricp``: the baseline fit of ``trimesh.registration.nricp_sumner``.

The same pairing as ``correspondence.markers`` (``triangle_correspondence``) on the fit of
trimesh's implementation of Sumner & Popović 2004 §5, whose markers are landmarks (a soft
term, weight 1000) rather than hard constraints.
"""

from __future__ import annotations

import time
from typing import Annotated, Any

import numpy as np

from ebdt.nodes.correspondence.fit import fit_weights
from ebdt.nodes.correspondence.marker_files import read_markers, require_markers
from ebdt.nodes.correspondence.pairing import THRESHOLD, fit_report, triangle_correspondence
from ebdt.nodes.types import Correspondence, Mesh
from ebdt.runner.node import node
from ebdt.runner.types import InputFile


@node(
    "correspondence.trimesh_nricp",
    version=2,
    outputs={"correspondence": Correspondence, "fitted": Mesh},
)
def correspondence_trimesh_nricp(
    source: Mesh,
    target: Mesh,
    *,
    markers: Annotated[InputFile, "marker file: 'source target' vertex pairs per line"],
    index_base: Annotated[int, "0 if the marker file's indices are 0-based, 1 if 1-based"] = 0,
    weights: Annotated[
        dict[str, float] | None, "{smooth: w_S, identity: w_I}; default trimesh's (1, 0.001)"
    ] = None,
    schedule: Annotated[
        list[float] | None, "w_C per step; default trimesh's [1, 1, 10, 100]"
    ] = None,
    threshold: Annotated[float, "triangle pairing radius, in mean target edge lengths"] = THRESHOLD,
) -> dict[str, Any]:
    """Baseline: the same correspondence, fitted by ``trimesh.registration.nricp_sumner``.

    The markers are trimesh's landmarks (a soft term, weight 1000, not hard constraints);
    the pairing is ``triangle_correspondence``, as in ``correspondence.markers``.
    """
    pairs_in = read_markers(markers, len(source.vertices), len(target.vertices), index_base)
    start = time.perf_counter()
    fitted_V = fit_with_trimesh(
        source,
        target,
        pairs_in,
        w_smooth=fit_weights(weights)[0] if weights else 1.0,
        w_identity=fit_weights(weights)[1] if weights else 0.001,
        w_closest=None if schedule is None else tuple(schedule),
    )
    fitted = Mesh(fitted_V, source.faces, f"{source.name} fitted to {target.name} (trimesh)")
    pairs = triangle_correspondence(fitted, target, threshold)
    return {
        "correspondence": Correspondence(
            pairs,
            "correspondence.trimesh_nricp",
            fit_report(fitted, target, pairs, pairs_in, time.perf_counter() - start),
        ),
        "fitted": fitted,
    }


def fit_with_trimesh(
    source: Mesh,
    target: Mesh,
    markers: np.ndarray,
    *,
    w_smooth: float = 1.0,
    w_identity: float = 0.001,
    w_closest: tuple[float, ...] | None = None,
) -> np.ndarray:
    """Fit the source onto the target with ``trimesh.registration.nricp_sumner``.

    Parameters
    ----------
    source, target : Mesh
    markers : (M, 2) int
        Landmarks: (source vertex, target vertex), 0-based.
    w_smooth, w_identity : float
        trimesh's ws and wi.
    w_closest : sequence of float, optional
        trimesh's wc per step; ``None`` keeps trimesh's [1, 1, 10, 100].

    Returns
    -------
    (V, 3) float64 fitted source vertices.
    """
    import trimesh
    from trimesh.registration import nricp_sumner

    markers = require_markers(markers, source, target)
    schedule = (1.0, 1.0, 10.0, 100.0) if w_closest is None else w_closest
    steps = [[w_c, w_identity, w_smooth, 1000.0, 0.0] for w_c in schedule]
    return np.asarray(
        nricp_sumner(
            trimesh.Trimesh(source.vertices, source.faces, process=False),
            trimesh.Trimesh(target.vertices, target.faces, process=False),
            source_landmarks=markers[:, 0],
            target_positions=target.vertices[markers[:, 1]],
            steps=steps,
        ),
        dtype=np.float64,
    )
