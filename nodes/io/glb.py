"""Animated GLB: one mesh, one morph target per frame, a STEP or LINEAR ``weights`` animation.

It plays in Blender and glTF viewers; ``read_glb_frames`` reads back what ``write_glb``
wrote (the frame numbers are kept in ``mesh.extras``), on the mesh's own vertices even where
UV seams split them (the split map is kept in the primitive's ``extras``, see ``write_glb``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ebdt.nodes.io.files import (
    PathLike,
    atomic_write,
    check_mesh_arrays,
    frame_access,
    frame_vertices,
    integer_frame_numbers,
    require_coordinates,
    stack_frames,
)
from ebdt.nodes.io.gltf_check import check_gltf
from ebdt.nodes.io.obj import corner_normals
from ebdt.nodes.io.usd_skel import refuse_skinned_gltf
from ebdt.nodes.types import Mesh, MeshError, Surface
from ebdt.runner.types import Frames

if TYPE_CHECKING:  # trimesh and pygltflib are imported on use: a fast CLI start
    import pygltflib


# The primitive's extras keys of the split map (see ``write_glb``).
_SOURCE_VERTEX, _VERTEX_COUNT = "ebdt_source_vertex", "ebdt_vertex_count"
# The mesh's extras key of the triangles' own order, where materials regrouped them.
_TRIANGLE_ORDER = "ebdt_triangle_order"


def write_glb(
    path: PathLike,
    frames: Mapping[int, np.ndarray] | Sequence[np.ndarray] | np.ndarray,
    faces: np.ndarray,
    *,
    fps: float = 24.0,
    base: np.ndarray | None = None,
    interpolation: str = "STEP",
    name: str = "ebdt",
    surface: Surface | None = None,
    colours: Mapping[str, Sequence[float]] | None = None,
) -> Path:
    """Write an animated GLB: one mesh, one morph target per frame, a ``weights`` animation.

    Parameters
    ----------
    path : destination ``.glb`` file
    frames : frame number -> (V, 3) positions (or sequence / (N, V, 3) array), N >= 1
    faces : (F, 3) int connectivity
    fps : frames per second; frame number n shows its morph target from time n / fps
        exactly (Blender's importer puts it on its frame n), and a last key one frame step
        after the last frame holds it; frame numbers must be >= 0 (glTF times are)
    base : (V, 3) base (rest) positions of the mesh; default the first frame
    interpolation : "STEP" (frames shown as they are) or "LINEAR" (blended in between)
    name : mesh and node name
    surface : the mesh file's own polygons (``Mesh.surface``, whose fan triangulation
        ``faces`` must be): with UVs, a ``TEXCOORD_0`` attribute (V axis flipped: glTF's
        origin is the top left, t = 1 - v); with materials, one primitive per material
        (all on the same vertices and morph targets); with indexed normals, their layout
        (smooth, flat or split, ``corner_normals``), else smooth normals. glTF attributes
        are per vertex, so the vertices are split where a vertex has several (UV, normal
        index) pairs: one glTF vertex per distinct (vertex, UV, normal index) of the
        corners, and one for each vertex no polygon uses; positions, normals and morph
        targets are gathered through that map
    colours : material name -> RGB(A) base colour in 0..1 (an ``.mtl``'s ``Kd``,
        ``material_colours``); clay grey for a material it lacks or for polygons without
        one

    Returns
    -------
    The written path.

    Notes
    -----
    glTF 2.0: positions and displacements float32 with accessor min/max, indices uint32,
    every buffer view 4-byte aligned. Each morph target has a NORMAL delta: base NORMAL +
    delta = that frame's unit normals (a viewer that blends normals shades each frame as
    itself; Blender turns the base's custom normals with the surface instead). Where
    materials regroup the triangles, ``mesh.extras["ebdt_triangle_order"]`` names an
    accessor (SCALAR uint32) of each written triangle's index in the mesh's own order.
    The frame numbers and morph target names (``frame_NNN``) are kept in ``mesh.extras``
    (``targetNames`` names Blender's shape keys).

    Where the vertices were split, the primitive's ``extras`` keep the way back to the
    mesh's own vertices: ``{"ebdt_source_vertex": A, "ebdt_vertex_count": V}``, where
    accessor ``A`` (SCALAR, uint32, one element per glTF vertex, in a buffer view without
    target) holds the mesh vertex each glTF vertex copies, and ``V`` is the mesh's vertex
    count; every mesh vertex has at least one copy (those no polygon uses are glTF
    vertices no index refers to). ``read_glb_animation``, ``read_glb_faces`` and
    ``read_glb_frames`` gather the first copy of each vertex back. A viewer ignores the
    extras: the Khronos validator reports the accessor only as possibly unused (an info).
    Without UVs nothing is split and the primitive has no extras.
    """
    import pygltflib

    if interpolation not in ("STEP", "LINEAR"):
        raise ValueError(f"interpolation must be STEP or LINEAR, got {interpolation!r}")
    if not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"fps must be positive, got {fps}")
    numbers, get = frame_access(frames)
    if numbers[0] < 0:
        raise ValueError(
            f"cannot write {path}: frame {numbers[0]} would be at time {numbers[0]}/{fps} s, "
            "and glTF times start at 0; renumber the frames from 0 or write usd or pc2"
        )
    stack = stack_frames(numbers, get)
    N, V_count = stack.shape[:2]
    base = stack[0] if base is None else frame_vertices(base, "base", V_count)
    _, F = check_mesh_arrays(base, faces, str(path))
    if surface is not None:
        Mesh(base, F, str(path), surface)  # faces must be the surface's triangulation
    shading = shading_surface(surface, F, V_count)
    vertex, uv, normal_index, F = _split(shading, V_count)
    normals = [_unit_normals(corner_normals(V, shading)[normal_index]) for V in (base, *stack)]
    base, stack = base[vertex], stack[:, vertex]

    buffer = _Buffer()
    vec3, scalar, float_ = pygltflib.VEC3, pygltflib.SCALAR, pygltflib.FLOAT
    array = pygltflib.ARRAY_BUFFER
    position = buffer.add(base.astype(np.float32), vec3, float_, array, True)
    attributes = pygltflib.Attributes(
        POSITION=position,
        NORMAL=buffer.add(normals[0].astype(np.float32), vec3, float_, array, False),
    )
    if shading.has_uvs:
        flipped = np.column_stack([uv[:, 0], 1 - uv[:, 1]]).astype(np.float32)
        attributes.TEXCOORD_0 = buffer.add(flipped, pygltflib.VEC2, float_, array, False)
    polygon = shading.triangle_polygons()
    material_of = shading.polygon_materials[polygon] if shading.materials else np.full(len(F), -1)
    groups = [(m, np.flatnonzero(material_of == m)) for m in np.unique(material_of)]
    indices = [
        (
            int(m),
            buffer.add(
                F[rows].reshape(-1).astype(np.uint32),
                scalar,
                pygltflib.UNSIGNED_INT,
                pygltflib.ELEMENT_ARRAY_BUFFER,
                False,
            ),
        )
        for m, rows in groups
    ]
    targets = [
        pygltflib.Attributes(
            POSITION=buffer.add((stack[k] - base).astype(np.float32), vec3, float_, array, True),
            NORMAL=buffer.add(
                (normals[k + 1] - normals[0]).astype(np.float32), vec3, float_, array, False
            ),
        )
        for k in range(N)
    ]
    keys = _keys(buffer, numbers, fps)
    materials = _materials(shading, colours or {})
    gltf = _document(
        buffer, attributes, indices, materials, targets, keys, numbers, name, interpolation
    )
    if not np.array_equal(vertex, np.arange(V_count)):  # the way back (see Notes)
        source = buffer.add(vertex.astype(np.uint32), scalar, pygltflib.UNSIGNED_INT, None, False)
        for primitive in gltf.meshes[0].primitives:
            primitive.extras = {_SOURCE_VERTEX: source, _VERTEX_COUNT: int(V_count)}
    order = np.concatenate([rows for _, rows in groups])
    if not np.array_equal(order, np.arange(len(F))):  # the mesh's own triangle order
        written = buffer.add(order.astype(np.uint32), scalar, pygltflib.UNSIGNED_INT, None, False)
        gltf.meshes[0].extras[_TRIANGLE_ORDER] = written
    blob = buffer.blob()
    gltf.buffers = [pygltflib.Buffer(byteLength=len(blob))]
    gltf.set_binary_blob(blob)
    with atomic_write(path) as handle:
        for part in gltf.save_to_bytes():
            handle.write(part)
    return Path(path)


def shading_surface(surface: Surface | None, faces: np.ndarray, vertex_count: int) -> Surface:
    """The polygons a GLB is written on, with a normal index per corner.

    Parameters
    ----------
    surface : the mesh file's own polygons (None: the triangles ``faces``)
    faces : (F, 3) int the fan triangulation of ``surface`` (or the triangles)
    vertex_count : V

    Returns
    -------
    ``surface`` itself where the file indexed its normals (its own layout: smooth, flat or
    split, as ``corner_normals`` recomputes it); otherwise smooth shading: normal index =
    vertex, one normal per vertex (``normal_count`` = V).
    """
    if surface is None:
        F = np.asarray(faces, np.int64)
        surface = Surface(np.full(len(F), 3, np.int64), F.reshape(-1))
    if surface.normal_count and (surface.normal_corners >= 0).all():
        return surface
    return replace(surface, normal_corners=surface.corners.copy(), normal_count=vertex_count)


def _unit_normals(normals: np.ndarray) -> np.ndarray:
    """(W, 3) unit normals; the zero ones (no face, or no area) +z, as glTF requires."""
    zero = ~np.any(normals, axis=1)
    normals = normals.copy()
    normals[zero] = (0.0, 0.0, 1.0)
    return normals


def _keys(buffer: _Buffer, numbers: list[int], fps: float) -> tuple[int, int]:
    """The animation's accessors (times, weights): frame number n at time n / fps shows its
    morph target alone, and a last key one step after the last frame holds it."""
    N = len(numbers)
    step = numbers[-1] - numbers[-2] if N > 1 else 1
    times = np.array([*numbers, numbers[-1] + step], dtype=np.float64) / fps
    weights = np.vstack([np.eye(N, dtype=np.float32), np.eye(N, dtype=np.float32)[-1:]])
    import pygltflib

    scalar, float_ = pygltflib.SCALAR, pygltflib.FLOAT
    return (
        buffer.add(times.astype(np.float32), scalar, float_, None, True),
        buffer.add(weights.reshape(-1), scalar, float_, None, False),
    )


def split_vertices(
    surface: Surface, vertex_count: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vertices of ``surface`` split at UV seams, for formats with one UV per vertex.

    Parameters
    ----------
    surface : the mesh's polygons, with UVs
    vertex_count : V, the mesh's vertex count (> every corner's vertex); the vertices no
        corner uses are kept too

    Returns
    -------
    vertex : (W,) int64, the mesh vertex of each split vertex, non-decreasing: one per
        distinct (vertex, UV value) pair of the corners, and one (UV 0 0) for each vertex
        no corner uses, in order of (vertex, UV bits); every vertex 0 .. V-1 occurs
    uv : (W, 2) float64 its UV (0 0 for corners without one)
    triangles : (F, 3) int64 the fan triangles on the split vertices

    Raises
    ------
    MeshError : a corner names a vertex outside 0 .. V-1
    """
    vertex, uv, _, triangles = _split(surface, vertex_count)
    return vertex, uv, triangles


def _split(
    surface: Surface, vertex_count: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``split_vertices``, the split also keyed by the corners' normal index (where the
    surface has them): (vertex, uv, normal index (W,) int64, -1 for none, triangles)."""
    C = len(surface.corners)
    if C and not 0 <= surface.corners.min() <= surface.corners.max() < vertex_count:
        raise MeshError(f"corners name vertices outside 0 .. {vertex_count - 1}")
    has = surface.uv_corners >= 0 if surface.uv_corners.size else np.zeros(C, bool)
    unused = np.setdiff1d(np.arange(vertex_count), surface.corners)  # one key each
    vertices = np.concatenate([surface.corners, unused])
    values = np.zeros((C + len(unused), 2))
    if has.any():
        values[:C][has] = surface.uvs[surface.uv_corners[has]]
    normal = np.full(C + len(unused), -1, np.int64)
    if surface.normal_corners.size:
        normal[:C] = surface.normal_corners
    # one key per distinct (vertex, u, v, normal): the values' bits, exact
    keys = np.column_stack([vertices, values.view(np.int64), normal])
    unique, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()[:C]
    return unique[:, 0], values[first], unique[:, 3], inverse[surface.triangle_corners()]


class _Buffer:
    """The binary chunk of a GLB being built: its buffer views and accessors.

    Every view is 4-byte aligned; float accessors carry min / max (glTF 2.0 requires them
    for positions).
    """

    def __init__(self) -> None:
        self.chunks: list[bytes] = []
        self.views: list[pygltflib.BufferView] = []
        self.accessors: list[pygltflib.Accessor] = []

    def add(
        self, data: np.ndarray, kind: str, component: int, target: int | None, bounds: bool
    ) -> int:
        """Append ``data`` (rows: elements) as a view and an accessor; the accessor index."""
        import pygltflib

        offset = sum(len(c) for c in self.chunks)
        raw = np.ascontiguousarray(data).tobytes()
        self.chunks.append(raw + b"\0" * (-len(raw) % 4))  # keep every view 4-byte aligned
        self.views.append(
            pygltflib.BufferView(buffer=0, byteOffset=offset, byteLength=len(raw), target=target)
        )
        flat = data.reshape(len(data), -1)
        self.accessors.append(
            pygltflib.Accessor(
                bufferView=len(self.views) - 1,
                componentType=component,
                count=len(data),
                type=kind,
                min=flat.min(axis=0).tolist() if bounds else None,
                max=flat.max(axis=0).tolist() if bounds else None,
            )
        )
        return len(self.accessors) - 1

    def blob(self) -> bytes:
        """The binary chunk: every view, in order."""
        return b"".join(self.chunks)


def _materials(surface: Surface, colours: Mapping[str, Sequence[float]]) -> list[Any]:
    """The glTF materials of ``surface``'s material names, in order, and a last ``clay``
    one for the polygons without a material (or every polygon, without names); base
    colours from ``colours`` (name -> RGB or RGBA in 0..1, e.g. an .mtl's ``Kd``), clay
    grey for a name it lacks."""
    import pygltflib

    clay = (0.72, 0.72, 0.75, 1.0)

    def material(name: str, colour: Sequence[float]) -> Any:
        rgba = [float(c) for c in (*colour[:3], colour[3] if len(colour) > 3 else 1.0)]
        return pygltflib.Material(
            name=name,
            doubleSided=True,
            pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
                baseColorFactor=rgba, metallicFactor=0.0, roughnessFactor=0.8
            ),
        )

    return [material(n, colours.get(n, clay)) for n in surface.materials] + [material("clay", clay)]


def _document(
    buffer: _Buffer,
    attributes: pygltflib.Attributes,
    indices: list[tuple[int, int]],
    materials: list[Any],
    targets: list[pygltflib.Attributes],
    keys: tuple[int, int],
    numbers: list[int],
    name: str,
    interpolation: str,
) -> pygltflib.GLTF2:
    """The glTF document of ``write_glb``: one node, one mesh of one primitive per
    material (``indices``: (material, indices accessor), material -1 = the last, clay),
    all sharing ``attributes`` and the morph ``targets``, and the ``weights`` animation
    (accessors ``keys`` = times, weights). Materials no primitive uses are left out."""
    import pygltflib

    width = max(3, len(str(max(abs(n) for n in numbers))))
    target_names = [f"frame_{n:0{width}d}" for n in numbers]
    used = sorted({m % len(materials) for m, _ in indices})
    primitives = [
        pygltflib.Primitive(
            attributes=attributes,
            indices=accessor,
            material=used.index(m % len(materials)),
            mode=pygltflib.TRIANGLES,
            targets=targets,
        )
        for m, accessor in indices
    ]
    animation = pygltflib.Animation(
        name="frames",
        samplers=[
            pygltflib.AnimationSampler(input=keys[0], output=keys[1], interpolation=interpolation)
        ],
        channels=[
            pygltflib.AnimationChannel(
                sampler=0, target=pygltflib.AnimationChannelTarget(node=0, path="weights")
            )
        ],
    )
    return pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0", generator="ebdt"),
        scene=0,
        scenes=[pygltflib.Scene(nodes=[0])],
        nodes=[pygltflib.Node(mesh=0, name=name)],
        meshes=[
            pygltflib.Mesh(
                name=name,
                primitives=primitives,
                weights=[0.0] * len(targets),
                extras={"targetNames": target_names, "frames": [int(n) for n in numbers]},
            )
        ],
        materials=[materials[m] for m in used],
        animations=[animation],
        accessors=buffer.accessors,
        bufferViews=buffer.views,
    )


def read_glb_animation(path: PathLike) -> tuple[np.ndarray, list[np.ndarray]]:
    """Read the mesh of a GLB written by ``write_glb``: base and morph target positions.

    Parameters
    ----------
    path : the ``.glb`` file

    Returns
    -------
    base : (V, 3) float64 positions of the first mesh primitive
    targets : list of (V, 3) float64, base + each morph target's POSITION displacement
        (float32 arithmetic, as a viewer computes it)

    Where ``write_glb`` split the vertices at UV seams (the primitive's ``extras`` name the
    split map), V is the mesh's own vertex count and row i the first glTF vertex copying
    vertex i; otherwise V is the POSITION accessor's count (a GLB of another tool).

    Raises
    ------
    MeshError : the split map does not fit the primitive (see ``write_glb``)
    """
    return _read_animation(*_load(path), path)


def read_glb_faces(path: PathLike) -> np.ndarray:
    """The (F, 3) int64 triangle indices of a GLB file's first mesh: its primitives on the
    first one's vertices (``write_glb`` writes one per material), in order, into the
    vertices ``read_glb_animation`` returns (the mesh's own where ``write_glb`` split them)."""
    gltf, blob = _load(path)
    position = gltf.meshes[0].primitives[0].attributes.POSITION
    parts = []
    for primitive in gltf.meshes[0].primitives:  # one per material, on the same vertices
        if primitive.attributes.POSITION != position:
            continue
        index = primitive.indices
        if not isinstance(index, int) or not 0 <= index < len(gltf.accessors):
            raise MeshError(f"{path}: a primitive names indices accessor {index!r}, which is none")
        if gltf.accessors[index].count % 3:
            raise MeshError(f"{path}: a primitive's indices are no triangles")
        parts.append(_read_accessor(gltf, blob, primitive.indices).reshape(-1, 3))
    faces = np.concatenate(parts).astype(np.int64)
    extras = gltf.meshes[0].extras if isinstance(gltf.meshes[0].extras, Mapping) else {}
    if _TRIANGLE_ORDER in extras:  # back to the mesh's own order (see ``write_glb``)
        faces = _reorder(gltf, blob, extras[_TRIANGLE_ORDER], faces, path)
    split = _vertex_map(gltf, blob, path)
    return faces if split is None else split[0][faces]


def read_ebdt_glb_mesh(path: PathLike) -> Mesh | None:
    """The base mesh of a ``.glb`` that ``write_glb`` wrote (asset generator ``ebdt``), on
    the mesh's own vertices and triangles in its own order; None for another tool's GLB."""
    import pygltflib

    check_gltf(path)
    if pygltflib.GLTF2.load_binary(str(path)).asset.generator != "ebdt":
        return None  # before ``_load``'s checks, which another tool's GLB need not pass
    gltf, blob = _load(path)
    return Mesh(_read_animation(gltf, blob, path)[0], read_glb_faces(path), str(path))


def read_glb_frames(path: Path, lazy: bool = True) -> Frames[np.ndarray]:
    """A GLB morph animation as frames, numbered by ``mesh.extras["frames"]`` if present:
    frame number -> (V, 3) float64 positions, as ``read_glb_animation``'s targets."""
    gltf, blob = _load(path)
    refuse_skinned_gltf(gltf, path)  # its motion is in the joints: not read
    targets = _read_animation(gltf, blob, path)[1]
    extras = gltf.meshes[0].extras if isinstance(gltf.meshes[0].extras, Mapping) else {}
    where = f"{path}: mesh extras.frames"
    numbers = integer_frame_numbers(extras.get("frames", range(len(targets))), len(targets), where)
    return Frames(dict(zip(numbers, targets, strict=True)))


def _load(path: PathLike) -> tuple[pygltflib.GLTF2, bytes]:
    """The document of a ``.glb`` file and its binary chunk, its sizes checked
    (``check_gltf``) and its first mesh primitive's accessors named in range."""
    import pygltflib

    check_gltf(path)
    gltf = pygltflib.GLTF2.load_binary(str(path))
    blob = gltf.binary_blob() or b""
    if not gltf.meshes or not gltf.meshes[0].primitives:
        raise MeshError(f"{path} holds no mesh primitive")
    primitive = gltf.meshes[0].primitives[0]
    points = [primitive.attributes.POSITION, *(_position(t) for t in primitive.targets or [])]
    named = points if primitive.indices is None else [*points, primitive.indices]
    for index in named:
        if not isinstance(index, int) or not 0 <= index < len(gltf.accessors):
            raise MeshError(f"{path}: its first primitive names accessor {index!r}, which is none")
        if gltf.accessors[index].bufferView is None:
            raise MeshError(f"{path}: accessor {index} has no bufferView (sparse: not read)")
    count = gltf.accessors[points[0]].count
    for index in points:
        accessor = gltf.accessors[index]
        kind = (accessor.type, accessor.componentType, accessor.count)
        if kind != (pygltflib.VEC3, pygltflib.FLOAT, count):
            raise MeshError(
                f"{path}: accessor {index} holds {accessor.count} {accessor.type} of component "
                f"type {accessor.componentType}, {count} float VEC3 positions expected"
            )
    return gltf, blob


def _read_animation(
    gltf: pygltflib.GLTF2, blob: bytes, path: PathLike
) -> tuple[np.ndarray, list[np.ndarray]]:
    """``read_glb_animation`` of a loaded document."""
    primitive = gltf.meshes[0].primitives[0]
    base = _read_accessor(gltf, blob, primitive.attributes.POSITION).astype(np.float32)
    moves = [_read_accessor(gltf, blob, _position(t)) for t in primitive.targets]
    split = _vertex_map(gltf, blob, path)
    if split is not None:  # the first copy of each mesh vertex
        first = split[1]
        base, moves = base[first], [move[first] for move in moves]
    base, frames = base.astype(np.float64), [(base + move).astype(np.float64) for move in moves]
    require_coordinates(base, f"{path} (base)")
    for k, frame in enumerate(frames):
        require_coordinates(frame, f"{path} (morph target {k})")
    return base, frames


def _reorder(
    gltf: pygltflib.GLTF2, blob: bytes, index: Any, faces: np.ndarray, path: PathLike
) -> np.ndarray:
    """``faces`` (F, 3) in primitive order put back in the mesh's own order: accessor
    ``index`` holds the own index of each written triangle (a permutation of 0 .. F-1)."""
    where = f"{path}: mesh extras.{_TRIANGLE_ORDER}"
    if not isinstance(index, int) or not 0 <= index < len(gltf.accessors):
        raise MeshError(f"{where} = {index!r} names no accessor")
    if gltf.accessors[index].count != len(faces):
        raise MeshError(f"{where}: {gltf.accessors[index].count} entries, {len(faces)} expected")
    order = _read_accessor(gltf, blob, index).astype(np.int64)
    if not np.array_equal(np.sort(order), np.arange(len(faces))):
        raise MeshError(f"{where} is no order of the {len(faces)} triangles")
    own = np.empty_like(faces)
    own[order] = faces
    return own


def _vertex_map(
    gltf: pygltflib.GLTF2, blob: bytes, path: PathLike
) -> tuple[np.ndarray, np.ndarray] | None:
    """The split map ``write_glb`` keeps in the first primitive's extras, None without one.

    Returns
    -------
    source : (W,) int64 mesh vertex of each glTF vertex (W = the POSITION count)
    first : (V,) int64 the first glTF vertex copying each mesh vertex
    """
    import pygltflib

    primitive = gltf.meshes[0].primitives[0]
    extras = primitive.extras if isinstance(primitive.extras, Mapping) else {}
    if _SOURCE_VERTEX not in extras:
        return None
    where = f"{path}: extras.{_SOURCE_VERTEX}"
    index, count = extras[_SOURCE_VERTEX], extras.get(_VERTEX_COUNT)
    if not isinstance(index, int) or not 0 <= index < len(gltf.accessors):
        raise MeshError(f"{where} = {index!r} names no accessor")
    if not isinstance(count, int) or count < 0:
        raise MeshError(f"{where}: extras.{_VERTEX_COUNT} = {count!r} is no vertex count")
    accessor = gltf.accessors[index]
    W = gltf.accessors[primitive.attributes.POSITION].count
    unsigned = (pygltflib.UNSIGNED_BYTE, pygltflib.UNSIGNED_SHORT, pygltflib.UNSIGNED_INT)
    if (
        accessor.type != pygltflib.SCALAR
        or accessor.count != W
        or accessor.componentType not in unsigned
    ):
        raise MeshError(f"{where}: {accessor.count} {accessor.type}, {W} unsigned SCALAR expected")
    source = _read_accessor(gltf, blob, index).astype(np.int64)
    vertices, first = np.unique(source, return_index=True)
    if len(vertices) != count or (count and (vertices[0] != 0 or vertices[-1] != count - 1)):
        raise MeshError(f"{where} does not copy each of the {count} vertices")
    return source, first.astype(np.int64)


def _position(attributes: pygltflib.Attributes | Mapping[str, int]) -> Any:
    """The POSITION accessor of a primitive's attributes or morph target (object or dict;
    None if it has none: ``_load`` checks it)."""
    if isinstance(attributes, Mapping):
        return attributes.get("POSITION")
    return attributes.POSITION


def _read_accessor(gltf: pygltflib.GLTF2, blob: bytes, index: int) -> np.ndarray:
    import pygltflib

    accessor = gltf.accessors[index]
    view = gltf.bufferViews[accessor.bufferView]
    dtype = {
        pygltflib.FLOAT: "<f4",
        pygltflib.UNSIGNED_INT: "<u4",
        pygltflib.UNSIGNED_SHORT: "<u2",
        pygltflib.UNSIGNED_BYTE: "u1",
    }[accessor.componentType]
    width = {pygltflib.SCALAR: 1, pygltflib.VEC2: 2, pygltflib.VEC3: 3, pygltflib.VEC4: 4}[
        accessor.type
    ]
    itemsize = np.dtype(dtype).itemsize
    stride = view.byteStride or width * itemsize
    start = (view.byteOffset or 0) + (accessor.byteOffset or 0)
    raw = np.frombuffer(
        blob, np.uint8, count=(accessor.count - 1) * stride + width * itemsize, offset=start
    )
    rows = np.lib.stride_tricks.as_strided(
        raw, shape=(accessor.count, width * itemsize), strides=(stride, 1)
    )
    values = np.ascontiguousarray(rows).view(dtype)
    return values.reshape(accessor.count) if width == 1 else values.reshape(accessor.count, width)
