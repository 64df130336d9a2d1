"""``parameterize.patch_rotations``: pose features of the transferred frames (seed §5.1).

Each near-rigid patch P is treated as a solid: its best rotation R_P from the target
reference to the transferred frame (seed Eq. 3, Besl–McKay / Kabsch) is written as a
unit quaternion (q0, q) with q0 ≥ 0, and the patch's feature is
F_P = (q_P, q_n1, …, q_n4): the vector parts of its own quaternion and of up to four
neighbouring patches', zero-padded (seed §5.1, n_pn = 4).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ebdt.nodes.geometry import require_vertices
from ebdt.nodes.types import Features, Mesh, Segmentation, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frame

if TYPE_CHECKING:
    import scipy.sparse as sp

NEIGHBOURS = 4
"""n_pn of the seed: neighbouring patches in a feature (seed §5.1)."""


def quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (q0, q1, q2, q3) of rotation matrices, with q0 ≥ 0 (seed §5.1).

    Shepperd's method: of the four algebraically equivalent formulas the one with the
    largest pivot is used, so the result is accurate for every angle in [0, π].

    Parameters
    ----------
    R : (..., 3, 3) float64, proper rotations

    Returns
    -------
    (..., 4) float64, unit norm, q0 ≥ 0 (the seed's "northern hemisphere").
    """
    R = np.asarray(R, dtype=np.float64)
    r = lambda i, j: R[..., i, j]  # noqa: E731
    pivots = np.stack(
        [
            1.0 + r(0, 0) + r(1, 1) + r(2, 2),
            1.0 + r(0, 0) - r(1, 1) - r(2, 2),
            1.0 - r(0, 0) + r(1, 1) - r(2, 2),
            1.0 - r(0, 0) - r(1, 1) + r(2, 2),
        ],
        axis=-1,
    )
    candidates = np.stack(
        [
            np.stack([pivots[..., 0], r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1)], -1),
            np.stack([r(2, 1) - r(1, 2), pivots[..., 1], r(0, 1) + r(1, 0), r(0, 2) + r(2, 0)], -1),
            np.stack([r(0, 2) - r(2, 0), r(0, 1) + r(1, 0), pivots[..., 2], r(1, 2) + r(2, 1)], -1),
            np.stack([r(1, 0) - r(0, 1), r(0, 2) + r(2, 0), r(1, 2) + r(2, 1), pivots[..., 3]], -1),
        ],
        axis=-2,
    )
    best = np.argmax(pivots, axis=-1)
    q = np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)  # q0 ≥ 0 (seed §5.1)


def patch_membership(labels: np.ndarray, F: np.ndarray, vertex_count: int) -> sp.csr_matrix:
    """Which vertices belong to which patch: (P, V) sparse, rows normalized to sum 1.

    A vertex belongs to every patch that has a face around it (boundary vertices belong
    to several), each counted once.
    """
    import scipy.sparse as sp

    P = int(labels.max()) + 1
    rows = np.repeat(labels, 3)
    member = sp.csr_matrix((np.ones(rows.size), (rows, F.ravel())), shape=(P, vertex_count)).astype(
        bool
    )
    member = sp.csr_matrix(member, dtype=np.float64)
    return sp.diags(1.0 / np.maximum(member.sum(axis=1).A1, 1.0)) @ member


