"""The least-squares gradient system shared by transfer, reconstruction and the marker fit.

"Find target vertices whose per-face gradients match given 3×3 matrices": the gradient
operator x -> T_f(x) of Sumner & Popović 2004 (4th vertices as unknowns), the weighted
normal equations of min Σ_f w_f ||T_f(x) − C_f||²_F, factorized once (``GradientSystem``),
and the sparse SPD factorization itself (``factorize``: cholespy or SuperLU). The one-time
work depends only on the mesh; each right-hand side is one back-substitution.
"""

from __future__ import annotations

import importlib.util
import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import xxhash

from ebdt.nodes.geometry import (
    DegenerateFaceError,
    components,
    degenerate_faces,
    frame_columns,
    inverse_frames,
    relative_areas,
)
from ebdt.nodes.pieces import Layout
from ebdt.nodes.types import Mesh, MeshError

if TYPE_CHECKING:
    import scipy.sparse as sp

Solve = Callable[[np.ndarray], np.ndarray]


class UnconstrainedVertexError(MeshError):
    """Some target vertices lie only in faces that the least-squares system leaves out."""


# --------------------------------------------------------------------------------------
# Sparse factorization of the SPD normal matrix: one-time work.
# --------------------------------------------------------------------------------------

WEIGHTINGS = ("area", "pairs")
"""Target face weights of deformation transfer (``DeformationTransfer``)."""

SOLVERS = ("auto", "cholespy", "splu")
"""Factorization back-ends: ``cholespy`` (CHOLMOD-based sparse Cholesky, pip wheel) or
scipy's SuperLU; ``auto`` takes cholespy when it is installed."""


