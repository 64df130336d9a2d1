"""Inputs that claim to be huge, each refused fast, in little memory, with one line.

    python bench/trust.py [--only NAME ...] [--limit-mb 200] [--limit-s 2]

Each case writes a hostile file into a fresh temporary folder (beside small, clean
companion meshes), then runs the real command on it (``ebdt transfer`` with the file as
``--source``, ``--target`` or ``--markers``) in a fresh subprocess. The child's peak
resident memory comes from ``os.wait4`` (its own ``ru_maxrss``), its time from the wall
clock. A case *holds* when the command exits as the case expects (1 or 2 for a refusal,
0 for a control), within the memory and CPU-time limits, with no traceback and no numpy
warning, and (for a refusal) its error line names the file and holds the expected words.

Prints one row per case, the baseline (an interpreter that imports numpy and ebdt's io),
and as its last line ``cases N held M worst_peak_mb X worst_seconds Y worst_cpu_seconds Z``
(wall and CPU seconds). Exit status 1 if a case did not hold. The time limit applies to
the child's CPU seconds: on a shared machine the wall clock also counts others' work.

To add a case from another part of ebdt, append a ``Case`` to ``CASES``: a name, a
builder that writes the input into a folder and returns its path, a function giving the
command's arguments for that file, and the words its error must hold.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

import numpy as np

EBDT = [sys.executable, "-c", "import sys; from ebdt.runner.cli import main; sys.exit(main())"]
"""The command line as its console script runs it, in the interpreter running this script."""


@dataclass(frozen=True)
class Case:
    """One input to try.

    Attributes
    ----------
    name : the row's name
    build : writes the input into a folder (and anything it needs beside it); its path
    command : the command's arguments (after ``ebdt``) for the folder and that path
        (``FOLDER/../out`` is free for outputs)
    expect : words the error line must hold (besides the file's path); "" for a control
        case that must succeed
    """

    name: str
    build: Callable[[Path], Path]
    command: Callable[[Path, Path], list[str]]
    expect: str


@dataclass(frozen=True)
class Outcome:
    """What a case's subprocess did."""

    status: int
    seconds: float
    cpu_seconds: float
    peak_mb: float
    stderr: str


# --------------------------------------------------------------------------- companions


def clean_meshes(folder: Path) -> None:
    """A small icosahedron as ``source.obj`` and a stretched copy as ``target.obj``, and
    two frames of it as ``frames.npz``."""
    V, F = icosahedron()
    write_obj(folder / "source.obj", V, F)
    write_obj(folder / "target.obj", V * [1.5, 1.0, 1.0], F)
    np.savez(folder / "frames.npz", vertices=np.stack([V, V * 1.1]))


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """(12, 3) vertices and (20, 3) faces of a regular icosahedron."""
    t = (1 + 5**0.5) / 2
    V = np.array(
        [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t]]
        + [[0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
        float,
    )
    F = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4]]
        + [[11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8]]
        + [[3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    )
    return V, F


def write_obj(path: Path, V: np.ndarray, F: np.ndarray) -> Path:
    """An OBJ written line by line (``repr`` of each coordinate: exact)."""
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(V, float).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(F).tolist()]
    path.write_text("\n".join(lines) + "\n")
    return path


def transfer(flag: str) -> Callable[[Path, Path], list[str]]:
    """``ebdt transfer`` on the clean companions, the case's file given as ``flag``."""

    def command(folder: Path, path: Path) -> list[str]:
        options = {
            "--source-ref": folder / "source.obj",
            "--source": folder / "frames.npz",
            "--target": folder / "target.obj",
        }
        options[flag] = path
        pairs = [str(a) for item in options.items() for a in item]
        out = ["--out", str(folder.parent / "out"), "--no-cache", "-q"]
        return ["transfer", *pairs, *out]

    return command


# --------------------------------------------------------------------------- builders


def pc2(path: Path, points: int, start: float, rate: float, samples: int, data: bytes) -> Path:
    """A PC2 file: its 32-byte header as given, then ``data``."""
    header = struct.pack("<12siiffi", b"POINTCACHE2\0", 1, points, start, rate, samples)
    path.write_bytes(header + data)
    return path


