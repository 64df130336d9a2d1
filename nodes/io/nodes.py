"""The ``io.*`` nodes: loaders of meshes and animations, writers of files."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np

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


@node("io.load_mesh", version=3)  # 2: OBJ by ebdt, with its Surface; 3: its `s` lines
def load_mesh(
    *,
    path: Annotated[InputFile, "mesh file: OBJ, PLY, OFF, GLB, STL, USD (.usd/.usda/.usdc)"],
    prim: Annotated[
        str | None, "USD: the mesh prim's path, e.g. /World/Lion (None: the stage's only mesh)"
    ] = None,
) -> Mesh:
    """Read a triangle mesh, keeping the file's vertex order (USD: the points' default
    value, in the prim's own space)."""
    return read_mesh(path, prim)


@node("io.load_frames", version=2)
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
) -> Frames[Vertices]:
    """Read an animation lazily: OBJ/PLY/OFF frame files, a PC2/NPZ cache or a USD stage.

    A USD stage's frames are the time samples of its mesh's points (``prim`` picks the
    mesh when it holds several). Give exactly one of ``pattern`` (files numbered by their
    names) and ``files`` (explicit frame numbers, e.g. ``{12: "pose.obj"}``; the files'
    bytes enter the cache key like the pattern's). With ``reference`` wired, frame files
    that carry faces must have the reference's faces: the error names the file and the
    first face that differs.
    """
    faces = reference.faces if reference is not None else None
    if files is not None and pattern is None:
        if prim is not None:
            raise ValueError("io.load_frames: prim picks a mesh of a USD pattern, not of files")
        return read_numbered_frames(files, lazy=True, faces=faces)
    if pattern is not None and files is None:
        return read_frames(pattern, lazy=True, faces=faces, prim=prim)
    raise ValueError("io.load_frames: give either pattern or files (frame -> path)")


def _frame_files(params: Mapping[str, Any]) -> dict[str, list[str]]:
    """The names ``io.write_frames`` may write into its folder (``write_frames``): the
    frames, and for obj the target's material libraries (``*.mtl``, ``copy_libraries``)."""
    format = params.get("format", "obj")
    return {"folder": [frame_file_pattern(format), *(["*.mtl"] if format == "obj" else [])]}


@node("io.write_frames", version=3, sink=True, writes=_frame_files, outputs={"files": list[str]})
def write_frames_node(
    frames: Frames[Vertices],
    mesh: Mesh,
    *,
    folder: Annotated[OutputPath, "output folder"],
    format: Annotated[
        Literal["obj", "ply", "npz", "pc2", "glb", "usd"],
        "obj | ply (one file per frame), npz, pc2, glb (morph targets), usd (one stage)",
    ] = "obj",
    fps: Annotated[float, "frames per second of the glb or usd animation"] = 24.0,
    precision: Annotated[
        Literal["float64", "float32"],
        "obj coordinates: float64 (read back exactly) or float32 (shortest text of their "
        "float32, smaller files)",
    ] = "float64",
) -> dict[str, list[str]]:
    """Write an animation on ``mesh``: its connectivity, and its own polygons, UVs, groups
    and materials when it was read from a file that has them (``Mesh.surface``; OBJ, PLY,
    GLB, USD). GLB base: ``mesh``'s vertices."""
    numbers = list(frames)
    if numbers and np.shape(frames[numbers[0]]) != mesh.vertices.shape:
        raise MeshError(
            f"frame {numbers[0]} has {np.shape(frames[numbers[0]])} vertices, "
            f"but the mesh {mesh.name or ''} has {mesh.vertices.shape}"
        )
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
