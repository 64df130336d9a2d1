"""The two characters' shapes: parts, proportions and the quad cage of the creature.

One coarse quad cage (a torso box with the limbs, the neck-and-head and the tail extruded
from its faces, one ring of the cage at every joint) per character; both cages share one
topology and differ in proportions (``SOURCE_PROPORTIONS``, ``TARGET_PROPORTIONS``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ebdt.runner.types import port_type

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
    builder = _CageBuilder(*_box(shape))
    joints: dict[str, np.ndarray] = {}
    axes: dict[str, dict[str, Any]] = {}
    for limb in LIMBS:  # arms from the side faces, legs from the bottom face
        _add_limb(builder, shape, limb, joints, axes)
    _add_head_and_tail(builder, shape, joints)
    keep = np.setdiff1d(np.arange(len(builder.quads)), builder.removed)
    return Cage(
        vertices=np.vstack(builder.vertices),
        quads=np.vstack([builder.quads[keep], np.array(builder.new_quads)]),
        region=np.vstack(builder.region),
        joints=joints,
        axes=axes,
    )


def _box(shape: Proportions) -> tuple[np.ndarray, np.ndarray, dict[tuple[int, ...], int]]:
    """The torso box: its rounded surface lattice points (B, 3), its quads (Q, 4) and
    ``where[(axis, side, i, j)]`` = the quad of cell (i, j) on that face of the box."""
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
    quads: list[np.ndarray] = []
    where: dict[tuple[int, ...], int] = {}
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        for side in (0, 1):
            grid_i, grid_j = np.meshgrid(np.arange(n[b] - 1), np.arange(n[c] - 1), indexing="ij")
            ii, jj = grid_i.ravel(), grid_j.ravel()
            corners = []
            for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                idx: list[Any] = [None, None, None]
                idx[a] = np.full_like(ii, side * (n[a] - 1))
                idx[b], idx[c] = ii + di, jj + dj
                corners.append(index[idx[0], idx[1], idx[2]])
            face = np.column_stack(corners)
            if side == 0:
                face = face[:, ::-1]  # outward normal is -e_a
            for k, (i, j) in enumerate(zip(ii, jj, strict=True)):
                where[(a, side, int(i), int(j))] = len(quads) + k
            quads.extend(face)
    rounded = _round_box(box, x_hip[-1], x_top[-1], ys[-1], height)
    return rounded, np.array(quads, dtype=np.int64), where


class _CageBuilder:
    """The cage being grown: the box, then one extruded tube per limb, head and tail."""

    def __init__(
        self, box: np.ndarray, quads: np.ndarray, where: dict[tuple[int, ...], int]
    ) -> None:
        self.vertices = [box]
        self.quads, self.where = quads, where
        self.count = len(box)
        self.region = [np.tile(np.eye(len(_REGIONS))[0], (self.count, 1))]
        self.removed: list[int] = []
        self.new_quads: list[np.ndarray] = []

    def center(self, q: int) -> np.ndarray:
        """(3,) the centre of box quad ``q``."""
        return self.vertices[0][self.quads[q]].mean(axis=0)

    def extrude(self, q: int, rings: list[tuple[np.ndarray, np.ndarray]], name: str) -> None:
        """Replace quad q by a tube through ``rings`` (center, half-size vector) + a cap.

        The first ring may be shared with the torso (``_FIRST_RING_SHARE``): the joint's
        falloff.
        """
        previous = self.quads[q]
        corners = self.vertices[0][previous]
        signs = np.sign(corners - corners.mean(axis=0))
        own = np.eye(len(_REGIONS))[_REGIONS.index(name)]
        for k, (center, half) in enumerate(rings):
            ring = np.arange(self.count, self.count + 4)
            self.vertices.append(center + signs * half)
            share = _FIRST_RING_SHARE[name] if k == 0 else 1.0
            torso = np.eye(len(_REGIONS))[0]
            self.region.append(np.tile(share * own + (1 - share) * torso, (4, 1)))
            self.count += 4
            for i in range(4):
                j = (i + 1) % 4
                self.new_quads.append(np.array([previous[i], previous[j], ring[j], ring[i]]))
            previous = ring
        self.new_quads.append(previous.copy())
        self.removed.append(q)


def _add_limb(
    builder: _CageBuilder,
    shape: Proportions,
    limb: str,
    joints: dict[str, np.ndarray],
    axes: dict[str, dict[str, Any]],
) -> None:
    """Extrude one limb (rings along its rest direction) and record its joints and axes."""
    axes_info = _LIMB_AXES[limb]
    d = axes_info["dir"]
    is_arm = limb.startswith("arm")
    upper, lower, half_u, half_l, half_end = shape.arm if is_arm else shape.leg
    # arms: x-face, y cell 1, z cell 3; legs: bottom face, x cell 0 or 2, y cell 1
    arm_cell = (0, int(d[0] > 0), 1, 3)
    q = builder.where[arm_cell if is_arm else (2, 0, 2 * int(limb.endswith("R")), 1)]
    inset = _INSET * upper
    origin = builder.center(q) - inset * d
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
    builder.extrude(q, rings, limb)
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


def _add_head_and_tail(
    builder: _CageBuilder, shape: Proportions, joints: dict[str, np.ndarray]
) -> None:
    """Extrude the neck and head (top face) and the tail (back face); the torso's joints."""
    height = top = shape.torso[3]
    neck, neck_half = shape.neck
    hw, hd, hl = shape.head
    head_rings = [
        (np.array([0, 0, top + 0.4 * neck]), np.array([neck_half, neck_half, 0])),
        (np.array([0, 0, top + neck]), np.array([neck_half, neck_half, 0])),
        (np.array([0, 0.05, top + neck + 0.3 * hl]), np.array([hw, hd, 0])),
        (np.array([0, 0.1, top + neck + 0.72 * hl]), np.array([hw, hd, 0])),
    ]
    builder.extrude(builder.where[(2, 1, 1, 1)], head_rings, "head")
    joints["head"] = np.array([0.0, 0.0, top - 0.05 * height])
    # Tail from the back face (-y), lowest row.
    tail_len, tail_half = shape.tail
    q = builder.where[(1, 0, 0, 1)]  # y-face: cells (z, x); z cell 0, x cell 1
    root = builder.center(q)
    tail_rings = [
        (root + f * tail_len * np.array([0, -1, 0.25]), tail_half * (1 - 0.6 * f) * (_X + _Z))
        for f in (0.2, 0.45, 0.72, 1.0)
    ]
    builder.extrude(q, tail_rings, "tail")
    joints["tail"] = root + 0.1 * _Y
    joints["pelvis"] = np.array([0.0, 0.0, 0.3 * height])
    joints["chest"] = np.array([0.0, 0.0, 0.55 * height])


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
