"""Benchmark: the example-based per-frame chain against one plain scipy deformation transfer.

For the synthetic creature at about 14k and 56k faces (``split="center"``), times the
per-frame nodes of ``graphs/ebdt.yaml`` — ``transfer.sumner``, ``blend.polar_exp``,
``reconstruct.poisson`` — called in-process on one core (as ``--jobs 1`` runs them),
their setups once beforehand, and, in the same run, the yardstick: a plain deformation
transfer written here with scipy alone (Sumner & Popović's normal equations of the
target with 4th vertices, unit weights, one vertex pinned, ``splu`` in symmetric mode
with ``MMD_AT_PLUS_A``, factorized once; per frame the source gradients, the right-hand
side and one back-substitution). It also times writing one frame as OBJ
(``io.write_obj``) and, with ``--segmentation``, the segmentation node once.

``reconstruct.poisson``'s setup finds ``transfer.sumner``'s factorization (the same
system: identity pairs, area weights; ``transfer.system.shared_system``), so its setup
figure is the cost of recognising it.

The blend's weights come from the graph's own nodes (``parameterize.relative_rotations``
and ``weights.rbf``) on the creature's ground-truth parts as the segmentation, so the
chain's figures do not depend on the (separately timed) segmentation.

    python bench/chain.py                    # 14k and 56k faces, 24 frames
    python bench/chain.py --faces 14000 --frames 34 --segmentation

Target (issue #10 item 1): chain / yardstick <= 1.5 at 14k faces (goal 1.0).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ebdt.nodes import io, synthetic
from ebdt.nodes.blend import polar_exp, prepare_polar_exp
from ebdt.nodes.geometry import face_adjacency
from ebdt.nodes.parameterize.patch_rotations import prepare_patch_rotations
from ebdt.nodes.parameterize.relative_rotations import relative_rotations
from ebdt.nodes.reconstruct.poisson import _poisson_setup, reconstruct_poisson
from ebdt.nodes.transfer.sumner import _sumner_setup, transfer_sumner
from ebdt.nodes.types import Correspondence, Mesh, Segmentation
from ebdt.nodes.weights.rbf import rbf
from ebdt.runner.types import Frames

TARGET = 1.5
CONFIGS = [(r, s) for r in range(1, 5) for s in synthetic.SPLITS]


def faces_of(resolution: int, split: str) -> int:
    """Face count of the creature at ``resolution`` with ``split``."""
    return 7232 * 4**resolution // 16 * (2 if split == "center" else 1)


def nearest_config(faces: int) -> tuple[int, str]:
    """The (resolution, split) whose face count is nearest ``faces`` (in ratio)."""
    return min(CONFIGS, key=lambda c: abs(math.log(faces_of(*c) / faces)))


# ----------------------------------------------------------------------------- yardstick


def _frames(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """[v2 − v1, v3 − v1, n / sqrt|n|] per face, (F, 3, 3) (Sumner & Popović §4)."""
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    n = np.cross(e1, e2)
    n /= np.sqrt(np.linalg.norm(n, axis=1))[:, None]
    return np.stack([e1, e2, n], axis=2)


class Yardstick:
    """Plain deformation transfer, scipy only: factorized once, one solve per frame."""

    def __init__(self, source_ref: Mesh, target: Mesh) -> None:
        F, n = target.faces, len(target.vertices)
        self.F, self.n = F, n
        self.source_ref = source_ref.vertices
        self.source_inverse = np.linalg.inv(_frames(source_ref.vertices, source_ref.faces))
        inverse = np.linalg.inv(_frames(target.vertices, F))
        coefficients = np.empty((len(F), 3, 4))
        coefficients[:, :, 1:] = inverse.transpose(0, 2, 1)
        coefficients[:, :, 0] = -inverse.sum(axis=1)
        unknowns = np.column_stack([F, n + np.arange(len(F))])
        rows = np.broadcast_to(np.arange(3 * len(F)).reshape(-1, 3, 1), (len(F), 3, 4))
        cols = np.broadcast_to(unknowns[:, None, :], (len(F), 3, 4))
        A = sp.csr_matrix(
            (coefficients.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * len(F), n + len(F))
        )[:, 1:]  # vertex 0 pinned
        self.At = A.T.tocsr()
        self.lu = spla.splu(
            (self.At @ A).tocsc(),
            permc_spec="MMD_AT_PLUS_A",
            diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )

    def transfer(self, source_V: np.ndarray) -> np.ndarray:
        """One frame: source gradients, right-hand side, one back-substitution."""
        Q = _frames(source_V, self.F) @ self.source_inverse
        rhs = self.At @ Q.transpose(0, 2, 1).reshape(-1, 3)
        X = np.vstack([np.zeros(3), self.lu.solve(rhs)])[: self.n]
        return X + (source_V.mean(axis=0) - X.mean(axis=0))


# ----------------------------------------------------------------------------- the chain


def best_ms(function: Callable[[int], Any], numbers: list[int], repeat: int) -> float:
    """Best of ``repeat`` passes over all frames, in ms per frame."""
    best = math.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for number in numbers:
            function(number)
        best = min(best, (time.perf_counter() - start) / len(numbers))
    return 1000 * best


def measure(resolution: int, split: str, frame_count: int, repeat: int, segment: bool) -> dict:
    """All figures for one mesh size."""
    c = synthetic.creature(frames=frame_count, resolution=resolution, split=split)
    numbers = c.source.numbers
    source = {n: np.asarray(c.source[n]) for n in numbers}
    F = c.target.faces
    identity = Correspondence(np.column_stack([np.arange(len(F))] * 2))
    figures: dict[str, float] = {"faces": len(F)}

    start = time.perf_counter()
    transfer_state = _sumner_setup(c.source_ref, c.target, identity)
    figures["transfer_setup_s"] = time.perf_counter() - start
    transferred = {n: transfer_sumner(transfer_state, source[n], frame=n) for n in numbers}
    figures["transfer"] = best_ms(
        lambda n: transfer_sumner(transfer_state, source[n], frame=n), numbers, repeat
    )

    if segment:
        from ebdt.nodes.segmentation import deformation_distance

        start = time.perf_counter()
        deformation_distance(c.target, Frames(transferred))
        figures["segmentation_s"] = time.perf_counter() - start
    graph = nx.Graph()
    graph.add_nodes_from(range(int(c.labels.max()) + 1))
    for a, b in np.unique(np.sort(c.labels[face_adjacency(F)], axis=1), axis=0):
        if a != b:
            graph.add_edge(int(a), int(b), length=1.0)
    segmentation = Segmentation(c.labels, graph)
    patches = prepare_patch_rotations(c.target, segmentation)
    features = Frames({n: relative_rotations(patches, transferred[n], frame=n) for n in numbers})
    weights = rbf(features, c.examples)

    start = time.perf_counter()
    blend_state = prepare_polar_exp(c.target, Frames(transferred), c.examples, segmentation)
    figures["blend_setup_s"] = time.perf_counter() - start
    blended = {n: polar_exp(blend_state, weights[n], frame=n) for n in numbers}
    figures["blend"] = best_ms(
        lambda n: polar_exp(blend_state, weights[n], frame=n), numbers, repeat
    )

    start = time.perf_counter()
    solver = _poisson_setup(c.target)
    figures["reconstruct_setup_s"] = time.perf_counter() - start
    figures["reconstruct"] = best_ms(
        lambda n: reconstruct_poisson(solver, blended[n], transferred[n], frame=n), numbers, repeat
    )
    figures["chain"] = figures["transfer"] + figures["blend"] + figures["reconstruct"]

    start = time.perf_counter()
    yardstick = Yardstick(c.source_ref, c.target)
    figures["yardstick_setup_s"] = time.perf_counter() - start
    ours = transferred[numbers[-1]]
    theirs = yardstick.transfer(source[numbers[-1]])
    figures["yardstick_vs_transfer"] = float(np.abs(ours - theirs).max())  # weights differ
    figures["yardstick"] = best_ms(lambda n: yardstick.transfer(source[n]), numbers, repeat)

    with tempfile.TemporaryDirectory(prefix="ebdt-chain-") as folder:
        path = Path(folder) / "frame.obj"
        figures["write_obj"] = best_ms(
            lambda n: io.write_obj(path, transferred[n], F), numbers[:8], repeat
        )
        start = time.perf_counter()
        io.write_frames(Frames(transferred), F, folder, "obj")
        figures["write_frames_obj"] = 1000 * (time.perf_counter() - start) / len(numbers)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--faces", type=int, nargs="+", default=[14_000, 56_000])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--repeat", type=int, default=3, help="passes; the best is kept")
    parser.add_argument("--segmentation", action="store_true", help="also time segmentation")
    args = parser.parse_args()
    print(f"# {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; ms per frame")
    results = []
    for faces in args.faces:
        r = measure(*nearest_config(faces), args.frames, args.repeat, args.segmentation)
        r["ratio"] = r["chain"] / r["yardstick"]
        results.append(r)
        segmentation = f" segmentation {r['segmentation_s']:.2f} s" if "segmentation_s" in r else ""
        print(
            f"faces={r['faces']} transfer {r['transfer']:.2f} blend {r['blend']:.2f} "
            f"reconstruct {r['reconstruct']:.2f} chain {r['chain']:.2f} | yardstick "
            f"{r['yardstick']:.2f} | ratio {r['ratio']:.2f}\n  write_obj {r['write_obj']:.2f}"
            f" write_frames(obj) {r['write_frames_obj']:.2f}{segmentation}; setups s: transfer "
            f"{r['transfer_setup_s']:.2f} blend {r['blend_setup_s']:.2f} reconstruct "
            f"{r['reconstruct_setup_s']:.2f} yardstick {r['yardstick_setup_s']:.2f}",
            flush=True,
        )
    first = results[0]
    verdict = "PASS" if first["ratio"] <= TARGET else "FAIL"
    print(
        " ".join(f"faces={r['faces']} ratio={r['ratio']:.2f}" for r in results)
        + f" (chain/yardstick at {first['faces']} faces, target <= {TARGET}): {verdict}"
    )


if __name__ == "__main__":
    main()
