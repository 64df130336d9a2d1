"""The shared skeleton animation: joint angles, forward kinematics, dual-quaternion skinning.

Both characters are posed by the same joint angles every frame, each with its own bone
lengths; skinning weights fall off smoothly across narrow joints so that every part has
a rigid core.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ebdt.nodes.synthetic.shape import (
    _BEND_MAX_DEG,
    _FALLOFF,
    _LIMB_AXES,
    _WAIST,
    _X,
    _Y,
    _Z,
    LIMBS,
    PARENT,
    PARTS,
    TWIST_MAX_DEG,
    Cage,
)

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation


def smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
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
    chest = smoothstep((0.5 - _WAIST) * height, (0.5 + _WAIST) * height, rest[:, 2])
    W[:, PARTS.index("pelvis")] = region[:, 0] * (1 - chest)
    W[:, PARTS.index("chest")] = region[:, 0] * chest
    W[:, PARTS.index("head")] = region[:, 1]
    W[:, PARTS.index("tail")] = region[:, 2]
    for r, limb in enumerate(LIMBS, start=3):
        ax = cage_.axes[limb]
        s = (rest - ax["origin"]) @ ax["dir"]
        h = _FALLOFF * ax["joint_radius"]
        lower = smoothstep(ax["upper"] - h, ax["upper"] + h, s)
        upper_bone, lower_bone = _LIMB_AXES[limb]["bones"]
        W[:, PARTS.index(upper_bone)] = region[:, r] * (1 - lower)
        W[:, PARTS.index(lower_bone)] = region[:, r] * lower
    return W / W.sum(axis=1, keepdims=True)


def animation(
    frames: int, seed: int, ranges: dict[str, float] | None = None
) -> dict[str, np.ndarray]:
    """Joint angles of every frame (degrees), the same for both characters.

    Parameters
    ----------
    frames : number of frames; the motion is one loop over them
    seed : seeds small changes of the phases and amplitudes of each joint's cycle
    ranges : channel name -> amplitude scale, and per limb L ``L.phase`` (radians added to
        its cycle's phase) and ``L.cycles`` (cycles per loop) (``variety``); None: the
        default ranges, the walk's phases, one cycle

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
        if ranges is not None:  # variety: the limb's own phase and number of cycles
            shift, cycles = ranges.get(f"{limb}.phase", 0.0), ranges.get(f"{limb}.cycles", 1.0)
            p = cycles * phi + phases[limb] + jitter[8 + k] + shift
        kind = limb.split("_")[0]
        angles[f"{limb}.bend"] = _BEND_MAX_DEG[kind] * bend_amp[k] * 0.5 * (1 - np.cos(p))
        angles[f"{limb}.swing"] = 40 * np.sin(p + 0.6)
        angles[f"{limb}.raise"] = 15 * np.sin(2 * p)
        if kind == "arm":
            angles[f"{limb}.twist"] = TWIST_MAX_DEG * np.cos(p + 0.25 * jitter[12 + k])
    if ranges is not None:
        angles = {name: ranges.get(name, 1.0) * value for name, value in angles.items()}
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
    from scipy.spatial.transform import Rotation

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
