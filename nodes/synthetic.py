"""The built-in synthetic creature: a ground truth for example-based deformation transfer.

The creature is a two-legged, two-armed animal with a torso (pelvis + chest), a head on a
neck and a tail: 12 near-rigid parts (pelvis, chest, head, tail, and an upper and a lower
segment for each of the four limbs, joined by a bending elbow or knee). Its surface is one
closed, connected, 2-manifold triangle mesh: a coarse quad cage (a torso box with the
limbs, the neck-and-head and the tail extruded from its faces, one ring of the cage at
every joint) refined by Catmull-Clark subdivision and triangulated.

Two characters share that connectivity (the same ``faces`` array) and differ in shape:

- the **source** has a compact torso, short limbs and a long neck;
- the **target** has a 15 % bigger torso, 1.4-1.45x longer and 0.8x thinner limbs, a
  smaller head and a short neck.

Both are posed by one skeleton animation (the *same joint angles* every frame, each
character with its own bone lengths): the torso turns and bends, the head nods, the tail
sways, shoulders and hips swing by up to 40 degrees, elbows and knees bend from straight
to 105-115 degrees, the limbs on cycles of their own (diagonal pairs in step, as in a
walk), and both forearms twist by up to 80 degrees. Skinning is dual-quaternion with
smooth weights across narrow joints, so that every part has a rigid core: the shoulder
and hip fall off between the torso and the limb's first cage ring, the elbow and knee
over +-0.8 limb radii around a hinge on the flexor-side skin (the inner skin does not
collapse at full bend). The joints' pivots and falloffs scale with the limb's length, so
that plain deformation transfer reproduces the skeletal motion on the target almost
exactly (mean error < 0.1 % of the bounding-box diagonal with ``characteristic=False``):
what it gets wrong is the characteristic deformation.

On top of the shared skeleton each character deforms *its own way* (its characteristic
deformation, modelled in the rest frame of the bone so that it rides along with the limb):

- the **source** bulges a muscle on each upper segment (upper arm, thigh) in proportion to
  the bend of its elbow / knee, up to +35 % of the limb radius, and concentrates its
  forearm twist near the wrist;
- the **target** does not bulge; instead its skin creases inward in a ring at the elbow
  and knee (up to -30 % of the radius at full bend), and its forearm twist is spread
  along the whole forearm. With ``twist="opposite"`` the target's forearms twist the
  other way from the source's (a hard case: the example corrections then differ by
  rotations well over 45 degrees).

``source`` is the source animation, ``truth`` is the target's ground-truth animation,
``examples`` is ``truth`` at a few key frames (default: three strongly bent poses spread
over the animation). Plain deformation transfer of ``source`` onto ``target`` copies the
source's bulge and twist onto the target; the example-based method must put the target's
crease and twist back, and ``truth`` says how well it did. ``labels`` give the
ground-truth part (bone) of each face.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial
from typing import Annotated, Any

import numpy as np
import scipy.sparse as sp
from scipy.spatial.transform import Rotation

from ebdt.nodes.types import Mesh, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames, port_type

Labels = port_type("Labels", np.ndarray, "(F,) int part of each face")

PARTS: tuple[str, ...] = (
    "pelvis",
    "chest",
    "head",
    "tail",
    "upperarm_L",
    "forearm_L",
    "upperarm_R",
    "forearm_R",
    "thigh_L",
    "shin_L",
    "thigh_R",
    "shin_R",
)
"""Bone (part) names; ``labels`` and the columns of ``weights`` index this tuple."""

PARENT: dict[str, str | None] = {
    "pelvis": None,
    "chest": "pelvis",
    "head": "chest",
    "tail": "pelvis",
    "upperarm_L": "chest",
    "forearm_L": "upperarm_L",
    "upperarm_R": "chest",
    "forearm_R": "upperarm_R",
    "thigh_L": "pelvis",
    "shin_L": "thigh_L",
    "thigh_R": "pelvis",
    "shin_R": "thigh_R",
}

LIMBS: tuple[str, ...] = ("arm_L", "arm_R", "leg_L", "leg_R")
"""The two-segment limbs; the character faces +y, z is up, its right side is +x."""

_REGIONS: tuple[str, ...] = ("torso", "head", "tail", *LIMBS)
"""Cage regions: every cage vertex belongs to one; weights split them into bones."""

_X, _Y, _Z = np.eye(3)

# Limb layout: rest direction, direction its joint bends the lower segment towards,
# the side it swings out to, and its two bones.
_LIMB_AXES: dict[str, dict[str, Any]] = {
    "arm_L": {"dir": -_X, "bend": _Y, "side": -_Z, "bones": ("upperarm_L", "forearm_L")},
    "arm_R": {"dir": _X, "bend": _Y, "side": -_Z, "bones": ("upperarm_R", "forearm_R")},
    "leg_L": {"dir": -_Z, "bend": -_Y, "side": -_X, "bones": ("thigh_L", "shin_L")},
    "leg_R": {"dir": -_Z, "bend": -_Y, "side": _X, "bones": ("thigh_R", "shin_R")},
}

# Joint geometry. Every length along a limb is a fraction of its upper segment's length,
# so that the target's joints are the source's stretched with the limb: the skinning
# weights (shared, per vertex) then fall off over the same rows of vertices and the
# pivots sit at the same fractions, and plain deformation transfer reproduces the
# skeletal part of the motion on the target almost exactly (the shear of each joint's
# falloff matches). Placing the pivots by the limb's radius instead leaves 10x the error
# (skeleton only: 0.76 % instead of 0.08 % of the bounding-box diagonal).
_UPPER_RINGS = (0.35, 0.6, 0.82, 1.0)  # cage rings, fractions of the part outside the torso
_LOWER_RINGS = (0.3, 0.65, 1.0)  # cage rings, fractions of the lower segment
_INSET = 0.15  # shoulder / hip pivot depth inside the torso, x upper length
_HINGE_SHIFT = 0.9  # elbow / knee pivot to the flexor side, x the source's joint half-width
_FALLOFF = 0.8  # elbow / knee falloff half-width, x the source's joint half-width
_WAIST = 0.08  # pelvis / chest falloff half-width, x torso height
# Share of its own region in an extrusion's first cage ring (the rest is the torso's):
# 1 = the falloff lies between the torso surface and that ring.
_FIRST_RING_SHARE = {"head": 1.0, "tail": 0.5, **dict.fromkeys(LIMBS, 1.0)}

TWIST_MAX_DEG = 80.0
"""Largest forearm twist of the animation (degrees)."""
BULGE = 0.35
"""Source muscle bulge at full bend, as a fraction of the limb radius."""
CREASE = 0.30
"""Target joint crease at full bend, as a fraction of the limb radius."""
_BEND_MAX_DEG = {"arm": 110.0, "leg": 105.0}


# --------------------------------------------------------------------------------------
# Shape: proportions of a character
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Proportions:
    """The shape parameters of one character (lengths in model units; the source stands
    about 9 units tall).

    Attributes
    ----------
    torso : (width at the hips, width at the shoulders, depth, height) of the torso box
    arm, leg : (upper length, lower length, upper half-width, lower half-width,
        wrist / ankle half-width) of the limb; lengths are measured between joints
    neck : (length, half-width) of the neck, from the top of the torso to the head
    head : (half-width, half-depth, length) of the head
    tail : (length, half-width at the root)
    """

    torso: tuple[float, float, float, float] = (2.6, 3.0, 2.1, 3.8)
    arm: tuple[float, float, float, float, float] = (1.6, 1.4, 0.5, 0.42, 0.34)
    leg: tuple[float, float, float, float, float] = (1.9, 1.7, 0.5, 0.44, 0.36)
    neck: tuple[float, float] = (0.9, 0.38)
    head: tuple[float, float, float] = (0.8, 0.9, 1.6)
    tail: tuple[float, float] = (2.0, 0.36)


SOURCE_PROPORTIONS = Proportions()
"""The source: compact torso, short limbs, long neck."""


def _target_proportions() -> Proportions:
    s = SOURCE_PROPORTIONS

    def limb(p: tuple[float, ...]) -> tuple[float, float, float, float, float]:
        return (1.4 * p[0], 1.45 * p[1], 0.8 * p[2], 0.8 * p[3], 0.8 * p[4])

    return replace(
        s,
        torso=tuple(1.15 * v for v in s.torso),  # type: ignore[arg-type]
        arm=limb(s.arm),
        leg=limb(s.leg),
        neck=(0.55 * s.neck[0], 1.15 * s.neck[1]),
        head=(0.9 * s.head[0], 0.9 * s.head[1], 0.9 * s.head[2]),
    )


TARGET_PROPORTIONS = _target_proportions()
"""The target: bigger torso, longer thinner limbs, short neck."""


# --------------------------------------------------------------------------------------
# The quad cage
# --------------------------------------------------------------------------------------


@dataclass
class Cage:
    """A closed quad cage.

    Attributes
    ----------
    vertices : (C, 3) float64
    quads : (Q, 4) int64, counter-clockwise seen from outside
    region : (C, R) float64, share of each region of ``_REGIONS`` (rows sum to 1)
    joints : bone name -> (3,) rest pivot of the bone
    axes : limb name -> dict(origin=(3,) shoulder / hip pivot, dir=(3,) unit rest
        direction, upper=float and lower=float segment lengths, radius=float and
        joint_radius=float cage half-widths of the upper segment and at the joint): the
        straight rest chain of the limb
    """

    vertices: np.ndarray
    quads: np.ndarray
    region: np.ndarray
    joints: dict[str, np.ndarray] = field(default_factory=dict)
    axes: dict[str, dict[str, Any]] = field(default_factory=dict)


def _torso_lines(shape: Proportions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Grid lines of the torso box: x at the hips, x at the shoulders, y, z.

    The legs grow from the two outer bottom cells, the neck from the middle top cell, the
    arms from the middle-y top-z cells of the sides, the tail from the back.
    """
    w_hip, w_top, depth, height = shape.torso
    x_hip = np.array([-w_hip / 2, -w_hip / 6, w_hip / 6, w_hip / 2])
    x_top = np.array([-w_top / 2, -shape.neck[1], shape.neck[1], w_top / 2])
    y = np.array([-depth / 2, -depth / 5, depth / 5, depth / 2])
    z = np.array([0.0, 0.3, 0.55, 0.78, 1.0]) * height
    return x_hip, x_top, y, z


