"""``synthetic.creature``: the built-in ground truth, assembled from shape, motion and character.

``creature()`` builds it eagerly or lazily (``Poser``: a frame is posed each time it is
read); the node returns it as ports.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Annotated, Any

import numpy as np

from ebdt.nodes.synthetic.character import LimbCoordinates, limb_coordinates, own_deformation
from ebdt.nodes.synthetic.motion import (
    _local_rotations,
    animation,
    dual_quaternion_skinning,
    forward_kinematics,
    key_frames,
    skin_weights,
)
from ebdt.nodes.synthetic.shape import (
    PARTS,
    SOURCE_PROPORTIONS,
    TARGET_PROPORTIONS,
    Labels,
    Proportions,
    cage,
)
from ebdt.nodes.synthetic.subdivision import catmull_clark, midpoint, quad_centers, triangulate
from ebdt.nodes.synthetic.variety import Variety
from ebdt.nodes.synthetic.variety import variety as variety_of
from ebdt.nodes.types import Mesh, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames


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


def _template(
    resolution: int,
    subdivide: int,
    split: str = "diagonal",
    proportions: tuple[Proportions, Proportions] = (SOURCE_PROPORTIONS, TARGET_PROPORTIONS),
) -> dict[str, Any]:
    """Both characters' cages (source, target ``proportions``) refined to the shared mesh."""
    import scipy.sparse as sp

    cages = {"source": cage(proportions[0]), "target": cage(proportions[1])}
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
    variety: bool = False,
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
    variety : True: the seed also draws the proportions, each limb's own deformation per
        character, and the animation ranges (``ebdt.nodes.synthetic.variety``); ``twist``
        then has no effect (each arm's forearm twist sign is drawn)

    Returns
    -------
    Creature
    """
    _check_parameters(frames, resolution, subdivide, seed, twist, split)
    family: Variety | None = variety_of(seed) if variety else None
    angles = animation(frames, seed, None if family is None else family.ranges)
    keys = key_frames(angles) if examples is None else _example_frames(examples, frames)

    shapes = (SOURCE_PROPORTIONS, TARGET_PROPORTIONS)
    if family is not None:
        shapes = (family.source, family.target)
    t = _template(resolution, subdivide, split, shapes)
    cages, faces, rest, region = t["cages"], t["faces"], t["rest"], t["region"]
    weights = skin_weights(region, rest["source"], cages["source"], shapes[0].torso[3])
    labels = np.argmax(weights[faces].mean(axis=1), axis=1).astype(np.int64)
    sign = {"source": 1.0, "target": 1.0 if twist == "same" or variety else -1.0}
    posers = {
        who: Poser(
            rest=rest[who],
            weights=weights,
            joints=cages[who].joints,
            angles=angles,
            limbs=limb_coordinates(
                rest[who],
                region,
                cages[who],
                kind=who,
                styles=None if family is None else family.styles[who],
            )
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


def _check_parameters(
    frames: int, resolution: int, subdivide: int, seed: int, twist: str, split: str
) -> None:
    """``CreatureError`` naming the first parameter of ``creature`` out of range."""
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


def _example_frames(examples: list[int], frames: int) -> list[int]:
    """The given key frames, sorted and deduplicated; ``CreatureError`` if one is bad."""
    if any(isinstance(k, bool) or not isinstance(k, int | np.integer) for k in examples):
        raise CreatureError(f"synthetic.creature: examples must be frame numbers, got {examples!r}")
    keys = sorted({int(k) for k in examples})
    bad = [k for k in examples if not 0 <= int(k) < frames]
    if bad:
        raise CreatureError(
            f"synthetic.creature: example frame {bad[0]} is outside 0..{frames - 1}"
        )
    if not keys:
        raise CreatureError("synthetic.creature: examples must name at least one frame")
    return keys


@node(
    "synthetic.creature",
    version=1,  # variety=False (the default) gives version 1's creature, bit for bit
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
    variety: Annotated[
        bool, "true: the seed also draws proportions, own deformations, ranges (benchmarks)"
    ] = False,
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
        variety=variety,
    )
    return {
        "source_ref": c.source_ref,
        "source": c.source,
        "target": c.target,
        "truth": c.truth,
        "examples": c.examples,
        "labels": c.labels,
    }
