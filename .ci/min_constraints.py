"""Print pip constraints pinning each dependency to the lowest version pyproject.toml allows.

    python .ci/min_constraints.py [EXTRA ...] > constraints.txt

Reads ``[project] dependencies`` and the named optional extras (following self-references
such as ``ebdt[dask,usd]``) and prints ``name==X`` for each ``name>=X`` (environment
markers kept). A dependency without a ``>=`` lower bound is an error: every bound that
pyproject.toml declares is one this job tests.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"
REQUIREMENT = re.compile(
    r"^\s*(?P<name>[A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[(?P<extras>[^\]]*)\])?"
    r"\s*(?P<specifiers>[^;]*?)\s*(?:;\s*(?P<marker>.*))?$"
)


def lowest(specifiers: str, requirement: str) -> str:
    """The version after ``>=`` in ``specifiers`` (``>=1.2,<3`` -> ``1.2``)."""
    bounds = [s.strip()[2:].strip() for s in specifiers.split(",") if s.strip().startswith(">=")]
    if len(bounds) != 1:
        raise SystemExit(f"{PYPROJECT.name}: {requirement!r} needs one '>=' lower bound")
    return bounds[0]


def constraints(project: dict, extras: list[str]) -> list[str]:
    """``name==lowest`` lines for the dependencies and ``extras`` of ``project``."""
    name = project["name"]
    optional = project.get("optional-dependencies", {})
    pending, seen_extras, lines = list(project["dependencies"]), set(), {}
    pending += [r for extra in extras for r in optional[extra]]
    while pending:
        requirement = pending.pop(0)
        match = REQUIREMENT.match(requirement)
        if match is None:
            raise SystemExit(f"{PYPROJECT.name}: cannot read requirement {requirement!r}")
        if match["name"] == name:  # ebdt[dask,usd]: those extras' requirements
            for extra in (e.strip() for e in (match["extras"] or "").split(",")):
                if extra and extra not in seen_extras:
                    seen_extras.add(extra)
                    pending += optional[extra]
            continue
        line = f"{match['name']}=={lowest(match['specifiers'], requirement)}"
        lines[match["name"].lower()] = f"{line}; {match['marker']}" if match["marker"] else line
    return [lines[key] for key in sorted(lines)]


def main(argv: list[str]) -> int:
    project = tomllib.loads(PYPROJECT.read_text())["project"]
    unknown = [e for e in argv if e not in project.get("optional-dependencies", {})]
    if unknown:
        raise SystemExit(f"no extra {', '.join(unknown)} in {PYPROJECT.name}")
    print("\n".join(constraints(project, argv)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
