"""Pairing the triangles of a fitted source and a target (Sumner & Popović 2004, §5).

Triangles whose centroids are close and whose normals are compatible are paired, both
from source to target and from target to source, so every triangle of either mesh is
paired. ``fit_report`` is what the fitting nodes report about a fit and its pairs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ebdt.nodes.correspondence.surface import TargetSurface, vertex_normals
from ebdt.nodes.geometry import (
    bbox_diagonal,
    edge_lengths,
    face_normals,
)
from ebdt.nodes.types import Mesh

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

THRESHOLD = 1.5
"""Default triangle-pairing radius, in mean edge lengths of the target. On cat → lion
with the default fit (markers released for the last two steps), mean / max error
0.0060 / 0.058 at 0.5, 0.0058 / 0.051 at 0.75, 0.0063 / 0.050 at 1, 0.0070 / 0.047 at
1.5 (470k pairs), 0.0070 / 0.048 at 2 (960k pairs). A wider radius averages the source
gradients over more triangles, which lowers the max (strongly deformed folds) and raises
the mean; 1.5 is the widest before the mean grows further. With the transfer system
weighting each target face by its area instead of its pair count (proposed for
``ebdt.nodes.transfer``; ``bench/cat_lion.py --area-weighted 1.5``) the same pairs give
0.0057 / 0.044."""


MARKERS_THRESHOLD = 1.75
"""Pairing radius of ``correspondence.markers`` (mean target edge lengths), chosen with its
fit's smoothness prior once the markers are released (``fit.W_SMOOTH_RELEASED``, issue
11): cat → lion mean / max 0.00548 / 0.0420 at 1.25, 0.00539 / 0.0406 at 1.5, 0.00540 /
0.0396 at 1.75 and 0.00560 / 0.0407 at 2 (bench/cat_lion.py --threshold). Overlapping-
area pairing (each triangle paired with the triangles its sample points project to, both
ways, plus the closest compatible pairs) gave 0.0069 / 0.053 alone and 0.0059 / 0.044
with the 1.5-edge pairs; keeping only pairs with normals within 45°, 0.0058 / 0.048:
averaging over a wider neighbourhood is what lowers the max."""


def triangle_correspondence(fitted: Mesh, target: Mesh, threshold: float = THRESHOLD) -> np.ndarray:
    """Pair triangles of a fitted source and a target (Sumner & Popović 2004, §5).

    Two triangles are compatible when their normals make an angle below 90°. Pairs are
    (a) every compatible pair whose centroids lie within ``threshold`` mean target edge
    lengths, (b) each source triangle with its closest compatible target triangle and
    (c) each target triangle with its closest compatible source triangle (so every
    triangle of either mesh is paired), deduplicated.

    Parameters
    ----------
    fitted : Mesh
        The source deformed onto the target (``fit_source_to_target``), source faces.
    target : Mesh
    threshold : float
        Pairing radius in mean edge lengths of the target (≥ 0).

    Returns
    -------
    (K, 2) int64
        Rows (source face, target face), sorted.
    """
    from scipy.spatial import cKDTree

    if threshold < 0:
        raise ValueError(f"threshold must be ≥ 0 (mean target edge lengths), got {threshold}")
    source_c = fitted.vertices[fitted.faces].mean(axis=1)
    target_c = target.vertices[target.faces].mean(axis=1)
    source_n = face_normals(fitted.vertices, fitted.faces)
    target_n = face_normals(target.vertices, target.faces)
    radius = threshold * float(edge_lengths(target.vertices, target.faces).mean())
    source_tree, target_tree = cKDTree(source_c), cKDTree(target_c)

    pairs = [np.zeros((0, 2), dtype=np.int64)]
    if radius > 0:
        near = source_tree.sparse_distance_matrix(target_tree, radius, output_type="ndarray")
        st = np.column_stack([near["i"], near["j"]]).astype(np.int64)
        pairs.append(st[np.einsum("kd,kd->k", source_n[st[:, 0]], target_n[st[:, 1]]) > 0])
    pairs.append(_closest_compatible(source_c, source_n, target_tree, target_n))
    pairs.append(_closest_compatible(target_c, target_n, source_tree, source_n)[:, ::-1])
    return np.unique(np.vstack(pairs), axis=0)


def _closest_compatible(
    centroids: np.ndarray, normals: np.ndarray, tree: cKDTree, tree_normals: np.ndarray
) -> np.ndarray:
    """(i, j) for each query triangle i and its closest compatible triangle j in ``tree``.

    The search widens (8, 64, ... nearest) until a compatible triangle is found; query
    triangles with no compatible triangle at all are left out.
    """
    count = tree.n
    query = np.arange(len(centroids))
    found = [np.zeros((0, 2), dtype=np.int64)]
    k = 8
    while query.size:
        k = min(k, count)
        _, nearest = tree.query(centroids[query], k=k)
        nearest = nearest.reshape(len(query), -1)
        ok = np.einsum("nkd,nd->nk", tree_normals[nearest], normals[query]) > 0
        hit = ok.any(axis=1)
        first = ok.argmax(axis=1)
        found.append(np.column_stack([query[hit], nearest[hit, first[hit]]]))
        query = query[~hit]
        if k == count:
            break
        k *= 8
    return np.vstack(found).astype(np.int64)


def fit_report(
    fitted: Mesh, target: Mesh, pairs: np.ndarray, markers: np.ndarray, seconds: float
) -> dict[str, Any]:
    """What a correspondence node reports: sizes, coverage, fit distance, timing."""
    surface = TargetSurface(target)
    c, found = surface.closest(fitted.vertices, vertex_normals(fitted.vertices, fitted.faces))
    distance = np.linalg.norm(fitted.vertices - c, axis=1)[found]
    scale = bbox_diagonal(target.vertices) or 1.0
    return {
        "pairs": len(pairs),
        "markers": len(markers),
        "source_faces_paired": float(np.unique(pairs[:, 0]).size / len(fitted.faces)),
        "target_faces_paired": float(np.unique(pairs[:, 1]).size / len(target.faces)),
        "fit_distance_mean": float(distance.mean() / scale) if distance.size else float("nan"),
        "fit_distance_max": float(distance.max() / scale) if distance.size else float("nan"),
        "seconds": seconds,
    }
