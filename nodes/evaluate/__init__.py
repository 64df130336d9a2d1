"""Stage ``evaluate``: figures of merit of a result (SPEC §3.7).

Contract: a family (members take different data) whose members all take the result and
the reference mesh and return scalar metrics::

    result: Frames[Vertices], reference: Mesh, ...  ->  out: Metrics   (whole)

``Metrics`` is a JSON-ready dict; every ``overall_*`` entry is one number summarizing the
run, an error or a defect count: 0 for a perfect result. Distances are relative to the
reference's bounding-box diagonal, angles in degrees.

Variants, one module each: ``evaluate.truth`` (``truth``: vertex error against a ground
truth, best translation removed) and ``evaluate.quality`` (``quality``: flips,
distortion, smoothness and example fidelity, no truth needed). The invariants are in
``checks``.
"""

from ebdt.nodes.evaluate.quality import (
    QualityReference,
    evaluate_quality,
    flipped_faces,
    frame_quality,
    local_rotations,
    quality_over_frames,
)
from ebdt.nodes.evaluate.truth import UNITS, errors_over_frames, evaluate_truth, truth_error
from ebdt.nodes.types import Mesh, Metrics, Vertices
from ebdt.runner.stages import stage
from ebdt.runner.types import Frames

STAGE = stage(
    "evaluate",
    inputs={"result": Frames[Vertices], "reference": Mesh},
    outputs={"out": Metrics},
    open=True,
    doc="scalar figures of merit of a result (overall_*: 0 = perfect)",
    checks="ebdt.nodes.evaluate.checks",
)

__all__ = [
    "STAGE",
    "UNITS",
    "QualityReference",
    "errors_over_frames",
    "evaluate_quality",
    "evaluate_truth",
    "flipped_faces",
    "frame_quality",
    "local_rotations",
    "quality_over_frames",
    "truth_error",
]
