"""Stage ``io``: mesh and animation files, read and written (SPEC §3.8).

Formats: meshes OBJ (``obj``, ebdt's own reader and writer: the file's polygons, UVs,
groups and materials kept as a ``Surface``), PLY (``ply``, ebdt's own reader and writer:
ascii and binary, polygons of any size and per-face UVs kept), OFF, GLB/glTF, STL
(``meshes``, through trimesh), always keeping the file's vertex order; animations as one
OBJ/PLY/OFF file per frame (``sequences``), PC2 and NPZ point caches (``caches``), an
animated GLB with one morph target per frame (``glb``) or a USD stage whose mesh points
are time-sampled per frame (``usd``, also a mesh reader: pxr imported on use); metrics as
JSON (``metrics``).
Every writer is atomic (``files.atomic_write``).

Contract: ``io`` is a family of three roles, and a node fits one of them by its ports
(so a plugin's ``io.load_fbx`` is a mesh reader because it takes nothing and gives a
``Mesh``)::

    load_mesh     -                 ->  out: Mesh                 (whole)
    load_frames   -                 ->  out: Frames[Vertices]     (whole)
    write         ... (its data)    ->  files: list[str]          (whole, sink)

Readers take no input (their files are parameters, whose bytes enter the cache key), so
any reader of a role replaces any other; writers take what they write. The nodes are in
``nodes``; the invariants are in ``checks``.
"""

from ebdt.nodes.io.caches import (
    PC2_MAGIC,
    read_npz,
    read_npz_faces,
    read_pc2,
    write_npz,
    write_pc2,
)
from ebdt.nodes.io.files import FrameNameError, PathLike, atomic_write
from ebdt.nodes.io.glb import (
    read_glb_animation,
    read_glb_faces,
    read_glb_frames,
    split_vertices,
    write_glb,
)
from ebdt.nodes.io.meshes import (
    MESH_SUFFIXES,
    read_mesh,
    read_obj_vertices,
    read_vertices,
    write_mesh,
    write_obj,
    write_ply,
)
from ebdt.nodes.io.metrics import write_metrics
from ebdt.nodes.io.nodes import (
    load_frames,
    load_mesh,
    write_frames_node,
    write_mesh_node,
    write_metrics_node,
)
from ebdt.nodes.io.obj import corner_normals, read_obj, read_obj_faces
from ebdt.nodes.io.ply import read_ply, read_ply_faces, read_ply_vertices
from ebdt.nodes.io.sequences import (
    FORMATS,
    FRAME_SUFFIXES,
    FileSequence,
    expand_paths,
    frame_number,
    frame_numbers,
    read_frames,
    read_numbered_frames,
    write_frames,
)
from ebdt.nodes.io.usd import (
    USD_SUFFIXES,
    UsdError,
    UsdPrimError,
    UsdTimeError,
    UsdTopologyError,
    read_usd_frames,
    read_usd_mesh,
    usd_meshes,
    write_usd,
)
from ebdt.nodes.io.usd_scene import read_usd_vertex_groups, usd_marker_pairs, usd_pins
from ebdt.nodes.types import Mesh, Vertices
from ebdt.runner.stages import role, stage
from ebdt.runner.types import Frames

STAGE = stage(
    "io",
    roles=[
        role("load_mesh", outputs={"out": Mesh}, doc="read a mesh"),
        role("load_frames", outputs={"out": Frames[Vertices]}, doc="read an animation"),
        role("write", outputs={"files": list[str]}, sink=True, open=True, doc="write files"),
    ],
    doc="mesh, animation and metrics files",
    checks="ebdt.nodes.io.checks",
)

__all__ = [
    "FORMATS",
    "FRAME_SUFFIXES",
    "MESH_SUFFIXES",
    "PC2_MAGIC",
    "STAGE",
    "USD_SUFFIXES",
    "FileSequence",
    "FrameNameError",
    "PathLike",
    "UsdError",
    "UsdPrimError",
    "UsdTimeError",
    "UsdTopologyError",
    "atomic_write",
    "corner_normals",
    "expand_paths",
    "frame_number",
    "frame_numbers",
    "load_frames",
    "load_mesh",
    "read_frames",
    "read_glb_animation",
    "read_glb_faces",
    "read_glb_frames",
    "read_mesh",
    "read_npz",
    "read_npz_faces",
    "read_numbered_frames",
    "read_obj",
    "read_obj_faces",
    "read_obj_vertices",
    "read_pc2",
    "read_ply",
    "read_ply_faces",
    "read_ply_vertices",
    "read_usd_frames",
    "read_usd_mesh",
    "read_usd_vertex_groups",
    "read_vertices",
    "split_vertices",
    "usd_marker_pairs",
    "usd_meshes",
    "usd_pins",
    "write_frames",
    "write_frames_node",
    "write_glb",
    "write_mesh",
    "write_mesh_node",
    "write_metrics",
    "write_metrics_node",
    "write_npz",
    "write_obj",
    "write_pc2",
    "write_ply",
    "write_usd",
]
