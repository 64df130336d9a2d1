"""Benchmark: deformation transfer and reconstruction, factorize once, milliseconds per frame.

Prints, for a ~10k-face and a ~200k-face capsule (and Sumner's lion when the shared data
is there): the one-time setup split into assembly and factorization, and the per-frame
time of ``DeformationTransfer.transfer`` (source gradients, right-hand side, one
back-substitution) and of ``GradientSolver.solve``, for each factorization back-end.

    python bench/transfer_speed.py                    # both sizes, every back-end
    python bench/transfer_speed.py --solvers cholespy --frames 50
    python bench/transfer_speed.py --sizes 70         # 70 → 9.8k faces, 320 → 205k

The seed paper reports 4–9 s per frame (Pentium 4, 2.4 GHz).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import trimesh

from ebdt.nodes.geometry import bbox_diagonal, gradients
from ebdt.nodes.reconstruct import GradientSolver
from ebdt.nodes.transfer import DeformationTransfer, factorize, gradient_operator
from ebdt.nodes.types import Mesh


def capsule(count: int) -> Mesh:
    m = trimesh.creation.capsule(height=2.0, radius=0.5, count=[count, count])
    return Mesh(m.vertices, m.faces, f"capsule-{count}")


def lion() -> tuple[Mesh, np.ndarray] | None:
    data = Path(
        os.environ.get("EBDT_DATA", Path(__file__).resolve().parents[1].parent / "shared/data")
    )
    folder = data / "sumner" / "lion-poses"
    if not folder.is_dir():
        return None

    def load(name: str) -> trimesh.Trimesh:
        return trimesh.load(folder / name, process=False, maintain_order=True, force="mesh")

    reference = load("lion-reference.obj")
    return Mesh(reference.vertices, reference.faces, "lion"), np.asarray(
        load("lion-01.obj").vertices
    )


def smooth_frames(V: np.ndarray, count: int, seed: int = 0) -> list[np.ndarray]:
    """Random smooth (non-affine) deformations: sums of low-frequency sines."""
    rng = np.random.default_rng(seed)
    scale = bbox_diagonal(V)
    frames = []
    for _ in range(count):
        k = rng.normal(size=(3, 3)) * 2.0 / scale
        phase = rng.uniform(0, 2 * np.pi, size=3)
        frames.append(V + 0.05 * scale * np.sin(V @ k + phase))
    return frames


def milliseconds(function, arguments: list) -> float:  # noqa: ANN001
    function(arguments[0])  # warm-up
    start = time.perf_counter()
    for argument in arguments:
        function(argument)
    return 1e3 * (time.perf_counter() - start) / len(arguments)


def bench(mesh: Mesh, solver: str, frame_count: int, poses: list[np.ndarray] | None) -> None:
    start = time.perf_counter()
    A = gradient_operator(mesh.vertices, mesh.faces)
    normal = (A.T @ A).tocsr()[1:, 1:]  # one vertex pinned, as GradientSystem does
    assembly = time.perf_counter() - start
    start = time.perf_counter()
    factorize(sp.csr_matrix(normal), solver)
    factorization = time.perf_counter() - start

    start = time.perf_counter()
    transfer = DeformationTransfer(mesh, mesh, solver=solver)
    setup = time.perf_counter() - start
    frames = poses or smooth_frames(mesh.vertices, frame_count)
    per_frame = milliseconds(transfer.transfer, frames)

    reconstruct = GradientSolver(mesh, solver=solver)
    G = [gradients(mesh.vertices, V, mesh.faces) for V in frames[: min(len(frames), 5)]]
    per_solve = milliseconds(reconstruct.solve, G)
    check = np.abs(transfer.transfer(frames[0]) - frames[0]).max() / bbox_diagonal(frames[0])
    print(
        f"{mesh.name:>12} {len(mesh.faces):>8} {normal.shape[0]:>9} {solver:>9} "
        f"{assembly:>9.2f} {factorization:>9.2f} {setup:>9.2f} {per_frame:>10.1f} "
        f"{per_solve:>10.1f} {check:>9.1e}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[70, 320], help="capsule counts")
    parser.add_argument("--frames", type=int, default=20, help="frames timed per mesh")
    parser.add_argument(
        "--solvers", nargs="*", default=["cholespy", "splu"], help="cholespy and/or splu"
    )
    arguments = parser.parse_args()
    solvers = [s for s in arguments.solvers if s != "cholespy" or importlib.util.find_spec(s)]
    print(
        f"{'mesh':>12} {'faces':>8} {'unknowns':>9} {'solver':>9} {'assemble':>9} "
        f"{'factor':>9} {'setup':>9} {'DT ms/fr':>10} {'rec ms/fr':>10} {'rel err':>9}"
    )
    print(f"{'':>12} {'':>8} {'':>9} {'':>9} {'s':>9} {'s':>9} {'s':>9}")
    meshes: list[tuple[Mesh, list[np.ndarray] | None]] = []
    found = lion()
    if found is not None:
        meshes.append((found[0], [found[1]] * arguments.frames))
    meshes += [(capsule(count), None) for count in arguments.sizes]
    for mesh, poses in meshes:
        for solver in solvers:
            bench(mesh, solver, arguments.frames, poses)


if __name__ == "__main__":
    main()
