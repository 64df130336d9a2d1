"""Animated GLB: one mesh, one morph target per frame, a STEP or LINEAR ``weights`` animation.

It plays in Blender and glTF viewers; ``read_glb_frames`` reads back what ``write_glb``
wrote (the frame numbers are kept in ``mesh.extras``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ebdt.nodes.io.files import (
    PathLike,
    atomic_write,
    check_mesh_arrays,
    frame_access,
    frame_vertices,
    stack_frames,
)
from ebdt.nodes.types import Mesh, Surface
from ebdt.runner.types import Frames

if TYPE_CHECKING:  # trimesh and pygltflib are imported on use: a fast CLI start
    import pygltflib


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
        pair of the corners (``split_vertices``), positions and morph targets gathered
        through that map; the V axis is flipped (glTF's origin is the top left: t = 1 - v)

    Returns
    -------
    The written path.

    Notes
    -----
    glTF 2.0: positions and displacements float32 with accessor min/max, indices uint32,
    every buffer view 4-byte aligned. The frame numbers and morph target names
    (``frame_NNN``) are kept in ``mesh.extras`` (``targetNames`` names Blender's shape
    keys).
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
    uv = None
    if surface is not None and surface.has_uvs:
        Mesh(base, F, str(path), surface)  # faces must be the surface's triangulation
        vertex, uv, F = split_vertices(surface)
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
    blob = buffer.blob()
    gltf.buffers = [pygltflib.Buffer(byteLength=len(blob))]
    gltf.set_binary_blob(blob)
    with atomic_write(path) as handle:
        for part in gltf.save_to_bytes():
            handle.write(part)
    return Path(path)


def split_vertices(surface: Surface) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vertices of ``surface`` split at UV seams, for formats with one UV per vertex.

    Returns
    -------
    vertex : (W,) int64, the mesh vertex of each split vertex (one per distinct
        (vertex, UV value) pair of the corners, in order of the pairs)
    uv : (W, 2) float64 its UV (0 0 for corners without one)
    triangles : (F, 3) int64 the fan triangles on the split vertices
    """
    C = len(surface.corners)
    has = surface.uv_corners >= 0 if surface.uv_corners.size else np.zeros(C, bool)
    values = np.zeros((C, 2))
    if has.any():
        values[has] = surface.uvs[surface.uv_corners[has]]
    # one key per distinct (vertex, u, v): the values' bits, exact
    keys = np.column_stack([surface.corners, values.view(np.int64)])
    unique, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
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
    """
    import pygltflib

    gltf = pygltflib.GLTF2.load_binary(str(path))
    blob = gltf.binary_blob()
    primitive = gltf.meshes[0].primitives[0]
    base = _read_accessor(gltf, blob, primitive.attributes.POSITION).astype(np.float32)
    targets = [
        (base + _read_accessor(gltf, blob, _position(t))).astype(np.float64)
        for t in primitive.targets
    ]
    return base.astype(np.float64), targets


def read_glb_faces(path: PathLike) -> np.ndarray:
    """The (F, 3) int64 triangle indices of the first primitive of a GLB file."""
    import pygltflib

    gltf = pygltflib.GLTF2.load_binary(str(path))
    indices = gltf.meshes[0].primitives[0].indices
    return _read_accessor(gltf, gltf.binary_blob(), indices).reshape(-1, 3).astype(np.int64)


def read_glb_frames(path: Path, lazy: bool = True) -> Frames[np.ndarray]:
    """A GLB morph animation as frames, numbered by ``mesh.extras["frames"]`` if present."""
    import pygltflib

    _, targets = read_glb_animation(path)
    gltf = pygltflib.GLTF2.load_binary(str(path))
    extras = gltf.meshes[0].extras or {}
    numbers = extras.get("frames", list(range(len(targets))))
    return Frames(dict(zip((int(n) for n in numbers), targets, strict=True)))


def _position(attributes: pygltflib.Attributes | Mapping[str, int]) -> int:
    """The POSITION accessor of a primitive's attributes or morph target (object or dict)."""
    if isinstance(attributes, Mapping):
        return attributes["POSITION"]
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
