"""One transfer from a Blender scene, without the UI: gather, run, apply.

``transfer_objects(scene, depsgraph, source, target, TransferOptions(...))`` is what the
``ebdt.transfer`` operator does with the scene's settings (``properties.options``); it is a
plain function so that scripts and tests can call it directly.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ebdt.nodes.contacts.pins import Pin
from ebdt.nodes.correspondence.face_order import same_connectivity
from ebdt.nodes.types import Mesh

from . import apply, gather, run

OUTPUT_ITEMS = (
    ("SHAPE_KEYS", "Shape Keys", "One shape key per frame, keyframed on its frame"),
    ("MESH_CACHE", "Mesh Cache", "A PC2 point cache read by a Mesh Cache modifier"),
)
"""Where the result goes, as (value, label, description): the panel's choices."""
EXAMPLE_SOURCE_ITEMS = (
    ("SHAPE_KEYS", "Shape Keys", "Target shape keys <prefix><N>: the pose at frame N"),
    ("FRAMES", "Frames", "The evaluated target at the example frames"),
)
"""Where examples come from, as (value, label, description)."""
CORRESPONDENCE_ITEMS = (
    ("AUTO", "Auto", "Markers if marker vertex groups exist, else same connectivity"),
    ("IDENTITY", "Same Connectivity", "Source and target share vertices and faces"),
    ("MARKERS", "Markers", "Vertex groups <prefix><name>, one vertex each, on both"),
)
"""How source and target correspond, as (value, label, description)."""
OUTPUTS = tuple(value for value, _, _ in OUTPUT_ITEMS)
EXAMPLE_SOURCES = tuple(value for value, _, _ in EXAMPLE_SOURCE_ITEMS)
CORRESPONDENCES = tuple(value for value, _, _ in CORRESPONDENCE_ITEMS)


@dataclass
class TransferOptions:
    """Everything a transfer takes besides the two objects (defaults as in the panel).

    Attributes
    ----------
    frame_start, frame_end, frame_step : the source frames to transfer (inclusive)
    method : "dt", "ebdt" or "pyun"
    reference : source reference, "BASE" (undeformed mesh data) or "FRAME"
    rest_frame : the frame of ``reference="FRAME"``
    object_motion : include the source object's own transform (``gather.source_animation``)
    correspondence : "AUTO", "IDENTITY" or "MARKERS" (``CORRESPONDENCES``)
    marker_prefix : vertex group prefix of markers (``ebdt_marker_<name>``)
    pin_group : target vertex group of pins (``ebdt_pin``; ``ebdt_pin_<a>-<b>``: frames)
    example_source : "SHAPE_KEYS" (``example_prefix + N``) or "FRAMES" (``example_frames``)
    example_prefix : shape key prefix of examples (``frame_<N>``)
    example_frames : frames whose evaluated target is an example (``example_source="FRAMES"``)
    output : "SHAPE_KEYS" or "MESH_CACHE"
    result_prefix : shape key prefix of the results (``ebdt_<N>``)
    cache_file : the PC2 file of ``output="MESH_CACHE"`` (``//`` = beside the .blend)
    backend, jobs : runner backend and worker count (``run.transfer_frames``)
    cache_folder : runner cache folder, or "" to keep everything in memory
    settings : further ``--set`` overrides of the graph
    """

    frame_start: int = 1
    frame_end: int = 250
    frame_step: int = 1
    method: str = "dt"
    reference: str = "BASE"
    rest_frame: int = 0
    object_motion: bool = False
    correspondence: str = "AUTO"
    marker_prefix: str = gather.MARKER_PREFIX
    pin_group: str = gather.PIN_GROUP
    example_source: str = "SHAPE_KEYS"
    example_prefix: str = gather.EXAMPLE_PREFIX
    example_frames: list[int] = field(default_factory=list)
    output: str = "SHAPE_KEYS"
    result_prefix: str = apply.RESULT_PREFIX
    cache_file: str = "//ebdt/{target}.pc2"
    backend: str = "threading"
    jobs: int | None = None
    cache_folder: str = ""
    settings: list[str] = field(default_factory=list)


