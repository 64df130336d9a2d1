"""Stage ``weights``: the weights of the key frames for every frame (seed §5.1, Eq. 4–5).

Contract (every variant)::

    features: Frames[Features], examples: Frames[Vertices]  ->  out: Frames[Weights]   (whole)

The key frames are the examples' frame numbers (only the numbers are read). Per frame,
one row per patch and one column per key frame, [P,K]: every weight in [0, 1], each row
summing to at most 1 (the remainder is "no correction"), and row e_j at key frame j
(cardinal), so that every blend reproduces the examples there.

Variant: ``weights.rbf`` (``rbf``): Gaussian radial basis functions per patch, of width
β given, from the key features' spread, or chosen by leaving one key frame out
or from the frames (``beta_rule``). The invariants are in ``checks``.
"""

from ebdt.nodes.types import Features, Vertices, Weights
from ebdt.nodes.weights.rbf import (
    BETA_RULES,
    LOO_SCALES,
    PINV_RCOND,
    ZERO_DISTANCE,
    WeightsError,
    automatic_beta,
    cardinal_coefficients,
    frames_beta,
    loo_beta,
    loo_error,
    pairwise_distances,
    rbf,
    rbf_weights,
    reproduction_error,
    search_beta,
)
from ebdt.runner.stages import stage
from ebdt.runner.types import Frames

STAGE = stage(
    "weights",
    inputs={"features": Frames[Features], "examples": Frames[Vertices]},
    outputs={"out": Frames[Weights]},
    doc="per-patch weights of the key frames for every frame (sum <= 1, cardinal)",
    checks="ebdt.nodes.weights.checks",
)

__all__ = [
    "BETA_RULES",
    "LOO_SCALES",
    "PINV_RCOND",
    "STAGE",
    "ZERO_DISTANCE",
    "WeightsError",
    "automatic_beta",
    "cardinal_coefficients",
    "frames_beta",
    "loo_beta",
    "loo_error",
    "pairwise_distances",
    "rbf",
    "rbf_weights",
    "reproduction_error",
    "search_beta",
]
