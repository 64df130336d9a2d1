"""What a run shows people: progress bars and the end-of-run table."""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any

from ebdt.runner.results import NodeSummary, RunResult, all_notes

PROGRESS_DELAY = 1.0
"""Seconds of work before a progress bar appears."""


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(name: str, total: int, enabled: bool) -> Any:
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(
        total=total, desc=name, unit="frame", file=sys.stderr, delay=PROGRESS_DELAY, leave=False
    )


def format_summary(result: RunResult | Mapping[str, NodeSummary], *, explain: bool = False) -> str:
    """The end-of-run table: node, variant, frames computed, from cache, seconds[, why]."""
    summary = result.summary if isinstance(result, RunResult) else result
    rows: list[tuple[str, ...]] = [
        ("node", "variant", "computed", "cached", "seconds") + (("why",) if explain else ())
    ]
    for s in summary.values():
        row = (s.name, s.variant, str(s.computed), str(s.cached), f"{s.seconds:.2f}")
        rows.append(row + ((s.why,) if explain else ()))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    right = {2, 3, 4}
    lines = []
    for cells_of_row in rows:
        cells = [
            c.rjust(w) if i in right else c.ljust(w)
            for i, (c, w) in enumerate(zip(cells_of_row, widths, strict=True))
        ]
        lines.append("  ".join(cells).rstrip())
    total = sum(s.seconds for s in summary.values())
    lines.append(f"{len(summary)} nodes, {total:.2f} s")
    lines += [f"note: {text}" for text in all_notes(summary)]
    return "\n".join(lines)
