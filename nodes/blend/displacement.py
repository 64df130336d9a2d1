"""``blend.displacement``: Pyun et al. 2003's displacement blending (the seed's baseline).

Per vertex, T_i + Σ_j w_j (E_j − T_j): the examples' offsets from their transferred key
models, blended with the weights of the vertex's patches (a vertex takes the mean of the
weights of the patches of its faces). Offsets live in world orientation, so they do not
turn with a limb.

Like every blend, the node returns deformation gradients: those of the displaced frame
relative to the target reference (seed Eq. 1). They are exactly integrable, so
``reconstruct.poisson`` gives the displaced frame back up to a translation (it places the
result's centroid at the transferred frame's), and any blend swaps for any other.
"""

from __future__ import annotations

import numpy as np

from ebdt.nodes.blend.corrections import (
    KeyCorrections,
    SmoothParam,
    check_inputs,
    key_models,
    smooth_coefficients,
)
from ebdt.nodes.geometry import vertex_faces
from ebdt.nodes.types import Gradients, Mesh, Segmentation, Vertices, Weights
from ebdt.runner.node import node
from ebdt.runner.types import Frame, Frames


def prepare_displacement(
    target: Mesh,
    transferred: Frames[Vertices],
    examples: Frames[Vertices],
    segmentation: Segmentation,
    *,
    smooth: SmoothParam = 0.0,
) -> KeyCorrections:
    """Setup of ``blend.displacement``: displacements E_j − T_j and vertex-patch weights.

    Ports and ``smooth`` as in ``blend.polar_exp``'s setup; no ``side`` (offsets are world
    vectors). With ``smooth`` > 0 a vertex takes the mean of its faces' smooth per-face
    coefficients (``corrections.patch_coefficients``) instead of their patches'.
    """
    import scipy.sparse as sp

    check_inputs(target, segmentation, "right", smooth)
    keys, T, E = key_models(target, transferred, examples)
    labels = segmentation.labels
    P = int(labels.max()) + 1
    coefficients = smooth_coefficients(target, segmentation, smooth)
    face_patch = coefficients
    if face_patch is None:
        face_patch = sp.csr_matrix(
            (np.ones(len(labels)), (np.arange(len(labels)), labels)), shape=(len(labels), P)
        )
    incidence = vertex_faces(target.faces, len(target.vertices)) @ face_patch  # (V, P)
    row = np.asarray(incidence.sum(axis=1)).ravel()
    vertex_patch = sp.csr_matrix(sp.diags(1.0 / np.maximum(row, 1.0)) @ incidence)
    return KeyCorrections(
        keys,
        target.vertices,
        target.faces,
        labels,
        "right",
        transferred,
        displacement=E - T,
        vertex_patch=vertex_patch,
        coefficients=coefficients,
    )


def displaced(state: KeyCorrections, V: np.ndarray, weights: np.ndarray, frame: int) -> np.ndarray:
    """T_i + Σ_j w_j (E_j − T_j) of one transferred frame V (V, 3), (V, 3) in vertex units.

    ``weights`` (P, K) are frame i's per-patch weights; a vertex takes the mean of the
    weights of the patches of its faces.
    """
    assert state.vertex_patch is not None and state.displacement is not None  # the setup's
    w = state.vertex_patch @ state.patch_weights(weights, frame)  # (V, K)
    return V + np.einsum("vk,kva->va", w, state.displacement)


@node("blend.displacement", version=2, setup=prepare_displacement)
def displacement(state: KeyCorrections, weights: Frame[Weights], *, frame: int) -> Gradients:
    """Gradients of the frame displaced by blended example offsets (Pyun et al. 2003; a baseline).

    Parameters
    ----------
    state : KeyCorrections
        From the setup (ports target, transferred, examples, segmentation).
    weights : (P, K) float64, frame i's weights of the key frames

    Returns
    -------
    (F, 3, 3) float64, Q(T_ref → T_i + Σ_j w_j (E_j − T_j)) (seed Eq. 1): the displaced
    frame's gradients, which ``reconstruct.poisson`` integrates back to it.
    """
    return state.gradients(displaced(state, state.frame(frame), weights, frame))
