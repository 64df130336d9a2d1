"""``parameterize.relative_rotations``: joint-like pose features (beyond seed §5.1).

The seed's feature of a patch P holds the absolute rotations of P and of its neighbours,
so two frames whose joints are bent alike but whose body faces another way look far
apart, and the RBF weights of the key frames fall off where the corrections do not
change. Here each neighbour n of P (the seed's neighbours: up to 4, longest shared
boundary first) contributes the rotation *relative to P*,

    R_Pn = R_Pᵀ R_n,  q(R_Pn) = q̄_P q_n,

through the vector part of its unit quaternion (q0 ≥ 0), like a joint angle: it does not
change when the whole frame turns (R_P → G R_P for every P leaves R_Pᵀ R_n alone).
Missing neighbours are zero-padded, as in ``patch_rotations``. The feature is

    F_P = (a · vec q_P, vec q(R_Pn1), …, vec q(R_Pn4)),

where the patch's own absolute rotation, scaled by ``absolute`` (a ≥ 0), keeps a little
of the pose's orientation: with a = 0 the features are exactly invariant to a global
rotation; a small a only separates poses whose joints all agree.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np

from ebdt.nodes.geometry import require_vertices
from ebdt.nodes.parameterize.patch_rotations import (
    PatchRotations,
    patch_rotations_of,
    prepare_patch_rotations,
    quaternions,
)
from ebdt.nodes.types import Features, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frame

ABSOLUTE = 0.3
"""Default weight of the patch's own absolute rotation in its feature (``absolute``)."""


def relative_quaternions(R: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """Unit quaternions of R_Pᵀ R_n for every patch P and neighbour slot, q0 ≥ 0.

    Parameters
    ----------
    R : (P, 3, 3) float64, the patches' rotations
    neighbours : (P, N) int64, −1 = padding

    Returns
    -------
    (P, N, 4) float64; the identity quaternion (1, 0, 0, 0) in padded slots.
    """
    R_n = R[np.maximum(neighbours, 0)]  # (P, N, 3, 3)
    relative = np.einsum("pba,pnbc->pnac", R, R_n)  # R_Pᵀ R_n
    q = quaternions(relative)
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    return np.where(neighbours[:, :, None] >= 0, q, identity)


def relative_features_of(
    R: np.ndarray, neighbours: np.ndarray, absolute: float = ABSOLUTE
) -> np.ndarray:
    """Joint-like feature vectors (a·vec q_P, vec q(R_Pᵀ R_n1), …), (P, 3·(N+1)).

    Parameters
    ----------
    R : (P, 3, 3) float64, the patches' rotations from the reference (seed Eq. 3)
    neighbours : (P, N) int64, −1 = padding
    absolute : weight a ≥ 0 of the patch's own rotation

    Returns
    -------
    (P, 3·(N+1)) float64, zero in padded neighbour slots.
    """
    own = absolute * quaternions(R)[:, 1:]
    joints = relative_quaternions(R, neighbours)[:, :, 1:]
    return np.concatenate([own[:, None, :], joints], axis=1).reshape(len(R), -1)


@node("parameterize.relative_rotations", version=1, setup=prepare_patch_rotations)
def relative_rotations(
    state: PatchRotations,
    transferred: Frame[Vertices],
    *,
    frame: int,
    absolute: Annotated[
        float, "weight of the patch's own absolute rotation (0: invariant to global turns)"
    ] = ABSOLUTE,
) -> Features:
    """Joint-like pose feature of every patch in one transferred frame.

    Parameters
    ----------
    state : PatchRotations
        From the setup (ports ``target: Mesh``, ``segmentation: Segmentation``), shared
        with ``parameterize.patch_rotations``: membership and neighbour order.
    transferred : (V, 3) float64
        The transferred frame.
    absolute : float
        Weight a ≥ 0 of the patch's own rotation in its feature.

    Returns
    -------
    (P, 15) float64
        Per patch, a × its own quaternion's vector part, then the vector parts of the
        quaternions of R_Pᵀ R_n for up to 4 neighbours n (longest shared boundary
        first), 0-padded.

    Raises
    ------
    ValueError
        If ``absolute`` is negative or the frame has the wrong vertex count.
    """
    if not absolute >= 0.0:
        raise ValueError(f"parameterize.relative_rotations: absolute must be >= 0, got {absolute}")
    V = require_vertices(transferred, len(state.reference), f"transferred frame {frame}")
    R = patch_rotations_of(state.membership, state.reference, V)
    return relative_features_of(R, state.neighbours, absolute)
