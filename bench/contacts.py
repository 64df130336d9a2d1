"""Benchmark: planted contacts and key frames, on the creature and the variety creatures.

Per seed (0: the built-in creature; others: ``variety: true``, each seed its own
proportions, deformations and motion), a **re-rooted** source: the creature's animation
moved, per frame, by minus the motion of one foot vertex (the rest pose's lowest) during
a span of frames, so that vertex is exactly still there by construction, and held after.
The truth is re-rooted the same way (its foot still over the span), and its key frames
are the examples. Through the packaged graphs (``ebdt.blender.run.transfer_frames``, the
graph ``ebdt transfer`` runs), it prints:

- ``drift on / off``: the corresponding target vertex's largest distance from its first
  position over the span, % of the target's bounding-box diagonal, with the default
  ``contacts.auto`` and with ``--set contacts.node=contacts.none`` (plain DT, graph dt);
- ``ebdt drift``: the same with the example-based method (graph ebdt), whose span holds
  two key frames;
- ``key``: the largest distance of the ebdt result from its example at the key frames,
  as a fraction of the diagonal (translation included).

Then the worst of each over the seeds, checked against the bounds (drift <= 0.1 %,
key <= 1e-6). ``bench/truth.py`` gives the example-based error relative to plain DT with
the graphs' defaults (contacts on).

    python bench/contacts.py                    # seeds 0-5 (0: the built-in creature)
    python bench/contacts.py --seeds 0 7 11 --frames 30
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from ebdt.blender.run import transfer_frames
from ebdt.nodes import synthetic
from ebdt.nodes.geometry import bbox_diagonal
from ebdt.nodes.types import Mesh

DRIFT_BOUND = 0.1
"""Requirement: a planted vertex's drift with contacts on, % of the diagonal."""
KEY_BOUND = 1e-6
"""Requirement: the result against its example at the key frames, fraction of the diagonal."""


def reroot(frames: dict[int, np.ndarray], vertex: int, span: tuple[int, int]) -> dict:
    """``frames`` moved per frame by minus ``vertex``'s motion since the span's start,
    held after the span: the vertex is still over ``span`` (inclusive), by construction."""
    a, b = span
    out = {}
    for n, V in frames.items():
        k = min(max(n, a), b)
        out[n] = np.array(V) - (frames[k][vertex] - frames[a][vertex])
    return out


def foot(mesh: Mesh) -> int:
    """The lowest vertex of a rest pose (the creature stands on z = min)."""
    return int(np.argmin(mesh.vertices[:, 2]))


def drift(frames: dict[int, np.ndarray], vertex: int, span: tuple[int, int]) -> float:
    """Largest distance of ``vertex`` from its first position over ``span`` (inclusive)."""
    P = np.stack([frames[n][vertex] for n in range(span[0], span[1] + 1)])
    return float(np.linalg.norm(P - P[0], axis=1).max())


def measure(seed: int, frames: int = 24, resolution: int = 1) -> dict[str, float]:
    """The figures of one seed (module text): drift in % of the diagonal, key as a fraction."""
    c = synthetic.creature(seed=seed, frames=frames, resolution=resolution, variety=seed > 0)
    vertex = foot(c.source_ref)
    keys = sorted(c.key_frames)
    dt_span = (frames // 5, frames // 5 + frames // 2)
    span = (max(keys[0] - 2, 0), min(keys[1] + 2, frames - 1))
    diagonal = bbox_diagonal(c.target.vertices)
    source = {n: c.source[n] for n in c.source.numbers}
    figures = {}
    start = time.perf_counter()
    rerooted = reroot(source, vertex, dt_span)
    for label, settings in (("on", []), ("off", ["contacts.node=contacts.none"])):
        out = transfer_frames(
            c.source_ref, rerooted, c.target, backend="sequential", settings=settings
        )
        figures[f"drift {label}"] = 100 * drift(out, vertex, dt_span) / diagonal
    rerooted = reroot(source, vertex, span)
    truth = reroot({n: c.truth[n] for n in c.truth.numbers}, vertex, span)
    examples = {k: truth[k] for k in keys}
    out = transfer_frames(
        c.source_ref, rerooted, c.target, method="ebdt", examples=examples, backend="sequential"
    )
    figures["ebdt drift"] = 100 * drift(out, vertex, span) / diagonal
    figures["key"] = max(float(np.abs(out[k] - examples[k]).max()) for k in keys) / diagonal
    figures["seconds"] = time.perf_counter() - start
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--resolution", type=int, default=1)
    args = parser.parse_args(argv)
    print(f"{'seed':>6} {'drift on %':>11} {'drift off %':>12} {'ebdt drift %':>13} "
          f"{'key':>9} {'s':>5}")  # fmt: skip
    rows = []
    for seed in args.seeds:
        f = measure(seed, args.frames, args.resolution)
        rows.append(f)
        print(
            f"{seed:>6} {f['drift on']:>11.4f} {f['drift off']:>12.3f} {f['ebdt drift']:>13.4f} "
            f"{f['key']:>9.1e} {f['seconds']:>5.1f}"
        )
    worst = {k: max(r[k] for r in rows) for k in ("drift on", "ebdt drift", "key")}
    least_off = min(r["drift off"] for r in rows)
    ok = True
    for label, value, bound in (
        ("drift on", worst["drift on"], DRIFT_BOUND),
        ("ebdt drift", worst["ebdt drift"], DRIFT_BOUND),
        ("key", worst["key"], KEY_BOUND),
    ):
        good = value <= bound
        ok &= good
        print(f"{'ok  ' if good else 'FAIL'} worst {label} {value:.3g} <= {bound:g}")
    print(f"drift off (contacts.none): least {least_off:.3f} %")
    print(
        f"contacts drift_on={worst['drift on']:.4f}% ebdt_drift={worst['ebdt drift']:.4f}% "
        f"key={worst['key']:.1e}"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
