"""The ``io.*`` nodes: loaders of meshes and animations, writers of files."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from functools import partial
from typing import Annotated, Any, Literal

import numpy as np

from ebdt.nodes.conventions import SceneConventions, UpAxis, frame_change, to_frame
from ebdt.nodes.io.meshes import read_mesh, write_mesh
from ebdt.nodes.io.metrics import write_metrics
from ebdt.nodes.io.sequences import (
    frame_file_pattern,
    read_frames,
    read_numbered_frames,
    write_frames,
)
from ebdt.nodes.types import Mesh, MeshError, Metrics, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames, InputFile, InputGlob, OutputPath

UP_AXIS_DOC = "up axis of a file that does not say (OBJ, PLY, PC2...; USD says its own)"
METERS_DOC = "metres per unit of a file that does not say (USD says its own)"


@node("io.load_mesh", version=4)  # 3: its `s` lines; 4: USD in world space, conventions
def load_mesh(
    frame: Mesh | None = None,
    *,
    path: Annotated[InputFile, "mesh file: OBJ, PLY, OFF, GLB, STL, USD (.usd/.usda/.usdc)"],
    prim: Annotated[
        str | None, "USD: the mesh prim's path, e.g. /World/Lion (None: the stage's only mesh)"
    ] = None,
    up_axis: Annotated[UpAxis, UP_AXIS_DOC] = "y",
    meters_per_unit: Annotated[float, METERS_DOC] = 1.0,
) -> Mesh:
    """Read a triangle mesh, keeping the file's vertex order (USD: the points' default
    value, in world space), with its scene conventions (``Mesh.conventions``); with
    ``frame`` wired (the target), brought into ``frame``'s conventions (up axis, units)."""
    mesh = read_mesh(path, prim)
    if mesh.conventions is None:
        mesh = dataclasses.replace(mesh, conventions=SceneConventions(up_axis, meters_per_unit))
    if frame is None or frame.conventions is None:
        return mesh
    assert mesh.conventions is not None
    V = to_frame(mesh.vertices, mesh.conventions, frame.conventions)
    return dataclasses.replace(mesh, vertices=V, conventions=frame.conventions)


def _changed(frames: Frames[Vertices], number: int, change: np.ndarray) -> np.ndarray:
    return np.asarray(frames[number], dtype=np.float64) @ change.T


def in_frame(frames: Frames[Vertices], change: np.ndarray) -> Frames[Vertices]:
    """Lazy frames with each (V, 3) frame through the (3, 3) change of frame ``change``
    (``conventions.frame_change``); ``frames`` themselves for the identity."""
    if np.array_equal(change, np.eye(3)):
        return frames
    return Frames(loaders={n: partial(_changed, frames, n, change) for n in frames.numbers})


@node("io.load_frames", version=3)  # 3: USD in world space; scene conventions
def load_frames(
    reference: Mesh | None = None,
    *,
    pattern: Annotated[
        InputGlob | None,
        "frame files (glob or list; number = last integer in the name), or a .pc2/.npz, "
        "or a USD stage (frames = the time samples of a mesh's points)",
    ] = None,
    files: Annotated[
        dict[int, InputFile] | None, "frame number -> file, any file names (instead of pattern)"
    ] = None,
    prim: Annotated[
        str | None, "USD: the mesh prim's path, e.g. /World/Cat (None: the stage's only mesh)"
    ] = None,
    up_axis: Annotated[UpAxis, UP_AXIS_DOC] = "y",
    meters_per_unit: Annotated[float, METERS_DOC] = 1.0,
) -> Frames[Vertices]:
    """Read an animation lazily: OBJ/PLY/OFF frame files, a PC2/NPZ cache or a USD stage.

    A USD stage's frames are the time samples of its mesh's points (``prim`` picks the
    mesh when it holds several). Give exactly one of ``pattern`` (files numbered by their
    names) and ``files`` (explicit frame numbers, e.g. ``{12: "pose.obj"}``; the files'
    bytes enter the cache key like the pattern's). With ``reference`` wired, frame files
    that carry faces must have the reference's faces: the error names the file and the
    first face that differs. Frames come in the reference's conventions (up axis, units;
    ``Mesh.conventions``) from their own: a USD stage's, else ``up_axis`` and
    ``meters_per_unit``; a USD stage's frames are in world space (its transforms applied,
    root motion included).
    """
    faces = reference.faces if reference is not None else None
    into = reference.conventions if reference is not None else None
    own = SceneConventions(up_axis, meters_per_unit)
    if files is not None and pattern is None:
        if prim is not None:
            raise ValueError("io.load_frames: prim picks a mesh of a USD pattern, not of files")
        frames = read_numbered_frames(files, lazy=True, faces=faces)
    elif pattern is not None and files is None:
        frames = read_frames(pattern, lazy=True, faces=faces, prim=prim, into=into)
        if _is_usd_pattern(pattern):  # brought into the reference's frame by the reader
            return frames
    else:
        raise ValueError("io.load_frames: give either pattern or files (frame -> path)")
    return frames if into is None else in_frame(frames, frame_change(own, into))


