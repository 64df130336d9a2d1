"""``contacts.auto``: planted contacts and pins stay still; examples are key frames.

A whole-animation step after reconstruction (after transfer for plain DT):

1. **Key frames** (``keyframes``): the examples' translation offsets, blended with the
   key weights of their shapes, so that the result equals each example at its frame.
2. **Contacts**: target vertices that must stay still over spans of frames, from
   - the source (``detect``): vertices still in the source (``stills``: within
     ``tolerance`` x the diagonal over at least ``min_frames`` frames), carried to the
     target through the correspondence;
   - explicit pins (``pins``, ``pin_file``: target vertices, optionally with frames).
3. **Translations** (``solve``): one per frame, smooth over the shot, that keep the
   contacts still, 0 at the key frames (hard).

The shape of every frame is the input's (one translation a frame; the key offsets move
each component rigidly, plus the examples' residuals where the blend was not exact).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated

import numpy as np

from ebdt.nodes.contacts.keyframes import keyed_offsets
from ebdt.nodes.contacts.pins import Pin, check_pins, parse_pins, read_pins
from ebdt.nodes.contacts.solve import STILLEST, Contact, contact_translations
from ebdt.nodes.contacts.stills import (
    TOLERANCE,
    automatic_min_frames,
    still_spans,
    vertex_map,
)
from ebdt.nodes.geometry import bbox_diagonal, require_vertices
from ebdt.nodes.types import Correspondence, Mesh, Segmentation, Vertices, Weights
from ebdt.runner.node import node
from ebdt.runner.types import Frames, InputFile


def detected_contacts(
    source: Frames[Vertices],
    source_ref: Mesh,
    target: Mesh,
    correspondence: Correspondence,
    numbers: list[int],
    tolerance: float,
    min_frames: int,
) -> list[Contact]:
    """The contacts of every still source vertex's span (frame indices into ``numbers``),
    carried to the target vertices that correspond to it (``stills``). A contact's weight
    grows as its vertex is stiller: 1 / (extent / radius + 1 / sqrt(STILLEST))², extent its
    largest distance from its first position, radius ``tolerance`` x the diagonal
    (``solve`` weighs the detected contacts of a frame together as at most one pin)."""
    mapped = vertex_map(source_ref, target, correspondence.pairs)
    used = np.unique(mapped[mapped >= 0])
    if not len(used) or len(numbers) < 2:
        return []
    count = len(source_ref.vertices)
    positions = np.stack(
        [require_vertices(source[n], count, f"source frame {n}")[used] for n in numbers]
    )
    least = min_frames or automatic_min_frames(len(numbers))
    diagonal = bbox_diagonal(source_ref.vertices)
    radius = tolerance * diagonal
    spans = still_spans(positions, diagonal, tolerance, least)
    if not spans:
        return []
    order = np.argsort(mapped, kind="stable")
    first = np.searchsorted(mapped[order], used)
    last = np.searchsorted(mapped[order], used, side="right")
    contacts: list[Contact] = []
    for u, a, b in spans:  # u indexes ``used``
        extent = np.linalg.norm(positions[a : b + 1, u] - positions[a, u], axis=1).max()
        relative = extent / radius if radius > 0 else 0.0
        weight = 1.0 / (relative + 1.0 / np.sqrt(STILLEST)) ** 2
        frames = np.arange(a, b + 1)
        targets = order[first[u] : last[u]]
        contacts.extend(Contact(int(v), frames, weight, detected=True) for v in targets)
    return contacts


def pinned_contacts(pins: list[Pin], numbers: list[int]) -> list[Contact]:
    """The contacts of explicit pins (frame indices into ``numbers``), of full weight."""
    index = {n: i for i, n in enumerate(numbers)}
    contacts = []
    for pin in pins:
        frames = np.array([index[n] for n in pin.frames(numbers)], dtype=np.int64)
        if len(frames):
            contacts.append(Contact(pin.vertex, frames))
    return contacts


def place(
    target: Mesh,
    result: Mapping[int, np.ndarray],
    contacts: list[Contact],
    examples: Mapping[int, np.ndarray] | None = None,
    weights: Mapping[int, np.ndarray] | None = None,
    segmentation: Segmentation | None = None,
) -> tuple[dict[int, np.ndarray], list[int]]:
    """The result with the key frames' offsets and the contacts' translations applied.

    Returns (frame -> (V, 3) vertices, the key frames used).
    """
    numbers = sorted(result)
    count = len(target.vertices)
    R = np.stack([require_vertices(result[n], count, f"frame {n}") for n in numbers])
    given = {n: examples[n] for n in examples} if examples is not None else {}
    W = {n: weights[n] for n in weights} if weights is not None else None
    offsets, keys = keyed_offsets(target, numbers, R, given, W, segmentation)
    Y = R + offsets
    index = {n: i for i, n in enumerate(numbers)}
    fixed = [index[k] for k in keys]
    Y += contact_translations(Y, contacts, fixed)[:, None, :]
    out = {n: Y[i] for i, n in enumerate(numbers)}
    for k in keys:  # exactly the example, bit for bit
        out[k] = np.array(given[k], dtype=np.float64)
    return out, keys


@node("contacts.auto", version=1)
def contacts_auto(
    source_ref: Mesh,
    source: Frames[Vertices],
    target: Mesh,
    correspondence: Correspondence,
    result: Frames[Vertices],
    examples: Frames[Vertices] | None = None,
    weights: Frames[Weights] | None = None,
    segmentation: Segmentation | None = None,
    *,
    detect: Annotated[bool, "pin what stays still in the source (through the correspondence)"] = (
        True
    ),
    tolerance: Annotated[
        float, "a still source vertex moves at most this x the source's bbox diagonal"
    ] = TOLERANCE,
    min_frames: Annotated[
        int, "fewest frames of a detected contact; 0 = max(3, 10 % of the frames)"
    ] = 0,
    pins: Annotated[
        list[str] | None, "target vertices to pin: 'VERTEX' or 'VERTEX FIRST:LAST ...'"
    ] = None,
    pin_file: Annotated[InputFile | None, "a pin file: one 'VERTEX [FIRST:LAST ...]' a line"] = (
        None
    ),
) -> Frames[Vertices]:
    """Planted contacts and pins stay still; the examples are key frames of the result.

    See the module text: the frames of ``result``, each moved by the key frames' offsets
    and one smooth translation.
    """
    if tolerance < 0:
        raise ValueError(f"contacts.auto: tolerance must be >= 0, got {tolerance}")
    if min_frames < 0:
        raise ValueError(f"contacts.auto: min_frames must be >= 0, got {min_frames}")
    explicit = parse_pins(pins or [])
    if pin_file:
        explicit += read_pins(pin_file)
    check_pins(explicit, len(target.vertices))
    numbers = sorted(result)
    found = (
        detected_contacts(
            source, source_ref, target, correspondence, numbers, tolerance, min_frames
        )
        if detect
        else []
    )
    pinned = pinned_contacts(explicit, numbers)
    out, _ = place(target, result, found + pinned, examples, weights, segmentation)
    return Frames(out)
