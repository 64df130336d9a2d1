"""``segmentation.from_file``: patches read from a file of per-face labels."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np

from ebdt.nodes.geometry import face_adjacency
from ebdt.nodes.segmentation.patches import (
    SegmentationError,
    patch_graph,
    renumber,
)
from ebdt.nodes.types import Mesh, Segmentation, Vertices
from ebdt.runner.node import node
from ebdt.runner.types import Frames, InputFile


def read_labels(path: str | Path) -> np.ndarray:
    """Face labels from a ``.npy`` file or a text file (whitespace-separated integers).

    Returns
    -------
    (N,) int64

    Raises
    ------
    SegmentationError
        If the file cannot be read or holds non-integer values (names the file).
    """
    path = Path(path)
    try:
        raw = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, ndmin=1)
    except (OSError, ValueError) as error:
        raise SegmentationError(f"{path}: cannot read face labels ({error})") from error
    raw = np.asarray(raw).ravel()
    if raw.size and not np.all(np.isfinite(raw) & (raw == np.round(raw))):
        raise SegmentationError(f"{path}: face labels must be integers")
    return raw.astype(np.int64)


@node("segmentation.from_file", version=2)
def from_file(
    target: Mesh,
    transferred: Frames[Vertices] | None = None,
    *,
    path: Annotated[InputFile, "face labels: .npy or text, one integer per face"],
) -> Segmentation:
    """Patches read from a file of per-face labels (any integers; renumbered 0..P-1).

    Parameters
    ----------
    target : Mesh
        The labels must have one entry per face of this mesh.
    transferred : Frames[Vertices], optional
        The stage's input (``segmentation`` contract); not read: the patches come from
        the file, so a graph swaps the automatic variants for this one in one line.
    path : InputFile
        ``.npy`` array or text file of F integers.

    Returns
    -------
    Segmentation

    Raises
    ------
    SegmentationError
        If the file's label count differs from the face count (names the file).
    """
    labels = read_labels(path)
    F = target.faces
    if len(labels) != len(F):
        raise SegmentationError(
            f"{path}: {len(labels)} labels but {target.name or 'the target'} has {len(F)} faces"
        )
    labels = renumber(labels)
    pairs = face_adjacency(F)
    info = {"method": "segmentation.from_file", "path": str(path), "patches": int(labels.max()) + 1}
    return Segmentation(labels, patch_graph(labels, target.vertices, F, pairs), info)
