"""Stage ``examples``: choosing the key frames whose target poses are sculpted as examples.

Roles (every variant fits one)::

    suggest:  features: Frames[Features]                        ->  out: KeyFrames  (whole)
    select:   frames: Frames[Vertices], keys: KeyFrames         ->  out: Frames[Vertices]

Variants: ``examples.suggest`` (``suggest``): farthest-point sampling in the pose-feature
space of the transferred target, from the most extreme pose; ``examples.select``: the
chosen frames of an animation (the sculpted files, or a ground truth), so that a graph
chooses its own examples. The invariants are in ``checks``.
"""

from ebdt.nodes.examples.suggest import (
    KeyFrames,
    SuggestError,
    farthest_points,
    pose_points,
    select,
    suggest,
    suggest_frames,
)
from ebdt.nodes.types import Features, Vertices
from ebdt.runner.stages import role, stage
from ebdt.runner.types import Frames

STAGE = stage(
    "examples",
    roles=(
        role(
            "suggest",
            inputs={"features": Frames[Features]},
            outputs={"out": KeyFrames},
            doc="the frames to sculpt as examples, from the pose features",
        ),
        role(
            "select",
            inputs={"frames": Frames[Vertices], "keys": KeyFrames},
            outputs={"out": Frames[Vertices]},
            doc="the chosen frames of an animation",
        ),
    ),
    doc="choosing the key frames to sculpt as examples",
    checks="ebdt.nodes.examples.checks",
)

__all__ = [
    "STAGE",
    "KeyFrames",
    "SuggestError",
    "farthest_points",
    "pose_points",
    "select",
    "suggest",
    "suggest_frames",
]
