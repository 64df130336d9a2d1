"""``contacts.none``: the result as it is (no contacts, no key-frame placement)."""

from __future__ import annotations

from ebdt.nodes.types import Correspondence, Mesh, Segmentation, Vertices, Weights
from ebdt.runner.node import node
from ebdt.runner.types import Frames


@node("contacts.none", version=1)
def contacts_none(
    source_ref: Mesh,
    source: Frames[Vertices],
    target: Mesh,
    correspondence: Correspondence,
    result: Frames[Vertices],
    examples: Frames[Vertices] | None = None,
    weights: Frames[Weights] | None = None,
    segmentation: Segmentation | None = None,
) -> Frames[Vertices]:
    """The identity: ``out`` is ``result`` (its frames, unchanged)."""
    return Frames({n: result[n] for n in sorted(result)})
