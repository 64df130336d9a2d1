"""Keep freed array memory in the process while frames run (glibc's malloc).

A frame of the per-frame chain allocates and frees tens of megabytes of temporaries (at
56k faces, a (3, 3, F) array is 4 MB). glibc's defaults hand such memory back to the
kernel as soon as the top of a heap holds a few megabytes free (its trim threshold grows
only up to twice the largest array freed so far), so the next frame faults the same pages
in again: 2–3 ms of kernel time per frame of the blend at 56k faces on one thread, and
more on several, where the threads' page faults contend for the process's memory map.

``keep_freed_memory`` raises the thresholds once per process: up to ``TRIM_BYTES`` free
at the top of a heap is kept, heaps grow by ``TOP_PAD_BYTES`` at a time, and arrays up to
``MMAP_BYTES`` come from the heaps (and are reused) instead of fresh mappings. It keeps
at most a few hundred megabytes of freed memory, which is not memory the run grows into:
it is reused by the next frame. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys
import threading
from typing import Any

M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3  # glibc's mallopt parameters
TRIM_BYTES = 256 << 20
TOP_PAD_BYTES = 64 << 20
MMAP_BYTES = 32 << 20  # glibc's largest mmap threshold (DEFAULT_MMAP_THRESHOLD_MAX)

_DONE: dict[str, bool] = {}
_LOCK = threading.Lock()


def keep_freed_memory() -> bool:
    """Tune glibc's malloc once per process (see the module); True when it applied."""
    with _LOCK:
        if "applied" not in _DONE:
            _DONE["applied"] = _apply()
        return _DONE["applied"]


def _glibc(function: str) -> Any:
    """glibc's ``function`` through ctypes, or None (not Linux, or another C library)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return getattr(ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6"), function)
    except (OSError, AttributeError):  # musl or another C library: nothing to tune
        return None


def _apply() -> bool:
    mallopt = _glibc("mallopt")
    if mallopt is None:
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    settings = [(M_MMAP_THRESHOLD, MMAP_BYTES), (M_TRIM_THRESHOLD, TRIM_BYTES)]
    settings.append((M_TOP_PAD, TOP_PAD_BYTES))
    return all(mallopt(parameter, value) == 1 for parameter, value in settings)


def drop_inherited_free_memory() -> bool:
    """Give the free memory of this process's heaps back to the kernel (glibc's
    ``malloc_trim(0)``); True when it applied.

    For a process just forked: the freed memory it inherited is shared, copy-on-write,
    with its parent, so the first frame it computes would copy every page of it it writes
    (0.8 ms a megabyte), and its parent's next writes to those pages would fault as well.
    Dropped, those pages are the parent's alone, and this process faults in zeroed pages
    instead, once (its later frames reuse them, ``keep_freed_memory``).
    """
    malloc_trim = _glibc("malloc_trim")
    if malloc_trim is None:
        return False
    malloc_trim.argtypes, malloc_trim.restype = [ctypes.c_size_t], ctypes.c_int
    malloc_trim(0)
    return True
