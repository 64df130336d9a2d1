"""Stage ``contacts``: planted contacts stay planted; examples are key frames of the result.

Contract (every variant)::

    source_ref: Mesh, source: Frames[Vertices], target: Mesh,
    correspondence: Correspondence, result: Frames[Vertices],
    [examples: Frames[Vertices], weights: Frames[Weights], segmentation: Segmentation]
        ->  out: Frames[Vertices]   (whole)

A whole-animation step after reconstruction (after transfer for plain DT): ``result`` is
the target's animation; ``out`` has its frames, each frame the same shape moved. The
optional ``examples`` (the key frames), ``weights`` (the blend's key weights per patch)
and ``segmentation`` (the patches) are what the example-based graphs wire.

Variants, one module each:

- ``contacts.auto`` (``auto``): the examples' offsets blended like their shapes (exact
  at the key frames: ``keyframes``), then one smooth translation a frame (``solve``) that
  keeps still what stays still in the source (``stills``) and what is pinned (``pins``);
- ``contacts.none`` (``none``): the identity.

The invariants are in ``checks``.
"""

from ebdt.nodes.contacts.auto import contacts_auto, detected_contacts, pinned_contacts, place
from ebdt.nodes.contacts.keyframes import KeyOffsets, hat_weights, keyed_offsets
from ebdt.nodes.contacts.none import contacts_none
from ebdt.nodes.contacts.pins import Pin, PinError, parse_pins, read_pins, write_pins
from ebdt.nodes.contacts.solve import FLAT, PIN, STILLEST, Contact, contact_translations
from ebdt.nodes.contacts.stills import (
    MIN_FRAMES,
    MIN_SHARE,
    TOLERANCE,
    automatic_min_frames,
    still_spans,
    vertex_map,
)
from ebdt.nodes.types import Correspondence, Mesh, Segmentation, Vertices, Weights
from ebdt.runner.stages import stage
from ebdt.runner.types import Frames

STAGE = stage(
    "contacts",
    inputs={
        "source_ref": Mesh,
        "source": Frames[Vertices],
        "target": Mesh,
        "correspondence": Correspondence,
        "result": Frames[Vertices],
        "examples": Frames[Vertices],
        "weights": Frames[Weights],
        "segmentation": Segmentation,
    },
    optional=("examples", "weights", "segmentation"),
    outputs={"out": Frames[Vertices]},
    doc="the result with planted contacts kept still and the examples as key frames",
    checks="ebdt.nodes.contacts.checks",
)

__all__ = [
    "FLAT",
    "MIN_FRAMES",
    "MIN_SHARE",
    "PIN",
    "STAGE",
    "STILLEST",
    "TOLERANCE",
    "Contact",
    "KeyOffsets",
    "Pin",
    "PinError",
    "automatic_min_frames",
    "contact_translations",
    "contacts_auto",
    "contacts_none",
    "detected_contacts",
    "hat_weights",
    "keyed_offsets",
    "parse_pins",
    "pinned_contacts",
    "place",
    "read_pins",
    "still_spans",
    "vertex_map",
    "write_pins",
]