def _is_usd_pattern(pattern: InputGlob) -> bool:
    from ebdt.nodes.io.usd import USD_SUFFIXES

    paths = [pattern] if isinstance(pattern, str) else list(pattern)
    return len(paths) == 1 and str(paths[0]).lower().endswith(USD_SUFFIXES)


def _frame_files(params: Mapping[str, Any]) -> dict[str, list[str]]:
    """The names ``io.write_frames`` may write into its folder (``write_frames``): the
    frames, and for obj the target's material libraries (``*.mtl``, ``copy_libraries``)."""
    format = params.get("format", "obj")
    return {"folder": [frame_file_pattern(format), *(["*.mtl"] if format == "obj" else [])]}


@node("io.write_frames", version=4, sink=True, writes=_frame_files, outputs={"files": list[str]})
def write_frames_node(
    frames: Frames[Vertices],
    mesh: Mesh,
    *,
    folder: Annotated[OutputPath, "output folder"],
    format: Annotated[
        Literal["obj", "ply", "npz", "pc2", "glb", "usd"],
        "obj | ply (one file per frame), npz, pc2, glb (morph targets), usd (one stage)",
    ] = "obj",
    fps: Annotated[
        float | None, "frames per second of the glb or usd animation (None: the target's, or 24)"
    ] = None,
    up_axis: Annotated[UpAxis, "up axis of an obj, ply, npz, pc2 or glb output"] = "y",
    precision: Annotated[
        Literal["float64", "float32"],
        "obj coordinates: float64 (read back exactly) or float32 (shortest text of their "
        "float32, smaller files)",
    ] = "float64",
) -> dict[str, list[str]]:
    """Write an animation on ``mesh``: its connectivity, and its own polygons, UVs, groups
    and materials when it was read from a file that has them (``Mesh.surface``; OBJ, PLY,
    GLB, USD). GLB base: ``mesh``'s vertices. A usd output has the target's conventions
    (``Mesh.conventions``: up axis, units, frame rate) and, for a USD target, its prim
    path, transforms, UV sets and material bindings; the other formats are turned to
    ``up_axis`` (units as the target's)."""
    numbers = list(frames)
    if numbers and np.shape(frames[numbers[0]]) != mesh.vertices.shape:
        raise MeshError(
            f"frame {numbers[0]} has {np.shape(frames[numbers[0]])} vertices, "
            f"but the mesh {mesh.name or ''} has {mesh.vertices.shape}"
        )
    if format != "usd" and mesh.conventions is not None:
        out = dataclasses.replace(mesh.conventions, up_axis=up_axis)
        change = frame_change(mesh.conventions, out)
        frames = in_frame(frames, change)
        mesh = dataclasses.replace(mesh, vertices=mesh.vertices @ change.T, conventions=out)
    written = write_frames(
        frames, mesh.faces, folder, format, fps, base=mesh.vertices, mesh=mesh, precision=precision
    )
    return {"files": [str(p) for p in written]}


@node("io.write_mesh", version=2, sink=True, outputs={"files": list[str]})
def write_mesh_node(
    mesh: Mesh, *, path: Annotated[OutputPath, "output mesh file (.obj, .ply, .off, .glb, .usd)"]
) -> dict[str, list[str]]:
    """Write one mesh in the format of the file's suffix."""
    return {"files": [str(write_mesh(path, mesh))]}


@node("io.write_metrics", version=1, sink=True, outputs={"files": list[str]})
def write_metrics_node(
    metrics: Metrics, *, path: Annotated[OutputPath, "output JSON file"]
) -> dict[str, list[str]]:
    """Write metrics as JSON."""
    return {"files": [str(write_metrics(path, metrics))]}
