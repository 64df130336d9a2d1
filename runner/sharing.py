"""How runs share one cache folder: nothing a running run may read is deleted under it.

Every run holds a *shared* lock (``flock``) on ``<cache>/ebdt-cache.lock`` while it runs
(``hold``). A run that ends with values to drop (``cache: recompute`` / ``memory``, or a
sweep's) does not delete them itself: it writes a *drop record*, ``<cache>/drops/*.keys``,
listing the keys to drop (``-key``) and the keys it keeps (``+key``). The records are
carried out (``collect``) only under an *exclusive* lock, which is free only when no run
holds the folder: by the last run to end, or by ``ebdt cache prune|clear``. A key that any
pending record keeps is not dropped. The kernel releases the locks of a process that dies,
even by SIGKILL, so a crashed run never blocks the folder.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import secrets
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from ebdt.runner import nofollow

LOCK = "ebdt-cache.lock"
DROPS = "drops"
_RECORD = re.compile(r"^\d{8}T\d{6}-\d+-[0-9a-f]{8}\.keys$")
_KEY = re.compile(r"^[0-9a-f]{32}$")
_RECORD_LIMIT = 64 << 20  # bytes read of one drop record


class CacheBusyError(OSError):
    """The cache folder is in use by a run (for commands that need it to themselves)."""


def _lock_file(root: Path) -> int:
    with nofollow.folder(root, ()) as parent:
        flags = os.O_RDONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
        return os.open(LOCK, flags, 0o644, dir_fd=parent)


@contextlib.contextmanager
def hold(root: Path) -> Iterator[None]:
    """Hold the folder for a run: while any run holds it, no drop record is carried out."""
    descriptor = _lock_file(root)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_SH)
        yield
    finally:
        os.close(descriptor)  # releases the lock


@contextlib.contextmanager
def alone(root: Path) -> Iterator[bool]:
    """Try to have the folder to oneself (no run holding it); yields whether it is so."""
    try:
        descriptor = _lock_file(root)
    except OSError:
        yield False
        return
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        yield True
    finally:
        os.close(descriptor)


def request_drop(root: Path, drop: Iterable[str], keep: Iterable[str]) -> None:
    """Write a drop record: delete ``drop`` (less every key a pending record keeps) once
    no run holds the folder."""
    lines = [f"-{key}" for key in sorted(set(drop))] + [f"+{key}" for key in sorted(set(keep))]
    stamp = time.strftime("%Y%m%dT%H%M%S")
    name = f"{stamp}-{os.getpid()}-{secrets.token_hex(4)}.keys"
    nofollow.write_atomic(root, (DROPS, name), ["\n".join(lines).encode()])


def collect(root: Path, delete: Callable[[str], None]) -> int:
    """Carry out the pending drop records if no run holds the folder (else leave them);
    returns the number of keys given to ``delete``."""
    with alone(root) as free:
        return carry_out(root, delete) if free else 0


def carry_out(root: Path, delete: Callable[[str], None]) -> int:
    """Carry out every pending drop record (the caller holds the folder alone)."""
    records = pending_records(root)
    drop: set[str] = set()
    keep: set[str] = set()
    for name in records:
        try:
            text = nofollow.read_file(root, (DROPS, name), _RECORD_LIMIT).decode("ascii")
        except (OSError, UnicodeDecodeError):
            continue
        for line in text.split():
            if _KEY.match(line[1:]):
                (drop if line[0] == "-" else keep if line[0] == "+" else set()).add(line[1:])
    for key in sorted(drop - keep):
        delete(key)
    for name in records:
        nofollow.remove(root, (DROPS, name))
    return len(drop - keep)


def pending_records(root: Path) -> list[str]:
    """The names of the drop records not yet carried out."""
    listed = nofollow.listing(root, (DROPS,))
    return [name for name, status in listed if _RECORD.match(name) and nofollow.is_file(status)]
