"""Check that a wheel holds every file of the packages it maps from the checkout.

    python .ci/check_wheel.py dist/ebdt-0.1.0-py3-none-any.whl

The truth is git's list of tracked files: each one under a folder that pyproject.toml's
``[tool.setuptools.package-dir]`` maps (``graphs/`` -> ``ebdt/graphs/``) must be in the
wheel at its mapped place, apart from the tests' own files. A module of a sub-package
missing from ``packages``, or a data file missing from ``package-data``, is named here.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def expected_files() -> set[str]:
    """Paths inside the wheel (``ebdt/graphs/demo.yaml``) of the tracked package files."""
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {folder: package for package, folder in setuptools["package-dir"].items()}
    tracked = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.splitlines()
    wanted = set()
    for path in tracked:
        top, _, rest = path.partition("/")
        if top in folders and rest:
            wanted.add(folders[top].replace(".", "/") + "/" + rest)
    return wanted


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        raise SystemExit(__doc__)
    with zipfile.ZipFile(argv[0]) as wheel:
        held = set(wheel.namelist())
    missing = sorted(expected_files() - held)
    for path in missing:
        print(f"{argv[0]}: missing {path}", file=sys.stderr)
    if missing:
        print(f"{len(missing)} tracked package files are not in the wheel", file=sys.stderr)
        return 1
    print(f"{Path(argv[0]).name}: all {len(held)} files in place")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
