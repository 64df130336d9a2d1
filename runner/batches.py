"""Work shipped to workers: batches of frames of one per-frame node, run in threads of
the main process (``run_threads``), in a worker process, or in-process, each frame's
outputs stored as soon as it is computed.

A worker builds a node's setup state once per run (``resources``: memoized under the
setup's key); no state is written to disk for workers to load (the ``fork`` backend's
processes inherit the main process's instead, ``ebdt.runner.forks``). ``WorkerPool`` keeps
one loky pool for the per-frame nodes of a run and hands batches to its workers one at a
time (``WorkerPool.share``), so that the main process can take batches too and no worker
is left holding work that the others could do.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass
from typing import Any

from ebdt.runner import node as node_api
from ebdt.runner import resources
from ebdt.runner.allocator import keep_freed_memory
from ebdt.runner.cache import (
    Cache,
)
from ebdt.runner.errors import InputError, RunError
from ebdt.runner.types import Frames


@dataclass(frozen=True)
class StoredRef:
    """A picklable loader of one entry of a cache folder (used in worker processes)."""

    folder: str
    key: str

    def __call__(self) -> Any:
        return _cache_at(self.folder).load(self.key)


@functools.lru_cache(maxsize=8)
def _cache_at(folder: str) -> Cache:
    """The ``Cache`` of a folder, made once per process (it resolves the path)."""
    return Cache(folder)


@dataclass(frozen=True)
class InlineRef:
    """A value shipped with the task (``--no-cache``)."""

    key: str
    value: Any

    def __call__(self) -> Any:
        return self.value


# --------------------------------------------------------------------------------------
# Work shipped to workers


@dataclass
class Batch:
    node: str
    variant: str
    spec: node_api.NodeSpec  # pickled by reference (by value for nodes defined in __main__)
    setup_key: str
    params: dict[str, Any]
    setup_inputs: dict[str, Any]  # port -> ref | {frame: ref}
    broadcast: dict[str, Any]
    frames: list[tuple[int, str, dict[str, Any]]]  # frame, result key, port -> ref
    folder: str | None  # cache folder, or None: return the values


@dataclass
class Outcome:
    frame: int
    seconds: float
    setup_seconds: float = 0.0  # the setup's time, on a batch's first frame
    values: dict[str, Any] | None = None  # --no-cache: the outputs
    manifest: dict[str, Any] | None = None  # with a cache: where they were stored
    error: str | None = None
    where: str = ""
    details: str = ""
    pid: int = 0  # the process that computed it
    input_error: bool = False  # an InputError: ``error`` is its message alone, printed as is


def _materialize(ref: Any) -> Any:
    if isinstance(ref, dict):
        return Frames(loaders=ref)
    return ref()


_SERVING: dict[str, str | None] = {"key": None}
_SERVING_LOCK = threading.Lock()


def _serve(setup_key: str) -> None:
    """Forget the setup states and broadcast values of other nodes when this process
    starts serving another node: a process holds one node's state at a time, so a worker
    that served transfer, blend and reconstruct does not keep three factorizations (nodes
    run one after the other; batches of one node share its key and its state)."""
    with _SERVING_LOCK:
        if _SERVING["key"] != setup_key:
            resources.clear()
            _SERVING["key"] = setup_key


def release_workers() -> None:
    """Shut the loky worker pool down (its workers killed).

    Idle workers would keep a node's setup state (a factorization: hundreds of MB on a
    large mesh) while the main process runs a whole node, so the memory of a run would
    depend on which nodes happened to use workers. The scheduler therefore releases the
    pool before it computes a whole node and when the run ends; consecutive per-frame
    nodes share it (a worker forgets the previous node's state when it serves the next).
    """
    from joblib.externals.loky import reusable_executor

    executor = getattr(reusable_executor, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=True)


def _build_state(batch: Batch) -> Any:
    """The setup state of ``batch``'s node, built here from its setup inputs."""
    values = {p: _materialize(r) for p, r in batch.setup_inputs.items()}
    return batch.spec.prepare(values, batch.params)


def run_batch(batch: Batch) -> list[Outcome]:
    """Run a batch of frames of one per-frame node (in a worker or in-process), its setup
    included, with one BLAS thread (``single_threaded``)."""
    with single_threaded():
        return _run_batch(batch)


def _run_batch(batch: Batch) -> list[Outcome]:
    outcomes: list[Outcome] = []
    try:
        spec = batch.spec
        _serve(batch.setup_key)
        started = time.perf_counter()
        state = (
            resources.state(batch.setup_key, lambda: _build_state(batch))
            if spec.setup is not None
            else None
        )
        setup_seconds = time.perf_counter() - started
        broadcast = {
            p: resources.value(r.key, r) if not isinstance(r, dict) else _materialize(r)
            for p, r in batch.broadcast.items()
        }
    except Exception as error:
        return [failure(batch.frames[0][0], 0.0, error, "setup: ")]
    cache = _cache_at(batch.folder) if batch.folder is not None else None
    for frame, result_key, refs in batch.frames:
        start = time.perf_counter()
        try:
            inputs = {**broadcast, **{p: r() for p, r in refs.items()}}
            values = spec.run_frame(state, inputs, batch.params, frame)
        except Exception as error:
            outcomes.append(failure(frame, time.perf_counter() - start, error))
            break
        if cache is None:
            outcomes.append(Outcome(frame, time.perf_counter() - start, values=values))
            continue
        try:
            manifest = manifest_of(functools.partial(cache.put, node=batch.variant), values)
            cache.store(result_key, manifest, node=batch.variant)
        except Exception as error:
            outcomes.append(failure(frame, 0.0, error, "cannot store the result: "))
            break
        outcomes.append(Outcome(frame, time.perf_counter() - start, manifest=manifest))
    if outcomes:
        outcomes[0].setup_seconds = setup_seconds
    pid = os.getpid()
    for outcome in outcomes:
        outcome.pid = pid
    return outcomes


def manifest_of(put: Callable[[Any], str], values: Mapping[str, Any]) -> dict[str, Any]:
    """Keep one result's output values by content (``put``: value -> its key); the
    manifest that names them."""
    return {"ports": {p: {"kind": "value", "key": put(v)} for p, v in values.items()}}


def failure(frame: int, seconds: float, error: BaseException, prefix: str = "") -> Outcome:
    """The outcome of a frame (or a setup, ``prefix``) that raised ``error``: its type,
    message and source line, or, for an ``InputError``, its message alone."""
    details = "".join(traceback.format_exception(error))
    if isinstance(error, InputError):
        return Outcome(
            frame, seconds, error=str(error), details=details, pid=os.getpid(), input_error=True
        )
    stack = traceback.extract_tb(error.__traceback__)
    last = stack[-1] if stack else None
    where = f"{last.filename}:{last.lineno} in {last.name}" if last else ""
    return Outcome(
        frame,
        seconds,
        error=f"{prefix}{type(error).__name__}: {error}",
        where=where,
        details=details,
        pid=os.getpid(),
    )


# --------------------------------------------------------------------------------------
# The worker pool


def _thread_environment(threads: int) -> dict[str, str]:
    """Environment variables that cap the BLAS / OpenMP thread pools of a worker."""
    from joblib._parallel_backends import LokyBackend

    return {name: str(threads) for name in LokyBackend.MAX_NUM_THREADS_VARS}


class WorkerPool:
    """One loky pool of worker processes for the per-frame nodes of a run.

    ``share`` hands batches to the workers one at a time (at most two in flight per
    worker that has answered, one per worker before), taking them from the end of the
    list, while the main process, if it takes part, runs batches from the front itself:
    every frame is computed exactly once, by whichever process is free first, so the
    workers' start-up and setup cost only the frames the main process would have done
    meanwhile. Every process runs frames with one BLAS thread (``single_threaded``), so
    that the processes together use ``jobs`` cores (no oversubscription).
    """

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        self._executor: Any = None

    @property
    def alive(self) -> bool:
        """Whether the pool's workers are running (started and not released)."""
        return self._executor is not None

    def _start(self, workers: int) -> Any:
        """The pool with ``workers`` processes (loky reuses, or resizes, a running one)."""
        from joblib.executor import get_memmapping_executor

        self._executor = get_memmapping_executor(workers, env=_thread_environment(1), timeout=300)
        return self._executor

    def release(self) -> None:
        """Kill the workers (their setup states go with them)."""
        if self._executor is not None:
            self._executor = None
            release_workers()

    def share(
        self, batches: list[Batch], *, main: bool, run: Callable[[Batch], list[Outcome]]
    ) -> Iterator[list[Outcome]]:
        """The outcomes of ``batches``, computed by the workers and (``main``) by this
        process with ``run``; in completion order."""
        workers = max(1, self.jobs - 1 if main else self.jobs)
        executor = self._start(workers)
        queue = deque(batches)
        inflight: dict[Future[list[Outcome]], Batch] = {}
        answered: set[int] = set()  # worker processes that have returned a batch
        try:
            while queue or inflight:
                while queue and len(inflight) < workers + len(answered):
                    batch = queue.pop()
                    inflight[executor.submit(run_batch, batch)] = batch
                finished = [future for future in inflight if future.done()]
                for future in finished:
                    del inflight[future]
                    outcomes = future.result()
                    answered.update(o.pid for o in outcomes)
                    yield outcomes
                if finished:
                    continue
                if main and queue:
                    yield run(queue.popleft())
                elif main and not answered:
                    # no worker is ready yet (start-up, setup): rather than wait, compute
                    # their batches here; a late worker writes the same entries again
                    for future, batch in list(inflight.items()):
                        future.cancel()
                        del inflight[future]
                        yield run(batch)
                elif inflight:
                    wait(list(inflight), return_when=FIRST_COMPLETED)
        finally:
            for future in inflight:
                future.cancel()


def run_threads(batches: list[Batch], threads: int) -> Iterator[list[Outcome]]:
    """The outcomes of ``batches``, run by ``threads`` threads of this process (in
    completion order; the ``threading`` backend).

    The threads share the process's setup states (``resources``: built once, by the
    first thread that needs one, the others waiting for it) and nothing is pickled. They
    overlap where the work releases the GIL: numpy's and the solvers' loops, and the
    cache's reads, writes and checksums (``ebdt.runner.store``). The caller caps BLAS at
    one thread (``single_threaded``, entered in the main thread), so that ``threads``
    threads use ``threads`` cores and every frame gives the same bits as with one job.
    On a failure (an ``Outcome`` with an error, or the caller stopping early) the batches
    not started are cancelled and the running ones finish before this returns.
    """
    from concurrent.futures import ThreadPoolExecutor, as_completed

    executor = ThreadPoolExecutor(max_workers=max(1, threads), thread_name_prefix="ebdt-frames")
    try:
        futures = [executor.submit(run_batch, batch) for batch in batches]
        for future in as_completed(futures):
            yield future.result()
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


_LIMIT_LOCK = threading.Lock()
_LIMIT: dict[str, Any] = {"users": 0, "limiter": None}


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Cap this process's BLAS / OpenMP thread pools at one thread while the block runs.

    Per-frame work runs in parallel over frames, not within a frame; and the same call
    gives the same bits only with the same thread count (OpenBLAS splits a solve
    differently over 1 and 2 threads), so every frame, wherever it runs, uses one.

    The cap is process-wide, so blocks running at once on several threads share it: the
    first to enter sets it, the last to leave restores the previous limits (a thread
    leaving early must not lift the cap under one still computing). Freed memory is kept
    for the next frame from then on (``allocator.keep_freed_memory``).
    """
    from threadpoolctl import threadpool_limits

    keep_freed_memory()

    with _LIMIT_LOCK:
        if _LIMIT["users"] == 0:
            _LIMIT["limiter"] = threadpool_limits(limits=1)
        _LIMIT["users"] += 1
    try:
        yield
    finally:
        with _LIMIT_LOCK:
            _LIMIT["users"] -= 1
            if _LIMIT["users"] == 0:
                _LIMIT["limiter"].restore_original_limits()
                _LIMIT["limiter"] = None


@contextlib.contextmanager
def dask_backend(scheduler: str | None, jobs: int) -> Iterator[None]:
    """joblib's dask backend on a cluster: the one at ``scheduler``, or a LocalCluster of
    ``jobs`` single-threaded worker processes (closed on exit)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise RunError(
            "the dask backend needs dask.distributed: pip install 'ebdt[dask]'", node="-"
        ) from None
    with contextlib.ExitStack() as stack:
        if scheduler:
            stack.enter_context(Client(scheduler))
        else:
            cluster = LocalCluster(
                n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None
            )
            stack.enter_context(cluster)
            stack.enter_context(Client(cluster))
        import joblib

        stack.enter_context(joblib.parallel_config(backend="dask"))
        yield