def patch_rotations_of(
    membership: sp.csr_matrix, V_ref: np.ndarray, V_def: np.ndarray
) -> np.ndarray:
    """Best rotation of each patch from the reference to the deformed pose (seed Eq. 3).

    Batched Kabsch / Besl–McKay: with centroids c, d and cross-covariance
    H_P = Σ_v (x_v − c)(y_v − d)ᵀ over P's vertices, H = U Σ Wᵀ gives
    R_P = W diag(1, 1, det(W Uᵀ)) Uᵀ, so that y ≈ R_P x + t.

    Parameters
    ----------
    membership : (P, V) sparse, row-normalized (``patch_membership``)
    V_ref, V_def : (V, 3) float64

    Returns
    -------
    (P, 3, 3) float64, proper rotations.
    """
    c = membership @ V_ref  # (P, 3) centroids
    d = membership @ V_def
    outer = (V_ref[:, :, None] * V_def[:, None, :]).reshape(-1, 9)
    H = (membership @ outer).reshape(-1, 3, 3) - c[:, :, None] * d[:, None, :]
    U, _, Wt = np.linalg.svd(H)
    W = Wt.transpose(0, 2, 1)
    sign = np.sign(np.linalg.det(W @ U.transpose(0, 2, 1)))  # det fix: no reflection
    sign = np.where(sign == 0, 1.0, sign)
    W[:, :, 2] *= sign[:, None]
    return W @ U.transpose(0, 2, 1)  # seed Eq. 3: min Σ ||R x + T − y||


def neighbour_order(segmentation: Segmentation, count: int = NEIGHBOURS) -> np.ndarray:
    """Up to ``count`` neighbours of every patch, (P, count) int64, −1 = padding.

    Fixed order per patch: the neighbours sharing the longest boundary first, ties by
    patch index.
    """
    P = segmentation.count
    order = np.full((P, count), -1, dtype=np.int64)
    graph = segmentation.adjacency
    for patch in range(P):  # loop over patches (few), not faces
        near = [] if patch not in graph else list(graph[patch].items())
        near.sort(key=lambda item: (-item[1].get("length", 0.0), item[0]))
        chosen = [n for n, _ in near if n != patch][:count]
        order[patch, : len(chosen)] = chosen
    return order


def features_of(q: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """Feature vectors F_P = (q_P, q_n1 … q_n4) of the quaternions' vector parts (seed §5.1).

    Parameters
    ----------
    q : (P, 4) float64 unit quaternions, q0 ≥ 0
    neighbours : (P, N) int64, −1 = padding

    Returns
    -------
    (P, 3·(N+1)) float64, zero where there is no neighbour.
    """
    vector = q[:, 1:]
    padded = np.where(neighbours[:, :, None] >= 0, vector[np.maximum(neighbours, 0)], 0.0)
    return np.concatenate([vector[:, None, :], padded], axis=1).reshape(len(q), -1)


@dataclass(frozen=True)
class PatchRotations:
    """One-time state of ``parameterize.patch_rotations``: membership and neighbour order."""

    membership: sp.csr_matrix
    neighbours: np.ndarray
    reference: np.ndarray


def prepare_patch_rotations(target: Mesh, segmentation: Segmentation) -> PatchRotations:
    """Setup: patch membership of the vertices and each patch's neighbour order.

    Raises
    ------
    ValueError
        If the segmentation's label count differs from the target's face count.
    """
    if len(segmentation.labels) != len(target.faces):
        raise ValueError(
            f"segmentation has {len(segmentation.labels)} labels but "
            f"{target.name or 'the target'} has {len(target.faces)} faces"
        )
    return PatchRotations(
        patch_membership(segmentation.labels, target.faces, len(target.vertices)),
        neighbour_order(segmentation),
        target.vertices,
    )


@node("parameterize.patch_rotations", version=1, setup=prepare_patch_rotations)
def patch_rotations(state: PatchRotations, transferred: Frame[Vertices], *, frame: int) -> Features:
    """Pose feature of every patch in one transferred frame (seed §5.1, Eq. 3).

    Parameters
    ----------
    state : PatchRotations
        From the setup (ports ``target: Mesh``, ``segmentation: Segmentation``).
    transferred : (V, 3) float64
        The transferred frame.

    Returns
    -------
    (P, 15) float64
        Per patch, the quaternion vector parts of its rotation from the target
        reference and of up to 4 neighbours' (longest shared boundary first), 0-padded.
    """
    V = require_vertices(transferred, len(state.reference), f"transferred frame {frame}")
    R = patch_rotations_of(state.membership, state.reference, V)
    return features_of(quaternions(R), state.neighbours)
