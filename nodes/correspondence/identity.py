"""``correspondence.identity``: the source and the target are one mesh, its faces in any
order (``face_order``); source face i pairs with the same face of the target."""

from __future__ import annotations

import numpy as np

from ebdt.nodes.correspondence.face_order import FaceMatch, match_faces
from ebdt.nodes.correspondence.pairs import CorrespondenceError, identity_pairs
from ebdt.nodes.types import Correspondence, Mesh
from ebdt.runner.node import node

USE_MARKERS = "give a markers file (--markers FILE, correspondence.markers)"
"""The way out for two meshes of different connectivity, named in every refusal."""


@node("correspondence.identity", version=2, outputs={"correspondence": Correspondence})
def correspondence_identity(source: Mesh, target: Mesh) -> dict[str, Correspondence]:
    """Pairs each source face with the same face of the target, in any face order (same
    connectivity).

    The meshes have the same vertices, and the same faces as cyclic sequences of corners,
    in any face order and from any starting corner (a DCC's face order; a reversed face
    is another face).

    Returns pairs (F, 2) rows (source face i, its target face), i = 0..F-1; ``info`` says
    whether the target's face order differs (``face_order``: "same", "permuted") and how
    many polygons start at another corner with another fan (``refanned``).

    Raises ``CorrespondenceError`` (one line, with what to do) when the face counts
    differ (the vertex counts may differ by vertices in no face: they ride with the
    surface), or a source face is not a face of the target (another vertex order,
    another mesh, or a flipped face).
    """
    _require_counts(source, target)
    if np.array_equal(source.faces, target.faces):
        pairs = identity_pairs(len(source.faces))
        info: dict[str, object] = {"face_order": "same", "refanned": 0}
    else:
        match = match_faces(source, target)
        if match.target_of is None:
            raise CorrespondenceError(_mismatch(source, target, match))
        pairs = np.column_stack([np.arange(len(match.target_of)), match.target_of])
        info = {"face_order": "permuted", "refanned": match.refanned}
    return {"correspondence": Correspondence(pairs, method="correspondence.identity", info=info)}


def _name(mesh: Mesh, side: str) -> str:
    return f"the {side} {mesh.name}" if mesh.name else f"the {side}"


def _require_counts(source: Mesh, target: Mesh) -> None:
    counts = [(len(m.vertices), len(m.faces)) for m in (source, target)]
    if counts[0][1] == counts[1][1]:  # vertex counts may differ by vertices in no face
        return
    (sv, sf), (tv, tf) = counts
    raise CorrespondenceError(
        f"{_name(source, 'source')} ({sv} vertices, {sf} triangles) and "
        f"{_name(target, 'target')} ({tv} vertices, {tf} triangles) are different meshes: "
        f"{USE_MARKERS}, or export both from one mesh with the same modifiers (in Blender: "
        f"the same Apply Modifiers and Triangulate settings, no Merge by Distance on one only)"
    )


def _mismatch(source: Mesh, target: Mesh, match: FaceMatch) -> str:
    """The one-line refusal of a source face (or polygon) that the target lacks."""
    face, corners = match.unmatched, source.faces[max(match.unmatched, 0)]
    if match.polygon >= 0 and source.surface is not None:  # the file's own face (f line)
        surface, face = source.surface, match.polygon
        start = int(surface.starts[face])
        corners = surface.corners[start : start + int(surface.counts[face])]
    what = f"face {face} (vertices {' '.join(map(str, corners.tolist()))})"
    head = f"{what} of {_name(source, 'source')} "
    if match.reversed:
        return (
            head + f"is reversed in {_name(target, 'target')} (its normal points the other "
            f"way): in Blender, select both meshes' faces and use Mesh > Normals > Recalculate "
            f"Outside, then export again"
        )
    return (
        head + f"is not a face of {_name(target, 'target')}: ebdt matches the same mesh with "
        f"its faces in any order, not with its vertices in another order. Export both from "
        f"one mesh without reordering vertices (in Blender: no Mesh > Sort Elements, the same "
        f"modifiers), or {USE_MARKERS}"
    )
