"""Small cases with known answers, for the stages' invariant checks (``<stage>/checks.py``).

``creature_case()`` is the built-in creature at its smallest (1,808 faces, 8 frames, 3
key frames) carried through the pipeline by plain function calls of the reference
variants: transfer (Sumner & Popović), the creature's true parts as the segmentation,
patch-rotation features and RBF weights. A stage's checks feed a variant the case's
inputs of that stage and compare its answer with a truth computed independently of the
variant (the examples' own gradients, a rigid motion, the definition of a weight).

``inputs_for`` and ``params_for`` give a variant of an open family (pictures, metrics,
writers) the values of its ports by name, then by type, and a file or folder in a
temporary folder for each path parameter. Nothing here is imported by a node, so the
checks never enter a node's cache key; the heavy work runs on first use only, once.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, get_args, get_origin

import numpy as np
from numpy.typing import ArrayLike

from ebdt.nodes.types import Mesh, Segmentation
from ebdt.runner.types import Frames, InputFile, InputGlob, OutputPath, type_name

if TYPE_CHECKING:
    from ebdt.runner.node import NodeSpec

TOLERANCE = 1e-8
"""Relative tolerance (of the bounding-box diagonal, or of a gradient) of exact answers."""


@dataclass(frozen=True, eq=False)
class Case:
    """One small example-based transfer, computed by the reference variants.

    Attributes
    ----------
    source_ref, target : Mesh, same connectivity (F faces, V vertices)
    source : Frames[Vertices], the source animation (frames 0..n-1)
    truth : Frames[Vertices], the target's ground-truth animation
    examples : Frames[Vertices], ``truth`` at the key frames
    keys : the key frame numbers, ascending
    labels : (F,) int64, the creature's true part of each face
    segmentation : Segmentation of those parts
    transferred : Frames[Vertices], ``source`` transferred onto ``target`` (transfer.sumner)
    features : Frames[Features], ``parameterize.patch_rotations`` of ``transferred``
    weights : Frames[Weights], ``weights.rbf`` of ``features``
    """

    source_ref: Mesh
    source: Frames[Any]
    target: Mesh
    truth: Frames[Any]
    examples: Frames[Any]
    keys: list[int]
    labels: np.ndarray
    segmentation: Segmentation
    transferred: Frames[Any]
    features: Frames[Any]
    weights: Frames[Any]

    @property
    def diagonal(self) -> float:
        """The target's bounding-box diagonal (the unit of vertex errors)."""
        V = self.target.vertices
        return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))


@functools.cache
def creature_case() -> Case:
    """The smallest creature through the reference pipeline (computed once per process)."""
    from ebdt.nodes.geometry import face_adjacency
    from ebdt.nodes.parameterize import patch_rotations, prepare_patch_rotations
    from ebdt.nodes.segmentation import patch_graph
    from ebdt.nodes.synthetic import creature
    from ebdt.nodes.transfer import DeformationTransfer
    from ebdt.nodes.weights import rbf

    c = creature(seed=0, frames=8, resolution=1)
    transfer = DeformationTransfer(c.source_ref, c.target)
    transferred = Frames({k: transfer.transfer(c.source[k]) for k in c.source.numbers})
    F = c.target.faces
    graph = patch_graph(c.labels, c.target.vertices, F, face_adjacency(F))
    segmentation = Segmentation(c.labels, graph, {"method": "truth"})
    state = prepare_patch_rotations(c.target, segmentation)
    features = Frames(
        {k: patch_rotations(state, transferred[k], frame=k) for k in transferred.numbers}
    )
    return Case(
        source_ref=c.source_ref,
        source=c.source,
        target=c.target,
        truth=c.truth,
        examples=c.examples,
        keys=list(c.key_frames),
        labels=c.labels,
        segmentation=segmentation,
        transferred=transferred,
        features=features,
        weights=rbf(features, c.examples),
    )


def translation_free_error(A: np.ndarray, B: np.ndarray, diagonal: float) -> float:
    """Largest vertex distance between A and B (V, 3) after the best translation, / diagonal."""
    difference = np.asarray(A, float) - np.asarray(B, float)
    difference -= difference.mean(axis=0)
    return float(np.linalg.norm(difference, axis=1).max() / diagonal)


def rotation(axis: ArrayLike, degrees: float) -> np.ndarray:
    """(3, 3) rotation about ``axis`` (3,) by ``degrees`` (Rodrigues)."""
    from scipy.spatial.transform import Rotation

    unit = np.asarray(axis, float) / np.linalg.norm(axis)
    return Rotation.from_rotvec(np.radians(degrees) * unit).as_matrix()


# --------------------------------------------------------------------------- open families


def inputs_for(spec: NodeSpec, pool: Mapping[str, Any], types: Mapping[str, Any]) -> dict:
    """Values for ``spec``'s input ports: by port name from ``pool``, else by port type.

    Parameters
    ----------
    spec : the variant
    pool : port name -> value the check offers (e.g. ``result``, ``truth``, ``target``)
    types : port type name (``Frames[Vertices]``) -> the value offered for any port of
        that type

    Returns
    -------
    port -> value for every port that could be given; a required port that cannot is an
    ``AssertionError`` naming it (the check does not know what to feed it).
    """
    given = {}
    for name, port in spec.inputs.items():
        if name in pool:
            given[name] = pool[name]
        elif type_name(port.type) in types:
            given[name] = types[type_name(port.type)]
        elif not port.optional:
            raise AssertionError(
                f"the {spec.name.split('.')[0]} checks have no value for required input "
                f"{name!r} ({type_name(port.type)}); offered: {sorted(pool)}, types "
                f"{sorted(types)}"
            )
    return given


def params_for(spec: NodeSpec, folder: Path, files: Mapping[str, Any] | None = None) -> dict:
    """Values for ``spec``'s path parameters, and ``AssertionError`` for any other required one.

    ``OutputPath`` parameters get a place in ``folder``: a folder for a parameter named
    ``folder``, else a file ``<name><suffix>`` (``files["suffix"]``, default ``.png``).
    ``InputFile`` / ``InputGlob`` parameters get ``files[name]`` or ``files[type]``
    (``"InputFile"``, ``"InputGlob"``) when the check offers one.
    """
    files = dict(files or {})
    params: dict[str, Any] = {}
    for name, param in spec.params.items():
        kind = _path_kind(param.type)
        if kind is OutputPath:
            suffix = files.get("suffix", ".png")
            params[name] = (
                str(folder / name) if name == "folder" else str(folder / f"{name}{suffix}")
            )
        elif kind is not None and (name in files or kind.__name__ in files):
            params[name] = str(files.get(name, files.get(kind.__name__)))
        elif param.required:
            raise AssertionError(
                f"the {spec.name.split('.')[0]} checks cannot set required parameter {name!r} "
                f"of {spec.name} (give it a default)"
            )
    return params


def _path_kind(annotation: Any) -> type | None:
    """``OutputPath``, ``InputFile`` or ``InputGlob`` if ``annotation`` is (or holds) one."""
    if annotation in (OutputPath, InputFile, InputGlob):
        return annotation
    if get_origin(annotation) is not None:
        for argument in get_args(annotation):
            found = _path_kind(argument)
            if found is not None:
                return found
    return None
