"""Metrics files: a metrics dict as indented JSON (numpy values converted)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ebdt.nodes.io.files import (
    PathLike,
    atomic_write,
)


def _json_value(value: Any) -> Any:
    """JSON form of numpy scalars and arrays (for ``json.dumps(default=...)``)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): v for k, v in value.items()}
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


def write_metrics(path: PathLike, metrics: Mapping[str, Any]) -> Path:
    """Write a metrics dict as indented JSON (numpy values converted).

    Parameters
    ----------
    path : destination ``.json`` file
    metrics : {name: number | list | dict | ndarray}

    Returns
    -------
    The written path.
    """
    text = json.dumps(dict(metrics), indent=2, default=_json_value, allow_nan=True)
    with atomic_write(path) as handle:
        handle.write((text + "\n").encode())
    return Path(path)


# --------------------------------------------------------------------------- nodes