def cage(shape: Proportions) -> Cage:
    """Build the quad cage of one character; the topology never depends on ``shape``.

    Parameters
    ----------
    shape : the character's proportions

    Returns
    -------
    Cage with about 240 quads; the torso spans z in [0, height], the legs hang below.
    """
    x_hip, x_top, ys, zs = _torso_lines(shape)
    height = shape.torso[3]
    n = (len(x_hip), len(ys), len(zs))
    # Lattice points on the surface of the box, numbered in lattice order.
    I, J, K = np.meshgrid(*(np.arange(m) for m in n), indexing="ij")
    on_surface = (I == 0) | (I == n[0] - 1) | (J == 0) | (J == n[1] - 1) | (K == 0)
    on_surface |= K == n[2] - 1
    index = np.full(n, -1, dtype=np.int64)
    index[on_surface] = np.arange(int(on_surface.sum()))
    t = zs[K[on_surface]] / height
    xs = (1 - t) * x_hip[I[on_surface]] + t * x_top[I[on_surface]]
    box = np.column_stack([xs, ys[J[on_surface]], zs[K[on_surface]]])
    vertices = [_round_box(box, x_hip[-1], x_top[-1], ys[-1], height)]
    count = len(vertices[0])

    quads: list[np.ndarray] = []
    where: dict[tuple[int, int, int, int], int] = {}
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        for side in (0, 1):
            ii, jj = np.meshgrid(np.arange(n[b] - 1), np.arange(n[c] - 1), indexing="ij")
            ii, jj = ii.ravel(), jj.ravel()
            corners = []
            for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                idx = [None, None, None]
                idx[a] = np.full_like(ii, side * (n[a] - 1))
                idx[b], idx[c] = ii + di, jj + dj
                corners.append(index[idx[0], idx[1], idx[2]])
            face = np.column_stack(corners)
            if side == 0:
                face = face[:, ::-1]  # outward normal is -e_a
            for k, (i, j) in enumerate(zip(ii, jj, strict=True)):
                where[(a, side, int(i), int(j))] = len(quads) + k
            quads.extend(face)
    quads_arr = np.array(quads, dtype=np.int64)
    region = [np.tile(np.eye(len(_REGIONS))[0], (count, 1))]
    removed: list[int] = []
    joints: dict[str, np.ndarray] = {}
    axes: dict[str, dict[str, Any]] = {}
    new_quads: list[np.ndarray] = []

    def extrude(q: int, rings: list[tuple[np.ndarray, np.ndarray]], name: str) -> None:
        """Replace quad q by a tube through ``rings`` (center, half-size vector) + a cap.

        The first ring may be shared with the torso (``_FIRST_RING_SHARE``): the joint's
        falloff.
        """
        nonlocal count
        previous = quads_arr[q]
        corners = vertices[0][previous]
        signs = np.sign(corners - corners.mean(axis=0))
        own = np.eye(len(_REGIONS))[_REGIONS.index(name)]
        for k, (center, half) in enumerate(rings):
            ring = np.arange(count, count + 4)
            vertices.append(center + signs * half)
            share = _FIRST_RING_SHARE[name] if k == 0 else 1.0
            region.append(np.tile(share * own + (1 - share) * np.eye(len(_REGIONS))[0], (4, 1)))
            count += 4
            for i in range(4):
                j = (i + 1) % 4
                new_quads.append(np.array([previous[i], previous[j], ring[j], ring[i]]))
            previous = ring
        new_quads.append(previous.copy())
        removed.append(q)

    # Limbs: arms from the side faces, legs from the bottom face.
    for limb in LIMBS:
        axes_info = _LIMB_AXES[limb]
        d = axes_info["dir"]
        is_arm = limb.startswith("arm")
        upper, lower, half_u, half_l, half_end = shape.arm if is_arm else shape.leg
        # arms: x-face, y cell 1, z cell 3; legs: bottom face, x cell 0 or 2, y cell 1
        arm_cell = (0, int(d[0] > 0), 1, 3)
        q = where[arm_cell if is_arm else (2, 0, 2 * int(limb.endswith("R")), 1)]
        surface = vertices[0][quads_arr[q]].mean(axis=0)
        inset = _INSET * upper
        origin = surface - inset * d
        off = np.abs(1 - np.abs(d))  # the two axes across the limb
        rings = []
        for f in _UPPER_RINGS:
            s = inset + f * (upper - inset)
            rings.append((origin + s * d, off * (half_u if f < 1 else 0.93 * half_u)))
        for f in _LOWER_RINGS:
            half = half_l + (half_end - half_l) * f
            rings.append((origin + (upper + f * lower) * d, off * half))
        hand = 1.15 * half_end
        rings.append((origin + (upper + lower + 0.5 * hand) * d, off * hand))
        extrude(q, rings, limb)
        bones = axes_info["bones"]
        joints[bones[0]] = origin
        # The hinge sits towards the flexor side, so that the inner skin does not collapse:
        # on the source's skin, and at the same fraction of the limb's length on others.
        ref_upper, _, ref_half = (SOURCE_PROPORTIONS.arm if is_arm else SOURCE_PROPORTIONS.leg)[:3]
        shift = _HINGE_SHIFT * 0.93 * ref_half * upper / ref_upper
        joints[bones[1]] = origin + upper * d + shift * axes_info["bend"]
        axes[limb] = {
            "origin": origin,
            "dir": d,
            "upper": upper,
            "lower": lower,
            "radius": half_u,
            "joint_radius": 0.93 * half_u,
        }
    # Neck and head from the top face, centered.
    top = height
    neck, neck_half = shape.neck
    hw, hd, hl = shape.head
    head_rings = [
        (np.array([0, 0, top + 0.4 * neck]), np.array([neck_half, neck_half, 0])),
        (np.array([0, 0, top + neck]), np.array([neck_half, neck_half, 0])),
        (np.array([0, 0.05, top + neck + 0.3 * hl]), np.array([hw, hd, 0])),
        (np.array([0, 0.1, top + neck + 0.72 * hl]), np.array([hw, hd, 0])),
    ]
    extrude(where[(2, 1, 1, 1)], head_rings, "head")
    joints["head"] = np.array([0.0, 0.0, top - 0.05 * height])
    # Tail from the back face (-y), lowest row.
    tail_len, tail_half = shape.tail
    q = where[(1, 0, 0, 1)]  # y-face: cells (z, x); z cell 0, x cell 1
    root = vertices[0][quads_arr[q]].mean(axis=0)
    tail_rings = [
        (root + f * tail_len * np.array([0, -1, 0.25]), tail_half * (1 - 0.6 * f) * (_X + _Z))
        for f in (0.2, 0.45, 0.72, 1.0)
    ]
    extrude(q, tail_rings, "tail")
    joints["tail"] = root + 0.1 * _Y
    joints["pelvis"] = np.array([0.0, 0.0, 0.3 * height])
    joints["chest"] = np.array([0.0, 0.0, 0.55 * height])

    keep = np.setdiff1d(np.arange(len(quads_arr)), removed)
    return Cage(
        vertices=np.vstack(vertices),
        quads=np.vstack([quads_arr[keep], np.array(new_quads)]),
        region=np.vstack(region),
        joints=joints,
        axes=axes,
    )


