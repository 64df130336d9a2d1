"""``segmentation.rotation_clusters``: patches of faces that rotate alike over all poses.

Each face is described by its rotation sequence (polar factor of its gradient relative to
the target reference in every transferred pose); connectivity-constrained Ward
agglomeration groups adjacent faces while each group's RMS rotation deviation stays
within a tolerance; small groups merge; the rigid steps (``rigid.rigid_tail``) follow.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Annotated

import numpy as np

from ebdt.nodes.geometry import (
    columns,
    face_adjacency,
    gradient_columns,
    inverse_frame_columns,
    polar,
)
from ebdt.nodes.segmentation.patches import (
    automatic_min_faces,
    checked_poses,
    merge_small,
    patch_graph,
    renumber,
)
from ebdt.nodes.segmentation.rigid import (
    RIGID_MERGE_RATIO,
    RIGID_POSES,
    MergeRatioParam,
    RefineParam,
    RigidPosesParam,
    rigid_moments,
    rigid_tail,
)
from ebdt.nodes.types import Mesh, Segmentation, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames

ROTATION_TOLERANCE = 0.15
"""rotation_clusters: RMS rotation angle (radians) of a face from its cluster centre."""


def rotation_sequences(V_ref: np.ndarray, poses: Iterable[np.ndarray], F: np.ndarray) -> np.ndarray:
    """Per face, the rotation part of its gradient in every pose, flattened.

    Returns
    -------
    (F, 9·N) float64
        Row f = the N rotation matrices R_f (polar factor of Q_f, seed Eq. 1 and 7),
        each flattened row-major; dimensionless.
    """
    inverse = inverse_frame_columns(V_ref, F, "reference")  # once, not per pose
    rotations = []
    for V in poses:
        Q = np.empty((len(F), 3, 3))
        gradient_columns(V, F, inverse, out=columns(Q))  # seed Eq. 1
        rotations.append(polar(Q)[0].reshape(len(F), 9))  # seed Eq. 7
    if not rotations:
        return np.zeros((len(F), 0))
    return np.concatenate(rotations, axis=1)


def agglomerate(
    X: np.ndarray, pairs: np.ndarray, *, tolerance: float = ROTATION_TOLERANCE
) -> np.ndarray:
    """Connectivity-constrained Ward agglomeration of rotation sequences.

    Every face starts as its own cluster; adjacent clusters (over the dual graph) merge in
    order of Ward's cost n_a n_b / (n_a + n_b) · ||μ_a − μ_b||², as long as the merged
    cluster's mean squared deviation per pose stays within the chordal equivalent of
    ``tolerance`` (8 sin²(θ/2) for an RMS rotation angle θ). Merges are made in rounds
    of reciprocal nearest neighbours (each cluster's cheapest admissible neighbour; the
    mutual pairs merge at once), which for Ward's cost gives the same hierarchy as
    one-at-a-time merging; clusters are connected by construction.

    Parameters
    ----------
    X : (F, 9·N) float64, flattened rotation matrices (``rotation_sequences``)
    pairs : (E, 2) int64, adjacent face pairs
    tolerance : float, radians

    Returns
    -------
    (F,) int64 labels 0..P-1, each patch connected.
    """
    face_count, width = X.shape
    poses = max(width // 9, 1)
    limit = poses * 8.0 * math.sin(tolerance / 2.0) ** 2
    n = np.ones(face_count)
    total = X.astype(np.float64).copy()
    sse = np.zeros(face_count)
    labels = np.arange(face_count)
    edges = pairs.copy()
    while True:  # rounds of reciprocal-nearest-neighbour merges (tens, not per face)
        edges = np.unique(np.sort(edges, axis=1), axis=0)
        edges = edges[edges[:, 0] != edges[:, 1]]
        if len(edges) == 0:
            break
        a, b = edges[:, 0], edges[:, 1]
        mean_a, mean_b = total[a] / n[a, None], total[b] / n[b, None]
        ward = n[a] * n[b] / (n[a] + n[b]) * ((mean_a - mean_b) ** 2).sum(axis=1)
        admissible = (sse[a] + sse[b] + ward) / (n[a] + n[b]) <= limit
        if not admissible.any():
            break
        src = np.concatenate([a[admissible], b[admissible]])
        dst = np.concatenate([b[admissible], a[admissible]])
        cost = np.concatenate([ward[admissible], ward[admissible]])
        order = np.lexsort((dst, cost, src))
        clusters, first = np.unique(src[order], return_index=True)
        best = np.full(face_count, -1)
        best[clusters] = dst[order][first]
        mutual = (best[best[clusters]] == clusters) & (clusters < best[clusters])
        keep, gone = clusters[mutual], best[clusters][mutual]
        merged_ward = (
            n[keep]
            * n[gone]
            / (n[keep] + n[gone])
            * ((total[keep] / n[keep, None] - total[gone] / n[gone, None]) ** 2).sum(axis=1)
        )
        sse[keep] += sse[gone] + merged_ward
        n[keep] += n[gone]
        total[keep] += total[gone]
        n[gone], total[gone], sse[gone] = 1.0, 0.0, 0.0  # dead clusters, never referenced
        mapping = np.arange(face_count)
        mapping[gone] = keep
        labels, edges = mapping[labels], mapping[edges]
    return renumber(labels)


@node("segmentation.rotation_clusters", version=5)
def rotation_clusters(
    target: Mesh,
    transferred: Frames[Vertices],
    *,
    tolerance: Annotated[float, "RMS rotation angle (radians) of a face from its cluster"] = (
        ROTATION_TOLERANCE
    ),
    min_faces: Annotated[int, "smaller patches merge into a neighbour; 0 = 1% of faces"] = 0,
    refine: RefineParam = True,
    merge_ratio: MergeRatioParam = RIGID_MERGE_RATIO,
    rigid_poses: RigidPosesParam = RIGID_POSES,
) -> Segmentation:
    """Patches of faces that rotate alike over all poses, made connected.

    Each face is described by its rotation sequence (polar factor of its gradient
    relative to the target reference in every transferred pose); connectivity-constrained
    Ward agglomeration (``agglomerate``) groups adjacent faces while each group's RMS
    rotation deviation stays within ``tolerance``; groups smaller than ``min_faces``
    merge into the neighbour whose mean rotation sequence is closest; then, with
    ``refine``, the boundaries move to where the patches' rigid motions per pose (seed
    Eq. 3) fit the faces best (``refine_rigid``), patches spanning a joint split
    (``split_rigid``), adjacent patches that one rigid motion fits nearly as well as two
    merge one pair at a time, refined after each (``merge_rigid``), and patches that
    became too small merge.

    Parameters
    ----------
    target : Mesh
    transferred : Frames[Vertices], each (V, 3)
    tolerance : float, radians
    min_faces : int, 0 = 1 % of the face count
    refine : bool, rigid-motion refinement, split and merge of the patches
    merge_ratio : float, ``split_rigid`` / ``merge_rigid``'s ratio (dimensionless);
        0 = refinement only
    rigid_poses : int, poses the rigid steps fit, evenly spaced (``evenly_spaced``); 0 = all

    Returns
    -------
    Segmentation
    """
    F = target.faces
    pairs = face_adjacency(F)
    X = rotation_sequences(target.vertices, checked_poses(transferred, len(target.vertices)), F)
    labels = agglomerate(X, pairs, tolerance=tolerance)
    clusters = int(labels.max()) + 1 if labels.size else 0
    cost = np.linalg.norm(X[pairs[:, 0]] - X[pairs[:, 1]], axis=1)
    smallest = int(min_faces) if min_faces > 0 else automatic_min_faces(len(F))
    labels = merge_small(labels, pairs, cost, smallest)
    merged = int(labels.max()) + 1 if labels.size else 0
    if refine:
        moments = rigid_moments(target, transferred, rigid_poses)
        labels = rigid_tail(
            labels, pairs, moments, cost, min_faces=smallest, merge_ratio=merge_ratio
        )
    info = {
        "method": "segmentation.rotation_clusters",
        "merged_patches": merged,
        "rigid_refinement": bool(refine),
        "merge_ratio": float(merge_ratio) if refine else 0.0,
        "clusters": clusters,
        "patches": int(labels.max()) + 1 if labels.size else 0,
        "min_faces": smallest,
        "tolerance": float(tolerance),
        "frames": len(transferred),
    }
    return Segmentation(labels, patch_graph(labels, target.vertices, F, pairs), info)
