"""Work shipped to workers: batches of frames of one per-frame node, run in a worker
process (or in-process), each frame's outputs stored as soon as it is computed."""

from __future__ import annotations

import contextlib
import threading
import time
import traceback
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import joblib

from ebdt.runner import node as node_api
from ebdt.runner import resources
from ebdt.runner.cache import (
    Cache,
)
from ebdt.runner.errors import RunError
from ebdt.runner.results import Store
from ebdt.runner.types import Frames


@dataclass(frozen=True)
class StoredRef:
    """A picklable loader of one entry of a cache folder (used in worker processes)."""

    folder: str
    key: str

    def __call__(self) -> Any:
        return Cache(self.folder).load(self.key)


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
    """Shut the loky worker pool down once a per-frame node is done.

    Idle workers would keep that node's setup state (a factorization: hundreds of MB on a
    large mesh) while the main process runs the next whole node, so the memory of a run
    would depend on which nodes happened to use workers. The next per-frame node starts
    a fresh pool (about a second), and holds only its own state.
    """
    from joblib.externals.loky import reusable_executor

    executor = getattr(reusable_executor, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=True)


def run_batch(batch: Batch) -> list[Outcome]:
    """Run a batch of frames of one per-frame node (in a worker or in-process)."""
    outcomes: list[Outcome] = []
    try:
        spec = batch.spec
        _serve(batch.setup_key)
        setup_values = lambda: {p: _materialize(r) for p, r in batch.setup_inputs.items()}  # noqa: E731
        started = time.perf_counter()
        state = (
            resources.state(batch.setup_key, lambda: spec.prepare(setup_values(), batch.params))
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
    cache = Cache(batch.folder) if batch.folder is not None else None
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
            manifest = manifest_of(cache, values, batch.variant)
            cache.store(result_key, manifest, node=batch.variant)
        except Exception as error:
            outcomes.append(failure(frame, 0.0, error, "cannot store the result: "))
            break
        outcomes.append(Outcome(frame, time.perf_counter() - start, manifest=manifest))
    if outcomes:
        outcomes[0].setup_seconds = setup_seconds
    return outcomes


def manifest_of(store: Store, values: Mapping[str, Any], node: str) -> dict[str, Any]:
    """Store one result's output values by content; the manifest that names them."""
    ports = {p: {"kind": "value", "key": store.put(v, node=node)} for p, v in values.items()}
    return {"ports": ports}


def failure(frame: int, seconds: float, error: BaseException, prefix: str = "") -> Outcome:
    stack = traceback.extract_tb(error.__traceback__)
    last = stack[-1] if stack else None
    where = f"{last.filename}:{last.lineno} in {last.name}" if last else ""
    return Outcome(
        frame,
        seconds,
        error=f"{prefix}{type(error).__name__}: {error}",
        where=where,
        details="".join(traceback.format_exception(error)),
    )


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
        stack.enter_context(joblib.parallel_config(backend="dask"))
        yield