@dataclass
class TransferInputs:
    """What ``gather_inputs`` took from the scene, as ``run.transfer_frames`` takes it.

    Attributes
    ----------
    source_ref : Mesh, the source reference (V_s vertices)
    source : frame number -> (V_s, 3) float64 source positions
    target : Mesh, the target (V_t vertices)
    examples : frame number -> (V_t, 3) float64 target examples (empty for ``dt``)
    markers : (M, 2) int64 (source vertex, target vertex), or None: identity
    marker_names : the M marker names
    pins : the target's pins (vertex groups ``pin_group``)
    """

    source_ref: Mesh
    source: dict[int, np.ndarray]
    target: Mesh
    examples: dict[int, np.ndarray]
    markers: np.ndarray | None
    marker_names: list[str]
    pins: list[Pin] = field(default_factory=list)


@dataclass
class TransferReport:
    """What a transfer did: the frames and where they went.

    Attributes
    ----------
    frames : frame number -> (V_t, 3) float64 result (local coordinates of the target)
    inputs : the gathered ``TransferInputs``
    shape_keys : names of the added shape keys (``output="SHAPE_KEYS"``)
    modifier : name of the added Mesh Cache modifier (``output="MESH_CACHE"``), or ""
    cache_file : the PC2 file written, or ""
    removed : shape keys and modifiers of a previous transfer that were removed
    """

    frames: dict[int, np.ndarray]
    inputs: TransferInputs
    shape_keys: list[str] = field(default_factory=list)
    modifier: str = ""
    cache_file: str = ""
    removed: int = 0

    def __str__(self) -> str:
        numbers = sorted(self.frames)
        where = (
            f"{len(self.shape_keys)} shape keys"
            if self.shape_keys
            else f"Mesh Cache {self.cache_file}"
        )
        markers = self.inputs.markers
        how = f"{len(markers)} markers" if markers is not None else "same connectivity"
        examples = f", {len(self.inputs.examples)} examples" if self.inputs.examples else ""
        pinned = f", {len(self.inputs.pins)} pins" if self.inputs.pins else ""
        return (
            f"ebdt: frames {numbers[0]}..{numbers[-1]} ({len(numbers)}) onto "
            f"{self.inputs.target.name!r} as {where} ({how}{examples}{pinned})"
        )


def gather_inputs(
    scene: Any, depsgraph: Any, source: Any, target: Any, options: TransferOptions
) -> TransferInputs:
    """Take the source animation, the target, markers and examples from the scene.

    Parameters
    ----------
    scene, depsgraph : the scene (its frame is set and restored) and its evaluated
        depsgraph
    source, target : the source and target mesh objects
    options : see ``TransferOptions``

    Returns
    -------
    TransferInputs; the target's previous results of ``options.result_prefix`` must have
    been removed (``apply.clear_results``) when examples come from evaluated frames.

    Raises
    ------
    gather.BlenderInputError
        See ``gather``'s functions; also MARKERS without marker groups, and IDENTITY or
        AUTO without markers on meshes of different connectivity.
    """
    if source is not None and source == target:
        raise gather.BlenderInputError(f"the source and the target are both {source.name!r}")
    frames = gather.frame_range(options.frame_start, options.frame_end, options.frame_step)
    source_ref, animation = gather.source_animation(
        scene,
        depsgraph,
        source,
        frames,
        reference=options.reference,
        rest_frame=options.rest_frame,
        object_motion=options.object_motion,
    )
    target_mesh = gather.object_mesh(target)
    markers: np.ndarray | None = None
    names: list[str] = []
    if options.correspondence not in CORRESPONDENCES:
        raise gather.BlenderInputError(f"unknown correspondence {options.correspondence!r}")
    if options.correspondence != "IDENTITY":
        pairs, names = gather.marker_pairs(source, target, options.marker_prefix)
        if len(pairs):
            markers = pairs
        elif options.correspondence == "MARKERS":
            raise gather.BlenderInputError(
                f"no marker vertex groups ({options.marker_prefix}<name>) on "
                f"{source.name!r} and {target.name!r}"
            )
    if markers is None and not same_connectivity(source_ref, target_mesh):  # any face order
        raise gather.BlenderInputError(
            f"{source.name!r} ({len(source_ref.vertices)} vertices, {len(source_ref.faces)} "
            f"triangles) and {target.name!r} ({len(target_mesh.vertices)} vertices, "
            f"{len(target_mesh.faces)} triangles) have different connectivity: mark at least "
            f"3 corresponding vertices with vertex groups {options.marker_prefix}<name> on both"
        )
    examples: dict[int, np.ndarray] = {}
    if options.method != "dt":
        if options.example_source == "SHAPE_KEYS":
            examples = gather.shape_key_examples(target, options.example_prefix)
        elif options.example_source == "FRAMES":
            examples = gather.frame_examples(scene, depsgraph, target, options.example_frames)
        else:
            raise gather.BlenderInputError(f"unknown example source {options.example_source!r}")
        missing = sorted(set(examples) - set(frames))
        if missing:
            raise gather.BlenderInputError(
                f"example(s) of frame(s) {missing} on {target.name!r} are not among the "
                f"transferred frames {frames[0]}..{frames[-1]} (step {options.frame_step})"
            )
    pins = gather.pins(target, options.pin_group)
    return TransferInputs(source_ref, animation, target_mesh, examples, markers, names, pins)


