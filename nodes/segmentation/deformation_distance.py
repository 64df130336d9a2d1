"""``segmentation.deformation_distance``: near-rigid patches by deformation distance (seed §5.1).

The seed decomposes the target with the method of Lee, Wang & Chen 2006 (its ref. [14]):
the *deformation distance* of two adjacent faces is the largest difference of their
deformation gradients (seed Eq. 1, target reference → transferred pose) over all poses;
faces with a large distance are boundary candidates, the low-distance regions connected
over the dual graph become patches, boundary faces join the most similar neighbouring
patch and patches that are too small merge into their most similar neighbour. The rigid
steps (``rigid.rigid_tail``) follow.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Annotated

import numpy as np

from ebdt.nodes.geometry import (
    face_adjacency,
    gradient_columns,
    inverse_frame_columns,
)
from ebdt.nodes.segmentation.patches import (
    automatic_min_faces,
    checked_poses,
    dilate,
    grow,
    mask_components,
    merge_small,
    patch_graph,
    threaded,
)
from ebdt.nodes.segmentation.rigid import (
    RIGID_MERGE_RATIO,
    RIGID_POSES,
    MergeRatioParam,
    RefineParam,
    RigidMoments,
    RigidPosesParam,
    rigid_moments,
    rigid_tail,
)
from ebdt.nodes.types import Mesh, Segmentation, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames

BOUNDARY_RINGS = 1
"""Rings of faces added around the boundary candidates before taking the patches."""

RIGID_DISTANCE = 1e-3
"""Automatic threshold never below this: gradients (dimensionless) that differ by less
are equal up to round-off and solver noise (0.1 % strain)."""


def deformation_distances(
    V_ref: np.ndarray, poses: Iterable[np.ndarray], F: np.ndarray, pairs: np.ndarray
) -> np.ndarray:
    """Deformation distance of adjacent faces: max over poses of ||Q_f − Q_g||_F.

    Parameters
    ----------
    V_ref : (V, 3) float64
        Target reference vertices.
    poses : iterable of (V, 3) float64
        Deformed poses (read one at a time, in this thread; a lazy sequence stays lazy;
        the poses' gradients are computed on ``threaded``'s threads).
    F : (F, 3) int64
    pairs : (E, 2) int64
        Adjacent face pairs (``geometry.face_adjacency``).

    Returns
    -------
    (E,) float64
        Dimensionless (gradients are unit-free); 0 when there is no pose.
    """
    inverse = inverse_frame_columns(V_ref, F, "reference")  # once: V_f(ref)^-1, (3, 3, F)
    first, second = pairs[:, 0], pairs[:, 1]

    def squared(V: np.ndarray) -> np.ndarray:  # ||Q_f − Q_g||² of one pose, (E,)
        Q = gradient_columns(V, F, inverse).reshape(9, -1)  # seed Eq. 1, (9, F)
        total, term = np.zeros(len(pairs)), np.empty(len(pairs))
        for entry in Q:  # the 9 entries of Q_f − Q_g, one (E,) array at a time
            np.subtract(entry[first], entry[second], out=term)
            term *= term
            total += term
        return total

    largest = np.zeros(len(pairs))
    for value in threaded(squared, poses):  # the poses' gradients on all cores
        np.maximum(largest, value, out=largest)  # max over all poses (Lee et al.)
    return np.sqrt(largest)


def face_distances(distance: np.ndarray, pairs: np.ndarray, face_count: int) -> np.ndarray:
    """Per face, the largest deformation distance over its incident dual edges, (F,)."""
    per_face = np.zeros(face_count)
    np.maximum.at(per_face, pairs[:, 0], distance)
    np.maximum.at(per_face, pairs[:, 1], distance)
    return per_face


def automatic_threshold(per_face: np.ndarray) -> float:
    """Boundary threshold from the distribution of per-face deformation distances.

    The median of the per-face distances: near-rigid parts make up most of an
    articulated surface, so faces deforming more than the typical face are boundary
    candidates. A robust statistic of the distribution itself (no per-dataset
    constant), but never below ``RIGID_DISTANCE``, so that exactly rigid regions (whose
    distances are round-off) stay whole. (Otsu's threshold, tried too, sits in the long
    tail of joint distances and merges weakly moving parts such as a head.)

    Parameters
    ----------
    per_face : (F,) float64

    Returns
    -------
    float, same unit as ``per_face``.
    """
    if per_face.size == 0:
        return RIGID_DISTANCE
    return max(float(np.median(per_face)), RIGID_DISTANCE)


def segment_by_distance(
    distance: np.ndarray,
    pairs: np.ndarray,
    face_count: int,
    *,
    threshold: float = 0.0,
    min_faces: int = 0,
    rings: int = BOUNDARY_RINGS,
    moments: RigidMoments | None = None,
    merge_ratio: float = RIGID_MERGE_RATIO,
) -> tuple[np.ndarray, dict]:
    """Near-rigid patches from the deformation distances of adjacent faces (Lee et al.).

    Steps: (1) faces whose largest incident distance exceeds ``threshold`` are boundary
    candidates, widened by ``rings``; (2) the other faces, connected over the dual graph,
    are the near-rigid cores; (3) boundary faces join the most similar neighbouring core
    (front propagation over the cheapest dual edges); (4) patches smaller than
    ``min_faces`` merge into their most similar neighbour; (5) with ``moments``, the patch
    boundaries move to where the patches' rigid motions stop explaining the faces
    (``refine_rigid``), patches that span a joint split (``split_rigid``), adjacent
    patches that one rigid motion fits nearly as well as two merge one pair at a time,
    refined after each (``merge_rigid``), and step (4) is repeated.

    Parameters
    ----------
    distance : (E,) float64
        Deformation distance of each dual edge (``deformation_distances``).
    pairs : (E, 2) int64
        The dual edges (adjacent face pairs).
    face_count : int
    threshold : float
        Faces whose largest incident distance exceeds it are boundary candidates;
        0 = ``automatic_threshold``.
    min_faces : int
        Patches with fewer faces merge into their most similar neighbour;
        0 = ``automatic_min_faces``.
    rings : int
        The boundary candidates are widened by this many rings of faces before the
        near-rigid regions are taken, so that a chance bridge of low-distance faces
        across a joint does not weld two parts together.
    moments : RigidMoments of the faces, optional
        Enables step (5); None = Lee et al.'s assignment by distance only.
    merge_ratio : float
        ``split_rigid`` / ``merge_rigid``'s ratio in step (5); 0 = neither.

    Returns
    -------
    labels : (F,) int64, 0..P-1
    info : dict with the threshold and minimum size used and the patch counts.
    """
    per_face = face_distances(distance, pairs, face_count)
    used = float(threshold) if threshold > 0 else automatic_threshold(per_face)
    smallest = int(min_faces) if min_faces > 0 else automatic_min_faces(face_count)
    boundary = dilate(per_face > used, pairs, rings)  # boundary candidates (Lee et al.)
    labels = mask_components(~boundary, pairs, face_count)
    cores = int(labels.max()) + 1 if (labels >= 0).any() else 0
    if cores == 0:  # everything is boundary: one patch per dual component
        labels = mask_components(np.ones(face_count, dtype=bool), pairs, face_count)
    labels = grow(labels, pairs, distance)
    # faces in dual components without any core (isolated pieces) form their own patches
    orphan = labels < 0
    if orphan.any():
        extra = mask_components(orphan, pairs, face_count)
        labels[orphan] = labels.max() + 1 + extra[orphan]
    labels = merge_small(labels, pairs, distance, smallest)
    merged = int(labels.max()) + 1
    if moments is not None:  # (5) the rigid steps
        labels = rigid_tail(
            labels, pairs, moments, distance, min_faces=smallest, merge_ratio=merge_ratio
        )
    info = {
        "threshold": used,
        "min_faces": smallest,
        "rings": int(rings),
        "boundary_faces": int(boundary.sum()),
        "core_patches": cores,
        "merged_patches": merged,
        "rigid_refinement": moments is not None,
        "merge_ratio": float(merge_ratio) if moments is not None else 0.0,
        "patches": int(labels.max()) + 1,
        "max_distance": float(per_face.max()) if per_face.size else 0.0,
    }
    return labels, info


@node("segmentation.deformation_distance", version=5)
def deformation_distance(
    target: Mesh,
    transferred: Frames[Vertices],
    *,
    threshold: Annotated[
        float, "boundary if a face's max deformation distance exceeds this; 0 = automatic"
    ] = 0.0,
    min_faces: Annotated[int, "smaller patches merge into a neighbour; 0 = 1% of faces"] = 0,
    rings: Annotated[int, "widen the boundary candidates by this many face rings"] = (
        BOUNDARY_RINGS
    ),
    refine: RefineParam = True,
    merge_ratio: MergeRatioParam = RIGID_MERGE_RATIO,
    rigid_poses: RigidPosesParam = RIGID_POSES,
) -> Segmentation:
    """Near-rigid patches by deformation distance (seed §5.1, Lee, Wang & Chen 2006).

    Lee et al.'s steps (``segment_by_distance``): boundary candidates where the deformation
    distance is high, connected near-rigid cores, boundary faces to the most similar core,
    small patches merged; then ``refine`` moves every boundary face to the neighbouring
    patch whose best rigid motion per pose (seed Eq. 3) fits it best, until nothing moves
    (``refine_rigid``), splits patches that span a joint (``split_rigid``), merges
    adjacent patches that one rigid motion per pose fits within ``merge_ratio`` times
    their separate misfit (``merge_rigid``) and merges the patches that became too small.
    Split and merge apply one test: two pieces belong together when one rigid motion
    leaves at most ``merge_ratio`` times their separate misfit (4 = the two halves of a
    uniformly twisting tube; a joint concentrates the change of motion and gives more).

    Parameters
    ----------
    target : Mesh
        Target reference (gradients are taken relative to it).
    transferred : Frames[Vertices]
        Transferred poses, each (V, 3); read one at a time.
    threshold : float
        Boundary threshold on the per-face deformation distance (dimensionless);
        0 = the median per-face distance, at least 1e-3 (``automatic_threshold``).
    min_faces : int
        Minimum patch size in faces; 0 = 1 % of the face count.
    rings : int
        Face rings added around the boundary candidates (closes one-face bridges).
    refine : bool
        Rigid-motion refinement, split and merge (False = Lee et al. as published).
    merge_ratio : float
        Rigid split / merge ratio (dimensionless; ``RIGID_MERGE_RATIO`` = 4 = two halves
        of a uniformly twisting tube); 0 = refinement only.
    rigid_poses : int
        Poses the rigid steps fit, evenly spaced over the frames (``evenly_spaced``;
        memory does not grow with the animation's length); 0 = all.

    Returns
    -------
    Segmentation
        ``info`` holds the threshold and minimum size used.
    """
    F = target.faces
    pairs = face_adjacency(F)
    distance = deformation_distances(
        target.vertices, checked_poses(transferred, len(target.vertices)), F, pairs
    )
    moments = rigid_moments(target, transferred, rigid_poses) if refine else None
    labels, info = segment_by_distance(
        distance,
        pairs,
        len(F),
        threshold=threshold,
        min_faces=min_faces,
        rings=rings,
        moments=moments,
        merge_ratio=merge_ratio,
    )
    info["method"] = "segmentation.deformation_distance"
    info["frames"] = len(transferred)
    return Segmentation(labels, patch_graph(labels, target.vertices, F, pairs), info)
