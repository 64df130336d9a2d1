"""``transfer.sumner``: deformation transfer (Sumner & Popović 2004), the seed's baseline ``[9]``.

Two parts, as in the paper: the one-time work depends only on the target reference and
the correspondence (assemble the normal matrix, factorize it: ``DeformationTransfer``);
the per-frame work is the source's deformation gradients (seed Eq. 1), a right-hand side
and one back-substitution (``DeformationTransfer.transfer``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np

from ebdt.nodes.correspondence.pairs import check_pairs
from ebdt.nodes.geometry import (
    bbox_diagonal,
    frame_columns,
    frames,
    inverse_frames,
)
from ebdt.nodes.geometry import require_vertices as _require_vertices
from ebdt.nodes.pieces import note_loose
from ebdt.nodes.transfer.system import (
    GradientSystem,
    face_weights,
    per_coordinate,
    shared_system,
)
from ebdt.nodes.types import Correspondence, Mesh, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frame

if TYPE_CHECKING:
    import scipy.sparse as sp

# --------------------------------------------------------------------------------------
# Deformation transfer.
# --------------------------------------------------------------------------------------


def _parse_anchor(anchor: str, vertex_count: int) -> tuple[str, int]:
    if anchor in ("centroid", "none"):
        return anchor, -1
    if anchor.startswith("vertex:"):
        try:
            index = int(anchor.split(":", 1)[1])
        except ValueError:
            index = -1
        if 0 <= index < vertex_count:
            return "vertex", index
        raise ValueError(f"anchor {anchor!r}: the target has vertices 0..{vertex_count - 1}")
    raise ValueError(f"unknown anchor {anchor!r}; use 'centroid', 'none' or 'vertex:<i>'")


class DeformationTransfer:
    """Sumner & Popović 2004 deformation transfer, factorized once per target.

    Minimizes Σ over pairs (s, t) ||Q_s − T_t(x)||²_F, Q_s the gradient of source face s
    from the source reference to the frame (seed Eq. 1), T_t(x) that of target face t
    from the target reference to the unknown x, 4th vertices as unknowns.

    Many-to-many pairs reduce to one term per target face: with n_t the number of pairs
    naming t and Q̄_t = (1/n_t) Σ_{s:(s,t)} Q_s their mean,
    Σ_{s:(s,t)} ||Q_s − T_t||² = n_t ||Q̄_t − T_t||² + Σ_s ||Q_s − Q̄_t||²
    (expand the square; the cross term vanishes because Σ_s (Q_s − Q̄_t) = 0), and the
    last sum does not depend on x. So the system is ``GradientSystem`` with targets Q̄_t
    and face weights w_t; target faces without pairs drop out with their 4th vertex.

    ``weighting`` chooses w_t:

    - ``"area"`` (default): w_t = area of t / mean area, the discretization of the
      surface integral ∫ ||T − Q̄||² dA over the target. The result does not depend on how
      densely the correspondence covers a region of the target (on Sumner's cat → lion
      it reproduces his lion-0k closer: mean 0.0057 vs 0.0070 of the bbox diagonal, max
      0.044 vs 0.047; ``bench/cat_lion.py``);
    - ``"pairs"``: w_t = n_t, Sumner & Popović's sum over pairs literally.

    Both agree when every target face has one pair and all faces have one area, and
    both are exact where an exact solution exists (a target equal to the source).

    The global translation is free; it is fixed by ``anchor``:

    - ``"centroid"`` (default): the target's vertex centroid moves by the source centroid's
      displacement from the source reference, times bbox diag(target) / bbox diag(source);
    - ``"vertex:<i>"``: target vertex i stays at its reference position;
    - ``"none"``: the target centroid stays at its reference centroid.

    That translation is the main body's (the target's component of largest area). Every
    other connected component of the target (an eye, a button) is placed by ``pieces``:

    - ``"ride"`` (default): it rides on the larger components it sits closest to: its
      centroid goes where the local frames of the nearest faces carry it
      (``ebdt.nodes.pieces.Layout``), its rotation and shape are its own solved ones;
    - ``"source"``: its centroid moves by the displacement of the centroid of the source
      vertices paired with it, relative to that of the main body's, times the scale.

    Loose target vertices (in no face) ride with their nearest face either way.

    Parameters
    ----------
    source_ref : Mesh
        Source reference pose; the source faces named by ``pairs`` must not be degenerate.
    target : Mesh
        Target reference pose.
    pairs : (K, 2) int64, optional
        (source face, target face) rows; ``None`` = identity (needs equal face counts).
    anchor : str
        See above.
    weighting : {"area", "pairs"}
        See above.
    pieces : {"ride", "source"}
        See above.
    solver : {"auto", "cholespy", "splu"}

    Raises
    ------
    CorrespondenceError, DegenerateFaceError, UnconstrainedVertexError, ValueError
    """

    def __init__(
        self,
        source_ref: Mesh,
        target: Mesh,
        pairs: np.ndarray | None = None,
        anchor: str = "centroid",
        *,
        weighting: str = "area",
        pieces: str = "ride",
        solver: str = "auto",
    ) -> None:
        import scipy.sparse as sp

        if pieces not in PIECES:
            raise ValueError(f"unknown pieces {pieces!r}; choose one of {PIECES}")

        self.source_ref, self.target = source_ref, target
        self.anchor, self._anchor_vertex = _parse_anchor(anchor, len(target.vertices))
        pairs = check_pairs(pairs, len(source_ref.faces), len(target.faces))
        # 1. per target face: pair count n_t, the weight w_t, the averaging of its sources
        counts = np.bincount(pairs[:, 1], minlength=len(target.faces)).astype(np.float64)
        weights = face_weights(target, weighting, counts)
        self.system = shared_system(target, weights, solver)  # reconstruct's, if equal
        self.source_faces, source_column = np.unique(pairs[:, 0], return_inverse=True)
        target_row = np.searchsorted(self.system.faces, pairs[:, 1])
        self._mean = sp.csr_matrix(
            (1.0 / counts[pairs[:, 1]], (target_row, source_column.ravel())),
            shape=(len(self.system.faces), len(self.source_faces)),
        )  # Qbar_t = (1/n_t) sum_s Q_s
        # 2. inverse reference frames of the source faces that are needed (seed Eq. 1)
        self._source_inverse = inverse_frames(
            source_ref.vertices,
            source_ref.faces[self.source_faces],
            source_ref.name or "source reference",
            self.source_faces,
        )
        # 3. per frame, the right-hand side is linear in the source frames V_s(frame):
        # stack(Q_s) = blockdiag(V_s(ref)^-T) stack(V_s), then the mean, then the system's
        # reduced right-hand side: one sparse matrix (Eq. 1 and the normal equations)
        k = len(self.source_faces)
        block = np.arange(3 * k).reshape(k, 3)
        inverse_t = sp.csr_matrix(  # block f: V_f(ref)^-T, entry (3f + c, 3f + j) = inv[j, c]
            (
                self._source_inverse.transpose(0, 2, 1).ravel(),
                (np.repeat(block, 3, axis=1).ravel(), np.tile(block, (1, 3)).ravel()),
            ),
            shape=(3 * k, 3 * k),
        )
        mean_rows = sp.kron(self._mean, sp.identity(3), format="csr")
        frames_to_rhs = self.system.right_hand_side(mean_rows @ inverse_t)  # (m, 3k)
        # ... as a map of the frames' component-major layout (geometry.frame_columns,
        # entry r·3k + c·k + s = row r of column c of source frame s) to the right-hand
        # side's (m, 3) layout raveled: one sparse matrix-vector product per frame
        self._columns_to_rhs = per_coordinate(
            frames_to_rhs, lambda s, c, r: r * 3 * k + c * k + s, 9 * k
        )
        self._frame_faces = np.ascontiguousarray(source_ref.faces[self.source_faces])
        self._scale = bbox_diagonal(target.vertices) / bbox_diagonal(source_ref.vertices)
        self._source_centroid = source_ref.vertices.mean(axis=0)
        self.pieces = pieces
        self._piece_sources = (
            _paired_source_means(self.system, source_ref, pairs) if pieces == "source" else None
        )
        note_loose(len(self.system.loose), target.name)

    def source_gradients(self, source_V: np.ndarray) -> np.ndarray:
        """Q_s (S, 3, 3) of the needed source faces ``self.source_faces`` (seed Eq. 1)."""
        O = frames(source_V, self.source_ref.faces[self.source_faces])
        return O @ self._source_inverse  # Q_s = V_s(frame) V_s(ref)^-1, seed Eq. 1

    def transfer(self, source_V: np.ndarray, where: str = "source frame") -> np.ndarray:
        """Transfer one source frame onto the target: one back-substitution.

        Parameters
        ----------
        source_V : (V_s, 3) float64
            Source vertex positions, the source reference's connectivity.
        where : str
            Name of the frame for error messages (e.g. "source frame 12").

        Returns
        -------
        (V_t, 3) float64 target vertex positions, translation fixed by ``anchor``.
        """
        source_V = _require_vertices(source_V, len(self.source_ref.vertices), where)
        displacement = source_V.mean(axis=0) - self._source_centroid
        O = frame_columns(source_V, self._frame_faces)  # V_s(frame), (3, 3, S)
        rhs = (self._columns_to_rhs @ O.reshape(-1)).reshape(-1, 3)  # Eq. 1 + normal eq.
        if self._piece_sources is None:
            return self._place(self.system.solve_reduced(rhs, pieces="ride"), displacement)
        # each component: its paired source vertices' displacement, relative to those of
        # the main body, scaled; the global translation follows in _place
        moved = self._piece_sources @ (source_V - self.source_ref.vertices)  # (K, 3)
        relative = moved - moved[self.system.layout.main]  # the main body stays at its own
        goal = self.system.component_centroids(self.target.vertices) + self._scale * relative
        return self._place(self.system.solve_reduced(rhs, centroids=goal), displacement)

    def transfer_gradients(
        self, Q: np.ndarray, source_displacement: np.ndarray | None = None
    ) -> np.ndarray:
        """Transfer given source gradients Q (F_s, 3, 3) onto the target.

        ``source_displacement`` (3,) is the source centroid's displacement used by the
        ``"centroid"`` anchor (default 0: the target centroid stays put).
        """
        Q = np.asarray(Q, dtype=np.float64)
        if Q.shape != (len(self.source_ref.faces), 3, 3):
            raise ValueError(
                f"expected ({len(self.source_ref.faces)}, 3, 3) source gradients, got {Q.shape}"
            )
        displacement = np.zeros(3) if source_displacement is None else source_displacement
        return self._place(self._solve_sources(Q[self.source_faces]), np.asarray(displacement))

    def _solve_sources(self, Q_needed: np.ndarray) -> np.ndarray:
        # targets = mean of the paired Q_s per target face (one sparse product); the main
        # body's centroid stays at its reference centroid, the pieces ride on it
        Q_mean = (self._mean @ Q_needed.reshape(len(Q_needed), 9)).reshape(-1, 3, 3)
        return self.system.solve(Q_mean, pieces="ride" if self.pieces == "ride" else "centroids")

    def _place(self, X: np.ndarray, source_displacement: np.ndarray) -> np.ndarray:
        if self.anchor == "centroid":
            return X + self._scale * source_displacement
        if self.anchor == "vertex":
            i = self._anchor_vertex
            return X + (self.target.vertices[i] - X[i])
        return X


PIECES = ("ride", "source")
"""How ``DeformationTransfer`` places the target's separate pieces (see its text)."""