def transfer_objects(
    scene: Any, depsgraph: Any, source: Any, target: Any, options: TransferOptions
) -> TransferReport:
    """Transfer the source object's animation onto the target object, in-process.

    Gathers the inputs (``gather_inputs``), runs the graph of ``ebdt transfer --method`` on
    them (``run.transfer_frames``), removes the target's previous results
    (``apply.clear_results``; before gathering when the evaluated target gives the
    examples) and adds the result to the target as keyframed shape keys or a Mesh Cache
    modifier (``apply``). The target's mesh data is not changed; a failed transfer leaves
    the previous result in place.

    Parameters
    ----------
    scene, depsgraph : the scene and its evaluated depsgraph
    source, target : mesh objects
    options : see ``TransferOptions``

    Returns
    -------
    TransferReport
    """
    if target is None:
        raise gather.BlenderInputError("no target object chosen")
    if options.output not in OUTPUTS:
        raise gather.BlenderInputError(f"unknown output {options.output!r}")
    path = options.cache_file.replace("{target}", re.sub(r"[^\w.-]", "_", target.name))
    if options.output == "MESH_CACHE":
        apply.pc2_file(path)  # an unsaved .blend is refused before any work
    # A previous result is kept until this transfer has succeeded, unless the evaluated
    # target gives the examples: then it must not show that result.
    evaluated_examples = options.method != "dt" and options.example_source == "FRAMES"
    removed = apply.clear_results(target, options.result_prefix) if evaluated_examples else 0
    inputs = gather_inputs(scene, depsgraph, source, target, options)
    frames = run.transfer_frames(
        inputs.source_ref,
        inputs.source,
        inputs.target,
        method=options.method,
        examples=inputs.examples,
        markers=inputs.markers,
        pins=inputs.pins,
        backend=options.backend,
        jobs=options.jobs,
        cache=options.cache_folder or None,
        settings=options.settings,
    )
    if not evaluated_examples:
        removed = apply.clear_results(target, options.result_prefix)
    report = TransferReport(frames, inputs, removed=removed)
    if options.output == "SHAPE_KEYS":
        report.shape_keys = apply.apply_shape_keys(target, frames, options.result_prefix)
    else:
        report.modifier = apply.apply_mesh_cache(target, frames, path).name
        report.cache_file = path
    return report


__all__ = [
    "CORRESPONDENCES",
    "CORRESPONDENCE_ITEMS",
    "EXAMPLE_SOURCES",
    "EXAMPLE_SOURCE_ITEMS",
    "OUTPUTS",
    "OUTPUT_ITEMS",
    "TransferInputs",
    "TransferOptions",
    "TransferReport",
    "gather_inputs",
    "transfer_objects",
]