def factorize(A: sp.spmatrix, solver: str = "auto") -> Solve:
    """Factorize a sparse symmetric positive-definite matrix once.

    Parameters
    ----------
    A : (N, N) sparse, symmetric positive definite
    solver : {"auto", "cholespy", "splu"}

    Returns
    -------
    callable (N,) or (N, k) float64 -> same shape
        One back-substitution per call.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {SOLVERS}")
    if solver == "auto":
        solver = "cholespy" if importlib.util.find_spec("cholespy") else "splu"
    A = sp.csr_matrix(A)
    if solver == "cholespy":
        from cholespy import CholeskySolverD, MatrixType

        A.sort_indices()
        factor = CholeskySolverD(
            A.shape[0],
            A.indptr.astype(np.int32),
            A.indices.astype(np.int32),
            A.data.astype(np.float64),
            MatrixType.CSR,
        )

        def solve_cholespy(b: np.ndarray) -> np.ndarray:
            b = np.ascontiguousarray(b, dtype=np.float64)
            x = np.zeros_like(b)
            factor.solve(b, x)
            return x

        return solve_cholespy
    lu = spla.splu(
        sp.csc_matrix(A),
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )
    return lu.solve


# --------------------------------------------------------------------------------------
# The shared system: per-face gradients of the target as a linear function of vertices.
# --------------------------------------------------------------------------------------


def gradient_operator(
    V_ref: np.ndarray, F: np.ndarray, where: str = "", face_ids: np.ndarray | None = None
) -> sp.csr_matrix:
    """The linear map x -> T_f(x) of Sumner's formulation, with 4th vertices as unknowns.

    For face f with unknown corners x1, x2, x3 and unknown 4th vertex x4,
    T_f(x) = [x2 − x1, x3 − x1, x4 − x1] V_f(ref)^−1 (Sumner & Popović 2004 §3–4;
    seed Eq. 1). Row r of T_f involves only coordinate r of the unknowns, so with
    X (N, 3) the unknown positions (the V mesh vertices, then one 4th vertex per face),
    T_f[r, c] = (A X)[3 f + c, r] for the (3F, N) sparse matrix A returned here; the three
    coordinate columns share A.

    Parameters
    ----------
    V_ref : (V, 3) float64
        Reference vertex positions; no degenerate face among ``F``.
    F : (F, 3) int64
    where : str
        Name of the mesh for error messages.
    face_ids : (F,) int64, optional
        Indices of ``F``'s faces in the whole mesh (``F`` a subset), for error messages.

    Returns
    -------
    (3F, V + F) scipy.sparse.csr_matrix, units 1 / vertex unit.
    """
    import scipy.sparse as sp

    inverse = inverse_frames(V_ref, F, where, face_ids)  # (F, 3, 3) V_f(ref)^-1
    count, vertex_count = len(F), len(V_ref)
    # T[r, c] = sum_k (x_{k+1} - x_1)[r] inv[k, c]: coefficient of x_{k+1} is inv[k, c],
    # coefficient of x_1 is -sum_k inv[k, c].
    coefficients = np.empty((count, 3, 4))
    coefficients[:, :, 1:] = inverse.transpose(0, 2, 1)
    coefficients[:, :, 0] = -inverse.sum(axis=1)
    unknowns = np.column_stack([F, vertex_count + np.arange(count)])  # (F, 4)
    rows = np.broadcast_to(np.arange(3 * count).reshape(count, 3, 1), (count, 3, 4))
    cols = np.broadcast_to(unknowns[:, None, :], (count, 3, 4))
    return sp.csr_matrix(
        (coefficients.ravel(), (rows.ravel(), cols.ravel())),
        shape=(3 * count, vertex_count + count),
    )


class GradientSystem:
    """min over x of Σ_f w_f ||T_f(x) − C_f||²_F for one mesh, factorized once.

    Unknowns are the mesh vertices and the 4th vertex of every face with w_f > 0 (Sumner's
    formulation); faces with w_f = 0 drop out together with their 4th vertex. The
    objective is invariant under translation, so one vertex per connected component is
    pinned (its column removed) and the result is translated afterwards (``solve``).
    Vertices in no face at all (loose) are no unknowns: they ride with their nearest face
    (``ebdt.nodes.pieces.Layout``, also the components' placement).

    Parameters
    ----------
    mesh : Mesh
        The target reference: V_f(ref) of every constrained face must be invertible.
    weights : (F,) float64 ≥ 0, optional
        Per-face weights w_f (default 1).
    solver : {"auto", "cholespy", "splu"}
        Factorization back-end (``factorize``).

    Raises
    ------
    DegenerateFaceError
        A constrained face of ``mesh`` has zero area (named by index).
    UnconstrainedVertexError
        A vertex lies in faces, but in none with w_f > 0 (no correspondence reaches it).
        A vertex in no face at all is loose: it rides with its nearest face.
    """

    def __init__(
        self, mesh: Mesh, weights: np.ndarray | None = None, *, solver: str = "auto"
    ) -> None:
        import scipy.sparse as sp

        V_ref, F = mesh.vertices, mesh.faces
        weights = np.ones(len(F)) if weights is None else np.asarray(weights, dtype=np.float64)
        if weights.shape != (len(F),) or (weights < 0).any() or not np.isfinite(weights).all():
            raise ValueError(f"face weights must be ({len(F)},) finite and ≥ 0")
        self.mesh = mesh
        self.faces = np.flatnonzero(weights > 0)
        """(C,) int64 indices of the constrained faces, the rows of ``solve``'s targets."""
        n = len(V_ref)
        touched = np.zeros(n, dtype=bool)
        touched[F[self.faces].ravel()] = True
        in_face = np.zeros(n, dtype=bool)
        in_face[F.ravel()] = True
        stranded = np.flatnonzero(in_face & ~touched)
        if stranded.size:
            shown = ", ".join(map(str, stranded[:10])) + (" ..." if len(stranded) > 10 else "")
            raise UnconstrainedVertexError(
                f"{len(stranded)} vertices of {mesh.name or 'the target'} lie in no constrained "
                f"face (only in faces without correspondence): {shown}; place markers "
                "near them, or raise correspondence.params.threshold"
            )
        self.loose = np.flatnonzero(~in_face)
        """(L,) int64 vertices in no face: excluded from the solve, they ride with the
        nearest face (``ebdt.nodes.pieces.Layout``)."""
        # 1. the gradient operator of the constrained faces (Sumner & Popovic 2004 §4)
        A = gradient_operator(V_ref, F[self.faces], mesh.name, self.faces)
        # 2. pin the first vertex of every connected component (translation is free) and
        # every loose vertex (no face constrains it: it is placed afterwards)
        _, raw = components(F[self.faces], n)
        compact = np.unique(raw[touched], return_inverse=True)[1]
        self.labels = np.full(n, -1, dtype=np.int64)
        """(V,) int64 connected component of each vertex over the constrained faces, −1
        for a loose vertex."""
        self.labels[touched] = compact.ravel()
        self.component_count = int(compact.max()) + 1
        surface = np.flatnonzero(touched)
        first = surface[np.unique(self.labels[surface], return_index=True)[1]]
        pinned = np.union1d(first, self.loose)
        self._free = np.setdiff1d(np.arange(A.shape[1]), pinned)
        A_free = A[:, self._free].tocsc()
        # 3. weighted normal equations (A^T W A) x = A^T W C (as (sqrt(W) A)^T (sqrt(W) A),
        # symmetric by construction: exact zeros stay zeros, which keeps the fill-reducing
        # ordering good)
        root_weights = np.repeat(np.sqrt(weights[self.faces]), 3)
        scaled = (sp.diags(root_weights) @ A_free).tocsc()
        normal = (scaled.T @ scaled).tocsr()
        AtW = (scaled.T @ sp.diags(root_weights)).tocsr()
        # 4. eliminate the 4th vertices (the last columns: each lies in one face only, so
        # their block D of the normal matrix is diagonal): the Schur complement
        # N_vv - N_vq D^-1 N_qv is SPD on the free mesh vertices alone and gives the same
        # vertices, for the reduced right-hand side b_v - N_vq D^-1 b_q
        self._free_vertices = self._free[self._free < n]
        self._free_entries = (3 * self._free_vertices[:, None] + np.arange(3)).ravel()
        m = len(self._free_vertices)
        d = normal[m:, m:].diagonal()
        coupling = normal[:m, m:]  # N_vq
        root = (coupling @ sp.diags(1.0 / np.sqrt(d))).tocsr()  # N_vq D^-1/2
        self._reduce = sp.hstack([sp.identity(m, format="csr"), -(coupling @ sp.diags(1.0 / d))])
        self._reduce = self._reduce.tocsr()
        """(m, N_free) sparse: b -> b_v - N_vq D^-1 b_q, a full right-hand side reduced."""
        self._operator = (self._reduce @ AtW).tocsr()
        """(m, 3C) sparse: B -> the reduced right-hand side of targets B (stacked columns)."""
        self._solve = factorize((normal[:m, :m] - root @ root.T).tocsr(), solver)
        self.unknowns = A.shape[1]
        self._single = self.component_count == 1 and not self.loose.size
        self._ones = np.full(n, 1.0 / n)  # the mean as one product (one component)
        self.layout = Layout(V_ref, F[self.faces], self.labels, self.component_count)
        """Where the components and loose vertices go (``ebdt.nodes.pieces``)."""
        # the same reduced right-hand side as a map of the targets' own layout, T.ravel():
        # entry 9f + 3r + c = T_f[r, c], so no transposed copy per frame
        self._targets_to_rhs = per_coordinate(
            self._operator, lambda f, c, r: 9 * f + 3 * r + c, 9 * len(self.faces)
        )
        self._reference_centroids = self.component_centroids(V_ref)

    def component_centroids(self, X: np.ndarray) -> np.ndarray:
        """Vertex mean of each connected component, (K, 3), for X (V, 3); loose left out."""
        if self._single:
            return (self._ones @ X)[None]
        return self.layout.centroids(X)

    def solve(
        self, targets: np.ndarray, placement: np.ndarray | None = None, *, pieces: str = "centroids"
    ) -> np.ndarray:
        """Least-squares vertices for per-face target gradients: one back-substitution.

        Parameters
        ----------
        targets : (C, 3, 3) float64
            C_f for the constrained faces ``self.faces``, in that order.
        placement : (V, 3) float64, optional
            Vertices whose per-component centroids the result takes; default the mesh's
            reference vertices (each component's centroid stays where it was).
        pieces : {"centroids", "ride"}
            ``"centroids"``: every component takes its centroid in ``placement``;
            ``"ride"``: only the main body does, and the other components ride on it
            (``ebdt.nodes.pieces.Layout``). Loose vertices ride with their nearest face
            either way.

        Returns
        -------
        (V, 3) float64 vertex positions (4th vertices dropped).
        """
        targets = np.asarray(targets, dtype=np.float64)
        if targets.shape != (len(self.faces), 3, 3):
            raise ValueError(f"expected ({len(self.faces)}, 3, 3) targets, got {targets.shape}")
        rhs = (self._targets_to_rhs @ targets.reshape(-1)).reshape(-1, 3)
        return self._vertices(self._solve(rhs), placement, pieces)

    def right_hand_side(self, M: sp.spmatrix) -> sp.csr_matrix:
        """The reduced right-hand side as a sparse map of y, for targets stacked as M y.

        ``solve_reduced(right_hand_side(M) @ y)`` equals ``solve(T)`` when
        ``stack_columns(T) = M @ y``, M (3C, k): a caller folds its own linear steps in.
        """
        import scipy.sparse as sp

        return (self._operator @ sp.csr_matrix(M)).tocsr()

    def solve_reduced(
        self,
        rhs: np.ndarray,
        placement: np.ndarray | None = None,
        *,
        pieces: str = "centroids",
        centroids: np.ndarray | None = None,
    ) -> np.ndarray:
        """Back-substitution for a reduced right-hand side (see ``right_hand_side``).

        ``centroids`` (K, 3), when given, are the components' goal centroids themselves
        (instead of those of ``placement``).
        """
        return self._vertices(self._solve(rhs), placement, pieces, centroids)

    def solve_normal(
        self, rhs: np.ndarray, placement: np.ndarray | None = None, *, pieces: str = "centroids"
    ) -> np.ndarray:
        """Back-substitution for a right-hand side A^T W B (N_free, 3); see ``solve``."""
        return self._vertices(self._solve(self._reduce @ rhs), placement, pieces)

    def _vertices(
        self,
        X_free: np.ndarray,
        placement: np.ndarray | None,
        pieces: str,
        centroids: np.ndarray | None = None,
    ) -> np.ndarray:
        """(V, 3) vertices from the free ones, the components and loose vertices placed."""
        X = np.empty((len(self.mesh.vertices), 3))
        if centroids is not None:
            goal = centroids
        elif placement is None:
            goal = self._reference_centroids
        else:
            goal = self.component_centroids(placement)
        if self._single:  # the pinned vertex is vertex 0
            X[0] = 0.0
            X[1:] = X_free
            X += goal - self.component_centroids(X)
            return X
        X[:] = 0.0
        X.reshape(-1)[self._free_entries] = X_free.reshape(-1)  # 4x a row scatter's speed
        return self.layout.place(X, goal, pieces)


def per_coordinate(
    operator: sp.spmatrix,
    column: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    width: int,
) -> sp.csr_matrix:
    """A map of stacked columns (``stack_columns``) as a map of another layout, raveled.

    Parameters
    ----------
    operator : (m, 3C) sparse, acting on (3C, 3) stacked columns, row 3f + c = column c
        of matrix f (the same map for the three coordinates r)
    column : (f, c, r) -> the index of entry (r, c) of matrix f in the raveled input
        (broadcasting integer arrays)
    width : the raveled input's length (9C)

    Returns
    -------
    (3m, width) csr: entry (3i + r, column(f, c, r)) = operator[i, 3f + c], so that
    ``(result @ x).reshape(m, 3)`` equals ``operator @`` the stacked columns of x.
    """
    import scipy.sparse as sp

    entries = sp.coo_matrix(operator)
    face, c = np.divmod(entries.col[:, None], 3)
    r = np.arange(3)
    rows = 3 * entries.row[:, None] + r
    return sp.csr_matrix(
        (np.repeat(entries.data, 3), (rows.ravel(), column(face, c, r).ravel())),
        shape=(3 * operator.shape[0], width),
    )


SHARED_SYSTEMS = 1
"""How many factorized systems ``shared_system`` keeps per process (most recent first)."""

_SHARED: OrderedDict[str, GradientSystem] = OrderedDict()
_SHARED_LOCK = threading.Lock()


def shared_system(mesh: Mesh, weights: np.ndarray, solver: str = "auto") -> GradientSystem:
    """``GradientSystem(mesh, weights, solver=solver)``, built once per process for equal inputs.

    Deformation transfer with one pair per target face and reconstruction (seed Eq. 9)
    minimize the same Σ_f w_f ||T_f(x) − C_f||² on the same target: same normal matrix,
    same factorization. The system is keyed by the bytes of the mesh's vertices and faces,
    the weights and the solver; the last ``SHARED_SYSTEMS`` are kept (the runner forgets a
    node's setup state when the process serves the next node, so a weak reference would
    not outlive transfer). The second setup of a run costs a hash instead of an assembly
    and a factorization (0.9 s at 56k faces), and a process holds one factorization.

    Parameters
    ----------
    mesh : Mesh, the reference (see ``GradientSystem``)
    weights : (F,) float64 ≥ 0, per-face weights
    solver : {"auto", "cholespy", "splu"}
    """
    weights = np.asarray(weights, dtype=np.float64)
    digest = xxhash.xxh3_128()
    for array in (mesh.vertices, mesh.faces, weights):
        array = np.ascontiguousarray(array)
        digest.update(f"{array.dtype.str}{array.shape};".encode())
        digest.update(array.data)
    key = f"{digest.hexdigest()}:{solver}"
    with _SHARED_LOCK:  # setups of one process may run on threads
        system = _SHARED.get(key)
        if system is None:
            system = GradientSystem(mesh, weights, solver=solver)
            _SHARED[key] = system
        _SHARED.move_to_end(key)
        while len(_SHARED) > SHARED_SYSTEMS:
            _SHARED.popitem(last=False)
    return system


def face_weights(mesh: Mesh, weighting: str, counts: np.ndarray | None = None) -> np.ndarray:
    """Per-face weights w_f of the gradient system (see ``DeformationTransfer``).

    Parameters
    ----------
    mesh : Mesh
    weighting : {"area", "pairs"}
        ``"area"``: area / mean area (the discretized surface integral); ``"pairs"``: the
        number of correspondence pairs of each face (1 each without ``counts``).
    counts : (F,) float64, optional
        Pairs per face; faces with none get weight 0 either way.

    Returns
    -------
    (F,) float64 ≥ 0

    Raises
    ------
    DegenerateFaceError
        A paired face has zero area: at most ``DEGENERATE_AREA`` (1e-14) of the squared
        bounding-box diagonal, at any scale.
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"unknown weighting {weighting!r}; choose one of {WEIGHTINGS}")
    counts = np.ones(len(mesh.faces)) if counts is None else np.asarray(counts, np.float64)
    degenerate = degenerate_faces(mesh.vertices, mesh.faces)
    paired = degenerate[counts[degenerate] > 0]
    if paired.size:  # the same rule at every scale, whatever the weighting
        raise DegenerateFaceError(paired, mesh.name or "the target")
    if weighting == "pairs":
        return counts
    areas = relative_areas(mesh.vertices, mesh.faces)
    return np.where(counts > 0, areas / areas.mean(), 0.0)


def stack_columns(M: np.ndarray) -> np.ndarray:
    """(K, 3, 3) -> (3K, 3) with row 3k + c = column c of M_k (the system's RHS layout)."""
    return M.transpose(0, 2, 1).reshape(-1, 3)  # B[3k + c, r] = M_k[r, c]


def stacked_frames(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``geometry.frames(V, F)`` with its columns as rows, (3F, 3): row 3f + c = column c.

    The layout of the system's right-hand sides (``stack_columns``): v2 − v1, v3 − v1 and
    n / sqrt(|n|), n = (v2 − v1) × (v3 − v1) (seed §4); a degenerate face gets a zero
    third row. (``geometry.frame_columns``, transposed.)
    """
    return frame_columns(V, F).transpose(2, 1, 0).reshape(-1, 3)
