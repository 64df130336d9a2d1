"""``examples.suggest`` and ``examples.select``: which frames to sculpt as examples.

The example-based method interpolates the examples' corrections over the pose space of
the transferred frames (seed §5.1), so the examples should span that space: a pose far
from every example is extrapolated. ``suggest`` picks K frames by farthest-point sampling
in the pose-feature space of the transferred target:

1. the first is the most extreme pose, the frame whose features are farthest from the
   reference pose's (both built-in feature variants give 0 at the reference pose: the
   vector part of the identity quaternion);
2. each next one is the frame farthest from all chosen so far, the distance between two
   frames being d(i, j)² = Σ_P ||F_P(i) − F_P(j)||² over the patches P.

Ties go to the lower frame number, so the answer is deterministic. ``select`` takes the
chosen frames out of an animation (e.g. the sculpted files, or a ground truth), so that a
graph can choose its own examples.
"""

from __future__ import annotations

from typing import Annotated, TypeAlias

import numpy as np

from ebdt.nodes.types import Features, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames, PortName

KeyFrames: TypeAlias = Annotated[
    np.ndarray, PortName("KeyFrames", "frame numbers chosen as key frames, [K] int64, ascending")
]


class SuggestError(ValueError):
    """The frames cannot give the requested examples (too few frames, bad features)."""


def farthest_points(X: np.ndarray, count: int) -> list[int]:
    """Farthest-point sampling of rows of X, starting from the row of largest norm.

    Parameters
    ----------
    X : (n, D) float64, one point per frame (the reference pose at the origin)
    count : K, 1 <= K <= n

    Returns
    -------
    K row indices in the order chosen (first: the most extreme, then each farthest from
    those before it; ties to the lowest index).
    """
    if not 1 <= count <= len(X):
        raise SuggestError(f"cannot choose {count} of {len(X)} frames")
    chosen = [int(np.argmax(np.linalg.norm(X, axis=1)))]  # argmax: first of ties
    nearest = np.linalg.norm(X - X[chosen[0]], axis=1)
    while len(chosen) < count:
        nearest[chosen] = -1.0
        best = int(np.argmax(nearest))
        chosen.append(best)
        np.minimum(nearest, np.linalg.norm(X - X[best], axis=1), out=nearest)
    return chosen


def pose_points(features: Frames[Features]) -> tuple[list[int], np.ndarray]:
    """(frame numbers, (n, P·D) flattened features) of every frame; ``SuggestError`` if bad."""
    numbers = list(features.numbers)
    rows = []
    shape: tuple[int, ...] | None = None
    for n in numbers:  # one frame at a time (lazy Frames)
        value = np.asarray(features[n], dtype=np.float64)
        if shape is None:
            shape = value.shape
        if value.shape != shape or value.ndim != 2:
            raise SuggestError(f"features of frame {n}: shape {value.shape}, expected {shape}")
        if not np.isfinite(value).all():
            raise SuggestError(f"features of frame {n} are not finite")
        rows.append(value.ravel())
    if not rows:
        raise SuggestError("no frames to choose examples from")
    return numbers, np.stack(rows)


def suggest_frames(features: Frames[Features], count: int) -> tuple[list[int], list[float]]:
    """The ``count`` frames to sculpt, in the order chosen, and each one's distance.

    Returns
    -------
    frames : K frame numbers (first the most extreme pose)
    distance : K floats: the first's distance from the reference pose, then each one's
        distance from the nearest frame chosen before it (how much new pose it covers)
    """
    numbers, X = pose_points(features)
    order = farthest_points(X, count)
    distance = [float(np.linalg.norm(X[order[0]]))]
    for k in range(1, len(order)):
        distance.append(float(np.linalg.norm(X[order[:k]] - X[order[k]], axis=1).min()))
    return [numbers[i] for i in order], distance


@node("examples.suggest", version=1)
def suggest(
    features: Frames[Features],
    *,
    count: Annotated[int, "how many frames to choose (K)"] = 3,
) -> KeyFrames:
    """Frames to sculpt as examples: farthest-point sampling of the pose features.

    Parameters
    ----------
    features : Frames[Features]
        (P, D) per transferred frame (``parameterize.*``).
    count : int
        K >= 1, at most the number of frames.

    Returns
    -------
    (K,) int64, the chosen frame numbers, ascending.

    Raises
    ------
    SuggestError
        If ``count`` is out of range or the features are malformed.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise SuggestError(f"examples.suggest: count must be an integer >= 1, got {count!r}")
    frames, _ = suggest_frames(features, count)
    return np.array(sorted(frames), dtype=np.int64)


@node("examples.select", version=1)
def select(frames: Frames[Vertices], keys: KeyFrames) -> Frames[Vertices]:
    """The frames of ``frames`` numbered by ``keys``: the examples at the chosen frames.

    Raises
    ------
    SuggestError
        If a key frame is not among ``frames`` (names it).
    """
    numbers = [int(k) for k in np.asarray(keys).ravel()]
    missing = [k for k in numbers if k not in frames]
    if missing:
        raise SuggestError(f"examples.select: no frame {missing[0]} (frames: {frames!r})")
    return frames.select(numbers)
