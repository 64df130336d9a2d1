"""Benchmark: Sumner's cat → lion, marker correspondence + deformation transfer.

Reproduces Sumner & Popović 2004 Fig. 5: the nine cat poses transferred onto the lion
with the 55 published markers, compared with Sumner's own lion poses (lion-0k.obj) after
removing the best translation, relative to the lion reference's bounding-box diagonal.
Prints the timings (correspondence, factorization, per-frame transfer), a per-frame error
table for our fit (``correspondence.markers``) and for trimesh's
(``correspondence.trimesh_nricp``), and as its last line the figures of ours:

    mean=… max=… corr_s=… frame_ms=…

Usage::

    python bench/cat_lion.py                       # defaults of correspondence.markers
    python bench/cat_lion.py --w-identity 0.001    # the paper's w_I
    python bench/cat_lion.py --w-smooth-released 1 --threshold 1.5   # before issue 11
    python bench/cat_lion.py --release 0 --schedule 0 1 20 300 5000   # markers pinned
    python bench/cat_lion.py --png cat_lion.png    # cat / our lion / Sumner's lion
    python bench/cat_lion.py --weighting pairs     # Sumner's literal sum over pairs

Data: $EBDT_DATA/sumner, default ../shared/data/sumner beside the repository.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from ebdt.nodes.correspondence import (
    MARKERS_THRESHOLD,
    RELEASE,
    W_CLOSEST,
    W_IDENTITY,
    W_SMOOTH,
    W_SMOOTH_RELEASED,
    fit_source_to_target,
    fit_with_trimesh,
    read_markers,
    triangle_correspondence,
)
from ebdt.nodes.evaluate import truth_error
from ebdt.nodes.io import read_mesh, read_obj_vertices
from ebdt.nodes.transfer import DeformationTransfer
from ebdt.nodes.types import Mesh

FRAMES = range(1, 10)


def data_folder() -> Path:
    """$EBDT_DATA/sumner, default ../shared/data/sumner relative to the repository."""
    root = Path(
        os.environ.get("EBDT_DATA", Path(__file__).resolve().parents[1].parent / "shared/data")
    )
    folder = root / "sumner"
    if not (folder / "markers-cat-lion.txt").is_file():
        raise SystemExit(f"Sumner's data not found in {folder} (set EBDT_DATA)")
    return folder


def evaluate(
    name: str,
    cat: Mesh,
    lion: Mesh,
    pairs: np.ndarray,
    cats: list[np.ndarray],
    lions: list[np.ndarray],
    repeats: int,
    weighting: str = "area",
) -> dict:
    """Factorize, transfer every frame, time it and measure the error against Sumner's."""
    start = time.perf_counter()
    transfer = DeformationTransfer(cat, lion, pairs, weighting=weighting)
    factor_s = time.perf_counter() - start
    results, seconds = [], []
    for source_V in cats:
        best = np.inf
        for _ in range(repeats):
            start = time.perf_counter()
            result = transfer.transfer(source_V)
            best = min(best, time.perf_counter() - start)
        results.append(result)
        seconds.append(best)
    pairs_of_frames = zip(results, lions, strict=True)
    errors = np.array([truth_error(r, s, lion.vertices) for r, s in pairs_of_frames])
    return {
        "name": name,
        "factor_s": factor_s,
        "frame_ms": 1000 * float(np.median(seconds)),
        "mean": errors[:, 0],
        "max": errors[:, 1],
        "results": results,
        "pairs": len(pairs),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--w-smooth", type=float, default=W_SMOOTH)
    parser.add_argument("--w-identity", type=float, default=W_IDENTITY)
    parser.add_argument(
        "--w-smooth-released",
        type=float,
        default=W_SMOOTH_RELEASED,
        help="w_S once the markers are released (the final fit's smoothness prior)",
    )
    parser.add_argument("--schedule", type=float, nargs="+", default=list(W_CLOSEST))
    parser.add_argument("--release", type=int, default=RELEASE, help="steps, markers released")
    parser.add_argument(
        "--threshold", type=float, default=MARKERS_THRESHOLD, help="mean edge lengths"
    )
    parser.add_argument("--align", default="rigid", choices=["rigid", "similarity", "none"])
    parser.add_argument("--repeats", type=int, default=5, help="timing repeats per frame")
    parser.add_argument("--no-trimesh", action="store_true", help="skip the trimesh variant")
    parser.add_argument("--png", type=Path, help="picture: cat / our lion / Sumner's lion")
    parser.add_argument(
        "--weighting",
        choices=["area", "pairs"],
        default="area",
        help="target face weights of the transfer system (transfer.sumner's weighting)",
    )
    args = parser.parse_args()

    folder = data_folder()
    cat = read_mesh(folder / "cat-poses/cat-reference.obj")
    lion = read_mesh(folder / "lion-poses/lion-reference.obj")
    markers = read_markers(folder / "markers-cat-lion.txt", len(cat.vertices), len(lion.vertices))
    cats = [read_obj_vertices(folder / f"cat-poses/cat-{k:02d}.obj") for k in FRAMES]
    lions = [read_obj_vertices(folder / f"lion-poses/lion-{k:02d}.obj") for k in FRAMES]
    print(
        f"cat {len(cat.vertices)} v / {len(cat.faces)} f, lion {len(lion.vertices)} v / "
        f"{len(lion.faces)} f, {len(markers)} markers; w_S={args.w_smooth} "
        f"w_I={args.w_identity} w_C={args.schedule} release={args.release} "
        f"w_S,released={args.w_smooth_released} "
        f"threshold={args.threshold} edges "
        f"align={args.align}"
    )

    variants = []
    start = time.perf_counter()
    fitted = fit_source_to_target(
        cat,
        lion,
        markers,
        w_smooth=args.w_smooth,
        w_identity=args.w_identity,
        w_closest=args.schedule,
        align=args.align,
        release=args.release,
        w_smooth_released=args.w_smooth_released,
    )
    fit_s = time.perf_counter() - start
    pairs = triangle_correspondence(Mesh(fitted, cat.faces), lion, args.threshold)
    corr_s = time.perf_counter() - start
    ours = evaluate("markers", cat, lion, pairs, cats, lions, args.repeats, args.weighting)
    ours.update(fit_s=fit_s, corr_s=corr_s)
    variants.append(ours)
    if not args.no_trimesh:
        start = time.perf_counter()
        fitted_tm = fit_with_trimesh(cat, lion, markers)
        fit_s = time.perf_counter() - start
        pairs_tm = triangle_correspondence(Mesh(fitted_tm, cat.faces), lion, args.threshold)
        corr_s = time.perf_counter() - start
        theirs = evaluate(
            "trimesh_nricp", cat, lion, pairs_tm, cats, lions, args.repeats, args.weighting
        )
        theirs.update(fit_s=fit_s, corr_s=corr_s)
        variants.append(theirs)

    rest = np.array([truth_error(lion.vertices, s, lion.vertices) for s in lions])
    print(f"untransferred lion (rest pose vs Sumner's): mean={rest[:, 0].mean():.4f}")
    print()
    print(f"{'variant':<15}{'pairs':>9}{'fit s':>8}{'corr s':>8}{'factor s':>10}{'frame ms':>10}")
    for v in variants:
        print(
            f"{v['name']:<15}{v['pairs']:>9}{v['fit_s']:>8.2f}{v['corr_s']:>8.2f}"
            f"{v['factor_s']:>10.2f}{v['frame_ms']:>10.2f}"
        )
    print()
    header = "".join(f"{v['name'] + ' mean':>22}{'max':>8}" for v in variants)
    print(f"{'frame':<7}{header}")
    for i, k in enumerate(FRAMES):
        row = "".join(f"{v['mean'][i]:>22.5f}{v['max'][i]:>8.4f}" for v in variants)
        print(f"{k:<7}{row}")
    row = "".join(f"{v['mean'].mean():>22.5f}{v['max'].max():>8.4f}" for v in variants)
    print(f"{'all':<7}{row}")

    if args.png is not None:
        write_picture(args.png, cat, lion, cats, lions, ours["results"])

    print(
        f"mean={ours['mean'].mean():.5f} max={ours['max'].max():.4f} "
        f"corr_s={ours['corr_s']:.2f} frame_ms={ours['frame_ms']:.2f}"
    )


def write_picture(
    path: Path,
    cat: Mesh,
    lion: Mesh,
    cats: list[np.ndarray],
    lions: list[np.ndarray],
    ours: list[np.ndarray],
) -> None:
    """Cat / our lion / Sumner's lion for the frames with the largest and median error."""
    try:
        from ebdt.nodes.render import View, render_meshes
    except ImportError:
        print("no picture: ebdt.nodes.render.render_meshes is not available")
        return
    errors = [truth_error(o, s, lion.vertices)[0] for o, s in zip(ours, lions, strict=True)]
    order = np.argsort(errors)
    shown = [int(order[len(order) // 2]), int(order[-1])]  # a typical and the worst frame
    panels = []
    for i in shown:
        k = FRAMES[i]
        panels += [
            (f"cat-{k:02d}", cats[i], cat.faces, None),
            (f"ours lion-{k:02d} (mean {errors[i]:.4f})", ours[i], lion.faces, None),
            (f"Sumner lion-{k:02d}", lions[i], lion.faces, None),
        ]
    render_meshes(panels, path, View(azimuth=70.0, elevation=15.0), columns=3, title="cat → lion")
    print(f"picture: {path}")


if __name__ == "__main__":
    main()
