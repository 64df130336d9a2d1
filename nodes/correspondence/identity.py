"""``correspondence.identity``: face i of the source is face i of the target."""

from __future__ import annotations

import numpy as np

from ebdt.nodes.correspondence.pairs import CorrespondenceError, identity_pairs
from ebdt.nodes.types import Correspondence, Mesh
from ebdt.runner.node import node


@node("correspondence.identity", version=1, outputs={"correspondence": Correspondence})
def correspondence_identity(source: Mesh, target: Mesh) -> dict[str, Correspondence]:
    """Pairs face i of the source with face i of the target (same connectivity).

    Raises ``CorrespondenceError`` when the face counts differ (use
    correspondence.markers for meshes of different connectivity).
    """
    if len(source.faces) != len(target.faces):
        raise CorrespondenceError(
            f"correspondence.identity needs the same connectivity: source "
            f"{source.name or 'mesh'} has {len(source.faces)} faces, target "
            f"{target.name or 'mesh'} has {len(target.faces)} (use correspondence.markers)"
        )
    if not np.array_equal(source.faces, target.faces):
        differing = int(np.flatnonzero((source.faces != target.faces).any(axis=1))[0])
        raise CorrespondenceError(
            f"correspondence.identity needs the same connectivity: face {differing} differs "
            f"between source {source.name or 'mesh'} and target {target.name or 'mesh'} "
            f"(use correspondence.markers)"
        )
    pairs = identity_pairs(len(source.faces))
    return {"correspondence": Correspondence(pairs, method="correspondence.identity")}
