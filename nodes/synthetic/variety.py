"""Per-seed variety of the creature: a broader ground truth that a method cannot be tuned to.

``variety(seed)`` draws, from its own random stream (independent of the animation's), a
whole family of creatures around the default one:

- **proportions** of the source and of the target, independently: torso, limb lengths and
  thicknesses, neck, head and tail;
- **characteristic deformations**, per limb and per character independently, each of
  one of three kinds with a random sign, placement and amount (in the bone's rest frame,
  driven by the bend of the limb's elbow / knee, as the default ones):

  - ``bulge``: a muscle on the upper or lower segment swells (+) or flattens (−);
  - ``crease``: a ring at the joint folds in (−) or puffs out (+), shifted along the limb;
  - ``twist``: part of the segment twists about its axis as the joint bends;

  and the arms' animated forearm twist is taken by the target the source's way or the
  other way;
- **animation ranges**: every joint channel's amplitude scaled (the body's turn up to 3x),
  each limb's cycle shifted out of the walk's phase and, for some, run twice per loop;
- the **number of frames**, 24–36 (a suggestion: ``synthetic.creature``'s ``frames``).

The example frames stay the generator's own choice (``motion.key_frames``: the strongest
poses, spread out), never a method's. ``synthetic.creature(variety=True)`` uses it; the
default creature (``variety=False``) is unchanged, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ebdt.nodes.synthetic.shape import LIMBS, SOURCE_PROPORTIONS, Proportions

KINDS: tuple[str, ...] = ("bulge", "crease", "twist")
"""The kinds of characteristic deformation a limb may have."""

FRAMES = (24, 36)
"""Range of the number of frames (inclusive)."""

_STREAM = 0x11_5EED
"""Second word of the random seed: variety's stream is not the animation's."""


@dataclass(frozen=True)
class LimbStyle:
    """One limb's own deformation in one character.

    Attributes
    ----------
    kind : "bulge", "crease" or "twist"
    sign : +1 or −1 (bulge: swell / flatten; crease: puff out / fold in; twist: direction)
    segment : "upper" or "lower": where a bulge or a twist sits (a crease is at the joint)
    place : bulge: centre along the segment (fraction, 0.3–0.7); crease: shift of the ring
        from the joint, in joint radii (−0.6–0.6); twist: start of the twisting span along
        the segment (fraction, 0–0.5; it reaches its full angle at the segment's end)
    amount : bulge / crease: radial change at full bend, fraction of the radius; twist:
        angle at full bend, radians
    forearm_sign : the arms' animated forearm twist: +1 the animation's way, −1 the other
    """

    kind: str
    sign: float
    segment: str
    place: float
    amount: float
    forearm_sign: float = 1.0


@dataclass(frozen=True)
class Variety:
    """One seed's creature family (see the module text).

    Attributes
    ----------
    seed : the seed it was drawn from
    source, target : the characters' proportions
    styles : character ("source" / "target") -> limb -> its ``LimbStyle``
    ranges : joint channel (``animation``'s names) -> amplitude scale; ``L.phase`` and
        ``L.cycles`` per limb L
    frames : suggested number of frames (24–36)
    """

    seed: int
    source: Proportions
    target: Proportions
    styles: dict[str, dict[str, LimbStyle]]
    ranges: dict[str, float]
    frames: int


def _limb(
    rng: np.random.Generator, p: tuple[float, ...], length: tuple[float, float], width: float
) -> tuple[float, float, float, float, float]:
    """A limb's (upper, lower, half-widths ×3) scaled: lengths each, widths all alike."""
    return (
        p[0] * rng.uniform(*length),
        p[1] * rng.uniform(*length),
        p[2] * width,
        p[3] * width,
        p[4] * width,
    )


def _proportions(rng: np.random.Generator, *, target: bool) -> Proportions:
    """Random proportions around the default source (the target's: longer, thinner limbs)."""
    s = SOURCE_PROPORTIONS
    torso = rng.uniform(1.0, 1.25) if target else rng.uniform(0.85, 1.1)
    length = (1.15, 1.6) if target else (0.85, 1.15)
    width = (0.72, 0.95) if target else (0.9, 1.1)
    return replace(
        s,
        torso=tuple(torso * v * rng.uniform(0.95, 1.05) for v in s.torso),  # type: ignore[arg-type]
        arm=_limb(rng, s.arm, length, rng.uniform(*width)),
        leg=_limb(rng, s.leg, length, rng.uniform(*width)),
        neck=(s.neck[0] * rng.uniform(0.5, 1.2), s.neck[1] * rng.uniform(0.95, 1.2)),
        head=tuple(v * rng.uniform(0.85, 1.05) for v in s.head),  # type: ignore[arg-type]
        tail=(s.tail[0] * rng.uniform(0.7, 1.3), s.tail[1] * rng.uniform(0.9, 1.1)),
    )


def _style(rng: np.random.Generator) -> LimbStyle:
    """One limb's random own deformation."""
    kind = KINDS[int(rng.integers(len(KINDS)))]
    sign = float(rng.choice([-1.0, 1.0]))
    segment = "upper" if rng.uniform() < 0.5 else "lower"
    if kind == "bulge":
        place, amount = rng.uniform(0.3, 0.7), rng.uniform(0.15, 0.35)
    elif kind == "crease":
        place, amount = rng.uniform(-0.6, 0.6), rng.uniform(0.15, 0.3)
    else:
        place, amount = rng.uniform(0.0, 0.5), np.radians(rng.uniform(20.0, 60.0))
    forearm = -1.0 if rng.uniform() < 0.3 else 1.0
    return LimbStyle(kind, sign, segment, float(place), float(amount), forearm)


def _ranges(rng: np.random.Generator) -> dict[str, float]:
    """Amplitude scales of every joint channel of ``animation``."""
    torso: tuple[str, ...] = ("pelvis.turn", "pelvis.tilt", "chest.turn", "chest.bend")
    torso += ("head.turn", "head.nod", "tail.sway", "tail.lift")
    out = {name: float(rng.uniform(0.6, 1.3)) for name in torso}
    out["pelvis.turn"] = float(rng.uniform(0.8, 3.0))  # the whole body turns, up to 60 deg
    for limb in LIMBS:
        out[f"{limb}.phase"] = float(rng.uniform(-np.pi / 2, np.pi / 2))  # out of the walk
        out[f"{limb}.cycles"] = 2.0 if rng.uniform() < 0.25 else 1.0
        out[f"{limb}.swing"] = float(rng.uniform(0.6, 1.2))
        out[f"{limb}.raise"] = float(rng.uniform(0.5, 1.3))
        out[f"{limb}.bend"] = float(rng.uniform(0.75, 1.0))  # stays within the largest bend
        if limb.startswith("arm"):
            out[f"{limb}.twist"] = float(rng.uniform(0.5, 1.0))
    return out


def variety(seed: int) -> Variety:
    """The creature family of ``seed`` (see the module text); same seed, same family.

    Parameters
    ----------
    seed : int >= 0

    Returns
    -------
    Variety
    """
    rng = np.random.default_rng([int(seed), _STREAM])
    source = _proportions(rng, target=False)
    target = _proportions(rng, target=True)
    styles = {who: {limb: _style(rng) for limb in LIMBS} for who in ("source", "target")}
    ranges = _ranges(rng)
    frames = int(rng.integers(FRAMES[0], FRAMES[1] + 1))
    return Variety(int(seed), source, target, styles, ranges, frames)
