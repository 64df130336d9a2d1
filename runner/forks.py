"""The ``fork`` backend: a node's frames on processes forked once its setup is built.

Threads of one process share a node's setup state but also its GIL: the sparse solvers
(CHOLMOD, SuperLU) and the Python between numpy's loops hold it, so on 2 cores the
per-frame chain ran about 1.45x faster with 2 threads. Worker processes that start
fresh (``loky``) have a GIL each but must import everything and build the state again.
Forked processes have both: the main process builds the setup state (a factorization)
and reads the broadcast inputs, then forks ``jobs - 1`` children that inherit them,
copy-on-write, in a few milliseconds; nothing is pickled.

Every process claims the next batch as soon as it is free (``_Queue``), so all finish
within a batch of each other. A child stores each frame's values and manifest
in the cache folder as it finishes it, exactly as a loky worker does, and reports the
frame's outcome to the main process as one JSON line on a pipe; the main process reads
them between its own batches, so progress and failures surface as they happen. A frame
that fails stops its process's share and the run (the frames finished are kept); a
child that dies is reported with the frames no process reported. The children end with
``os._exit``: no exit handlers, nothing of the main process flushed twice.

Only with a cache folder (values travel through it) and where ``os.fork`` exists; the
scheduler runs threads otherwise.
"""

from __future__ import annotations

import dataclasses
import fcntl
import json
import math
import mmap
import os
import select
import signal
import tempfile
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from ebdt.runner.allocator import drop_inherited_free_memory
from ebdt.runner.batches import Batch, Outcome
from ebdt.runner.errors import RunError

AVAILABLE = hasattr(os, "fork")
"""Whether this platform can fork (not Windows)."""

MIN_SECONDS = 0.05
"""Forking pays when the frames left would take longer than this in one process."""

BATCH_SECONDS = 0.004
"""A batch takes at least about this long (``batch_frames``)."""


@dataclass
class _Child:
    pid: int
    pipe: int  # the read end of its pipe (-1 once it closed)
    pending: bytes = b""  # the start of a line not complete yet


class _Queue:
    """The batches left, claimed one at a time by every process as it becomes free: a
    counter in an unlinked temporary file mapped into memory before forking (so shared),
    under a POSIX record lock on that file (held per process, and released by the kernel
    if its holder dies). The processes then finish within a batch of each other, whatever
    their start or their speed."""

    def __init__(self, count: int) -> None:
        self.count = count
        self._fd, path = tempfile.mkstemp(prefix="ebdt-batches-")
        os.unlink(path)
        os.write(self._fd, bytes(8))
        self._next = mmap.mmap(self._fd, 8)

    def claim(self) -> int | None:
        """The index of the next batch to run, or None when none is left."""
        fcntl.lockf(self._fd, fcntl.LOCK_EX)
        try:
            index = int.from_bytes(self._next[:8], "little")
            if index >= self.count:
                return None
            self._next[:8] = (index + 1).to_bytes(8, "little")
        finally:
            fcntl.lockf(self._fd, fcntl.LOCK_UN)
        return index

    def close(self) -> None:
        self._next.close()
        os.close(self._fd)


