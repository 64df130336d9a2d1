"""Per-process memo of the one-time state of per-frame nodes (``setup=``).

A per-frame node's setup (a sparse factorization, neighbour lists) runs once per worker
process and is reused for every frame that process serves. The state is keyed by the
node's key without the frame (its name, version, sources, parameters and broadcast
inputs), held in a module-level dict, and never pickled to disk. Only the most recently
used ``MAX_STATES`` states are kept, so a long-lived worker does not accumulate them.
Threads of one process share the state (the ``threading`` backend); a lock per key makes
the setup run once even when several threads ask for it at the same time.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

MAX_STATES = 4
"""How many setup states (and broadcast input values) a process keeps."""

_STATES: OrderedDict[str, Any] = OrderedDict()
_VALUES: OrderedDict[str, Any] = OrderedDict()
_LOCK = threading.Lock()
_KEY_LOCKS: dict[str, threading.Lock] = {}


def state(key: str, build: Callable[[], Any]) -> Any:
    """The setup state under ``key``, built with ``build()`` the first time in this process."""
    return _memo(_STATES, key, build)


def value(key: str, load: Callable[[], Any]) -> Any:
    """A broadcast input value under its key, loaded once per process (small LRU)."""
    return _memo(_VALUES, key, load)


def _memo(table: OrderedDict[str, Any], key: str, build: Callable[[], Any]) -> Any:
    with _LOCK:
        if key in table:
            table.move_to_end(key)
            return table[key]
        key_lock = _KEY_LOCKS.setdefault(key, threading.Lock())
    with key_lock:
        with _LOCK:
            if key in table:
                return table[key]
        result = build()
        with _LOCK:
            table[key] = result
            while len(table) > MAX_STATES:
                old, _ = table.popitem(last=False)
                _KEY_LOCKS.pop(old, None)
        return result


def clear() -> None:
    """Forget every state and value of this process."""
    with _LOCK:
        _STATES.clear()
        _VALUES.clear()
        _KEY_LOCKS.clear()
