"""``reconstruct.poisson``: vertices from per-face deformation gradients (seed §5.2, Eq. 9).

The refined gradients G_f of a frame are made consistent by the least-squares problem
min_x Σ_f ||T_f(x) − G_f||²_F over the target's vertices (and 4th vertices), T_f(x) the
gradient of face f from the target reference to x — the same system as deformation
transfer (``ebdt.nodes.transfer.system.GradientSystem``), with the same face weighting
(area by default: Σ_f A_f ||T_f(x) − G_f||², the discretized surface integral),
factorized once.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np

from ebdt.nodes.geometry import require_vertices
from ebdt.nodes.transfer.system import face_weights, shared_system
from ebdt.nodes.types import Gradients, Mesh, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frame

PIECES = ("ride", "placement")
"""How ``GradientSolver`` places the target's separate pieces (see its text)."""


class GradientSolver:
    """Vertices from per-face gradients on one target mesh, factorized once.

    Parameters
    ----------
    target : Mesh
        The target reference: gradients are relative to it; no degenerate face, no
        unreferenced vertex.
    weighting : {"area", "pairs"}
        Face weights (``ebdt.nodes.transfer.face_weights``; "pairs" = unit weights here).
    solver : {"auto", "cholespy", "splu"}
        Factorization back-end (``ebdt.nodes.transfer.factorize``).
    pieces : {"ride", "placement"}
        The target's separate pieces (connected components other than the main body, the
        one of largest area): ``"ride"`` on the reconstructed body they sit on
        (``ebdt.nodes.pieces.Layout``), or each at its centroid in ``placement``. Loose
        vertices (in no face) ride with their nearest face either way.

    Raises
    ------
    DegenerateFaceError, UnconstrainedVertexError
    """

    def __init__(
        self, target: Mesh, *, weighting: str = "area", solver: str = "auto", pieces: str = "ride"
    ) -> None:
        if pieces not in PIECES:
            raise ValueError(f"unknown pieces {pieces!r}; choose one of {PIECES}")
        self.target = target
        self._pieces = "ride" if pieces == "ride" else "centroids"
        # the same system as transfer.sumner's when its weights are (identity pairs, the
        # same weighting): then one factorization serves both (``shared_system``)
        self.system = shared_system(target, face_weights(target, weighting), solver)

    def solve(
        self, G: np.ndarray, placement: np.ndarray | None = None, where: str = "gradients"
    ) -> np.ndarray:
        """Least-squares vertices whose face gradients best match G (seed Eq. 9).

        Parameters
        ----------
        G : (F, 3, 3) float64
            Target gradient per face, relative to the target reference.
        placement : (V, 3) float64, optional
            The result's centroid (the main body's, or every component's: ``pieces``) is
            put at this array's; default: the target reference's.
        where : str
            Name of the frame for error messages.

        Returns
        -------
        (V, 3) float64 vertex positions; one back-substitution.
        """
        G = np.asarray(G, dtype=np.float64)
        count = len(self.target.faces)
        if G.shape != (count, 3, 3):
            raise ValueError(f"{where}: expected ({count}, 3, 3) gradients, got {G.shape}")
        if not np.isfinite(G).all():
            bad = int(np.flatnonzero(~np.isfinite(G).reshape(count, 9).all(axis=1))[0])
            raise ValueError(f"{where}: gradient of face {bad} is not finite")
        if placement is not None:
            placement = require_vertices(placement, len(self.target.vertices), where)
        # seed Eq. 9 (unconstrained least squares)
        return self.system.solve(G, placement, pieces=self._pieces)


def _poisson_setup(
    target: Mesh,
    *,
    weighting: Annotated[
        Literal["area", "pairs"], "face weights: 'area' (surface integral) or 'pairs' (unit)"
    ] = "area",
    solver: Annotated[Literal["auto", "cholespy", "splu"], "sparse factorization"] = "auto",
    pieces: Annotated[
        Literal["ride", "placement"],
        "separate pieces: 'ride' on the body they sit on, or at their 'placement' centroids",
    ] = "ride",
) -> GradientSolver:
    return GradientSolver(target, weighting=weighting, solver=solver, pieces=pieces)


@node("reconstruct.poisson", version=3, setup=_poisson_setup)
def reconstruct_poisson(
    solver: GradientSolver,
    gradients: Frame[Gradients],
    placement: Frame[Vertices],
    *,
    frame: int,
) -> Vertices:
    """Vertices from refined per-face gradients (seed Eq. 9), one back-substitution.

    The result's centroid (its main body's) is put at that of ``placement`` (the
    transferred frame), so it keeps the translation that deformation transfer's anchor
    chose; separate pieces ride on the body they sit on.
    """
    return solver.solve(gradients, placement, where=f"frame {frame}")