def batch_frames(seconds: float, count: int, processes: int) -> int:
    """Frames per batch for ``count`` frames of ``seconds`` each on ``processes`` (0: not
    worth forking, the frames left would take less than ``MIN_SECONDS`` in one process).

    Batches of at least ``BATCH_SECONDS`` (claiming one and reporting it cost tens of
    microseconds), and at least eight per process, so that all finish within a frame or
    two of each other.
    """
    if processes <= 1 or count < 2 or seconds * count < MIN_SECONDS:
        return 0
    by_time = math.ceil(BATCH_SECONDS / max(seconds, 1e-9))
    return max(1, min(by_time, count // (8 * processes)))


def run_forked(
    batches: list[Batch], processes: int, run: Callable[[Batch], list[Outcome]]
) -> Iterator[list[Outcome]]:
    """The outcomes of ``batches``, run by this process and ``processes - 1`` children
    forked now (``run``: a batch -> its outcomes, ``batches.run_batch``).

    The caller has built the setup state in this process (by computing a first frame), so
    that the children inherit it. On a failure, or when the caller stops early, the
    children are terminated and reaped before this returns.
    """
    reap()  # the previous node's children, if they have exited
    queue = _Queue(len(batches))
    children: list[_Child] = []
    reported: set[int] = set()

    def tally(stream: Iterable[list[Outcome]]) -> Iterator[list[Outcome]]:
        for outcomes in stream:
            reported.update(o.frame for o in outcomes)
            yield outcomes

    try:
        for _ in range(processes - 1):
            children.append(_fork(batches, queue, run))
        while (index := queue.claim()) is not None:
            yield from tally([run(batches[index])])
            yield from tally(_ready(children, wait=False))
        while any(c.pipe >= 0 for c in children):
            yield from tally(_ready(children, wait=True))
        _check(children, [f for b in batches for f, _, _ in b.frames if f not in reported])
    finally:
        for child in children:
            _stop(child)
        queue.close()


def _fork(batches: list[Batch], queue: _Queue, run: Callable[[Batch], list[Outcome]]) -> _Child:
    """Fork a child that runs the batches it claims from ``queue`` and reports each one's
    outcomes as a JSON line."""
    read, write = os.pipe()
    with warnings.catch_warnings():  # (Python 3.12 warns about forking with threads)
        warnings.simplefilter("ignore", DeprecationWarning)
        pid = os.fork()
    if pid == 0:  # the child
        status = 1
        try:
            os.close(read)
            drop_inherited_free_memory()
            # Ctrl-C (the terminal signals the whole group) and _stop's SIGTERM unwind the
            # child like an exception: a cache entry being written removes its temporary
            # file; the ``finally`` below then exits, printing nothing
            signal.signal(signal.SIGINT, signal.default_int_handler)
            signal.signal(signal.SIGTERM, _exit_on_signal)
            with os.fdopen(write, "w") as out:
                while (index := queue.claim()) is not None:
                    outcomes = run(batches[index])
                    out.write(json.dumps([dataclasses.asdict(o) for o in outcomes]) + "\n")
                    out.flush()
                    if any(o.error is not None for o in outcomes):
                        break
            status = 0
        finally:
            os._exit(status)
    os.close(write)
    return _Child(pid, read)


def _exit_on_signal(number: int, frame: object) -> None:
    raise SystemExit(128 + number)


def _ready(children: list[_Child], wait: bool) -> Iterator[list[Outcome]]:
    """The outcomes the children have reported, every complete line of every pipe that
    has data (``wait``: block until one has)."""
    open_pipes = [c for c in children if c.pipe >= 0]
    if not open_pipes:
        return
    readable, _, _ = select.select([c.pipe for c in open_pipes], [], [], None if wait else 0)
    for child in open_pipes:
        if child.pipe not in readable:
            continue
        data = os.read(child.pipe, 1 << 16)
        if not data:  # the child is done (or died): its pipe closed
            os.close(child.pipe)
            child.pipe = -1
            continue
        *lines, child.pending = (child.pending + data).split(b"\n")
        for line in lines:
            yield [Outcome(**item) for item in json.loads(line)]


_EXITING: list[int] = []
"""Children that reported every frame and are exiting: reaped later (``reap``), not
waited for (freeing a forked process's pages takes a while)."""


def reap(block: bool = False) -> None:
    """Reap the children that have exited (``block``: wait for all of them)."""
    for pid in list(_EXITING):
        try:
            done, _ = os.waitpid(pid, 0 if block else os.WNOHANG)
        except ChildProcessError:
            done = pid
        if done:
            _EXITING.remove(pid)


def _check(children: list[_Child], missing: list[int]) -> None:
    """All pipes closed: the children are reaped later if every frame was reported; if
    some were not, a child died computing them, which is an error naming them."""
    if not missing:
        _EXITING.extend(c.pid for c in children)
        for child in children:
            child.pid = 0
        return
    hows = []
    for child in children:
        _, status = os.waitpid(child.pid, 0)
        child.pid = 0
        code = os.waitstatus_to_exitcode(status)
        if code:
            hows.append(f"killed by signal {-code}" if code < 0 else f"exited with status {code}")
    shown = ", ".join(map(str, sorted(missing)[:10])) + (" ..." if len(missing) > 10 else "")
    raise RunError(
        f"a forked worker process {' / '.join(hows) or 'ended'} before computing frames "
        f"{shown}; the frames finished are cached: run again to resume",
        node="-",
    )


def _stop(child: _Child) -> None:
    """Terminate and reap a child still running (after a failure or an interruption)."""
    if child.pid:
        try:
            os.kill(child.pid, signal.SIGTERM)
            os.waitpid(child.pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
        child.pid = 0
    if child.pipe >= 0:
        os.close(child.pipe)
        child.pipe = -1
