"""A creature with a separate piece and loose vertices, and where they must be: a test truth.

The synthetic creature (``creature``) gets, on both characters, a small icosphere (its own
connected component, the same connectivity on both) sitting on top of the head, carried
rigidly by the head bone: its position at every frame is the head's rigid transform
(``forward_kinematics``) of its rest position, so it is known without any transfer. With
``spin`` the sphere also turns about its own centre, relative to the head (an eye in its
socket), on both characters alike. The target also gets loose vertices (in no face) at
known normal offsets from faces that a single bone moves rigidly; their truth is that
bone's transform.

Vertices and faces: the creature's first, then the sphere's, so that source and target
share their faces (identity correspondence); the target's loose vertices come last (the
source has none: they need no source).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ebdt.nodes.geometry import bbox_diagonal, face_normals
from ebdt.nodes.synthetic.creature import creature
from ebdt.nodes.synthetic.motion import _local_rotations, forward_kinematics
from ebdt.nodes.synthetic.shape import PARTS
from ebdt.nodes.types import Mesh

RIGID_PARTS = ("pelvis", "chest", "head", "tail")
"""Bones without a characteristic deformation of their own: their cores move rigidly."""


@dataclass(frozen=True, eq=False)
class PiecedCreature:
    """The creature plus a piece on the head and loose target vertices, with their truth.

    Attributes
    ----------
    source_ref, target : Mesh (same faces)
    source : (n, V_s, 3) float64, the source animation, the piece included
    truth : (n, V, 3) float64, the target's true animation (the creature's own truth for
        its vertices; the rigid truth for the piece and the loose vertices)
    body : (B,) int64 the creature's vertices; piece : (P,) its sphere's; loose : (L,)
    diagonal : float, the target's bounding-box diagonal
    """

    source_ref: Mesh
    source: np.ndarray
    target: Mesh
    truth: np.ndarray
    body: np.ndarray
    piece: np.ndarray
    loose: np.ndarray
    diagonal: float


def _icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(sphere.vertices, np.float64), np.asarray(sphere.faces, np.int64)


def _bone_motion(joints: dict[str, np.ndarray], angles: dict, i: int, bone: str):  # noqa: ANN202
    """The rotation and translation (x -> R x + t) of ``bone`` at frame i."""
    from scipy.spatial.transform import Rotation

    quats, trans = forward_kinematics(joints, _local_rotations(angles, i))
    b = PARTS.index(bone)
    return Rotation.from_quat(quats[b], scalar_first=True), trans[b]


def pieced_creature(
    *,
    seed: int = 0,
    frames: int = 24,
    variety: bool = False,
    spin: float = 0.0,
    loose: int = 0,
    resolution: int = 2,
) -> PiecedCreature:
    """The creature with a sphere on its head and ``loose`` loose target vertices.

    Parameters
    ----------
    seed, frames, variety, resolution : the creature's (``creature``)
    spin : degrees the sphere turns about its own centre (about the head's x axis),
        relative to the head, at the loop's extreme (a sine over the frames)
    loose : number of loose vertices, each at a random face moved by one bone of
        ``RIGID_PARTS`` alone (skin weight > 0.999), offset along its normal by 0.5-2 %
        of the diagonal
    """
    from scipy.spatial.transform import Rotation

    c = creature(seed=seed, frames=frames, variety=variety, resolution=resolution)
    rng = np.random.default_rng(seed)
    unit, sphere_faces = _icosphere(2)
    count = len(c.target.vertices)
    head = np.flatnonzero(c.weights[:, PARTS.index("head")] > 0.999)
    spin_angles = spin * np.sin(2 * np.pi * np.arange(frames) / frames)
    meshes, motions = {}, {}
    for who, ref, poses in (
        ("source", c.source_ref, c.source),
        ("target", c.target, c.truth),
    ):
        V = ref.vertices
        radius = 0.12 * bbox_diagonal(V[head])
        top = V[head[np.argmax(V[head, 1])]]
        centre = top + [0.0, 1.05 * radius, 0.0]
        rest_piece = centre + radius * unit
        posed = []
        for i in range(frames):
            R, t = _bone_motion(c.joints[who], c.angles, i, "head")
            turn = Rotation.from_rotvec([np.radians(spin_angles[i]), 0.0, 0.0])
            own = centre + turn.apply(rest_piece - centre)
            posed.append(np.vstack([poses[i], R.apply(own) + t]))
        meshes[who] = np.vstack([V, rest_piece])
        motions[who] = np.array(posed)
    faces = np.vstack([c.target.faces, sphere_faces + count])
    total = len(meshes["target"])
    target_loose, loose_truth = _loose_vertices(c, loose, rng, frames)
    truth = np.concatenate([motions["target"], loose_truth], axis=1)
    target_V = np.vstack([meshes["target"], target_loose])
    return PiecedCreature(
        source_ref=Mesh(meshes["source"], faces, "source with a piece"),
        source=motions["source"],
        target=Mesh(target_V, faces, "target with a piece"),
        truth=truth,
        body=np.arange(count),
        piece=np.arange(count, total),
        loose=np.arange(total, total + loose),
        diagonal=bbox_diagonal(target_V),
    )


def _loose_vertices(
    c: object, count: int, rng: np.random.Generator, frames: int
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` rest positions off rigidly moved target faces, and their (n, count, 3) truth."""
    target = c.target  # type: ignore[attr-defined]
    weights = c.weights  # type: ignore[attr-defined]
    bone = np.argmax(weights, axis=1)
    rigid = (weights.max(axis=1) > 0.999)[target.faces].all(axis=1)
    rigid &= np.isin(bone[target.faces[:, 0]], [PARTS.index(b) for b in RIGID_PARTS])
    same = (bone[target.faces] == bone[target.faces[:, :1]]).all(axis=1)
    faces = rng.choice(np.flatnonzero(rigid & same), size=count, replace=False)
    corners = target.vertices[target.faces[faces]]
    bary = rng.dirichlet(np.ones(3), size=count)
    diagonal = bbox_diagonal(target.vertices)
    offset = rng.uniform(0.005, 0.02, size=count) * diagonal
    normals = face_normals(target.vertices, target.faces[faces])
    rest = np.einsum("kc,kcd->kd", bary, corners) + offset[:, None] * normals
    truth = np.empty((frames, count, 3))
    bones = bone[target.faces[faces, 0]]
    for i in range(frames):
        for b in np.unique(bones):
            R, t = _bone_motion(c.joints["target"], c.angles, i, PARTS[b])  # type: ignore[attr-defined]
            truth[i, bones == b] = R.apply(rest[bones == b]) + t
    return rest, truth


@functools.cache
def pieced_case() -> PiecedCreature:
    """The small pieced creature of the stage invariants (resolution 1, 4 frames, 5 loose)."""
    return pieced_creature(seed=0, frames=4, loose=5, spin=30.0, resolution=1)


def piece_errors(case: PiecedCreature, X: np.ndarray, i: int) -> tuple[float, float]:
    """Frame i's piece centroid error and worst loose vertex error, fractions of the
    diagonal, once the main body's mean offset from the truth is removed."""
    T = case.truth[i]
    X = X + (T[case.body] - X[case.body]).mean(axis=0)
    piece = np.linalg.norm(X[case.piece].mean(axis=0) - T[case.piece].mean(axis=0))
    loose = np.linalg.norm(X[case.loose] - T[case.loose], axis=1).max() if len(case.loose) else 0.0
    return float(piece / case.diagonal), float(loose / case.diagonal)
