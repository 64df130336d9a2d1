"""Where the shared reference data usually is: the default of ``${EBDT_DATA}``."""

from __future__ import annotations

from pathlib import Path


def default_data_folder() -> Path | None:
    """``shared/data`` found walking up from the current directory, then from the package.

    Sumner's cat/lion meshes are expected in ``<data>/sumner/`` (see the README).
    """
    for start in (Path.cwd(), Path(__file__).resolve().parent):
        for folder in (start, *start.parents):
            candidate = folder / "shared" / "data"
            if candidate.is_dir():
                return candidate
    return None
