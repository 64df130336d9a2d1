"""Examples as key frames: the translation offsets of the examples, blended like their shapes.

At key frame k the uncorrected result R_k has the example's shape but not its place:
the offset o_k = E_k − R_k (per vertex, (V, 3)) is split, per connected component c of
the target, into its mean T_{k,c} (the component's translation) and a residual r_k
(what is left: 0 where the shape is exact). Frame t then gets

    O_t(v) = Σ_k wc_t[c(v), k] T_{k,c(v)} + Σ_k wv_t[v, k] r_k(v)

with the key frames' blend weights (``weights``: per patch [P,K], the RBF weights the
blend used): wc is their area-weighted mean over all the target's faces, the same for
every component (a component moves rigidly, and a piece keeps its place on the body it
rides on: weights of its own would move it by another blend than the body's), wv their
mean over the faces around the vertex. The weights are cardinal
(row e_k at key frame k), so O_k = o_k: the result equals the example there. Without
weights the key frames are interpolated linearly in time (held beyond the first and the
last).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ebdt.nodes.geometry import components, face_areas, vertex_faces
from ebdt.nodes.types import Mesh, Segmentation


def hat_weights(numbers: Sequence[int], keys: Sequence[int]) -> np.ndarray:
    """(T, K) linear interpolation weights in time of the key frames ``keys`` (ascending)
    at each frame of ``numbers``: 1 at its own key, held constant beyond the ends."""
    T, K = len(numbers), len(keys)
    W = np.zeros((T, K))
    for i, n in enumerate(numbers):
        j = int(np.searchsorted(keys, n))
        if j < K and keys[j] == n:
            W[i, j] = 1.0
        elif j == 0:
            W[i, 0] = 1.0
        elif j == K:
            W[i, K - 1] = 1.0
        else:
            s = (n - keys[j - 1]) / (keys[j] - keys[j - 1])
            W[i, j - 1], W[i, j] = 1.0 - s, s
    return W


class KeyOffsets:
    """The examples' offsets of one animation and how they spread (module text).

    Parameters
    ----------
    target : the target reference (its faces and components)
    keys : the key frame numbers, ascending
    offsets : (K, V, 3) float64, E_k − R_k at each key frame
    """

    def __init__(self, target: Mesh, keys: Sequence[int], offsets: np.ndarray) -> None:
        V, F = len(target.vertices), target.faces
        self.keys = list(keys)
        self.offsets = offsets
        self.count, self.component = components(F, V)
        sizes = np.bincount(self.component, minlength=self.count).astype(np.float64)
        sums = [
            np.stack([np.bincount(self.component, o[:, a], self.count) for a in range(3)], 1)
            for o in offsets
        ]
        self.translations = np.stack(sums) / sizes[None, :, None]  # (K, C, 3) T_{k,c}
        self.residuals = offsets - self.translations[:, self.component]  # (K, V, 3) r_k
        self.areas = face_areas(target.vertices, F)
        self.incidence = vertex_faces(F, V)
        self.degree = np.asarray(self.incidence.sum(axis=1)).ravel()

    def offset(self, face_weights: np.ndarray) -> np.ndarray:
        """(V, 3) offset of a frame whose key weights are ``face_weights`` (F, K), or (K,)
        for the same weights everywhere."""
        if face_weights.ndim == 1:
            return np.einsum("k,kva->va", face_weights, self.offsets)
        overall = self.areas @ face_weights / max(self.areas.sum(), np.finfo(float).tiny)
        by_vertex = np.asarray(self.incidence @ face_weights)
        has = self.degree > 0
        by_vertex[has] /= self.degree[has, None]
        by_vertex[~has] = overall
        placed = np.einsum("k,kca->ca", overall, self.translations)[self.component]
        return placed + np.einsum("vk,kva->va", by_vertex, self.residuals)


def face_key_weights(
    weights: np.ndarray, segmentation: Segmentation | None, face_count: int, where: str
) -> np.ndarray:
    """(F, K) weights of each face from per-patch weights (P, K) and the patch labels."""
    W = np.asarray(weights, dtype=np.float64)
    if segmentation is not None:
        if segmentation.count > len(W):
            raise ValueError(
                f"{where}: weights for {len(W)} patches, the segmentation has {segmentation.count}"
            )
        return W[segmentation.labels]
    if len(W) != 1:
        raise ValueError(
            f"{where}: weights of {len(W)} patches need the segmentation input (patch labels)"
        )
    return np.repeat(W, face_count, axis=0)


def keyed_offsets(
    target: Mesh,
    numbers: Sequence[int],
    result: np.ndarray,
    examples: Mapping[int, np.ndarray],
    weights: Mapping[int, np.ndarray] | None,
    segmentation: Segmentation | None,
) -> tuple[np.ndarray, list[int]]:
    """The key-frame offsets of every frame (module text).

    Parameters
    ----------
    target : the target reference
    numbers : the T frame numbers of ``result``, ascending
    result : (T, V, 3) the uncorrected result
    examples : frame -> (V, 3) example; those at frames of ``numbers`` are key frames
    weights : frame -> (P, K) key weights, K = len(examples) (its frames ascending), or None
    segmentation : the patches of ``weights`` (None: one patch)

    Returns
    -------
    offsets : (T, V, 3), exactly E_k − R_k at key frame k
    keys : the key frames used (ascending)
    """
    all_keys = sorted(examples)
    keys = [k for k in all_keys if k in set(numbers)]
    offsets = np.zeros_like(result)
    if not keys:
        return offsets, keys
    index = {n: i for i, n in enumerate(numbers)}
    columns = [all_keys.index(k) for k in keys]
    key_offsets = np.stack([np.asarray(examples[k]) - result[index[k]] for k in keys])
    spread = KeyOffsets(target, keys, key_offsets)
    hats = hat_weights(numbers, keys)
    F = len(target.faces)
    for i, n in enumerate(numbers):
        if n in keys:
            offsets[i] = key_offsets[keys.index(n)]  # exact at its own key frame
        elif weights is not None and n in weights:
            where = f"frame {n}"
            W = np.asarray(weights[n], dtype=np.float64)
            if W.ndim != 2 or W.shape[1] != len(all_keys):
                raise ValueError(
                    f"{where}: expected weights (P, {len(all_keys)}) of the key frames, "
                    f"got {W.shape}"
                )
            face_weights = face_key_weights(W[:, columns], segmentation, F, where)
            offsets[i] = spread.offset(face_weights)
        else:
            offsets[i] = spread.offset(hats[i])
    return offsets, keys
