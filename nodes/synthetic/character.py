"""Each character's own deformation, in the rest frame of its bones.

The source bulges its upper arms and thighs as the joint bends and twists its forearm
near the wrist; the target creases inward at elbows and knees and spreads the twist
along the whole forearm (``twist_sign`` -1: the other way).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ebdt.nodes.synthetic.motion import smoothstep
from ebdt.nodes.synthetic.shape import (
    _BEND_MAX_DEG,
    _Y,
    BULGE,
    CREASE,
    LIMBS,
    Cage,
)
from ebdt.nodes.synthetic.variety import LimbStyle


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
    bend_twist : (n,) float or None, radians of own twist about the axis per unit of bend
        (``variety``'s twist style; None: none)
    """

    limb: str
    index: np.ndarray
    mask: np.ndarray
    axial: np.ndarray
    radial: np.ndarray
    across: np.ndarray
    radius_profile: np.ndarray
    twist_profile: np.ndarray
    bend_twist: np.ndarray | None = None


def _styled_profiles(
    style: LimbStyle, s: np.ndarray, ax: dict[str, Any], kind: str, limb: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(radius_profile, twist_profile, bend_twist) of a ``variety`` limb style.

    ``s`` is each vertex's position along the rest axis; ``ax`` the limb's axes entry.
    """
    L_u, L_l = float(ax["upper"]), float(ax["lower"])
    u = s / L_u if style.segment == "upper" else (s - L_u) / L_l  # along the segment
    radius = np.zeros(len(s))
    bend_twist = None
    if style.kind == "bulge":
        lo = style.place - 0.3
        inside = (u > lo) & (u < lo + 0.6)
        radius = (
            style.sign * style.amount * np.where(inside, np.sin(np.pi * (u - lo) / 0.6) ** 2, 0)
        )
    elif style.kind == "crease":
        width = 0.75 * float(ax["joint_radius"])
        centre = L_u + style.place * float(ax["joint_radius"])
        radius = style.sign * style.amount * np.exp(-(((s - centre) / width) ** 2))
    else:  # twist: ramps up over the segment (and back down before the elbow / knee)
        share = smoothstep(style.place, 0.8 if style.segment == "upper" else 1.0, u)
        if style.segment == "upper":
            share = share * (1 - smoothstep(0.8, 1.0, u))
        bend_twist = style.sign * style.amount * share
    twist = np.zeros(len(s))
    if limb.startswith("arm"):
        u_l = (s - L_u) / L_l
        twist = smoothstep(0.35, 1.0, u_l) if kind == "source" else smoothstep(0, 1, u_l)
        twist = style.forearm_sign * twist
    return radius, twist, bend_twist


def limb_coordinates(
    rest: np.ndarray,
    region: np.ndarray,
    cage_: Cage,
    *,
    kind: str,
    styles: dict[str, LimbStyle] | None = None,
) -> list[LimbCoordinates]:
    """Measure every limb's vertices in its rest frame, with the character's profiles.

    Parameters
    ----------
    rest : (V, 3) float, the character's rest positions
    region : (V, R) float, subdivided cage regions (masks each limb)
    cage_ : the character's cage (limb axes)
    kind : "source" (muscle bulge on upper segments, forearm twist near the wrist) or
        "target" (inward crease ring at elbows / knees, forearm twist along the forearm)
    styles : limb -> ``variety.LimbStyle``: that own deformation instead of the kind's
        (the forearm twist keeps the kind's distribution, with the style's sign)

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
        bend_twist = None
        if styles is not None:
            profile, twist, bend_twist = _styled_profiles(styles[limb], s, ax, kind, limb)
        elif kind == "source":  # a muscle on the upper segment, biggest on the front
            u = s / L_u
            bump = np.where((u > 0.2) & (u < 0.85), np.sin(np.pi * (u - 0.2) / 0.65) ** 2, 0.0)
            rho = np.linalg.norm(radial, axis=1)
            front = radial @ _Y / np.maximum(rho, 1e-12)  # biceps, quadriceps
            profile = BULGE * bump * (0.5 + 0.25 * (1 + front))
        else:  # a ring folding in at the joint
            width = 0.75 * ax["joint_radius"]
            profile = -CREASE * np.exp(-(((s - L_u) / width) ** 2))
        if styles is None:
            twist = np.zeros(len(index))
            if limb.startswith("arm"):
                u_l = (s - L_u) / L_l
                twist = smoothstep(0.35, 1.0, u_l) if kind == "source" else smoothstep(0, 1, u_l)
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
                bend_twist=bend_twist,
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
        if L.bend_twist is not None:  # variety's own twist, driven by the bend
            angle = angle + bend * L.bend_twist
        c, sn = np.cos(angle), np.sin(angle)
        # Rodrigues about the axis d; radial is normal to d
        turned = L.radial * (scale * c)[:, None] + L.across * (scale * sn)[:, None]
        out[L.index] += L.mask * (L.axial + turned - rest[L.index])
    return out
