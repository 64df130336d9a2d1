"""Speed of ebdt's file I/O and pictures on Sumner's cat (7,207 vertices, 14,410 faces).

Run: ``python bench/io_render.py`` (needs the shared data: $EBDT_DATA or ../shared/data).
Prints milliseconds per operation (best of a few repeats); no assertions.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from ebdt.nodes import io, render


def best(function: Callable[[], object], repeats: int = 5) -> float:
    """Best wall time of ``function`` in milliseconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return 1000 * min(times)


def report(label: str, ms: float, extra: str = "") -> None:
    """One line of the table: label, milliseconds, optional note."""
    print(f"{label:48s} {ms:8.2f} ms  {extra}")


def main() -> None:
    root = Path(os.environ.get("EBDT_DATA", Path(__file__).parents[2] / "shared" / "data"))
    folder = root / "sumner" / "cat-poses"
    if not folder.is_dir():
        raise SystemExit(f"shared data not found at {folder} (set EBDT_DATA)")
    frame = folder / "cat-01.obj"
    mesh = io.read_mesh(folder / "cat-reference.obj")
    frames = io.read_frames(str(folder / "cat-0*.obj"), lazy=False)
    print(f"cat: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, {len(frames)} frames")
    report("read one OBJ frame, vectorized v parser", best(lambda: io.read_obj_vertices(frame)))
    trimesh_ms = best(lambda: trimesh.load(frame, process=False, maintain_order=True))
    report("read one OBJ frame, trimesh.load", trimesh_ms)
    report("read_mesh (trimesh + vertex order check)", best(lambda: io.read_mesh(frame)))
    with tempfile.TemporaryDirectory() as scratch:
        for fmt in io.FORMATS:
            out = Path(scratch) / fmt
            ms = best(lambda out=out, fmt=fmt: io.write_frames(frames, mesh.faces, out, fmt), 3)
            size = sum(p.stat().st_size for p in out.iterdir()) / 1e6
            report(f"write {len(frames)} frames as {fmt}", ms, f"({size:.1f} MB)")
        pc2 = io.write_frames(frames, mesh.faces, Path(scratch) / "p", "pc2")[0]
        lazy = io.read_frames(pc2)
        report("read one PC2 frame (lazy)", best(lambda: lazy[5]))
        npz = io.write_frames(frames, mesh.faces, Path(scratch) / "n", "npz")[0]
        lazy = io.read_frames(npz)
        report("read one NPZ frame (lazy)", best(lambda: lazy[5]))

        view = render.View()
        P = mesh.vertices @ view.basis()[:2].T
        center = (P.min(axis=0) + P.max(axis=0)) / 2
        for size in (220, 400, 800):
            scale = 0.88 * size / float(np.ptp(P, axis=0).max())
            ms = best(
                lambda size=size, scale=scale: render.shade(
                    mesh.vertices,
                    mesh.faces,
                    width=size,
                    height=size,
                    view=view,
                    scale=scale,
                    center=center,
                ),
                3,
            )
            report(f"render one {size}x{size} panel (2x2 supersampled)", ms)
        numbers = frames.numbers[::2]
        ms = best(
            lambda: render.comparison_sheet(
                numbers,
                {"cat": frames, "again": frames},
                [mesh.faces, mesh.faces],
                Path(scratch) / "sheet.png",
            ),
            2,
        )
        report(f"comparison sheet PNG, 2 x {len(numbers)} panels of 220 px", ms)


if __name__ == "__main__":
    main()