def _paired_source_means(
    system: GradientSystem, source_ref: Mesh, pairs: np.ndarray
) -> sp.csr_matrix:
    """(K, V_s) sparse: the mean of the source vertices paired with each target component.

    A target component's paired source vertices are the corners of the source faces that
    ``pairs`` pairs with its faces (each vertex counted once).
    """
    import scipy.sparse as sp

    component = system.labels[system.mesh.faces[pairs[:, 1], 0]]
    corners = source_ref.faces[pairs[:, 0]]
    member = sp.csr_matrix(
        (np.ones(corners.size), (np.repeat(component, 3), corners.ravel())),
        shape=(system.component_count, len(source_ref.vertices)),
    )
    member.data[:] = 1.0  # duplicates summed by the constructor: each vertex once
    counts = np.asarray(member.sum(axis=1)).ravel()
    return (sp.diags(1.0 / counts) @ member).tocsr()


def _sumner_setup(
    source_ref: Mesh,
    target: Mesh,
    correspondence: Correspondence,
    *,
    anchor: Annotated[
        str, "translation: 'centroid' (follows the source, scaled), 'vertex:<i>' or 'none'"
    ] = "centroid",
    weighting: Annotated[
        Literal["area", "pairs"], "target face weights: 'area' (surface integral) or 'pairs'"
    ] = "area",
    pieces: Annotated[
        Literal["ride", "source"],
        "separate pieces: 'ride' on the body they sit on, or follow their 'source' pieces",
    ] = "ride",
    solver: Annotated[Literal["auto", "cholespy", "splu"], "sparse factorization"] = "auto",
) -> DeformationTransfer:
    return DeformationTransfer(
        source_ref,
        target,
        correspondence.pairs,
        anchor,
        weighting=weighting,
        pieces=pieces,
        solver=solver,
    )


@node("transfer.sumner", version=3, setup=_sumner_setup)
def transfer_sumner(
    transfer: DeformationTransfer, source: Frame[Vertices], *, frame: int
) -> Vertices:
    """Deformation transfer (Sumner & Popović 2004): the source frame's pose on the target.

    Setup factorizes the target's normal matrix once (per worker); every frame is the
    source gradients (seed Eq. 1) and one back-substitution.
    """
    return transfer.transfer(source, where=f"source frame {frame}")