def _round_box(
    box: np.ndarray, half_hip: float, half_top: float, half_depth: float, height: float
) -> np.ndarray:
    """Map points on the torso box onto a rounded box (the unit L4 sphere, rescaled)."""
    t = box[:, 2] / height
    half = np.column_stack(
        [
            (1 - t) * half_hip + t * half_top,
            np.full_like(t, half_depth),
            np.full_like(t, height / 2),
        ]
    )
    center = np.array([0.0, 0.0, height / 2])
    unit = (box - center) / half
    unit /= np.linalg.norm(unit, ord=4, axis=1, keepdims=True)
    return center + unit * half


# --------------------------------------------------------------------------------------
# Subdivision (linear operators, so that one topology serves both characters)
# --------------------------------------------------------------------------------------


def _edges(polygons: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (E, 2) of closed polygons (P, k) and each side's edge id."""
    k = polygons.shape[1]
    half = np.stack([polygons, np.roll(polygons, -1, axis=1)], axis=-1).reshape(-1, 2)
    unique, inverse = np.unique(np.sort(half, axis=1), axis=0, return_inverse=True)
    return unique, inverse.reshape(-1, k)


def catmull_clark(quads: np.ndarray, n_vertices: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """One Catmull-Clark step of a closed quad mesh, as a linear operator.

    Parameters
    ----------
    quads : (Q, 4) int, closed 2-manifold, consistently oriented
    n_vertices : number of vertices V

    Returns
    -------
    S : (V + E + Q, V) sparse; new vertices = S @ old vertices (vertex points, then edge
        points, then face points), rows sum to 1
    quads : (4Q, 4) int64, the refined quads, same orientation
    """
    Q = len(quads)
    edges, side = _edges(quads)
    E = len(edges)
    rows = np.repeat(np.arange(Q), 4)
    face_pts = sp.csr_matrix((np.full(4 * Q, 0.25), (rows, quads.ravel())), shape=(Q, n_vertices))
    edge_faces = sp.csr_matrix((np.ones(4 * Q), (side.ravel(), rows)), shape=(E, Q))
    ends = sp.csr_matrix(
        (np.ones(2 * E), (np.repeat(np.arange(E), 2), edges.ravel())), shape=(E, n_vertices)
    )
    edge_pts = 0.25 * ends + 0.25 * (edge_faces @ face_pts)
    vertex_faces = sp.csr_matrix((np.ones(4 * Q), (quads.ravel(), rows)), shape=(n_vertices, Q))
    vertex_edges = sp.csr_matrix(
        (np.ones(2 * E), (edges.ravel(), np.repeat(np.arange(E), 2))), shape=(n_vertices, E)
    )
    valence = np.asarray(vertex_edges.sum(axis=1)).ravel()
    inv = sp.diags(1.0 / valence)
    # v' = (F + 2R + (n - 3) v) / n with F, R the means of adjacent face points / edge midpoints
    vertex_pts = (
        inv @ inv @ (vertex_faces @ face_pts)
        + inv @ inv @ (vertex_edges @ ends)  # 2R/n = 2/n * (1/n) * sum of midpoints
        + sp.diags((valence - 3) / valence)
    )
    S = sp.vstack([vertex_pts, edge_pts, face_pts]).tocsr()
    e = n_vertices + side  # (Q, 4) edge point of side i (vertex i -> i+1)
    f = n_vertices + E + np.arange(Q)
    a = quads
    new = np.concatenate(
        [np.column_stack([a[:, i], e[:, i], f, e[:, (i - 1) % 4]]) for i in range(4)]
    )
    return S, new.astype(np.int64)


def midpoint(faces: np.ndarray, n_vertices: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """One midpoint (1-to-4) subdivision step of a triangle mesh, as a linear operator.

    Parameters
    ----------
    faces : (F, 3) int
    n_vertices : number of vertices V

    Returns
    -------
    M : (V + E, V) sparse; new vertices = M @ old vertices (old ones, then edge midpoints)
    faces : (4F, 3) int64
    """
    edges, side = _edges(faces)
    E = len(edges)
    mid = sp.csr_matrix(
        (np.full(2 * E, 0.5), (np.repeat(np.arange(E), 2), edges.ravel())), shape=(E, n_vertices)
    )
    M = sp.vstack([sp.identity(n_vertices, format="csr"), mid]).tocsr()
    m = n_vertices + side  # midpoint of side (v_i, v_i+1)
    a, b, c = faces.T
    new = np.concatenate(
        [
            np.column_stack([a, m[:, 0], m[:, 2]]),
            np.column_stack([b, m[:, 1], m[:, 0]]),
            np.column_stack([c, m[:, 2], m[:, 1]]),
            m,
        ]
    )
    return M, new.astype(np.int64)


def triangulate(quads: np.ndarray, *positions: np.ndarray) -> np.ndarray:
    """Split each quad along its shorter diagonal (summed over the given vertex sets).

    Parameters
    ----------
    quads : (Q, 4) int
    positions : one or more (V, 3) vertex arrays sharing the quads

    Returns
    -------
    (2Q, 3) int64 triangles, same orientation as the quads
    """
    ac = sum(np.linalg.norm(P[quads[:, 0]] - P[quads[:, 2]], axis=1) for P in positions)
    bd = sum(np.linalg.norm(P[quads[:, 1]] - P[quads[:, 3]], axis=1) for P in positions)
    split_ac = ac <= bd
    a, b, c, d = quads.T
    first = np.where(split_ac[:, None], np.column_stack([a, b, c]), np.column_stack([a, b, d]))
    second = np.where(split_ac[:, None], np.column_stack([a, c, d]), np.column_stack([b, c, d]))
    return np.vstack([first, second]).astype(np.int64)


def quad_centers(quads: np.ndarray, n_vertices: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """Split each quad into 4 triangles around a new vertex at its center, as an operator.

    Parameters
    ----------
    quads : (Q, 4) int, consistently oriented
    n_vertices : number of vertices V

    Returns
    -------
    C : (V + Q, V) sparse; new vertices = C @ old vertices (old ones, then quad centers,
        the mean of the 4 corners), rows sum to 1
    faces : (4Q, 3) int64 triangles, same orientation as the quads (twice the triangles
        of ``triangulate``, with no diagonal to choose)
    """
    Q = len(quads)
    centers = sp.csr_matrix(
        (np.full(4 * Q, 0.25), (np.repeat(np.arange(Q), 4), quads.ravel())), shape=(Q, n_vertices)
    )
    C = sp.vstack([sp.identity(n_vertices, format="csr"), centers]).tocsr()
    c = n_vertices + np.arange(Q)
    faces = np.concatenate(
        [np.column_stack([quads[:, i], quads[:, (i + 1) % 4], c]) for i in range(4)]
    )
    return C, faces.astype(np.int64)


# --------------------------------------------------------------------------------------
# Skeleton, animation, skinning
# --------------------------------------------------------------------------------------


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def skin_weights(region: np.ndarray, rest: np.ndarray, cage_: Cage, height: float) -> np.ndarray:
    """Smooth skinning weights of every vertex for every bone of ``PARTS``.

    Parameters
    ----------
    region : (V, R) float, the cage regions subdivided to the vertices (rows sum to 1)
    rest : (V, 3) float, rest positions (of the source, whose cage is ``cage_``)
    cage_ : the cage that gave ``rest`` (limb axes, joints)
    height : torso height of that character

    Returns
    -------
    (V, B) float64 weights, rows sum to 1. The torso splits into pelvis / chest by a
    smoothstep over the middle sixth of its height, each limb into its upper / lower bone by
    a smoothstep across the elbow / knee (half-width 0.8 joint radii); the regions (torso,
    head, tail, limbs) fade into each other through the cage: the torso's ring around an
    extrusion belongs to the torso, the extrusion's first ring (mostly) to it, and
    subdivision smooths that step into a B-spline falloff.
    """
    W = np.zeros((len(rest), len(PARTS)))
    chest = _smoothstep((0.5 - _WAIST) * height, (0.5 + _WAIST) * height, rest[:, 2])
    W[:, PARTS.index("pelvis")] = region[:, 0] * (1 - chest)
    W[:, PARTS.index("chest")] = region[:, 0] * chest
    W[:, PARTS.index("head")] = region[:, 1]
    W[:, PARTS.index("tail")] = region[:, 2]
    for r, limb in enumerate(LIMBS, start=3):
        ax = cage_.axes[limb]
        s = (rest - ax["origin"]) @ ax["dir"]
        h = _FALLOFF * ax["joint_radius"]
        lower = _smoothstep(ax["upper"] - h, ax["upper"] + h, s)
        upper_bone, lower_bone = _LIMB_AXES[limb]["bones"]
        W[:, PARTS.index(upper_bone)] = region[:, r] * (1 - lower)
        W[:, PARTS.index(lower_bone)] = region[:, r] * lower
    return W / W.sum(axis=1, keepdims=True)


def animation(frames: int, seed: int) -> dict[str, np.ndarray]:
    """Joint angles of every frame (degrees), the same for both characters.

    Parameters
    ----------
    frames : number of frames; the motion is one loop over them
    seed : seeds small changes of the phases and amplitudes of each joint's cycle

    Returns
    -------
    dict name -> (frames,) float64 degrees: ``pelvis.turn``, ``pelvis.tilt``, ``chest.turn``,
    ``chest.bend``, ``head.turn``, ``head.nod``, ``tail.sway``, ``tail.lift`` and, per limb
    L in ``LIMBS``, ``L.swing``, ``L.raise`` (shoulder / hip), ``L.bend`` (elbow / knee,
    0 = straight) and, for the arms, ``L.twist`` (forearm twist).
    """
    rng = np.random.default_rng(seed)
    phi = 2 * np.pi * np.arange(frames) / frames
    jitter = rng.uniform(-0.35, 0.35, size=16)
    amp = rng.uniform(0.9, 1.0, size=16)
    bend_amp = rng.uniform(0.97, 1.05, size=4)
    angles = {
        "pelvis.turn": 20 * amp[0] * np.sin(phi + jitter[0]),
        "pelvis.tilt": 8 * amp[1] * np.sin(2 * phi + jitter[1]),
        "chest.turn": 18 * amp[2] * np.sin(phi + 1.2 + jitter[2]),
        "chest.bend": 12 * amp[3] * np.sin(2 * phi + 0.5 + jitter[3]),
        "head.turn": 30 * amp[4] * np.sin(phi + 2.0 + jitter[4]),
        "head.nod": 15 * amp[5] * np.sin(2 * phi + jitter[5]),
        "tail.sway": 25 * amp[6] * np.sin(2 * phi + jitter[6]),
        "tail.lift": 15 * amp[7] * np.sin(phi + jitter[7]),
    }
    # Diagonal pairs move together, as in a walk: right arm with left leg.
    phases = {"arm_L": 0.0, "arm_R": np.pi, "leg_L": np.pi + 0.5, "leg_R": 0.5}
    for k, limb in enumerate(LIMBS):
        p = phi + phases[limb] + jitter[8 + k]
        kind = limb.split("_")[0]
        angles[f"{limb}.bend"] = _BEND_MAX_DEG[kind] * bend_amp[k] * 0.5 * (1 - np.cos(p))
        angles[f"{limb}.swing"] = 40 * np.sin(p + 0.6)
        angles[f"{limb}.raise"] = 15 * np.sin(2 * p)
        if kind == "arm":
            angles[f"{limb}.twist"] = TWIST_MAX_DEG * np.cos(p + 0.25 * jitter[12 + k])
    return angles


def key_frames(angles: dict[str, np.ndarray], count: int = 3) -> list[int]:
    """The default key frames: ``count`` strong poses spread over the animation.

    A pose's strength is the sum over the limbs of (bend / largest bend)^2 plus half of
    (twist / largest twist)^2; frames are picked greedily by strength, at least a quarter
    of the loop apart when possible. With the walk-like cycle that gives the two poses
    where each diagonal pair of limbs is most bent, and one in between: every limb is
    both nearly straight and strongly bent in some example.
    """
    frames = len(next(iter(angles.values())))
    count = min(count, frames)
    strength = np.zeros(frames)
    for limb in LIMBS:
        strength += (angles[f"{limb}.bend"] / _BEND_MAX_DEG[limb.split("_")[0]]) ** 2
        if f"{limb}.twist" in angles:
            strength += 0.5 * (angles[f"{limb}.twist"] / TWIST_MAX_DEG) ** 2
    order = np.argsort(-strength, kind="stable")
    gap = max(1, frames // 4)
    while True:
        chosen: list[int] = []
        for i in order:
            distance = [min(abs(i - j), frames - abs(i - j)) for j in chosen]
            if all(d >= gap for d in distance):
                chosen.append(int(i))
            if len(chosen) == count:
                return sorted(chosen)
        gap -= 1


def _local_rotations(angles: dict[str, np.ndarray], i: int) -> dict[str, Rotation]:
    """Each bone's rotation relative to its parent at frame i (rest-aligned axes).

    Positive angles: turn = about +z (up), tilt / bend / nod / lift = about +x; a limb's
    swing carries it forward (+y), its raise towards its ``side``, its bend folds the
    lower segment towards ``bend``.
    """
    a = {k: np.radians(v[i]) for k, v in angles.items()}

    def about(axis: np.ndarray, name: str) -> Rotation:
        return Rotation.from_rotvec(a[name] * axis)

    rot = {
        "pelvis": about(_Z, "pelvis.turn") * about(_X, "pelvis.tilt"),
        "chest": about(_Z, "chest.turn") * about(_X, "chest.bend"),
        "head": about(_Z, "head.turn") * about(_X, "head.nod"),
        "tail": about(_Z, "tail.sway") * about(_X, "tail.lift"),
    }
    for limb in LIMBS:
        ax = _LIMB_AXES[limb]
        d = ax["dir"]
        upper, lower = ax["bones"]
        swing = about(np.cross(d, _Y), f"{limb}.swing")
        rot[upper] = swing * about(np.cross(d, ax["side"]), f"{limb}.raise")
        rot[lower] = about(np.cross(d, ax["bend"]), f"{limb}.bend")
    return rot


def forward_kinematics(
    joints: dict[str, np.ndarray], local: dict[str, Rotation]
) -> tuple[np.ndarray, np.ndarray]:
    """World rotations and translations of the bones: x -> R_b x + t_b.

    Parameters
    ----------
    joints : bone name -> (3,) rest pivot
    local : bone name -> rotation relative to the parent, about the bone's pivot

    Returns
    -------
    quaternions : (B, 4) float64 scalar-first unit quaternions of R_b, in ``PARTS`` order
    translations : (B, 3) float64 t_b
    """
    world: dict[str, tuple[Rotation, np.ndarray]] = {}
    for bone in PARTS:  # parents come before children in PARTS
        parent = PARENT[bone]
        pivot = joints[bone]
        if parent is None:
            R, moved = local[bone], pivot
        else:
            Rp, tp = world[parent]
            R, moved = Rp * local[bone], Rp.apply(pivot) + tp
        world[bone] = (R, moved - R.apply(pivot))
    quats = np.array([world[b][0].as_quat(scalar_first=True) for b in PARTS])
    trans = np.array([world[b][1] for b in PARTS])
    return quats, trans


def _qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) scalar-first quaternions."""
    pw, pv = p[..., :1], p[..., 1:]
    qw, qv = q[..., :1], q[..., 1:]
    w = pw * qw - np.sum(pv * qv, axis=-1, keepdims=True)
    v = pw * qv + qw * pv + np.cross(pv, qv)
    return np.concatenate([w, v], axis=-1)


def dual_quaternion_skinning(
    rest: np.ndarray, weights: np.ndarray, quats: np.ndarray, trans: np.ndarray
) -> np.ndarray:
    """Pose rest vertices by dual-quaternion skinning (Kavan et al. 2007).

    Parameters
    ----------
    rest : (V, 3) float, rest positions
    weights : (V, B) float, rows sum to 1
    quats : (B, 4) unit quaternions (scalar first) of the bones' world rotations
    trans : (B, 3) the bones' world translations

    Returns
    -------
    (V, 3) float64 posed positions
    """
    dual = 0.5 * _qmul(np.concatenate([np.zeros((len(trans), 1)), trans], axis=1), quats)
    pivot = np.argmax(weights, axis=1)
    hemisphere = np.where(quats @ quats.T < 0, -1.0, 1.0)  # (B, B)
    w = weights * hemisphere[pivot]  # blend on the pivot bone's side: shortest paths
    b0 = w @ quats
    be = w @ dual
    norm = np.sqrt(np.sum(b0 * b0, axis=1, keepdims=True))
    b0, be = b0 / norm, be / norm
    w0, v0 = b0[:, :1], b0[:, 1:]
    we, ve = be[:, :1], be[:, 1:]
    t = 2 * (w0 * ve - we * v0 + np.cross(v0, ve))
    uv = np.cross(v0, rest)
    rotated = rest + 2 * w0 * uv + 2 * np.cross(v0, uv)
    return rotated + t


# --------------------------------------------------------------------------------------
# Characteristic deformation (in the rest frame of the bone)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LimbCoordinates:
    """Rest-frame coordinates of one limb's vertices, and its own-deformation profiles.

    Attributes
    ----------
    limb : name in ``LIMBS``
    index : (n,) int, the vertices the limb's region touches
    mask : (n, 1) float, the limb's share of each (1 inside, fading at the torso)
    axial : (n, 3) float, origin + s d: each vertex's foot on the straight rest axis
    radial : (n, 3) float, the offset from the axis (normal to d)
    across : (n, 3) float, d x radial: the radial offset turned by 90 degrees about d
    radius_profile : (n,) float, the radial scale per unit of bend: +BULGE x bump x lobe
        on the upper segment (source), -CREASE x ring at the joint (target)
    twist_profile : (n,) float, the share of the forearm twist (0 at the elbow, 1 at
        the wrist and beyond); zeros on the legs
    """

    limb: str
    index: np.ndarray
    mask: np.ndarray
    axial: np.ndarray
    radial: np.ndarray
    across: np.ndarray
    radius_profile: np.ndarray
    twist_profile: np.ndarray


def limb_coordinates(
    rest: np.ndarray, region: np.ndarray, cage_: Cage, *, kind: str
) -> list[LimbCoordinates]:
    """Measure every limb's vertices in its rest frame, with the character's profiles.

    Parameters
    ----------
    rest : (V, 3) float, the character's rest positions
    region : (V, R) float, subdivided cage regions (masks each limb)
    cage_ : the character's cage (limb axes)
    kind : "source" (muscle bulge on upper segments, forearm twist near the wrist) or
        "target" (inward crease ring at elbows / knees, forearm twist along the forearm)

    Returns
    -------
    one ``LimbCoordinates`` per limb of ``LIMBS``
    """
    if kind not in ("source", "target"):
        raise ValueError(f"kind must be 'source' or 'target', got {kind!r}")
    out = []
    for r, limb in enumerate(LIMBS, start=3):
        ax = cage_.axes[limb]
        d, L_u, L_l = ax["dir"], ax["upper"], ax["lower"]
        index = np.flatnonzero(region[:, r] > 1e-12)
        rel = rest[index] - ax["origin"]
        s = rel @ d
        radial = rel - s[:, None] * d
        if kind == "source":  # a muscle on the upper segment, biggest on the front
            u = s / L_u
            bump = np.where((u > 0.2) & (u < 0.85), np.sin(np.pi * (u - 0.2) / 0.65) ** 2, 0.0)
            rho = np.linalg.norm(radial, axis=1)
            front = radial @ _Y / np.maximum(rho, 1e-12)  # biceps, quadriceps
            profile = BULGE * bump * (0.5 + 0.25 * (1 + front))
        else:  # a ring folding in at the joint
            width = 0.75 * ax["joint_radius"]
            profile = -CREASE * np.exp(-(((s - L_u) / width) ** 2))
        twist = np.zeros(len(index))
        if limb.startswith("arm"):
            u_l = (s - L_u) / L_l
            twist = _smoothstep(0.35, 1.0, u_l) if kind == "source" else _smoothstep(0, 1, u_l)
        out.append(
            LimbCoordinates(
                limb=limb,
                index=index,
                mask=region[index, r : r + 1],
                axial=ax["origin"] + s[:, None] * d,
                radial=radial,
                across=np.cross(d, radial),
                radius_profile=profile,
                twist_profile=twist,
            )
        )
    return out


def own_deformation(
    rest: np.ndarray,
    limbs: list[LimbCoordinates],
    angles: dict[str, np.ndarray],
    i: int,
    *,
    twist_sign: float = 1.0,
) -> np.ndarray:
    """A character's own deformation at frame i, applied to its rest positions.

    Each limb vertex is scaled away from (or towards) the limb's rest axis by
    1 + profile x bend (bend = joint angle / largest joint angle) and turned about the
    axis by twist_sign x twist angle x twist share; then skinning carries it along.

    Parameters
    ----------
    rest : (V, 3) float, the character's rest positions
    limbs : the character's ``limb_coordinates``
    angles : joint angles of the animation, see ``animation``
    i : frame index
    twist_sign : +1, or -1 for a forearm twisting the other way

    Returns
    -------
    (V, 3) float64 deformed rest positions, to be skinned.
    """
    out = rest.copy()
    for L in limbs:
        bend = angles[f"{L.limb}.bend"][i] / _BEND_MAX_DEG[L.limb.split("_")[0]]
        scale = 1 + bend * L.radius_profile
        twist = angles.get(f"{L.limb}.twist")
        angle = twist_sign * np.radians(twist[i]) * L.twist_profile if twist is not None else 0
        c, sn = np.cos(angle), np.sin(angle)
        # Rodrigues about the axis d; radial is normal to d
        turned = L.radial * (scale * c)[:, None] + L.across * (scale * sn)[:, None]
        out[L.index] += L.mask * (L.axial + turned - rest[L.index])
    return out


# --------------------------------------------------------------------------------------
# The creature
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Creature:
    """The synthetic source / target pair with the target's ground truth.

    Attributes
    ----------
    source_ref : Mesh, the source at rest (straight limbs, arms out)
    source : Frames[Vertices], (V, 3) source positions of frames 0..n-1
    target : Mesh, the target at rest; same ``faces`` as ``source_ref``
    truth : Frames[Vertices], the target's ground-truth animation, frames 0..n-1
    examples : Frames[Vertices], ``truth`` at the key frames only
    labels : (F,) int64, ground-truth part of each face, an index into ``parts``
    parts : the bone names
    key_frames : the frame numbers of ``examples``
    weights : (V, B) float64 skinning weights of both characters
    angles : name -> (n,) joint angles in degrees, see ``animation``
    joints : {"source": {bone: (3,)}, "target": {...}} rest pivots of the bones
    """

    source_ref: Mesh
    source: Frames[Vertices]
    target: Mesh
    truth: Frames[Vertices]
    examples: Frames[Vertices]
    labels: np.ndarray
    parts: tuple[str, ...]
    key_frames: tuple[int, ...]
    weights: np.ndarray
    angles: dict[str, np.ndarray]
    joints: dict[str, dict[str, np.ndarray]]


class CreatureError(ValueError):
    """A parameter of the synthetic creature is out of range (names the parameter)."""


def _check_int(name: str, value: object, low: int, high: int | None) -> None:
    """Raise ``CreatureError`` unless ``value`` is an integer in [low, high]."""
    is_int = isinstance(value, int | np.integer) and not isinstance(value, bool)
    if not is_int or value < low or (high is not None and value > high):  # type: ignore[operator]
        bounds = f"{low}..{high}" if high is not None else f">= {low}"
        raise CreatureError(
            f"synthetic.creature: {name} must be an integer {bounds}, got {value!r}"
        )


def _template(resolution: int, subdivide: int, split: str = "diagonal") -> dict[str, Any]:
    """Both characters' cages refined to the final shared triangle mesh."""
    cages = {"source": cage(SOURCE_PROPORTIONS), "target": cage(TARGET_PROPORTIONS)}
    quads = cages["source"].quads
    if not np.array_equal(quads, cages["target"].quads):  # pragma: no cover - a bug
        raise RuntimeError("source and target cages differ in topology")
    n = len(cages["source"].vertices)
    S = sp.identity(n, format="csr")
    for _ in range(resolution):
        step, quads = catmull_clark(quads, S.shape[0])
        S = (step @ S).tocsr()
    if split == "center":
        step, faces = quad_centers(quads, S.shape[0])
        S = (step @ S).tocsr()
    else:
        rest = {k: S @ c.vertices for k, c in cages.items()}
        faces = triangulate(quads, *rest.values())
    for _ in range(subdivide):
        step, faces = midpoint(faces, S.shape[0])
        S = (step @ S).tocsr()
    rest = {k: S @ c.vertices for k, c in cages.items()}
    region = S @ cages["source"].region
    return {"cages": cages, "faces": faces, "rest": rest, "region": region}


@dataclass(frozen=True, eq=False)
class Poser:
    """Poses one character at any frame on demand: the loader of a lazy creature.

    Calling it with a frame index returns the same array, bit for bit, as the eager
    creature holds for that frame (it is the same computation); nothing is cached.

    Attributes
    ----------
    rest : (V, 3) float64, the character's rest positions
    weights : (V, B) float64, skinning weights
    joints : bone name -> (3,) rest pivot of the character's bones
    angles : the animation's joint angles, see ``animation``
    limbs : the character's ``limb_coordinates``, or None for the skeleton alone
    twist_sign : +1, or -1 for forearms twisting the other way
    """

    rest: np.ndarray
    weights: np.ndarray
    joints: dict[str, np.ndarray]
    angles: dict[str, np.ndarray]
    limbs: list[LimbCoordinates] | None
    twist_sign: float = 1.0

    def __call__(self, i: int) -> np.ndarray:
        """(V, 3) float64 positions of frame ``i`` (0 <= i < frames)."""
        quats, trans = forward_kinematics(self.joints, _local_rotations(self.angles, i))
        shaped = self.rest
        if self.limbs is not None:
            shaped = own_deformation(
                self.rest, self.limbs, self.angles, i, twist_sign=self.twist_sign
            )
        return dual_quaternion_skinning(shaped, self.weights, quats, trans)

    def frames(self, count: int, *, lazy: bool) -> Frames[Vertices]:
        """Frames 0..count-1: posed now (``lazy=False``) or on each access (``lazy=True``)."""
        if lazy:
            return Frames(loaders={i: partial(self, i) for i in range(count)})
        return Frames({i: self(i) for i in range(count)})


SPLITS = ("diagonal", "center")
"""How the subdivided quads become triangles, see ``creature``."""


def creature(
    *,
    seed: int = 0,
    frames: int = 24,
    examples: list[int] | None = None,
    resolution: int = 2,
    twist: str = "same",
    subdivide: int = 0,
    characteristic: bool = True,
    split: str = "diagonal",
    lazy: bool = False,
) -> Creature:
    """Build the synthetic creature (see the module text).

    Parameters
    ----------
    seed : seeds the phases and amplitudes of the joints' cycles; same seed, same output
        (bit for bit)
    frames : number of animation frames n >= 2, numbered 0..n-1; one motion loop
    examples : key frames of the examples; None = 3 strong poses spread over the loop
    resolution : Catmull-Clark levels of the cage, 1..5 (faces = 7232 * 4^(resolution-2))
    twist : "same" (the target's forearms twist the source's way) or "opposite"
    subdivide : extra 1-to-4 midpoint subdivisions of the triangles (flat; for scale tests)
    characteristic : False poses both characters by the skeleton alone (no bulge, crease
        or own twist): what remains of deformation transfer's error is then due to the
        proportions alone (an error budget)
    split : "diagonal" cuts each subdivided quad along its shorter diagonal (2 triangles);
        "center" adds a vertex at its center (4 triangles: twice the faces, e.g. 231,424
        at resolution 4, for scale tests between the powers of 4)
    lazy : True: ``source``, ``truth`` and ``examples`` pose a frame each time it is
        read (``Poser``), so that a long animation of a big mesh is never all in memory;
        the values are identical to the eager ones

    Returns
    -------
    Creature
    """
    _check_int("frames", frames, 2, None)
    _check_int("resolution", resolution, 1, 5)
    _check_int("subdivide", subdivide, 0, 4)
    _check_int("seed", seed, 0, None)
    if twist not in ("same", "opposite"):
        raise CreatureError(
            f"synthetic.creature: twist must be 'same' or 'opposite', got {twist!r}"
        )
    if split not in SPLITS:
        raise CreatureError(
            f"synthetic.creature: split must be 'diagonal' or 'center', got {split!r}"
        )
    angles = animation(frames, seed)
    if examples is None:
        keys = key_frames(angles)
    else:
        if any(isinstance(k, bool) or not isinstance(k, int | np.integer) for k in examples):
            raise CreatureError(
                f"synthetic.creature: examples must be frame numbers, got {examples!r}"
            )
        keys = sorted({int(k) for k in examples})
        bad = [k for k in examples if not 0 <= int(k) < frames]
        if bad:
            raise CreatureError(
                f"synthetic.creature: example frame {bad[0]} is outside 0..{frames - 1}"
            )
        if not keys:
            raise CreatureError("synthetic.creature: examples must name at least one frame")

    t = _template(resolution, subdivide, split)
    cages, faces, rest, region = t["cages"], t["faces"], t["rest"], t["region"]
    weights = skin_weights(region, rest["source"], cages["source"], SOURCE_PROPORTIONS.torso[3])
    labels = np.argmax(weights[faces].mean(axis=1), axis=1).astype(np.int64)
    sign = {"source": 1.0, "target": 1.0 if twist == "same" else -1.0}
    posers = {
        who: Poser(
            rest=rest[who],
            weights=weights,
            joints=cages[who].joints,
            angles=angles,
            limbs=limb_coordinates(rest[who], region, cages[who], kind=who)
            if characteristic
            else None,
            twist_sign=sign[who],
        )
        for who in ("source", "target")
    }
    truth = posers["target"].frames(frames, lazy=lazy)
    return Creature(
        source_ref=Mesh(rest["source"], faces, f"synthetic source (seed {seed})"),
        source=posers["source"].frames(frames, lazy=lazy),
        target=Mesh(rest["target"], faces, f"synthetic target (seed {seed}, twist {twist})"),
        truth=truth,
        examples=truth.select(keys),
        labels=labels,
        parts=PARTS,
        key_frames=tuple(keys),
        weights=weights,
        angles=angles,
        joints={k: dict(c.joints) for k, c in cages.items()},
    )


@node(
    "synthetic.creature",
    version=1,
    outputs={
        "source_ref": Mesh,
        "source": Frames[Vertices],
        "target": Mesh,
        "truth": Frames[Vertices],
        "examples": Frames[Vertices],
        "labels": Labels,
    },
)
def synthetic_creature(
    *,
    seed: Annotated[int, "seeds the phases and amplitudes of the joint cycles"] = 0,
    frames: Annotated[int, "number of animation frames, numbered 0..frames-1"] = 24,
    examples: Annotated[
        list[int] | None, "key frames of the examples; none = 3 strong poses spread out"
    ] = None,
    resolution: Annotated[int, "Catmull-Clark levels, 1..5 (2 = 7.2k faces, x4 per level)"] = 2,
    twist: Annotated[str, "'same' or 'opposite': the target forearm twists the other way"] = "same",
    subdivide: Annotated[int, "extra 1-to-4 midpoint subdivisions (scale benchmark)"] = 0,
    characteristic: Annotated[
        bool, "false: skeleton only, no bulge / crease / own twist (error budgets)"
    ] = True,
    split: Annotated[str, "'diagonal' (2 triangles per quad) or 'center' (4, scale tests)"] = (
        "diagonal"
    ),
) -> dict[str, Any]:
    """The built-in synthetic creature: source animation, target, ground truth, examples.

    A two-armed, two-legged creature with a head and a tail whose source and target share
    connectivity and skeleton animation but differ in proportions and in characteristic
    deformation (source: muscle bulges, wrist twist; target: joint creases, forearm
    twist). See ``ebdt.nodes.synthetic``. The animations are posed one frame at a time
    as the runner stores them (``lazy=True``).
    """
    c = creature(
        seed=seed,
        frames=frames,
        examples=examples,
        resolution=resolution,
        twist=twist,
        subdivide=subdivide,
        characteristic=characteristic,
        split=split,
        lazy=True,
    )
    return {
        "source_ref": c.source_ref,
        "source": c.source,
        "target": c.target,
        "truth": c.truth,
        "examples": c.examples,
        "labels": c.labels,
    }
