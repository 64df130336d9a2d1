"""What a transfer takes from a Blender scene: meshes, the source animation, markers and
target examples, as ebdt's own types (``Mesh``, ``{frame: (V, 3) array}``).

Conventions (docs/blender.md):

- **Space.** Vertices are in each object's own (local) coordinates, the space of its
  mesh data and shape keys. The source object's own transform (and its parents') is not
  part of the motion unless ``object_motion`` is on.
- **Triangles.** A polygon with corners ``c0 .. cn`` gives the fan ``(c0 ck ck+1)``, in
  polygon order (``ebdt.nodes.types.Surface.triangles``), which depends on the
  connectivity alone, so that two meshes with the same polygons get the
  same triangles. Very concave n-gons should be triangulated in Blender first.
- **Source animation.** The evaluated mesh (``evaluated_get``: shape keys, armature and
  every other modifier) at each frame; the vertex count and polygons must not change.
- **Source reference.** ``BASE``: the undeformed mesh data (the reference shape key if
  there are shape keys), i.e. the bind pose of a rigged character; ``FRAME``: the
  evaluated mesh at a chosen rest frame.
- **Target.** Its undeformed mesh data (the reference shape key if any); the results are
  added as shape keys or a first modifier, so the target's own modifiers act on top.
- **Markers.** Vertex groups ``ebdt_marker_<name>`` on both objects, one vertex each,
  matched by ``<name>``.
- **Pins.** Vertex groups of the target named ``ebdt_pin`` (its vertices stay still over
  the whole shot) or ``ebdt_pin_<first>-<last>`` (over frames first..last, inclusive).
- **Examples.** Shape keys of the target named ``frame_<N>`` (``frame_12``, ``frame_012``):
  the target's pose at source frame ``N``; muted keys are left out. Or the evaluated target
  at chosen frames.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ebdt.nodes.contacts.pins import Pin
from ebdt.nodes.correspondence.marker_files import MIN_MARKERS
from ebdt.nodes.types import Mesh, Surface

MARKER_PREFIX = "ebdt_marker_"
"""Vertex groups named ``MARKER_PREFIX + name`` are markers, matched by ``name``."""
PIN_GROUP = "ebdt_pin"
"""Target vertex groups named ``PIN_GROUP`` (whole shot) or ``PIN_GROUP + "_<a>-<b>"``
(frames a..b) are pins: their vertices stay still."""
EXAMPLE_PREFIX = "frame_"
"""Target shape keys named ``EXAMPLE_PREFIX + N`` are the examples of source frame N."""
REFERENCES = ("BASE", "FRAME")
"""Source reference: the undeformed mesh data, or the evaluated mesh at a rest frame."""


class BlenderInputError(ValueError):
    """The scene does not give what a transfer needs; the message names object and frame."""


def _mesh_object(obj: Any, role: str) -> Any:
    """``obj`` itself if it is a mesh object; ``BlenderInputError`` naming ``role``."""
    if obj is None:
        raise BlenderInputError(f"no {role} object chosen")
    if obj.type != "MESH":
        raise BlenderInputError(f"the {role} {obj.name!r} is a {obj.type.lower()}, not a mesh")
    return obj


def polygon_corners(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    """The polygons of a ``bpy.types.Mesh``.

    Returns
    -------
    counts : (P,) int64 corners of each polygon
    corners : (C,) int64 vertex of each corner, polygon after polygon
    """
    counts = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", counts)
    corners = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corners)
    # Polygons are stored in loop order (loop_start ascending): corners follow polygons.
    return counts.astype(np.int64), corners.astype(np.int64)


def fan_triangles(counts: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(F, 3) int64 fan triangulation of polygons: ``(c0 ck ck+1)`` per polygon, in order,
    as ebdt's readers split them (``Surface.triangles``).

    Parameters
    ----------
    counts : (P,) int corners of each polygon (>= 3; ``MeshError`` otherwise)
    corners : (C,) int vertex of each corner, C = counts.sum()
    """
    return Surface(counts, corners).triangles()


