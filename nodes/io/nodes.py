"""The ``io.*`` nodes: loaders of meshes and animations, writers of files."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np

from ebdt.nodes.io.meshes import read_mesh, write_mesh
from ebdt.nodes.io.metrics import write_metrics
from ebdt.nodes.io.sequences import read_frames, read_numbered_frames, write_frames
from ebdt.nodes.types import Mesh, MeshError, Metrics, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames, InputFile, InputGlob, OutputPath


@node("io.load_mesh", version=1)
def load_mesh(*, path: Annotated[InputFile, "mesh file: OBJ, PLY, OFF, GLB, STL"]) -> Mesh:
    """Read a triangle mesh, keeping the file's vertex order."""
    return read_mesh(path)


@node("io.load_frames", version=2)
def load_frames(
    reference: Mesh | None = None,
    *,
    pattern: Annotated[
        InputGlob | None,
        "frame files (glob or list; number = last integer in the name), or a .pc2/.npz",
    ] = None,
    files: Annotated[
        dict[int, InputFile] | None, "frame number -> file, any file names (instead of pattern)"
    ] = None,
) -> Frames[Vertices]:
    """Read an animation lazily: one OBJ/PLY/OFF file per frame, or one PC2/NPZ point cache.

    Give exactly one of ``pattern`` (files numbered by their names) and ``files``
    (explicit frame numbers, e.g. ``{12: "pose.obj"}``; the files' bytes enter the cache
    key like the pattern's). With ``reference`` wired, frame files that carry faces must
    have the reference's faces: the error names the file and the first face that differs.
    """
    faces = reference.faces if reference is not None else None
    if files is not None and pattern is None:
        return read_numbered_frames(files, lazy=True, faces=faces)
    if pattern is not None and files is None:
        return read_frames(pattern, lazy=True, faces=faces)
    raise ValueError("io.load_frames: give either pattern or files (frame -> path)")


@node("io.write_frames", version=1, sink=True, outputs={"files": list[str]})
def write_frames_node(
    frames: Frames[Vertices],
    mesh: Mesh,
    *,
    folder: Annotated[OutputPath, "output folder"],
    format: Annotated[
        Literal["obj", "ply", "npz", "pc2", "glb"],
        "obj | ply (one file per frame), npz, pc2, glb (morph targets)",
    ] = "obj",
    fps: Annotated[float, "frames per second of the glb animation"] = 24.0,
) -> dict[str, list[str]]:
    """Write an animation with the connectivity of ``mesh`` (GLB base: ``mesh``'s vertices)."""
    numbers = list(frames)
    if numbers and np.shape(frames[numbers[0]]) != mesh.vertices.shape:
        raise MeshError(
            f"frame {numbers[0]} has {np.shape(frames[numbers[0]])} vertices, "
            f"but the mesh {mesh.name or ''} has {mesh.vertices.shape}"
        )
    written = write_frames(frames, mesh.faces, folder, format, fps, base=mesh.vertices)
    return {"files": [str(p) for p in written]}


@node("io.write_mesh", version=1, sink=True, outputs={"files": list[str]})
def write_mesh_node(
    mesh: Mesh, *, path: Annotated[OutputPath, "output mesh file (.obj, .ply, .off, .glb)"]
) -> dict[str, list[str]]:
    """Write one mesh in the format of the file's suffix."""
    return {"files": [str(write_mesh(path, mesh))]}


@node("io.write_metrics", version=1, sink=True, outputs={"files": list[str]})
def write_metrics_node(
    metrics: Metrics, *, path: Annotated[OutputPath, "output JSON file"]
) -> dict[str, list[str]]:
    """Write metrics as JSON."""
    return {"files": [str(write_metrics(path, metrics))]}
