"""The transfer itself, in-process and without Blender: numpy arrays in, numpy arrays out.

``transfer_frames`` runs the packaged graph of a method (``graphs/dt.yaml``, ``ebdt.yaml``,
``pyun.yaml``: the very graph ``ebdt transfer`` runs) through ``ebdt.runner``, with the
meshes and frames given as in-memory values (``load_graph(values=...)``) instead of the
files the ``io.load_*`` nodes would read, and the sink ``write`` given an empty value so
that it formats no files. Only the markers travel through a (temporary) file, because
``correspondence.markers`` takes a marker file as its parameter, and the pins (as
``ebdt transfer --pin FILE`` passes them to ``contacts.auto``).

This module imports no ``bpy``: it can be tested, and used from scripts, anywhere.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ebdt.app.cli import MIN_EXAMPLES, transfer_overrides
from ebdt.app.cli import TRANSFER_METHODS as METHODS
from ebdt.nodes.contacts.pins import Pin, write_pins
from ebdt.nodes.correspondence.marker_files import write_markers
from ebdt.nodes.types import Mesh

BACKENDS = ("threading", "sequential", "loky")
"""Runner backends offered inside Blender: threads and in-process keep the work inside
Blender's process; ``loky`` starts worker processes of Blender's Python."""


class TransferSetupError(ValueError):
    """The inputs of a transfer do not fit together (method, examples, markers, counts)."""


def check_inputs(
    source_ref: Mesh,
    source: Mapping[int, np.ndarray],
    target: Mesh,
    method: str,
    examples: Mapping[int, np.ndarray] | None,
) -> None:
    """Check what ``ebdt transfer`` checks before it runs; ``TransferSetupError`` otherwise.

    Parameters
    ----------
    source_ref : the source reference mesh (V_s vertices)
    source : frame number -> (V_s, 3) float positions of the source animation
    target : the target reference mesh (V_t vertices)
    method : one of ``METHODS``
    examples : frame number -> (V_t, 3) target example; needed (at least ``MIN_EXAMPLES``)
        by ``ebdt`` and ``pyun``, ignored by ``dt``

    Raises
    ------
    TransferSetupError
        Unknown method, no source frames, a frame with another vertex count than the
        source reference, too few examples, an example at a frame the source lacks, or an
        example with another vertex count than the target.
    """
    if method not in METHODS:
        raise TransferSetupError(f"unknown method {method!r}: one of {', '.join(METHODS)}")
    if not source:
        raise TransferSetupError("no source frames to transfer")
    count = len(source_ref.vertices)
    for number, V in source.items():
        if np.shape(V) != (count, 3):
            raise TransferSetupError(
                f"source frame {number} has {np.shape(V)} vertices, but the source "
                f"reference {source_ref.name or ''} has ({count}, 3)"
            )
    if method == "dt":
        return
    examples = examples or {}
    if len(examples) < MIN_EXAMPLES:
        raise TransferSetupError(
            f"method {method} needs at least {MIN_EXAMPLES} target examples, got "
            f"{len(examples)} (frames {sorted(examples)})"
        )
    for number, V in examples.items():
        if number not in source:
            raise TransferSetupError(
                f"the example of frame {number} is for a frame that is not transferred "
                f"(source frames {min(source)}..{max(source)}, {len(source)} of them)"
            )
        if np.shape(V) != target.vertices.shape:
            raise TransferSetupError(
                f"the example of frame {number} has {np.shape(V)} vertices, but the target "
                f"{target.name or ''} has {target.vertices.shape}"
            )


def transfer_frames(
    source_ref: Mesh,
    source: Mapping[int, np.ndarray],
    target: Mesh,
    *,
    method: str = "dt",
    examples: Mapping[int, np.ndarray] | None = None,
    markers: np.ndarray | None = None,
    pins: Sequence[Pin] = (),
    backend: str = "threading",
    jobs: int | None = None,
    cache: str | Path | None = None,
    settings: Sequence[str] = (),
) -> dict[int, np.ndarray]:
    """Transfer a source animation onto a target with the graph of ``ebdt transfer``.

    Parameters
    ----------
    source_ref : the source reference mesh, (V_s, 3) vertices and (F_s, 3) faces
    source : frame number -> (V_s, 3) float positions of the source animation
    target : the target reference mesh, (V_t, 3) vertices and (F_t, 3) faces
    method : "dt" (Sumner & Popovic 2004), "ebdt" (Chu & Lin 2009) or "pyun"
    examples : frame number -> (V_t, 3) target pose matching that source frame
        (``ebdt``, ``pyun``: at least ``MIN_EXAMPLES``; not used by ``dt``)
    markers : (M, 2) int (source vertex, target vertex) pairs, M >= 3, for meshes of
        different connectivity (``correspondence.markers``); None: the meshes share their
        connectivity (``correspondence.identity``)
    pins : target vertices that stay still (over their frames), as ``--pin FILE``
    backend : runner backend, one of ``BACKENDS``
    jobs : worker count (default: the number of CPUs)
    cache : a cache folder (a rerun with unchanged inputs reuses the correspondence, the
        segmentation and the frames), or None to keep everything in memory
    settings : further ``--set`` overrides of the graph, e.g. ``["blend.node=blend.linear"]``

    Returns
    -------
    frame number -> (V_t, 3) float64 positions of the target, same units and space as
    ``target``, for every frame of ``source``.

    Raises
    ------
    TransferSetupError
        See ``check_inputs``; ``ebdt.runner.GraphError`` / ``RunError`` and the nodes'
        errors (``MarkerError``, ``MeshError``, ...) pass through with their messages.
    """
    from ebdt.runner import load_graph, run

    if backend not in BACKENDS:
        raise TransferSetupError(f"unknown backend {backend!r}: one of {', '.join(BACKENDS)}")
    check_inputs(source_ref, source, target, method, examples)
    values: dict[str, object] = {
        "load_source_ref": source_ref,
        "load_source": {int(n): np.asarray(V, dtype=np.float64) for n, V in source.items()},
        "load_target": target,
    }
    if method != "dt":
        values["load_examples"] = {
            int(n): np.asarray(V, dtype=np.float64) for n, V in (examples or {}).items()
        }
    with tempfile.TemporaryDirectory(prefix="ebdt-blender-") as folder:
        overrides = list(settings)
        if markers is not None:  # the overrides of `ebdt transfer --markers FILE`
            written = write_markers(Path(folder) / "markers.txt", markers, origin="ebdt.blender")
            overrides[:0] = transfer_overrides({"markers": str(written)})
        if pins:  # the overrides of `ebdt transfer --pin FILE`
            written = write_pins(Path(folder) / "pins.txt", pins, origin="ebdt.blender")
            overrides[:0] = transfer_overrides({"pin": str(written)})
        # The frames are those the sink `write` would write; the sink itself is given a
        # value, so that it does not format the whole animation for nothing.
        wire = load_graph(method, overrides, missing_ok=True).nodes["write"].inputs["frames"]
        graph = load_graph(method, overrides, out=folder, values={**values, "write": []})
        result = run(graph, cache=cache, backend=backend, jobs=jobs, write=False, progress=False)
        frames = result.value(wire.node, wire.port)
        return {int(n): np.array(frames[n], dtype=np.float64) for n in frames}


__all__ = [
    "BACKENDS",
    "METHODS",
    "MIN_EXAMPLES",
    "TransferSetupError",
    "check_inputs",
    "transfer_frames",
]