def vertex_positions(mesh: Any) -> np.ndarray:
    """(V, 3) float64 vertex coordinates of a ``bpy.types.Mesh`` (stored as float32)."""
    co = np.empty(3 * len(mesh.vertices), dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def base_vertices(obj: Any) -> np.ndarray:
    """(V, 3) float64 undeformed vertices of a mesh object, in its local coordinates: the
    reference shape key when it has shape keys, otherwise the mesh data's vertices."""
    mesh = obj.data
    if mesh.shape_keys is not None and mesh.shape_keys.reference_key is not None:
        key = mesh.shape_keys.reference_key
        co = np.empty(3 * len(key.data), dtype=np.float32)
        key.data.foreach_get("co", co)
        return co.reshape(-1, 3).astype(np.float64)
    return vertex_positions(mesh)


def object_mesh(obj: Any) -> Mesh:
    """The undeformed mesh of a mesh object as an ebdt ``Mesh``.

    Returns
    -------
    Mesh with (V, 3) float64 local coordinates (``base_vertices``), (F, 3) int64 fan
    triangles of the polygons (``fan_triangles``) and the object's name.
    """
    _mesh_object(obj, "mesh")
    return Mesh(base_vertices(obj), fan_triangles(*polygon_corners(obj.data)), obj.name)


def frame_range(start: int, end: int, step: int = 1) -> list[int]:
    """The frames ``start, start + step, ..., <= end``; ``BlenderInputError`` when empty."""
    if step < 1:
        raise BlenderInputError(f"frame step must be at least 1, got {step}")
    if end < start:
        raise BlenderInputError(f"frame range {start}..{end} is empty")
    return list(range(start, end + 1, step))


def _matrix(matrix: Any) -> np.ndarray:
    """A ``mathutils.Matrix`` 4x4 as a (4, 4) float64 array."""
    return np.array([list(row) for row in matrix], dtype=np.float64)


def evaluated_vertices(
    scene: Any,
    depsgraph: Any,
    obj: Any,
    frames: Iterable[int],
    *,
    role: str = "source",
    world_inverse: np.ndarray | None = None,
) -> dict[int, np.ndarray]:
    """The evaluated mesh of ``obj`` at each frame (shape keys and modifiers applied).

    Sets the scene's frame to each frame in turn (and back to the frame it was on).

    Parameters
    ----------
    scene : the ``bpy.types.Scene`` whose frame is set
    depsgraph : the view layer's evaluated depsgraph (``context.evaluated_depsgraph_get()``)
    obj : a mesh object
    frames : frame numbers
    role : what ``obj`` is, for error messages ("source", "target")
    world_inverse : (4, 4) inverse world matrix of a reference moment: when given, the
        vertices are moved by the object's world transform at each frame and brought back
        by this matrix (``M_ref^-1 M_f v``), so that object-level motion is included

    Returns
    -------
    frame number -> (V, 3) float64 local coordinates.

    Raises
    ------
    BlenderInputError
        Naming the frame, when the evaluated mesh has another vertex count or other
        polygons than the object's mesh data (a modifier that adds, removes or reconnects
        vertices).
    """
    _mesh_object(obj, role)
    count = len(obj.data.vertices)
    polygons = polygon_corners(obj.data)
    current, subframe = scene.frame_current, scene.frame_subframe
    result: dict[int, np.ndarray] = {}
    try:
        for number in frames:
            scene.frame_set(number)
            evaluated = obj.evaluated_get(depsgraph)
            mesh = evaluated.to_mesh()
            try:
                V = vertex_positions(mesh)
                counts, corners = polygon_corners(mesh)
                world = _matrix(evaluated.matrix_world)
            finally:
                evaluated.to_mesh_clear()
            if len(V) != count:
                what = f"{len(V)} vertices instead of {count}"
            elif len(counts) != len(polygons[0]):
                what = f"{len(counts)} polygons instead of {len(polygons[0])}"
            elif not (np.array_equal(counts, polygons[0]) and np.array_equal(corners, polygons[1])):
                what = "other polygons than its mesh data"
            else:
                what = ""
            if what:
                raise BlenderInputError(
                    f"the {role} {obj.name!r} evaluated at frame {number} has {what}: the "
                    "vertex count and polygons must stay those of the mesh over the animation "
                    "(a modifier adds, removes or reconnects vertices: apply or disable it)"
                )
            if world_inverse is not None:
                A = world_inverse @ world
                V = V @ A[:3, :3].T + A[:3, 3]
            result[number] = V
    finally:
        scene.frame_set(current, subframe=subframe)
    return result


def source_animation(
    scene: Any,
    depsgraph: Any,
    obj: Any,
    frames: Sequence[int],
    *,
    reference: str = "BASE",
    rest_frame: int | None = None,
    object_motion: bool = False,
) -> tuple[Mesh, dict[int, np.ndarray]]:
    """The source reference and the source animation of a mesh object.

    Parameters
    ----------
    scene, depsgraph : see ``evaluated_vertices``
    obj : the source mesh object
    frames : the frames to transfer
    reference : "BASE": the undeformed mesh data (``object_mesh``), whose vertex count and
        polygons every frame must keep; "FRAME": the evaluated mesh at ``rest_frame``
    rest_frame : the rest frame of ``reference="FRAME"`` (default: the first frame); not
        used with "BASE"
    object_motion : include the object's own transform: each frame's vertices go through
        its world matrix and back through the world matrix of the rest frame (``BASE``:
        the first frame)

    Returns
    -------
    source_ref : Mesh, (V, 3) float64 local coordinates, (F, 3) fan triangles
    source : frame number -> (V, 3) float64 local coordinates
    """
    _mesh_object(obj, "source")
    if reference not in REFERENCES:
        raise BlenderInputError(f"unknown source reference {reference!r}: BASE or FRAME")
    if not frames:
        raise BlenderInputError("no frames to transfer")
    polygons = polygon_corners(obj.data)
    rest = rest_frame if reference == "FRAME" and rest_frame is not None else frames[0]
    inverse = None
    if object_motion:
        current, subframe = scene.frame_current, scene.frame_subframe
        try:
            scene.frame_set(rest)
            inverse = np.linalg.inv(_matrix(obj.evaluated_get(depsgraph).matrix_world))
        finally:
            scene.frame_set(current, subframe=subframe)
    if reference == "BASE":
        V_ref = base_vertices(obj)
    else:
        V_ref = evaluated_vertices(scene, depsgraph, obj, [rest], world_inverse=inverse)[rest]
    source_ref = Mesh(V_ref, fan_triangles(*polygons), obj.name)
    source = evaluated_vertices(scene, depsgraph, obj, frames, world_inverse=inverse)
    return source_ref, source


def vertex_group_members(obj: Any, names: Iterable[str]) -> dict[str, list[int]]:
    """The vertices assigned to each of the named vertex groups of a mesh object.

    Parameters
    ----------
    obj : a mesh object
    names : vertex group names (each must exist on ``obj``)

    Returns
    -------
    group name -> ascending vertex indices assigned to it (with any weight)
    """
    index = {obj.vertex_groups[name].index: name for name in names}
    members: dict[str, list[int]] = {name: [] for name in index.values()}
    if not index:
        return members
    for vertex in obj.data.vertices:
        for element in vertex.groups:
            name = index.get(element.group)
            if name is not None:
                members[name].append(vertex.index)
    return members


def marker_pairs(
    source: Any, target: Any, prefix: str = MARKER_PREFIX
) -> tuple[np.ndarray, list[str]]:
    """Marker pairs from vertex groups ``prefix + name`` on the source and the target.

    Every such group holds exactly one vertex; a group on one object is matched with the
    group of the same name on the other.

    Parameters
    ----------
    source, target : the mesh objects
    prefix : the vertex group name prefix of markers

    Returns
    -------
    pairs : (M, 2) int64 (source vertex, target vertex), markers sorted by name (M may be
        0: no marker groups on either object)
    names : the M marker names (without the prefix)

    Raises
    ------
    BlenderInputError
        A group with no vertex or several, a name on one object only, two markers on
        one vertex, or fewer than ``MIN_MARKERS`` markers (but some).
    """
    groups = {}
    for role, obj in (("source", source), ("target", target)):
        _mesh_object(obj, role)
        groups[role] = {g.name[len(prefix) :]: g.name for g in obj.vertex_groups}
        groups[role] = {k: v for k, v in groups[role].items() if v.startswith(prefix) and k}
    only_source = sorted(groups["source"].keys() - groups["target"].keys())
    only_target = sorted(groups["target"].keys() - groups["source"].keys())
    for names, here, there in (
        (only_source, source, target),
        (only_target, target, source),
    ):
        if names:
            listed = ", ".join(prefix + n for n in names)
            raise BlenderInputError(
                f"marker vertex group(s) {listed} of {here.name!r} have no group of the same "
                f"name on {there.name!r}"
            )
    names = sorted(groups["source"])
    pairs = np.empty((len(names), 2), dtype=np.int64)
    for column, (role, obj) in enumerate((("source", source), ("target", target))):
        members = vertex_group_members(obj, [groups[role][n] for n in names])
        for row, name in enumerate(names):
            vertices = members[groups[role][name]]
            if len(vertices) != 1:
                shown = ", ".join(map(str, vertices[:5])) + (", ..." if len(vertices) > 5 else "")
                raise BlenderInputError(
                    f"marker vertex group {prefix + name!r} of {obj.name!r} has "
                    f"{len(vertices)} vertices{f' ({shown})' if vertices else ''}: "
                    "a marker is exactly one vertex"
                )
            pairs[row, column] = vertices[0]
        used: dict[int, str] = {}
        for row, name in enumerate(names):
            vertex = int(pairs[row, column])
            if vertex in used:
                raise BlenderInputError(
                    f"marker vertex groups {prefix + used[vertex]!r} and {prefix + name!r} of "
                    f"{obj.name!r} are the same vertex {vertex}: a vertex is one marker"
                )
            used[vertex] = name
    if 0 < len(names) < MIN_MARKERS:
        raise BlenderInputError(
            f"{len(names)} marker(s) ({', '.join(prefix + n for n in names)}): at least "
            f"{MIN_MARKERS} are needed to place the source on the target"
        )
    return pairs, names


def pin_groups(obj: Any, name: str = PIN_GROUP) -> dict[str, tuple[int, int] | None]:
    """The pin vertex groups of a mesh object: group name -> (first, last) frames, or None
    for ``name`` itself (the whole shot); ``BlenderInputError`` for a malformed range."""
    _mesh_object(obj, "target")
    pattern = re.compile(re.escape(name) + r"_(-?\d+)-(-?\d+)")
    groups: dict[str, tuple[int, int] | None] = {}
    for group in obj.vertex_groups:
        if group.name == name:
            groups[group.name] = None
        elif group.name.startswith(name + "_"):
            match = pattern.fullmatch(group.name)
            if match is None or int(match.group(2)) < int(match.group(1)):
                raise BlenderInputError(
                    f"pin vertex group {group.name!r} of {obj.name!r}: name it {name!r} "
                    f"(the whole shot) or {name}_<first>-<last> (frames, e.g. {name}_12-30)"
                )
            groups[group.name] = (int(match.group(1)), int(match.group(2)))
    return groups


def pins(obj: Any, name: str = PIN_GROUP) -> list[Pin]:
    """The pins of the target: every vertex of its pin groups (``pin_groups``), over the
    group's frames; [] when it has none."""
    groups = pin_groups(obj, name)
    members = vertex_group_members(obj, groups)
    found = []
    for group, frames in groups.items():
        first, last = frames if frames is not None else (None, None)
        found += [Pin(v, first, last, f"vertex group {group!r}") for v in members[group]]
    return found


def shape_key_examples(obj: Any, prefix: str = EXAMPLE_PREFIX) -> dict[int, np.ndarray]:
    """Target examples from shape keys named ``prefix + N`` (``frame_12``, ``frame_012``).

    Parameters
    ----------
    obj : the target mesh object
    prefix : the shape key name prefix; the rest of the name is the frame number

    Returns
    -------
    frame number -> (V, 3) float64 absolute positions of the key (local coordinates);
    muted keys and the reference key are left out.

    Raises
    ------
    BlenderInputError
        Two keys for the same frame (``frame_12`` and ``frame_012``).
    """
    _mesh_object(obj, "target")
    keys = obj.data.shape_keys
    if keys is None:
        return {}
    pattern = re.compile(re.escape(prefix) + r"(-?\d+)")
    examples: dict[int, np.ndarray] = {}
    names: dict[int, str] = {}
    for block in keys.key_blocks:
        match = pattern.fullmatch(block.name)
        if match is None or block.mute or block == keys.reference_key:
            continue
        number = int(match.group(1))
        if number in examples:
            raise BlenderInputError(
                f"shape keys {names[number]!r} and {block.name!r} of {obj.name!r} are both "
                f"the example of frame {number}"
            )
        co = np.empty(3 * len(block.data), dtype=np.float32)
        block.data.foreach_get("co", co)
        examples[number], names[number] = co.reshape(-1, 3).astype(np.float64), block.name
    return dict(sorted(examples.items()))


def parse_frames(text: str) -> list[int]:
    """Frame numbers from text such as ``"12, 30 45"``; ``BlenderInputError`` otherwise."""
    fields = [f for f in re.split(r"[\s,;]+", text.strip()) if f]
    if not all(re.fullmatch(r"-?\d+", f) for f in fields):
        raise BlenderInputError(f"example frames must be integers, got {text!r}")
    return sorted({int(f) for f in fields})


def frame_examples(
    scene: Any, depsgraph: Any, obj: Any, frames: Sequence[int]
) -> dict[int, np.ndarray]:
    """Target examples from the evaluated target at chosen frames (its own animation).

    Parameters
    ----------
    scene, depsgraph : see ``evaluated_vertices``
    obj : the target mesh object
    frames : the frames whose evaluated target is the example of the same source frame

    Returns
    -------
    frame number -> (V, 3) float64 local coordinates; the vertex count and polygons must
    be the mesh data's (``BlenderInputError`` naming the frame otherwise).
    """
    return evaluated_vertices(scene, depsgraph, obj, frames, role="target")


__all__ = [
    "EXAMPLE_PREFIX",
    "MARKER_PREFIX",
    "PIN_GROUP",
    "REFERENCES",
    "BlenderInputError",
    "base_vertices",
    "evaluated_vertices",
    "fan_triangles",
    "frame_examples",
    "frame_range",
    "marker_pairs",
    "object_mesh",
    "parse_frames",
    "pin_groups",
    "pins",
    "polygon_corners",
    "shape_key_examples",
    "source_animation",
    "vertex_group_members",
    "vertex_positions",
]
