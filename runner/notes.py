"""Notes a node leaves for the user: a line each, shown with the run's summary and report.

A node (or its setup) calls ``note("the target has 5 vertices in no face: ...")`` for
something the user should know that is no error: a repaired input, a choice made for
them. The runner takes the notes a node left once it has run (``drain``) and keeps them
in that node's summary, so ``ebdt`` prints them under the summary table, the report lists
them and ``--summary-json`` holds them. The same text noted twice (by every frame's
process) is kept once. A node read from the cache computes nothing and leaves no note.
"""

from __future__ import annotations

import threading

_NOTES: dict[str, None] = {}  # insertion-ordered set
_LOCK = threading.Lock()


def note(text: str) -> None:
    """Leave ``text`` (one line, no trailing period needed) for the user."""
    with _LOCK:
        _NOTES.setdefault(" ".join(text.split()), None)


def drain() -> list[str]:
    """The notes left since the last call, in order, and forget them."""
    with _LOCK:
        texts = list(_NOTES)
        _NOTES.clear()
    return texts
