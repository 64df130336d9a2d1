"""Benchmark: a target written in a DCC's face order gives the same result.

For the built-in creature and the ``variety`` creatures (one per seed), the target's faces
are shuffled (grouped by three materials, as Blender's OBJ exporter writes them) and each
face starts at a random corner. ``correspondence.identity`` pairs the faces, plain
deformation transfer (``transfer.sumner``) runs every frame onto both targets, and the
largest vertex difference between the two results is printed, relative to the target's
bounding-box diagonal (the bar: <= 1e-9). Then the time of the face matching alone
(``face_order.match_faces``, median of 5) on the creature at 56k faces
(``resolution=3, split="center"``).

    python bench/face_order.py                      # creature + variety seeds 0-3
    python bench/face_order.py --seeds 0 1 2 3 4 5 --frames 12
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from ebdt.nodes import synthetic
from ebdt.nodes.correspondence import correspondence_identity
from ebdt.nodes.correspondence.face_order import match_faces
from ebdt.nodes.transfer.sumner import DeformationTransfer
from ebdt.nodes.types import Mesh

MATERIALS = 3
BAR = 1e-9


def shuffled(mesh: Mesh, seed: int) -> Mesh:
    """``mesh`` with its faces grouped by a random material, shuffled within each group,
    and each face rotated to start at a random corner (Blender's OBJ order)."""
    rng = np.random.default_rng(seed)
    F = mesh.faces
    material = rng.integers(0, MATERIALS, len(F))
    order = np.lexsort((rng.random(len(F)), material))
    turns = rng.integers(0, 3, len(F))[order]
    columns = (turns[:, None] + np.arange(3)) % 3
    return Mesh(mesh.vertices, np.take_along_axis(F[order], columns, axis=1), mesh.name)


def largest_difference(creature: synthetic.Creature, seed: int) -> float:
    """max |V_permuted - V_original| over frames and vertices / diagonal."""
    target = creature.target
    results = []
    for mesh in (target, shuffled(target, seed)):
        pairs = correspondence_identity(source=creature.source_ref, target=mesh)
        solver = DeformationTransfer(creature.source_ref, mesh, pairs["correspondence"].pairs)
        results.append(np.stack([solver.transfer(creature.source[n]) for n in creature.source]))
    diagonal = np.linalg.norm(np.ptp(target.vertices, axis=0))
    return float(np.abs(results[0] - results[1]).max() / diagonal)


def matching_seconds(repeats: int = 5) -> tuple[int, float]:
    """(faces, median seconds of ``match_faces``) on the creature at 56k faces."""
    creature = synthetic.creature(frames=2, resolution=3, split="center")
    target = shuffled(creature.target, 0)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        match = match_faces(creature.source_ref, target)
        times.append(time.perf_counter() - start)
        assert match.target_of is not None
    return len(target.faces), statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--frames", type=int, default=8)
    args = parser.parse_args()
    cases = [("creature", 0, synthetic.creature(frames=args.frames))]
    cases += [
        (
            f"variety seed {seed}",
            seed,
            synthetic.creature(frames=args.frames, seed=seed, variety=True),
        )
        for seed in args.seeds
    ]
    worst = 0.0
    print(f"{'case':<18} {'faces':>6} {'frames':>6}  max |permuted - original| / diagonal")
    for name, seed, creature in cases:
        difference = largest_difference(creature, seed)
        worst = max(worst, difference)
        frames = len(list(creature.source))
        print(f"{name:<18} {len(creature.target.faces):>6} {frames:>6}  {difference:.2e}")
    faces, seconds = matching_seconds()
    print(f"face matching at {faces} faces: {1000 * seconds:.1f} ms (median of 5)")
    print(f"worst={worst:.2e} bar={BAR:.0e} {'ok' if worst <= BAR else 'FAILED'}")


if __name__ == "__main__":
    main()
