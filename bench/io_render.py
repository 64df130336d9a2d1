"""Speed of ebdt's file I/O and pictures on Sumner's cat (7,207 vertices, 14,410 faces).

Run: ``python bench/io_render.py`` (needs the shared data: $EBDT_DATA or ../shared/data);
``--obj`` runs only the OBJ / point-cache writing section (issue #10): ms per frame before
(the ``%r`` formatting of every line, every frame) and after (``io.write_obj``: faces
formatted once, vertices by the array formatter) at 14k faces (the cat) and 56k (the cat
midpoint-subdivided), and the PC2 / NPZ write speed in MB/s.
Prints milliseconds per operation (best of a few repeats); no assertions.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from ebdt.nodes import io, render
from ebdt.runner.types import Frames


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


def write_obj_before(path: Path, V: np.ndarray, F: np.ndarray, comment: str = "") -> None:
    """``write_obj`` as it was before issue #10: every line formatted with %r / %d."""
    header = f"# {comment}\n" if comment else ""
    vertex_lines = ("v %r %r %r\n" * len(V)) % tuple(V.ravel().tolist())
    face_lines = ("f %d %d %d\n" * len(F)) % tuple((F + 1).ravel().tolist())
    with io.atomic_write(path) as handle:
        handle.write((header + vertex_lines + face_lines).encode("ascii"))


def obj_writing(mesh: io.Mesh, frames: Frames[np.ndarray]) -> None:
    """OBJ per-frame writing before / after at 14k and 56k faces; PC2 / NPZ in MB/s."""
    from ebdt.nodes.synthetic.subdivision import midpoint

    subdivide, faces = midpoint(mesh.faces, len(mesh.vertices))
    sizes = {"14k": (mesh.faces, lambda V: V), "56k": (faces, lambda V: subdivide @ V)}
    with tempfile.TemporaryDirectory() as scratch:
        for label, (F, lift) in sizes.items():
            moved = [lift(frames[n]) for n in frames.numbers]
            path = Path(scratch) / "frame.obj"
            count = len(moved)

            def before(moved=moved, F=F, path=path) -> None:
                for V in moved:
                    write_obj_before(path, V, F, "ebdt frame")

            def after(moved=moved, F=F, path=path) -> None:
                for V in moved:
                    io.write_obj(path, V, F, "ebdt frame")

            old, new = best(before, 3) / count, best(after, 3) / count
            report(f"write OBJ frame, {len(F)} faces, before", old)
            report(f"write OBJ frame, {len(F)} faces, after", new, f"({old / new:.1f}x faster)")
            write_obj_before(Path(scratch) / "old.obj", moved[-1], F)
            io.write_obj(Path(scratch) / "new.obj", moved[-1], F)
            old_floats = io.read_obj_vertices(Path(scratch) / "old.obj")
            new_floats = io.read_obj_vertices(Path(scratch) / "new.obj")
            same = np.array_equal(old_floats.view(np.int64), new_floats.view(np.int64))
            print(f"{'':48s} reads back the same float64 as before: {same}")
            stack = np.stack(moved)
            for fmt in ("pc2", "npz"):
                out = Path(scratch) / f"{label}-{fmt}"
                ms = best(lambda o=out, f=fmt, s=stack, F=F: io.write_frames(s, F, o, f), 3)
                size = sum(p.stat().st_size for p in out.iterdir()) / 1e6
                report(f"write {count} frames as {fmt}, {len(F)} faces", ms,
                       f"({size:.1f} MB, {size / (ms / 1000):.0f} MB/s)")  # fmt: skip


def main() -> None:
    root = Path(os.environ.get("EBDT_DATA", Path(__file__).parents[2] / "shared" / "data"))
    folder = root / "sumner" / "cat-poses"
    if not folder.is_dir():
        raise SystemExit(f"shared data not found at {folder} (set EBDT_DATA)")
    frame = folder / "cat-01.obj"
    mesh = io.read_mesh(folder / "cat-reference.obj")
    frames = io.read_frames(str(folder / "cat-0*.obj"), lazy=False)
    print(f"cat: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, {len(frames)} frames")
    obj_writing(mesh, frames)
    if "--obj" in sys.argv[1:]:
        return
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
