"""Correspondence pairs: the identity, and validation of given pairs.

A correspondence is a list of (source face, target face) pairs (``Correspondence``);
deformation transfer applies the gradient of each paired source face to its target face.
"""

from __future__ import annotations

import numpy as np

from ebdt.runner.errors import InputError


class CorrespondenceError(InputError):
    """Correspondence pairs are malformed or do not fit the meshes (an input's refusal:
    the run prints its message alone)."""


def identity_pairs(face_count: int) -> np.ndarray:
    """Pairs (i, i) for i in 0..face_count−1, (F, 2) int64."""
    return np.repeat(np.arange(face_count, dtype=np.int64)[:, None], 2, axis=1)


def check_pairs(pairs: np.ndarray | None, source_faces: int, target_faces: int) -> np.ndarray:
    """Validate correspondence pairs; ``None`` means identity (equal face counts).

    Parameters
    ----------
    pairs : (K, 2) int, optional
        Rows (source face, target face).
    source_faces, target_faces : int
        Face counts of the two meshes.

    Returns
    -------
    (K, 2) int64

    Raises
    ------
    CorrespondenceError
        Wrong shape or dtype, no pairs, an index out of range (naming the first bad pair),
        or ``None`` with different face counts.
    """
    if pairs is None:
        if source_faces != target_faces:
            raise CorrespondenceError(
                f"identity correspondence needs equal face counts, got source {source_faces} "
                f"and target {target_faces} faces (use correspondence.markers)"
            )
        return identity_pairs(source_faces)
    pairs = np.asarray(pairs)
    if pairs.ndim != 2 or pairs.shape[1] != 2 or len(pairs) == 0:
        raise CorrespondenceError(
            f"correspondence pairs must be non-empty [K,2], got {pairs.shape}"
        )
    if not np.issubdtype(pairs.dtype, np.integer):
        raise CorrespondenceError(f"correspondence pairs must be integers, got {pairs.dtype}")
    for column, (side, limit) in enumerate((("source", source_faces), ("target", target_faces))):
        bad = np.flatnonzero((pairs[:, column] < 0) | (pairs[:, column] >= limit))
        if bad.size:
            raise CorrespondenceError(
                f"correspondence pair {int(bad[0])} names {side} face "
                f"{int(pairs[bad[0], column])}, outside 0..{limit - 1} ({bad.size} bad pairs)"
            )
    return pairs.astype(np.int64)
