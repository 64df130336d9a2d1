"""``evaluate.quality``: mesh quality per frame without ground truth.

Flipped triangles, edge-length and angle distortion, per-face smoothness of the
deformation gradients, and fidelity at the example frames; distances relative to the
reference bounding-box diagonal, angles in degrees.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ebdt.nodes.evaluate.truth import UNITS, errors_over_frames
from ebdt.nodes.geometry import (
    corner_angles,
    face_adjacency,
    face_normals,
    inverse_frames,
    polar,
    require_vertices,
)
from ebdt.nodes.geometry import frames as triangle_frames
from ebdt.nodes.types import Mesh, Metrics, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames

if TYPE_CHECKING:
    import scipy.sparse as sp


@dataclass(frozen=True)
class QualityReference:
    """What the quality measures need from the reference mesh, computed once.

    Attributes
    ----------
    mesh : Mesh
    edges : (E, 2) int64, unique undirected edges
    lengths : (E,) float64, their reference lengths
    angles : (F, 3) float64, reference corner angles (radians)
    normals : (F, 3) float64, reference unit normals
    adjacency : (A, 2) int64, pairs of faces sharing an edge
    inverse : (F, 3, 3) float64, inverse reference frames V_f^−1
    edge_to_vertex : (V, E) sparse, vertex–edge incidence
    """

    mesh: Mesh
    edges: np.ndarray
    lengths: np.ndarray
    angles: np.ndarray
    normals: np.ndarray
    adjacency: np.ndarray
    inverse: np.ndarray
    edge_to_vertex: sp.csr_matrix

    @classmethod
    def of(cls, mesh: Mesh) -> QualityReference:
        """Precompute the reference quantities of ``mesh`` (no degenerate face)."""
        import scipy.sparse as sp

        V, F = mesh.vertices, mesh.faces
        edges = np.unique(np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
        incidence = sp.csr_matrix(
            (np.ones(2 * len(edges)), (edges.ravel(), np.repeat(np.arange(len(edges)), 2))),
            shape=(len(V), len(edges)),
        )
        return cls(
            mesh=mesh,
            edges=edges,
            lengths=np.linalg.norm(V[edges[:, 1]] - V[edges[:, 0]], axis=1),
            angles=corner_angles(V, F),
            normals=face_normals(V, F),
            adjacency=face_adjacency(F),
            inverse=inverse_frames(V, F, mesh.name or "reference"),
            edge_to_vertex=incidence,
        )


def local_rotations(reference: QualityReference, V: np.ndarray) -> np.ndarray:
    """Best local rotation of each face's neighbourhood from the reference to V, (F, 3, 3).

    The neighbourhood of face f is every edge at its three corners; R_f is the rotation
    factor of Σ e_def e_refᵀ over those edges (Kabsch on edge vectors, as in ARAP).
    """
    P, F = reference.mesh.vertices, reference.mesh.faces
    e_def = V[reference.edges[:, 1]] - V[reference.edges[:, 0]]
    e_ref = P[reference.edges[:, 1]] - P[reference.edges[:, 0]]
    per_edge = (e_def[:, :, None] * e_ref[:, None, :]).reshape(-1, 9)
    per_vertex = reference.edge_to_vertex @ per_edge  # (V, 9)
    per_face = per_vertex[F].sum(axis=1).reshape(-1, 3, 3)
    return polar(per_face)[0]


def flipped_faces(reference: QualityReference, V: np.ndarray) -> np.ndarray:
    """Faces (indices) whose normal points against their neighbourhood's motion.

    Face f is flipped when n_f(V) · (R_f n_f(ref)) < 0, R_f from ``local_rotations``: the
    triangle turned over relative to the rigid motion of the surface around it (a
    global rotation would miscount articulated poses, where limbs turn independently).
    A face folded by more than 90° against its neighbours in a sharp crease counts too.
    """
    expected = np.einsum("fij,fj->fi", local_rotations(reference, V), reference.normals)
    normals = face_normals(V, reference.mesh.faces)
    return np.flatnonzero(np.einsum("fi,fi->f", normals, expected) < 0)


def frame_quality(reference: QualityReference, V: np.ndarray) -> dict[str, float]:
    """Quality measures of one deformed frame V (V, 3) against its reference.

    Returns
    -------
    dict
        ``flipped`` (count of faces, ``flipped_faces``), ``edge_distortion`` (mean
        |l/l0 − 1| over unique edges, dimensionless), ``angle_distortion`` (mean
        |angle − angle0| over corners, degrees), ``smoothness`` (mean over adjacent face
        pairs of ||Q_f − Q_g||_F, Q the deformation gradient from the reference, seed
        Eq. 1; dimensionless).
    """
    F = reference.mesh.faces
    lengths = np.linalg.norm(V[reference.edges[:, 1]] - V[reference.edges[:, 0]], axis=1)
    angles = corner_angles(V, F)
    Q = triangle_frames(V, F) @ reference.inverse  # seed Eq. 1
    a, b = reference.adjacency[:, 0], reference.adjacency[:, 1]
    jumps = np.linalg.norm((Q[a] - Q[b]).reshape(-1, 9), axis=1)
    return {
        "flipped": int(len(flipped_faces(reference, V))),
        "edge_distortion": float(np.mean(np.abs(lengths / reference.lengths - 1.0))),
        "angle_distortion": float(np.degrees(np.mean(np.abs(angles - reference.angles)))),
        "smoothness": float(jumps.mean()) if len(jumps) else 0.0,
    }


def quality_over_frames(result: Frames[Vertices], reference: Mesh) -> Metrics:
    prepared = QualityReference.of(reference)
    count = len(reference.vertices)
    numbers = list(result)
    rows = [
        frame_quality(prepared, require_vertices(result[n], count, f"result frame {n}"))
        for n in numbers  # one frame at a time: Frames may be lazy
    ]
    names = ("flipped", "edge_distortion", "angle_distortion", "smoothness")
    metrics: Metrics = {"frames": numbers}
    for name in names:
        values = [row[name] for row in rows]
        metrics[name] = values
        metrics[f"overall_{name}"] = float(np.mean(values)) if values else 0.0
    metrics["overall_flipped_max"] = int(max(metrics["flipped"], default=0))
    return metrics


@node("evaluate.quality", version=1)
def evaluate_quality(
    result: Frames[Vertices],
    reference: Mesh,
    examples: Frames[Vertices] | None = None,  # optional port
) -> Metrics:
    """Mesh quality per frame without ground truth: flips, distortion, smoothness, fidelity.

    ``flipped``: faces turned over relative to the local rigid motion around them;
    ``edge_distortion``: mean |l/l0 − 1|; ``angle_distortion``: mean |angle − angle0| in
    degrees; ``smoothness``: mean ||Q_f − Q_g||_F over adjacent faces (Eq. 1 gradients
    from ``reference``). When ``examples`` is wired, ``fidelity``: per key frame, the
    mean/max error of the result against the example after removing the best
    translation, relative to the reference bbox diagonal.
    """
    metrics = quality_over_frames(result, reference)
    if examples is not None:
        fidelity = errors_over_frames(result, examples, reference, "example")
        metrics["fidelity"] = fidelity
        metrics["overall_fidelity_mean"] = float(np.mean(fidelity["mean"]))
        metrics["overall_fidelity_max"] = float(np.max(fidelity["max"]))
    metrics["units"] = UNITS + "; angles in degrees"
    return metrics