def npy(shape: tuple[int, ...], data: bytes, dtype: str = "<f8") -> bytes:
    """A ``.npy`` file's bytes: a version 1.0 header claiming ``shape``, then ``data``."""
    buffer = BytesIO()
    header = {"descr": dtype, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buffer, header)
    return buffer.getvalue() + data


def npz(path: Path, members: dict[str, bytes], method: int = zipfile.ZIP_STORED) -> Path:
    """An NPZ (a zip) of the given ``.npy`` members' bytes."""
    with zipfile.ZipFile(path, "w", method) as archive:
        for name, data in members.items():
            archive.writestr(f"{name}.npy", data)
    return path


def glb(path: Path, document: dict, binary: bytes) -> Path:
    """A GLB: header, the JSON chunk (padded with spaces), the BIN chunk (with zeros)."""
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    chunks += struct.pack("<II", len(binary), 0x004E4942) + binary
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks)
    return path


def triangle_glb(
    path: Path, view: dict | None = None, accessor: dict | None = None, buffer: dict | None = None
) -> Path:
    """One triangle (float VEC3 positions, uint indices) with a morph target; ``view``,
    ``accessor`` and ``buffer`` override fields of the POSITION's buffer view and accessor
    and of the buffer. A ``.gltf`` path gets the JSON alone (its buffer needs a uri)."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4").tobytes()
    indices = np.array([0, 1, 2], "<u4").tobytes()
    binary = positions + positions + indices
    views = [
        {"buffer": 0, "byteOffset": 0, "byteLength": 36, **(view or {})},
        {"buffer": 0, "byteOffset": 36, "byteLength": 36},
        {"buffer": 0, "byteOffset": 72, "byteLength": 12},
    ]
    vec3 = {"componentType": 5126, "count": 3, "type": "VEC3"}
    accessors = [
        {"bufferView": 0, **vec3, "min": [0, 0, 0], "max": [1, 1, 0], **(accessor or {})},
        {"bufferView": 1, **vec3, "min": [0, 0, 0], "max": [1, 1, 0]},
        {"bufferView": 2, "componentType": 5125, "count": 3, "type": "SCALAR"},
    ]
    primitive = {"attributes": {"POSITION": 0}, "indices": 2, "targets": [{"POSITION": 1}]}
    document = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [primitive], "weights": [0.0]}],
        "buffers": [{"byteLength": len(binary), **(buffer or {})}],
        "bufferViews": views,
        "accessors": accessors,
    }
    if path.suffix == ".gltf":
        return written(path, json.dumps(document))
    return glb(path, document, binary)


def nested_glb(path: Path) -> Path:
    """A GLB whose JSON nests 100 000 lists deep."""
    text = b"[" * 100_000 + b"]" * 100_000
    chunk = struct.pack("<II", len(text), 0x4E4F534A) + text
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(chunk)) + chunk)
    return path


def scaled_obj(path: Path, scale: float) -> Path:
    """The companion target scaled by ``scale`` (1e300: its products overflow)."""
    V, F = icosahedron()
    return write_obj(path, V * [1.5, 1.0, 1.0] * scale, F)


def huge_ply_header(path: Path, vertices: int = 10**12, faces: int = 1) -> Path:
    """A binary PLY claiming ``vertices`` and ``faces``, holding three and one."""
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {vertices}\n"
        "property float x\nproperty float y\nproperty float z\n"
        f"element face {faces}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    data = np.eye(3, dtype="<f4").tobytes() + b"\3" + np.arange(3, dtype="<i4").tobytes()
    path.write_bytes(header.encode() + data)
    return path


def sparse_file(path: Path, size: int) -> Path:
    """A file of ``size`` zero bytes that takes no room on disk (a sparse file)."""
    with path.open("wb") as handle:
        handle.truncate(size)
    return path


def two_frames(scale: float = 1.0) -> np.ndarray:
    """(2, 12, 3) float64: the icosahedron and a grown copy, times ``scale``."""
    V = icosahedron()[0]
    return np.stack([V, V * 1.1]) * scale


def written(path: Path, data: bytes | str) -> Path:
    """``path`` holding ``data``."""
    if isinstance(data, str):
        data = data.encode()
    path.write_bytes(data)
    return path


CASES: list[Case] = [
    Case(
        "control: clean npz",
        lambda d: d / "frames.npz",
        transfer("--source"),
        "",
    ),
    Case(
        "pc2 claims 2^31-1 frames of 0 points (32 bytes)",
        lambda d: pc2(d / "huge.pc2", 0, 0.0, 1.0, 2**31 - 1, b""),
        transfer("--source"),
        "2147483647 frames of 0 points",
    ),
    Case(
        "pc2 claims 2^31-1 frames of 1 point (32 bytes)",
        lambda d: pc2(d / "huge1.pc2", 1, 0.0, 1.0, 2**31 - 1, b""),
        transfer("--source"),
        "32 bytes, expected",
    ),
    Case(
        "pc2 startFrame inf",
        lambda d: pc2(
            d / "inf.pc2", 12, float("inf"), 1.0, 2, two_frames().astype("<f4").tobytes()
        ),
        transfer("--source"),
        "must be finite",
    ),
    Case(
        "pc2 startFrame 3e9",
        lambda d: pc2(d / "far.pc2", 12, 3e9, 1.0, 2, two_frames().astype("<f4").tobytes()),
        transfer("--source"),
        "frame numbers beyond",
    ),
    Case(
        "npz header claims 10^12 frames (stored)",
        lambda d: npz(d / "huge.npz", {"vertices": npy((10**12, 12, 3), two_frames().tobytes())}),
        transfer("--source"),
        "claims shape [1000000000000, 12, 3]",
    ),
    Case(
        "npz header claims 10^12 frames (deflated)",
        lambda d: npz(
            d / "huged.npz",
            {"vertices": npy((10**12, 12, 3), two_frames().tobytes())},
            zipfile.ZIP_DEFLATED,
        ),
        transfer("--source"),
        "claims shape [1000000000000, 12, 3]",
    ),
    Case(
        "npz 10^12 frames of 0 vertices",
        lambda d: npz(d / "empty.npz", {"vertices": npy((10**12, 0, 3), b"")}),
        transfer("--source"),
        "N, V ≥ 1",
    ),
    Case(
        "npz 'frames' claims 10^12 numbers",
        lambda d: npz(
            d / "frames.npz.npz",
            {
                "vertices": npy((2, 12, 3), two_frames().tobytes()),
                "frames": npy((10**12,), b"\0" * 16, "<i8"),
            },
        ),
        transfer("--source"),
        "'frames': its header claims shape [1000000000000]",
    ),
    Case(
        "npz frames [0.2, 0.7]",
        lambda d: npz(
            d / "fractional.npz",
            {
                "vertices": npy((2, 12, 3), two_frames().tobytes()),
                "frames": npy((2,), np.array([0.2, 0.7]).tobytes()),
            },
        ),
        transfer("--source"),
        "index 0 is 0.2",
    ),
    Case(
        "a .npy claiming 10^12 frames, named .npz",
        lambda d: written(d / "bare.npz", npy((10**12, 12, 3), b"")),
        transfer("--source"),
        "BadZipFile",
    ),
    Case(
        "npz frames at 1e300",
        lambda d: npz(d / "far.npz", {"vertices": npy((2, 12, 3), two_frames(1e300).tobytes())}),
        transfer("--source"),
        "too large for the computation",
    ),
    *(
        Case(
            f"glb {flag[2:]}: bufferView byteOffset 10^15",
            lambda d: triangle_glb(d / "offset.glb", view={"byteOffset": 10**15}),
            transfer(flag),
            "bufferView 0 (byteOffset 1000000000000000",
        )
        for flag in ("--source", "--target")  # ebdt's GLB reader, then trimesh's
    ),
    Case(
        "glb target: accessor count 10^12",
        lambda d: triangle_glb(d / "count.glb", accessor={"count": 10**12}),
        transfer("--target"),
        "accessor 0: 1000000000000 elements",
    ),
    Case(
        "glb target: bufferView byteLength 10^12",
        lambda d: triangle_glb(d / "length.glb", view={"byteLength": 10**12}),
        transfer("--target"),
        "byteLength 1000000000000",
    ),
    Case(
        "glb target: header claims more bytes than the file",
        lambda d: written(d / "cut.glb", triangle_glb(d / "cut.glb").read_bytes()[:-8]),
        transfer("--target"),
        "the GLB header claims",
    ),
    Case(
        "gltf target: buffer uri /dev/zero",
        lambda d: triangle_glb(d / "zero.gltf", buffer={"uri": "/dev/zero"}),
        transfer("--target"),
        "buffer 0 claims byteLength 84, but holds 0 bytes",
    ),
    Case(
        "glb source: JSON nested 10^5 deep",
        lambda d: nested_glb(d / "nested.glb"),
        transfer("--source"),
        "nested too deeply",
    ),
    Case(
        "obj target at 1e300",
        lambda d: scaled_obj(d / "far.obj", 1e300),
        transfer("--target"),
        "too large for the computation",
    ),
    Case(
        "control: obj target at 1e29",
        lambda d: scaled_obj(d / "large.obj", 1e29),
        transfer("--target"),
        "",
    ),
    Case(
        "ply target claims 10^12 vertices",
        lambda d: huge_ply_header(d / "huge.ply", vertices=10**12),
        transfer("--target"),
        "",  # any one-line refusal (ply.py's own message)
    ),
    Case(
        "ply target claims 10^12 faces",
        lambda d: huge_ply_header(d / "faces.ply", vertices=3, faces=10**12),
        transfer("--target"),
        "",
    ),
    Case(
        "binary markers file",
        lambda d: written(d / "m.txt", b"0 0\n1 1\n" + bytes(range(128, 256))),
        transfer("--markers"),
        ":3: not a text file",
    ),
    Case(
        "markers file of 1 GiB (sparse)",
        lambda d: sparse_file(d / "big.txt", 2**30),
        transfer("--markers"),
        "more than a marker file's",
    ),
    Case(
        "markers JSON nested 10^5 deep",
        lambda d: written(d / "m.json", "[" * 100_000 + "]" * 100_000),
        transfer("--markers"),
        "maximum nesting depth",
    ),
]
"""Every case this script tries, in order."""


# --------------------------------------------------------------------------- running


LAUNCHER = """
import json, os, resource, sys, time
argv, cap, timeout = json.loads(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
start = time.perf_counter()
pid = os.fork()
if pid == 0:
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.execv(argv[0], argv)
while True:
    done, status, usage = os.wait4(pid, os.WNOHANG)
    if done:
        break
    if time.perf_counter() - start > timeout:
        os.kill(pid, 9)
        done, status, usage = os.wait4(pid, 0)
        break
    time.sleep(0.005)
seconds = time.perf_counter() - start
cpu = usage.ru_utime + usage.ru_stime
report = [os.waitstatus_to_exitcode(status), seconds, cpu, usage.ru_maxrss / 1024]
print(json.dumps(report))
"""
"""Runs a command as its own child, from a process that imported nothing: the child's
``ru_maxrss`` then counts no memory of the process that forked it (a fork shares the
parent's resident pages until ``exec``, and Linux keeps their count as the child's peak)."""


def measure(
    argv: list[str], cwd: Path, timeout: float = 60.0, address_space_gb: float = 4.0
) -> Outcome:
    """Run ``argv`` in a fresh process; its exit status, wall and CPU seconds, peak
    resident MB (``ru_maxrss`` of that child alone, from ``os.wait4`` in ``LAUNCHER``)
    and standard error.

    The child may use at most ``address_space_gb`` of address space (``RLIMIT_AS``) and
    ``timeout`` seconds, so that a regression fails fast instead of filling the machine.
    """
    import subprocess

    cap = int(address_space_gb * 2**30)
    launcher = [sys.executable, "-S", "-c", LAUNCHER, json.dumps(argv), str(cap), str(timeout)]
    with tempfile.TemporaryFile() as err:
        done = subprocess.run(launcher, cwd=cwd, stdout=subprocess.PIPE, stderr=err, check=True)
        err.seek(0)
        text = err.read().decode(errors="replace")
    status, seconds, cpu, peak = json.loads(done.stdout)
    return Outcome(status, seconds, cpu, peak, text)


def verdict(case: Case, path: Path, outcome: Outcome, limit_mb: float, limit_s: float) -> str:
    """ "held", or what went wrong."""
    if outcome.peak_mb > limit_mb:
        return f"peak {outcome.peak_mb:.0f} MB > {limit_mb:.0f}"
    if outcome.cpu_seconds > limit_s:
        return f"{outcome.cpu_seconds:.1f} CPU s > {limit_s:.0f}"
    if "Traceback" in outcome.stderr or "Warning" in outcome.stderr:
        return "traceback or warning"
    if not case.expect and case.name.startswith("control"):
        return "held" if outcome.status == 0 else f"exit {outcome.status}"
    if outcome.status not in (1, 2):
        return f"exit {outcome.status}"
    line = error_line(outcome.stderr)
    if str(path) not in line:
        return "error names no file"
    if case.expect not in line:
        return f"error lacks {case.expect!r}"
    return "held"


def error_line(stderr: str) -> str:
    """The line of ``stderr`` that states the error (``error: ...`` / ``ebdt ...: ...``)."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    for line in lines:
        if line.startswith(("error:", "ebdt")):
            return line
    return lines[0] if lines else ""


def run_case(case: Case, limit_mb: float, limit_s: float) -> tuple[Outcome, str, str]:
    """Build a case in a fresh folder, run it; (outcome, verdict, error line)."""
    with tempfile.TemporaryDirectory(prefix="ebdt-trust-") as name:
        folder = Path(name) / "inputs"
        folder.mkdir()
        clean_meshes(folder)
        path = case.build(folder)
        outcome = measure(EBDT + case.command(folder, path), folder)
        return outcome, verdict(case, path, outcome, limit_mb, limit_s), error_line(outcome.stderr)


def baseline() -> Outcome:
    """An interpreter that imports numpy and ebdt's io, and nothing else."""
    code = "import numpy, ebdt.nodes.io"
    return measure([sys.executable, "-c", code], Path.cwd())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="*", default=None, help="case names holding these words")
    parser.add_argument("--limit-mb", type=float, default=200.0, help="peak memory per case")
    parser.add_argument("--limit-s", type=float, default=2.0, help="CPU seconds per case")
    args = parser.parse_args(argv)
    cases = [c for c in CASES if not args.only or any(w in c.name for w in args.only)]
    base = baseline()
    print(
        f"baseline (python -c 'import numpy, ebdt.nodes.io'): {base.peak_mb:.0f} MB, "
        f"{base.seconds:.2f} s wall, {base.cpu_seconds:.2f} s CPU"
    )
    print(f"{'case':50} {'exit':>4} {'MB':>5} {'wall':>5} {'CPU':>5}  verdict: error line")
    held, worst_mb, worst_s, worst_cpu = 0, 0.0, 0.0, 0.0
    for case in cases:
        outcome, result, line = run_case(case, args.limit_mb, args.limit_s)
        held += result == "held"
        worst_mb, worst_s = max(worst_mb, outcome.peak_mb), max(worst_s, outcome.seconds)
        worst_cpu = max(worst_cpu, outcome.cpu_seconds)
        shown = line if len(line) <= 150 else line[:147] + "..."
        figures = f"{outcome.peak_mb:5.0f} {outcome.seconds:5.2f} {outcome.cpu_seconds:5.2f}"
        print(f"{case.name:50} {outcome.status:>4} {figures}  {result}: {shown}")
    print(
        f"cases {len(cases)} held {held} worst_peak_mb {worst_mb:.0f} "
        f"worst_seconds {worst_s:.2f} worst_cpu_seconds {worst_cpu:.2f}"
    )
    return 0 if held == len(cases) else 1


if __name__ == "__main__":
    sys.exit(main())
