"""Per-frame translations, solved smoothly over the shot, that keep contacts still.

Unknowns: one translation d_t (3,) per frame t (frames in order) and, per contact j (a
target vertex v_j over its frames S_j), the point p_j where it stays. Per coordinate, the
least-squares problem (the same matrix for x, y and z)::

    min  PIN Σ_j w_j Σ_{t∈S_j} |Y_t(v_j) + d_t − p_j|²     (contacts stay at p_j)
       + Σ_t |d_{t−1} − 2 d_t + d_{t+1}|²                   (no pops: smooth acceleration)
       + FLAT Σ_t |d_t − d_{t−1}|²                          (held, not extrapolated, away)
    s.t. d_t = 0 at the fixed frames (the key frames: the result is the example there)

Without fixed frames, moving every d_t and p_j by one vector changes none of these terms:
that one free direction is fixed by Σ_t d_t + Σ_j p_j = 0 (one more row; the smallest
translations overall, as the limit of a vanishing Σ|d|² + Σ|p|² term would give, but
well conditioned: a tiny such term made the normal equations lose about 15 digits, so
that 1e-14 changes of the input moved the result by 3e-5 of its diagonal).

PIN is large (near-hard pins). w_j is a contact's own weight: ``STILLEST`` for an
explicit pin; for a detected contact its stillness (up to ``STILLEST``: a vertex exactly
still in the source outweighs its nearly still neighbours), divided per frame by the
detected contacts' total when that exceeds 1, so that all the contacts detected at a
frame weigh at most one pin; at a frame with an explicit pin the detected contacts are
left out (the artist's pin overrides what was detected). FLAT makes
a correction fade to a constant over about sqrt(1 / FLAT) = 10 frames away from the
constraints instead of growing linearly. A frame with no contact and no key frame near
moves by the smooth interpolation of its neighbours' corrections. One sparse
factorization of a (T + J)² matrix.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

PIN = 1e4
"""Weight of a contact's residual per frame, against unit smoothness."""
FLAT = 1e-2
"""Weight of the first differences (the correction is held beyond its constraints)."""
STILLEST = 100.0
"""Largest weight w_j of one contact (an explicit pin, or a vertex exactly still)."""


@dataclass(frozen=True)
class Contact:
    """Target vertex ``vertex`` stays at one point over ``frames`` (indices into the
    animation's frames), with weight ``weight`` (<= ``STILLEST``) against other contacts;
    ``detected``: found in the source (weighed down per frame), else an explicit pin."""

    vertex: int
    frames: np.ndarray
    weight: float = STILLEST
    detected: bool = False


def contact_translations(
    frames: np.ndarray,
    contacts: Sequence[Contact],
    fixed: Sequence[int] = (),
) -> np.ndarray:
    """The smooth per-frame translations that keep every contact still (module text).

    Parameters
    ----------
    frames : (T, V, 3) float64, the animation, frames in order
    contacts : the contacts (their frames index ``frames``)
    fixed : frame indices whose translation is 0 (hard)

    Returns
    -------
    (T, 3) float64 translations d_t: ``frames[t] + d[t]`` keeps each contact at one point
    over its frames (exactly for one contact at a time; in the least-squares sense for
    several at once).
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    T = len(frames)
    contacts = [c for c in contacts if len(c.frames)]
    if not contacts or T == 0:
        return np.zeros((T, 3))
    J = len(contacts)
    detected = np.zeros(T)  # the detected contacts' total weight per frame
    pinned = np.zeros(T, dtype=bool)  # frames with an explicit pin
    for contact in contacts:
        if contact.detected:
            detected[contact.frames] += min(contact.weight, STILLEST)
        else:
            pinned[contact.frames] = True
    spans = [np.asarray(c.frames, dtype=np.int64) for c in contacts]
    spans = [s[~pinned[s]] if c.detected else s for c, s in zip(contacts, spans, strict=True)]
    kept = [j for j, s in enumerate(spans) if len(s)]  # a detected contact a pin overrides
    contacts, spans = [contacts[j] for j in kept], [spans[j] for j in kept]  # everywhere: gone
    J = len(contacts)
    rows, cols, vals, rhs = [], [], [], []
    row = 0
    for j, (contact, span) in enumerate(zip(contacts, spans, strict=True)):  # w (d_t − p_j)
        v = contact.vertex  # = −w Y_t(v)
        weight = np.full(len(span), min(contact.weight, STILLEST))
        if contact.detected:
            weight /= np.maximum(detected[span], 1.0)
        w = np.sqrt(PIN * weight)
        n = len(span)
        r = row + np.arange(n)
        rows += [r, r]
        cols += [span, np.full(n, T + j)]
        vals += [w, -w]
        rhs.append(-w[:, None] * frames[span, v])
        row += n
    for order, strength in ((2, 1.0), (1, FLAT)):
        stencil = np.array([1.0, -2.0, 1.0]) if order == 2 else np.array([-1.0, 1.0])
        count = T - order
        if count <= 0:
            continue
        r = row + np.arange(count)
        for k, c in enumerate(stencil):
            rows.append(r)
            cols.append(np.arange(count) + k)
            vals.append(np.full(count, np.sqrt(strength) * c))
        rhs.append(np.zeros((count, 3)))
        row += count
    if not len(fixed):  # the one free direction (module text): Σ d + Σ p = 0
        rows.append(np.full(T + J, row))
        cols.append(np.arange(T + J))
        vals.append(np.full(T + J, 1.0 / np.sqrt(T + J)))
        rhs.append(np.zeros((1, 3)))
        row += 1
    A = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(row, T + J)
    )
    b = np.concatenate(rhs)
    free = np.setdiff1d(np.arange(T + J), np.asarray(fixed, dtype=np.int64))
    A = A[:, free]  # fixed translations are 0: their columns drop out
    solve = spla.splu((A.T @ A).tocsc())
    x = np.zeros((T + J, 3))
    x[free] = solve.solve(np.asarray(A.T @ b))
    return x[:T]
