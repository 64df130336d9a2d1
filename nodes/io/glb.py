"""Animated GLB: one mesh, one morph target per frame, a STEP or LINEAR ``weights`` animation.

It plays in Blender and glTF viewers; ``read_glb_frames`` reads back what ``write_glb``
wrote (the frame numbers are kept in ``mesh.extras``), on the mesh's own vertices even where
UV seams split them (the split map is kept in the primitive's ``extras``, see ``write_glb``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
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
from ebdt.nodes.io.usd_skel import refuse_skinned_gltf
from ebdt.nodes.types import Mesh, MeshError, Surface
from ebdt.runner.types import Frames

if TYPE_CHECKING:  # trimesh and pygltflib are imported on use: a fast CLI start
    import pygltflib


# The primitive's extras keys of the split map (see ``write_glb``).
_SOURCE_VERTEX, _VERTEX_COUNT = "ebdt_source_vertex", "ebdt_vertex_count"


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
) -> Path:
    """Write an animated GLB: one mesh, one morph target per frame, a ``weights`` animation.

    Parameters
    ----------
    path : destination ``.glb`` file
    frames : frame number -> (V, 3) positions (or sequence / (N, V, 3) array), N >= 1
    faces : (F, 3) int connectivity
    fps : frames per second; frame k (0-based, in frame-number order) shows morph target
        k from time k / fps, and the animation lasts N / fps seconds (the last key, at
        N / fps, holds the last frame)
    base : (V, 3) base (rest) positions of the mesh; default the first frame
    interpolation : "STEP" (frames shown as they are) or "LINEAR" (blended in between)
    name : mesh and node name
    surface : the mesh file's own polygons (``Mesh.surface``, whose fan triangulation
        ``faces`` must be): with UVs, a ``TEXCOORD_0`` attribute. glTF UVs are per vertex,
        so the vertices are split at UV seams: one glTF vertex per distinct (vertex, UV)
        pair of the corners, and one for each vertex no polygon uses (``split_vertices``),
        positions and morph targets gathered through that map; the V axis is flipped
        (glTF's origin is the top left: t = 1 - v)

    Returns
    -------
    The written path.

    Notes
    -----
    glTF 2.0: positions and displacements float32 with accessor min/max, indices uint32,
    every buffer view 4-byte aligned. The frame numbers and morph target names
    (``frame_NNN``) are kept in ``mesh.extras`` (``targetNames`` names Blender's shape
    keys).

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
    stack = stack_frames(numbers, get)
    N, V_count = stack.shape[:2]
    base = stack[0] if base is None else frame_vertices(base, "base", V_count)
    _, F = check_mesh_arrays(base, faces, str(path))
    uv = vertex = None
    if surface is not None and surface.has_uvs:
        Mesh(base, F, str(path), surface)  # faces must be the surface's triangulation
        vertex, uv, F = split_vertices(surface, V_count)
        base, stack = base[vertex], stack[:, vertex]

    buffer = _Buffer()
    vec3, scalar, float_ = pygltflib.VEC3, pygltflib.SCALAR, pygltflib.FLOAT
    position = buffer.add(base.astype(np.float32), vec3, float_, pygltflib.ARRAY_BUFFER, True)
    texcoord = None
    if uv is not None:
        flipped = np.column_stack([uv[:, 0], 1 - uv[:, 1]]).astype(np.float32)
        texcoord = buffer.add(flipped, pygltflib.VEC2, float_, pygltflib.ARRAY_BUFFER, False)
    indices = buffer.add(
        F.reshape(-1).astype(np.uint32),
        scalar,
        pygltflib.UNSIGNED_INT,
        pygltflib.ELEMENT_ARRAY_BUFFER,
        False,
    )
    targets = [
        buffer.add((stack[k] - base).astype(np.float32), vec3, float_, pygltflib.ARRAY_BUFFER, True)
        for k in range(N)
    ]
    # Key k at k/fps shows target k alone; a last key at N/fps holds the last frame.
    times = np.arange(N + 1, dtype=np.float32) / np.float32(fps)
    weights = np.vstack([np.eye(N, dtype=np.float32), np.eye(N, dtype=np.float32)[-1:]])
    keys = (
        buffer.add(times, scalar, float_, None, True),
        buffer.add(weights.reshape(-1), scalar, float_, None, False),
    )
    gltf = _document(buffer, position, indices, targets, keys, numbers, name, interpolation)
    if texcoord is not None:
        gltf.meshes[0].primitives[0].attributes.TEXCOORD_0 = texcoord
    if vertex is not None:  # the way back to the mesh's vertices (see Notes)
        source = buffer.add(vertex.astype(np.uint32), scalar, pygltflib.UNSIGNED_INT, None, False)
        gltf.meshes[0].primitives[0].extras = {
            _SOURCE_VERTEX: source,
            _VERTEX_COUNT: int(V_count),
        }
    blob = buffer.blob()
    gltf.buffers = [pygltflib.Buffer(byteLength=len(blob))]
    gltf.set_binary_blob(blob)
    with atomic_write(path) as handle:
        for part in gltf.save_to_bytes():
            handle.write(part)
    return Path(path)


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
    C = len(surface.corners)
    if C and not 0 <= surface.corners.min() <= surface.corners.max() < vertex_count:
        raise MeshError(f"corners name vertices outside 0 .. {vertex_count - 1}")
    has = surface.uv_corners >= 0 if surface.uv_corners.size else np.zeros(C, bool)
    unused = np.setdiff1d(np.arange(vertex_count), surface.corners)  # one key each
    vertices = np.concatenate([surface.corners, unused])
    values = np.zeros((C + len(unused), 2))
    if has.any():
        values[:C][has] = surface.uvs[surface.uv_corners[has]]
    # one key per distinct (vertex, u, v): the values' bits, exact
    keys = np.column_stack([vertices, values.view(np.int64)])
    unique, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()[:C]
    return unique[:, 0], values[first], inverse[surface.triangle_corners()]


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


def _document(
    buffer: _Buffer,
    position: int,
    indices: int,
    targets: list[int],
    keys: tuple[int, int],
    numbers: list[int],
    name: str,
    interpolation: str,
) -> pygltflib.GLTF2:
    """The glTF document of ``write_glb``: one node, one mesh with a morph target per frame,
    a clay material and the ``weights`` animation (accessors ``keys`` = times, weights)."""
    import pygltflib

    width = max(3, len(str(max(abs(n) for n in numbers))))
    target_names = [f"frame_{n:0{width}d}" for n in numbers]
    primitive = pygltflib.Primitive(
        attributes=pygltflib.Attributes(POSITION=position),
        indices=indices,
        material=0,
        mode=pygltflib.TRIANGLES,
        targets=[pygltflib.Attributes(POSITION=t) for t in targets],
    )
    material = pygltflib.Material(
        name="clay",
        doubleSided=True,
        pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
            baseColorFactor=[0.72, 0.72, 0.75, 1.0], metallicFactor=0.0, roughnessFactor=0.8
        ),
    )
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
                primitives=[primitive],
                weights=[0.0] * len(targets),
                extras={"targetNames": target_names, "frames": [int(n) for n in numbers]},
            )
        ],
        materials=[material],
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
    """The (F, 3) int64 triangle indices of the first primitive of a GLB file, into the
    vertices ``read_glb_animation`` returns (the mesh's own where ``write_glb`` split them)."""
    gltf, blob = _load(path)
    primitive = gltf.meshes[0].primitives[0]
    if primitive.indices is None or gltf.accessors[primitive.indices].count % 3:
        raise MeshError(f"{path}: its first primitive has no triangle indices")
    faces = _read_accessor(gltf, blob, primitive.indices).reshape(-1, 3).astype(np.int64)
    split = _vertex_map(gltf, blob, path)
    return faces if split is None else split[0][faces]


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
