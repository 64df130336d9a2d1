"""Build the add-on's zip for Blender's *Install from Disk* (an extension, Blender 4.2+).

    python -m ebdt.blender.package ebdt-blender.zip

The zip holds this package's modules and ``blender_manifest.toml`` at its root, the
layout of ``blender --command extension build``. It does not hold ebdt itself: ebdt and its
dependencies must be importable in Blender's Python (docs/blender.md).
"""

from __future__ import annotations

import argparse
import zipfile
from pathlib import Path

FOLDER = Path(__file__).resolve().parent
MANIFEST = "blender_manifest.toml"


def addon_files(folder: Path = FOLDER) -> list[Path]:
    """The add-on's files: its modules and the manifest (no caches), sorted."""
    files = sorted(folder.glob("*.py")) + [folder / MANIFEST]
    missing = [p for p in files if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"add-on file missing: {missing[0]}")
    return files


def build(path: str | Path, folder: Path = FOLDER) -> Path:
    """Write the add-on zip to ``path``; returns it.

    Parameters
    ----------
    path : the zip file to write (its folder is created)
    folder : the add-on's folder (default: this package's)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for file in addon_files(folder):
            archive.write(file, file.name)
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m ebdt.blender.package [ZIP]``: build the zip, print its path."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("zip", nargs="?", default="ebdt-blender.zip", help="zip to write")
    args = parser.parse_args(argv)
    print(build(args.zip).resolve())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
