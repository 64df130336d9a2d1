"""Stage ``synthetic``: built-in ground truths for example-based deformation transfer.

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

Contract (every generator, so that another built-in case drops in where the creature
does)::

    -  ->  source_ref: Mesh, source: Frames[Vertices], target: Mesh,
           truth: Frames[Vertices], examples: Frames[Vertices]   (whole)

``source_ref`` and ``target`` share connectivity; ``examples`` is ``truth`` at the key
frames. Further outputs are allowed (the creature's ``labels``: the true part of each
face).

Modules: ``shape`` (parts, proportions, the quad cage), ``subdivision`` (linear
subdivision operators), ``motion`` (joint angles, forward kinematics, dual-quaternion
skinning), ``character`` (each character's own deformation) and ``creature`` (the
assembly and the node ``synthetic.creature``); the invariants are in ``checks``.
"""

from ebdt.nodes.synthetic.character import LimbCoordinates, limb_coordinates, own_deformation
from ebdt.nodes.synthetic.creature import (
    SPLITS,
    Creature,
    CreatureError,
    Poser,
    creature,
    synthetic_creature,
)
from ebdt.nodes.synthetic.motion import (
    animation,
    dual_quaternion_skinning,
    forward_kinematics,
    key_frames,
    skin_weights,
    smoothstep,
)
from ebdt.nodes.synthetic.shape import (
    BULGE,
    CREASE,
    LIMBS,
    PARENT,
    PARTS,
    SOURCE_PROPORTIONS,
    TARGET_PROPORTIONS,
    TWIST_MAX_DEG,
    Cage,
    Labels,
    Proportions,
    cage,
)
from ebdt.nodes.synthetic.subdivision import catmull_clark, midpoint, quad_centers, triangulate
from ebdt.nodes.types import Mesh, Vertices
from ebdt.runner.stages import stage
from ebdt.runner.types import Frames

STAGE = stage(
    "synthetic",
    outputs={
        "source_ref": Mesh,
        "source": Frames[Vertices],
        "target": Mesh,
        "truth": Frames[Vertices],
        "examples": Frames[Vertices],
    },
    doc="a built-in source animation, target, ground truth and examples",
    checks="ebdt.nodes.synthetic.checks",
)

__all__ = [
    "BULGE",
    "CREASE",
    "LIMBS",
    "PARENT",
    "PARTS",
    "SOURCE_PROPORTIONS",
    "SPLITS",
    "STAGE",
    "TARGET_PROPORTIONS",
    "TWIST_MAX_DEG",
    "Cage",
    "Creature",
    "CreatureError",
    "Labels",
    "LimbCoordinates",
    "Poser",
    "Proportions",
    "animation",
    "cage",
    "catmull_clark",
    "creature",
    "dual_quaternion_skinning",
    "forward_kinematics",
    "key_frames",
    "limb_coordinates",
    "midpoint",
    "own_deformation",
    "quad_centers",
    "skin_weights",
    "smoothstep",
    "synthetic_creature",
    "triangulate",
]
