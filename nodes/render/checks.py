"""Invariants every ``render`` variant must pass (``check_stage("render")``).

Pictures are a family (each takes its own data); the checks offer the small creature's
animations and meshes by port name (``source``, ``source_mesh``, ``transferred``,
``result``, ``target``, ``truth``, ``segmentation``) or by type, and put every output
path in a temporary folder. Every variant writes its files there, each a PNG that decodes
to a picture with something drawn on it.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ebdt.nodes.cases import creature_case, inputs_for, params_for
from ebdt.runner.node import NodeSpec
from ebdt.runner.stages import call, invariant

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@invariant("render")
def writes_a_png_with_content(spec: NodeSpec) -> None:
    """Its files exist in the output folder, are PNGs, decode, and are not blank."""
    import matplotlib.image as mpimg

    case = creature_case()
    frames = case.transferred.select(case.transferred.numbers[:3])
    pool = {
        "source": case.source.select(frames.numbers),
        "source_mesh": case.source_ref,
        "transferred": frames,
        "result": frames,
        "target": case.target,
        "truth": case.truth.select(frames.numbers),
        "segmentation": case.segmentation,
    }
    types = {"Frames[Vertices]": frames, "Mesh": case.target, "Segmentation": case.segmentation}
    with tempfile.TemporaryDirectory() as folder:
        out = call(spec, inputs_for(spec, pool, types), params_for(spec, Path(folder)))
        files = [Path(f) for f in out["files"]]
        assert files, "no file written"
        for path in files:
            assert path.resolve().is_relative_to(Path(folder).resolve()), f"{path} is elsewhere"
            assert path.read_bytes()[:8] == PNG_SIGNATURE, f"{path.name} is not a PNG"
            image = mpimg.imread(path)
            assert image.shape[0] >= 16 and image.shape[1] >= 16, f"{path.name}: {image.shape}"
            colours = np.unique(image.reshape(-1, image.shape[-1]).round(2), axis=0)
            assert len(colours) > 8, f"{path.name} is nearly blank ({len(colours)} colours)"
