"""Running a validated graph: keys, cache hits, batching over frames, streaming, summary.

Nodes run in topological order. A whole node runs in the main process. Every result (a
whole node, or one frame of a per-frame node) is a small manifest at its key naming the
content keys of its output values (see ``ebdt.runner.cache``); a ``Frames`` output of a
whole node is stored one entry per frame.

A per-frame node runs on the frames common to its mapped inputs, intersected with the
frame selection. Frames found in the cache are not recomputed; the others are cut into
batches of frames, run by the backend (``fork``, the default on Linux, ``threading``,
``loky``, ``sequential`` or ``dask``; why: ``ebdt.runner.backends``). With ``fork`` the
first frame is computed here (it builds the node's setup state and times a frame), then
the rest are shared by this process and ``jobs - 1`` processes forked from it, which
inherit the state (``ebdt.runner.forks``). With ``threading`` (and without a cache
folder) the frames run on ``jobs`` threads of this process, which share the state
(``batches.run_threads``). With ``loky`` or ``dask`` the first frame is timed here too,
and the rest go to worker processes only if that saves more than their start-up and
their own setup (``adaptive``); with ``loky`` the main process keeps taking batches
itself next to ``jobs - 1`` workers.
Results are the same function calls whatever the backend, so they are bit-identical. The
loky pool lives across consecutive per-frame nodes and is released before a whole node
computes (idle workers would hold setup states) and when the run ends. Workers write each
frame's outputs to the cache as soon as it is computed and return only the manifest;
downstream nodes see lazy ``Frames`` whose loaders read the entries, so memory does not
grow with the number of frames. A failing frame stops the run with a ``FrameError``
naming the node, the frame and the graph's input files; the frames finished before it
stay cached, so the next run resumes where this one stopped.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any, get_origin

from ebdt.runner import forks, notes, write_gate
from ebdt.runner import outputs as sink_files
from ebdt.runner.backends import BACKENDS, DEFAULT_BACKEND, STARTUP_SECONDS
from ebdt.runner.batches import (
    Batch,
    InlineRef,
    Outcome,
    StoredRef,
    WorkerPool,
    dask_backend,
    failure,
    manifest_of,
    run_batch,
    run_threads,
    single_threaded,
)
from ebdt.runner.cache import (
    FORMAT,
    Cache,
    CacheMissError,
    MemoryStore,
    NotACacheError,
    canonical,
    expand_files,
    file_digest,
    key_of,
    library_versions,
    sub_key,
)
from ebdt.runner.codehash import code_digests
from ebdt.runner.errors import FrameError, NodeError, RunError
from ebdt.runner.explain import explain_change
from ebdt.runner.frame_selection import FrameSelection, parse_frames
from ebdt.runner.graph import Graph, GraphError, GraphNode
from ebdt.runner.results import (
    FramesValue,
    NodeSummary,
    RunResult,
    SingleValue,
    Store,
    Value,
)
from ebdt.runner.summary import format_summary, progress_bar
from ebdt.runner.types import Frames, InputFile, InputGlob, path_kind

# --------------------------------------------------------------------------------------
# The run

MIN_GAIN = 0.2
"""Seconds that loky workers must save on a per-frame node (adaptive runs) to be used."""

THREAD_BATCH = 2
"""At most this many frames per batch on threads (handing one over costs microseconds)."""

BATCH_SECONDS = 0.25
"""About how long a batch of frames runs (shared runs): long enough that handing it to a
worker costs little, short enough that no process waits long for the last ones."""


def run(
    graph: Graph | str | os.PathLike[str],
    *,
    overrides: Sequence[str] = (),
    cache: str | os.PathLike[str] | None = ".ebdt-cache",
    out: str | os.PathLike[str] | None = None,
    frames: Sequence[int] | FrameSelection | None = None,
    backend: str = DEFAULT_BACKEND,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    adaptive: bool = True,
    write: bool = True,
    keep_all: bool = False,
    overwrite: bool = False,
) -> RunResult:
    """Run a graph; returns its outputs and per-node summary.

    Parameters
    ----------
    graph : a ``Graph`` from ``load_graph``, or a YAML path / packaged graph name
    overrides : ``--set`` strings (only when ``graph`` is a path)
    cache : the cache folder, or None to keep results in memory (``--no-cache``)
    out : the output folder (``${OUT}``), when ``graph`` is a path
    frames : frame selection replacing the graph's ``frames:`` (frame numbers, a
        ``range`` or a ``FrameSelection``; a range is never listed)
    backend : "fork" (the default on Linux: processes forked once a node's setup is
        built), "threading" (threads of this process; the default elsewhere), "loky"
        (worker processes), "sequential" or "dask" (``ebdt.runner.backends``)
    jobs : worker count (default: the number of CPUs)
    scheduler : a dask scheduler address (``backend="dask"``; default: a LocalCluster)
    progress : show progress bars (default: when stderr is a terminal)
    adaptive : with "loky" / "dask", time a node's first frame in-process and use worker
        processes only if they would save more than their start-up (``STARTUP_SECONDS``)
        and setup; False always uses the workers. Results are identical either way.
    write : copy the sinks' files to their destinations once the run has succeeded
        (False: they stay in the cache only; ``RunResult.files`` is then empty)
    keep_all : keep the values of ``cache: recompute`` nodes in the cache folder too (to
        read them from the result: ``RunResult.value``)
    overwrite : let the copy-out replace files in the output folder that ebdt did not
        write (else the run is refused before any work, or before any file is written,
        naming the first such file: ``write_gate.WriteRefusedError``)
    """
    if not isinstance(graph, Graph):
        from ebdt.runner.graph import load_graph

        graph = load_graph(graph, overrides, out=out)
    if graph.missing:
        raise GraphError.collect(graph.missing)
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r} (choose from {', '.join(BACKENDS)})")
    if scheduler and backend != "dask":
        raise GraphError(
            "--scheduler", None, f"a scheduler address needs the dask backend, not {backend!r}"
        )
    if scheduler:
        _check_scheduler(scheduler)
    inputs = sink_files.check_graph(graph, overwrite=overwrite) if write else []
    store = _open_store(cache, graph, inputs)
    runner = _Runner(
        graph,
        store,
        frames=parse_frames(frames) if frames is not None else graph.frames,
        backend=backend,
        jobs=max(1, jobs) if jobs else None,
        scheduler=scheduler,
        progress=sys.stderr.isatty() if progress is None else progress,
        adaptive=adaptive,
        write=write,
        keep_all=keep_all,
    )
    runner.inputs, runner.overwrite = inputs, overwrite
    with store.session():  # what this run reads is not dropped by another run meanwhile
        return runner.run()


def _open_store(
    cache: str | os.PathLike[str] | None, graph: Graph, inputs: Sequence[Path]
) -> Store:
    """The run's store: the cache folder (through the write gate against the graph's
    input files, ``inputs`` when the outputs' check found them, made a cache if new) or,
    without one, memory. ``RunError`` (before any work) for a folder that cannot be one."""
    if cache is None:
        return MemoryStore()
    inputs = inputs or write_gate.graph_inputs(graph.nodes.values())
    write_gate.check([write_gate.Target(Path(cache), "--cache", folder=True)], inputs)
    store = Cache(cache)
    try:
        store.create()
    except NotACacheError as error:
        raise RunError(str(error), node="-") from None
    except OSError as error:
        raise RunError(
            f"cannot use the cache folder {store.folder}: {error.strerror or error}", node="-"
        ) from None
    return store


def _check_scheduler(address: str) -> None:
    """``GraphError`` (before any work) unless a dask scheduler answers at ``address``."""
    try:
        from distributed import Client
    except ImportError:
        raise GraphError(
            "--scheduler", None, "the dask backend needs dask.distributed: pip install 'ebdt[dask]'"
        ) from None
    try:
        with Client(address, timeout="5s"):
            pass
    except (OSError, TimeoutError, ValueError, TypeError) as error:
        raise GraphError(
            "--scheduler", None, f"no dask scheduler answers at {address!r}: {error}"
        ) from None


class _Runner:
    def __init__(
        self,
        graph: Graph,
        store: Store,
        *,
        frames: FrameSelection | None,
        backend: str,
        jobs: int | None,
        scheduler: str | None,
        progress: bool,
        adaptive: bool = True,
        write: bool = True,
        keep_all: bool = False,
    ) -> None:
        self.adaptive = adaptive
        self.graph, self.store, self.selection = graph, store, frames
        self.backend, self.scheduler, self.progress = backend, scheduler, progress
        self._jobs = jobs
        self._pool: WorkerPool | None = None
        self.values: dict[tuple[str, str], Value] = {}
        self.summary: dict[str, NodeSummary] = {}
        self.used: set[str] = set()
        self.sinks: dict[str, dict[str, list[list[Any]]]] = {}  # node -> manifest files
        self.write = write
        self.inputs: list[Path] = []  # the graph's input files: never written over
        self.overwrite = False  # the copy-out may replace files ebdt did not write
        self.pending: dict[str, Callable[[], None]] = {}  # node -> recompute its values
        self.dropped: set[str] = set()  # value keys of `cache: recompute` / `memory` nodes
        self._finished: set[str] = set()  # nodes that have run (for _release_held)
        self._released: set[str] = set()  # `cache: memory` nodes whose values were released
        self.kept: set[str] = set()  # value keys of the other nodes
        self.keep_all = keep_all
        self._dask_started = False
        self._stack: contextlib.ExitStack[Any] | None = None

    @property
    def jobs(self) -> int:
        """The worker count (default: the CPUs; joblib is imported only when needed)."""
        if self._jobs is None:
            import joblib

            self._jobs = max(1, joblib.cpu_count())
        return self._jobs

    def run(self) -> RunResult:
        try:
            with self._backend_context():
                for name, graph_node in self.graph.nodes.items():
                    summary = NodeSummary(name, graph_node.variant, graph_node.spec.per_frame)
                    self.summary[name] = summary
                    start = time.perf_counter()
                    try:
                        if name in self.graph.values:
                            self._run_value(graph_node, summary)
                        elif graph_node.spec.per_frame:
                            self._run_per_frame(graph_node, summary)
                        else:
                            self._run_whole(graph_node, summary)
                    except RunError as error:
                        error.summary = dict(self.summary)
                        raise
                    finally:
                        summary.seconds = time.perf_counter() - start
                        summary.notes = notes.drain()
                    self._release_held(name)
        finally:
            self._release_pool()
            forks.reap(block=True)
            if isinstance(self.store, Cache) and self.used:
                with contextlib.suppress(OSError):
                    self.store.record_run(self.used)
        result = RunResult(self.graph, self.summary, {}, self.store, self.values)
        result.outputs = {
            name: result.value(w.node, w.port) for name, w in self.graph.outputs.items()
        }
        if self.write:
            result.files = self._write_files()
        self._drop_recomputable()
        kept_all = self.keep_all or not isinstance(self.store, Cache)  # (in memory: all)
        result.transient = self.dropped - self.kept
        result.kept = set(self.kept)
        result.dropped = set() if kept_all else result.transient
        return result

    def _write_files(self) -> dict[str, list[str]]:
        """Copy every sink's cached files to its destinations, all or nothing (the time
        is added to the sink's seconds)."""
        for name in [n for n in self.pending if self.graph.nodes[n].spec.sink]:
            self.pending.pop(name)()  # files not kept (cache: recompute): write them again
        plan: dict[str, list[tuple[Path, str]]] = {}
        for name, files in self.sinks.items():
            graph_node = self.graph.nodes[name]
            outputs = sink_files.output_params(graph_node.spec.params, graph_node.params)
            plan[name] = sink_files.planned(files, outputs)
        start = time.perf_counter()
        items = [item for items in plan.values() for item in items]
        try:
            sink_files.materialize(
                self.store,
                items,
                inputs=self.inputs,
                manifest_folder=self.graph.out,
                overwrite=self.overwrite,
            )
        except CacheMissError as error:
            raise RunError(
                f"a cached output file vanished or is corrupted ({error}); run again", node="-"
            ) from None
        except OSError as error:
            raise RunError(f"nothing was written: {error}", node="-") from None
        seconds = (time.perf_counter() - start) / max(1, len(plan))
        for name in plan:
            self.summary[name].seconds += seconds
        return {name: [str(path) for path, _ in items] for name, items in plan.items()}

    @contextlib.contextmanager
    def _backend_context(self) -> Iterator[None]:
        """Owns what the backend starts (a dask cluster: only once work needs it)."""
        with contextlib.ExitStack() as stack:
            self._stack = stack
            yield

    def _start_dask(self) -> None:
        if self._dask_started:
            return
        assert self._stack is not None
        self._stack.enter_context(dask_backend(self.scheduler, self.jobs))
        self._dask_started = True

    # Keys ----------------------------------------------------------------------------

    def _ingredients(self, graph_node: GraphNode, inputs: Mapping[str, str]) -> dict[str, Any]:
        try:
            return self._key_ingredients(graph_node, inputs)
        except TypeError as error:  # a parameter value that has no canonical form
            raise NodeError(
                f"node {graph_node.name} ({graph_node.variant}): {error}", node=graph_node.name
            ) from None

    def _key_ingredients(self, graph_node: GraphNode, inputs: Mapping[str, str]) -> dict[str, Any]:
        spec = graph_node.spec
        files: dict[str, list[list[str]]] = {}
        for name, param in spec.params.items():
            kind = path_kind(param.type)
            if kind in (InputFile, InputGlob) and graph_node.params.get(name) is not None:
                paths = expand_files(graph_node.params[name], kind is InputGlob)
                files[name] = [[os.path.basename(p), file_digest(p)] for p in paths]
        code = code_digests(spec.function, spec.setup)
        return {
            "format": FORMAT,
            "node": spec.name,
            "version": spec.version,
            "code": code,
            "libraries": library_versions(code),
            "params": json.loads(canonical(sink_files.key_params(spec.params, graph_node.params))),
            "files": files,
            "inputs": dict(inputs),
        }

    def _input_files(self, name: str) -> list[str]:
        """The InputFile / InputGlob parameters of ``name`` and everything upstream."""
        found = []
        for other in [*self.graph.upstream(name), name]:
            graph_node = self.graph.nodes[other]
            for param_name, param in graph_node.spec.params.items():
                value = graph_node.params.get(param_name)
                if path_kind(param.type) in (InputFile, InputGlob) and value:
                    found += expand_files(value, is_glob=False)
        return found

    # Values given in memory ----------------------------------------------------------

    def _run_value(self, graph_node: GraphNode, summary: NodeSummary) -> None:
        """Store a value given to ``load_graph(values=...)`` by content: its key is what
        the nodes downstream see, so the same arrays give the same (cached) results."""
        given = self.graph.values[graph_node.name]
        ports = graph_node.spec.outputs
        values = given if len(ports) > 1 else {next(iter(ports)): given}
        for port, value in values.items():
            if get_origin(ports[port].type) is Frames or isinstance(value, Frames):
                frames = _as_frames(value, f"{graph_node.name}.{port}")
                keys = {f: self.store.put(frames[f], node="value") for f in frames}
                self.values[(graph_node.name, port)] = FramesValue(keys)
                self.used.update(keys.values())
            else:
                key = self.store.put(value, node="value")
                self.values[(graph_node.name, port)] = SingleValue(key)
                self.used.add(key)
        summary.cached, summary.why = 1, "given in memory"

    # Whole nodes ---------------------------------------------------------------------

    def _run_whole(self, graph_node: GraphNode, summary: NodeSummary) -> None:
        spec = graph_node.spec
        upstream = {p: self.values[(w.node, w.port)] for p, w in graph_node.inputs.items()}
        ingredients = self._ingredients(graph_node, {p: v.digest() for p, v in upstream.items()})
        key = key_of(ingredients)
        previous = self._previous(graph_node.name)
        transient = graph_node.cache != "persist"
        manifest, miss_reason = self._result_hit(key, values=not transient)
        if manifest is not None:
            summary.cached, summary.why = 1, "cached"
            if transient and not self._values_present(manifest):
                self.pending[graph_node.name] = partial(
                    self._restore_whole, key, graph_node, upstream, summary
                )
        else:
            summary.why = explain_change(previous, ingredients) or miss_reason
            self._restore_inputs(graph_node)
            inputs = {p: v.get(self.store) for p, v in upstream.items()}
            self._release_pool()  # idle workers would hold setup states meanwhile
            manifest = self._compute_whole(key, graph_node, inputs)
            summary.computed = 1
        (self.dropped if transient else self.kept).update(_value_keys(manifest))
        if spec.sink:
            self.sinks[graph_node.name] = manifest.get("files", {})
        for port, entry in manifest["ports"].items():
            if entry["kind"] == "frames":
                self.values[(graph_node.name, port)] = FramesValue(
                    {int(f): k for f, k in entry["keys"].items()}
                )
                self.used.update(entry["keys"].values())
            else:
                self.values[(graph_node.name, port)] = SingleValue(entry["key"])
                self.used.add(entry["key"])
        self.used.add(key)
        self._record(graph_node.name, ingredients)

    # Recomputing on demand (``cache: recompute``) -------------------------------------

    def _values_present(self, manifest: Mapping[str, Any]) -> bool:
        return all(self.store.contains(k) for k in _value_keys(manifest))

    def _restore_inputs(self, graph_node: GraphNode) -> None:
        """Recompute the dropped values of the nodes ``graph_node`` reads (before it runs)."""
        for wire in graph_node.inputs.values():
            restore = self.pending.pop(wire.node, None)
            if restore is not None:
                restore()

    def _restore_whole(
        self,
        key: str,
        graph_node: GraphNode,
        upstream: Mapping[str, Value],
        summary: NodeSummary,
    ) -> None:
        start = time.perf_counter()
        self._restore_inputs(graph_node)
        inputs = {p: v.get(self.store) for p, v in upstream.items()}
        self._release_pool()
        manifest = self._compute_whole(key, graph_node, inputs)
        if graph_node.spec.sink:
            self.sinks[graph_node.name] = manifest.get("files", {})
        summary.computed += 1
        summary.why = f"recomputed: its values are not kept (cache: {graph_node.cache})"
        summary.seconds += time.perf_counter() - start

    def _restore_frames(
        self,
        graph_node: GraphNode,
        broadcast: Mapping[str, Value],
        mapped: Mapping[str, Value],
        frames: list[int],
        result_keys: Mapping[int, str],
        manifests: dict[int, dict[str, Any]],
        summary: NodeSummary,
    ) -> None:
        start = time.perf_counter()
        self._restore_inputs(graph_node)
        self._compute_frames(graph_node, broadcast, mapped, frames, result_keys, manifests, summary)
        summary.why = (
            f"recomputed {len(frames)} frames: values not kept (cache: {graph_node.cache})"
        )
        summary.seconds += time.perf_counter() - start

    def _drop_recomputable(self) -> None:
        """Remove the values of ``cache: recompute`` nodes (their manifests stay), except
        those a kept node's result shares."""
        if not isinstance(self.store, Cache) or self.keep_all:
            return
        self.store.drop(self.dropped - self.kept, keep=self.kept)

    def _compute_whole(
        self, key: str, graph_node: GraphNode, inputs: Mapping[str, Any]
    ) -> dict[str, Any]:
        """Run a whole node (a sink into a staging folder) and store its result."""
        spec = graph_node.spec
        with contextlib.ExitStack() as stack:
            params = dict(graph_node.params)
            root = None
            if spec.sink:
                parent = self.store.staging_folder() if isinstance(self.store, Cache) else None
                root = stack.enter_context(sink_files.staging(parent))
                outputs = sink_files.output_params(spec.params, params)
                params.update(sink_files.stage(outputs, root))
            try:
                result = spec.run_whole(inputs, params)
            except Exception as error:
                outcome = failure(0, 0.0, error)
                raise NodeError(
                    self._failure_message(graph_node, None, outcome),
                    node=graph_node.name,
                    details=outcome.details,
                ) from None
            try:
                files = {}
                if root is not None:
                    files = sink_files.collect(self.store, root, spec.name)
                    result = sink_files.relative(result, root)
                return self._store_whole(key, graph_node, result, files)
            except NodeError:
                raise
            except Exception as error:
                raise NodeError(
                    f"node {graph_node.name} ({spec.name}): cannot store its result: "
                    f"{type(error).__name__}: {error}",
                    node=graph_node.name,
                ) from None

    def _result_hit(self, key: str, *, values: bool = True) -> tuple[dict[str, Any] | None, str]:
        """The manifest of a cached result, if it and every value it names are intact
        (``values=False``: the manifest alone, for nodes whose values are recomputed)."""
        if not self.store.contains(key):
            return None, "no entry"
        try:
            manifest = self.store.load(key)
        except CacheMissError:
            return None, "entry corrupted"
        if not values:
            return manifest, ""
        for entry in manifest["ports"].values():
            keys = entry["keys"].values() if entry["kind"] == "frames" else [entry["key"]]
            if not all(self.store.contains(k) for k in keys):
                return None, "entry corrupted or incomplete"
        for entries in manifest.get("files", {}).values():
            if not all(self.store.contains(entry[1]) for entry in entries):
                return None, "a file it wrote is missing from the cache"
        return manifest, ""

    def _store_whole(
        self,
        key: str,
        graph_node: GraphNode,
        result: dict[str, Any],
        files: Mapping[str, list[list[Any]]],
    ) -> dict[str, Any]:
        spec = graph_node.spec
        ports: dict[str, Any] = {}
        for port, value in result.items():
            if get_origin(spec.outputs[port].type) is Frames:
                if not isinstance(value, Mapping):
                    raise NodeError(
                        f"node {graph_node.name} ({spec.name}): output {port!r} is declared "
                        f"{spec.outputs[port].type_name} but the node returned "
                        f"{type(value).__name__}",
                        node=graph_node.name,
                    )
                keys = {}
                for frame in sorted(value):
                    try:
                        item = value[frame]  # a lazy Frames loads here
                    except Exception as error:
                        outcome = failure(int(frame), 0.0, error)
                        raise NodeError(
                            self._failure_message(graph_node, int(frame), outcome, loading=port),
                            node=graph_node.name,
                            details=outcome.details,
                        ) from None
                    keys[int(frame)] = self._keep(graph_node, item)
                ports[port] = {"kind": "frames", "keys": keys}
            else:
                ports[port] = {"kind": "value", "key": self._keep(graph_node, value)}
        manifest = {"ports": ports, "files": dict(files)}
        self.store.store(key, manifest, node=spec.name)
        return manifest

    # Per-frame nodes -----------------------------------------------------------------

    def _run_per_frame(self, graph_node: GraphNode, summary: NodeSummary) -> None:
        spec, name = graph_node.spec, graph_node.name
        upstream = {p: self.values[(w.node, w.port)] for p, w in graph_node.inputs.items()}
        mapped = {p: v for p, v in upstream.items() if spec.inputs[p].mapped}
        broadcast = {p: v for p, v in upstream.items() if not spec.inputs[p].mapped}
        for port, value in mapped.items():
            if not isinstance(value, FramesValue):
                wire = graph_node.inputs[port]
                raise NodeError(
                    f"node {name} ({spec.name}): input {port!r} is mapped over frames but "
                    f"{wire} did not produce Frames",
                    node=name,
                )
        frames = _common_frames(list(mapped.values()), self.selection)  # type: ignore[arg-type]
        ingredients = self._ingredients(
            graph_node,
            {p: (v.digest() if p in broadcast else "mapped") for p, v in upstream.items()},
        )
        base_key = key_of(ingredients)
        result_keys: dict[int, str] = {}
        for frame in frames:
            per_port = {p: v.keys[frame] for p, v in mapped.items()}  # type: ignore[union-attr]
            result_keys[frame] = sub_key(base_key, "frame", frame, sorted(per_port.items()))
        manifests: dict[int, dict[str, Any]] = {}
        transient = graph_node.cache != "persist"
        for frame in frames:
            manifest, _ = self._result_hit(result_keys[frame], values=not transient)
            if manifest is not None:
                manifests[frame] = manifest
        todo = [f for f in frames if f not in manifests]
        dropped = [f for f in manifests if transient and not self._values_present(manifests[f])]
        summary.cached = len(frames) - len(todo)
        record = dict(ingredients)
        record["mapped"] = {p: v.digest() for p, v in mapped.items()}
        if not todo:
            summary.why = "cached" if frames else "no frames to compute"
        else:
            why = explain_change(self._previous(name), record) or "no entry"
            if summary.cached:
                why += f" ({summary.cached} of {len(frames)} frames cached)"
            summary.why = why
            self._restore_inputs(graph_node)
            self._compute_frames(
                graph_node, broadcast, mapped, todo, result_keys, manifests, summary
            )
        if dropped:
            self.pending[name] = partial(
                self._restore_frames,
                graph_node,
                broadcast,
                mapped,
                dropped,
                result_keys,
                manifests,
                summary,
            )
        for port in spec.outputs:
            self.values[(name, port)] = FramesValue(
                {f: manifests[f]["ports"][port]["key"] for f in frames}
            )
        self.used.update(result_keys.values())
        produced = {e["key"] for m in manifests.values() for e in m["ports"].values()}
        self.used.update(produced)
        (self.dropped if transient else self.kept).update(produced)
        self._record(name, record)

    def _keep(self, graph_node: GraphNode, value: Any) -> str:
        """Store one output value by content (held in memory for ``cache: memory``)."""
        if self._holds(graph_node):
            assert isinstance(self.store, Cache)
            return self.store.hold(value)
        return self.store.put(value, node=graph_node.spec.name)

    def _holds(self, graph_node: GraphNode) -> bool:
        """Whether the node's values live in memory only (``cache: memory`` with a cache
        folder; ``keep_all`` writes them as ``recompute`` would)."""
        return graph_node.cache == "memory" and isinstance(self.store, Cache) and not self.keep_all

    def _release_held(self, finished: str) -> None:
        """Release the held values of ``cache: memory`` nodes every reader of which has
        now run (none left to restore), unless they are graph outputs."""
        self._finished.add(finished)
        if not isinstance(self.store, Cache) or not self.store.held:
            return
        outputs = {w.node for w in self.graph.outputs.values()}
        for name, graph_node in self.graph.nodes.items():
            if name in self._released or name in outputs or not self._holds(graph_node):
                continue
            if name not in self._finished:
                continue
            readers = {
                n for n, g in self.graph.nodes.items() for w in g.inputs.values() if w.node == name
            }
            if readers <= self._finished and not readers & set(self.pending):
                self._released.add(name)
                for key in self._keys_of(name) - self._still_held():
                    self.store.release(key)

    def _keys_of(self, name: str) -> set[str]:
        keys: set[str] = set()
        for (node, _), value in self.values.items():
            if node == name:
                keys.update(value.keys.values() if isinstance(value, FramesValue) else [value.key])
        return keys

    def _still_held(self) -> set[str]:
        """Keys the memory nodes not yet released hold (identical values share a key)."""
        keys: set[str] = set()
        for name, graph_node in self.graph.nodes.items():
            if name not in self._released and self._holds(graph_node):
                keys |= self._keys_of(name)
        return keys

    def _ref(self, key: str) -> Any:
        if isinstance(self.store, Cache):
            if key in self.store.held:  # cache: memory, shipped with the task
                return InlineRef(key, self.store.held[key])
            return StoredRef(str(self.store.folder), key)
        return InlineRef(key, self.store.load(key))

    def _refs(self, value: Value) -> Any:
        if isinstance(value, FramesValue):
            return {f: self._ref(k) for f, k in value.keys.items()}
        return self._ref(value.key)

    def _compute_frames(
        self,
        graph_node: GraphNode,
        broadcast: Mapping[str, Value],
        mapped: Mapping[str, Value],
        todo: list[int],
        result_keys: Mapping[int, str],
        manifests: dict[int, dict[str, Any]],
        summary: NodeSummary,
    ) -> None:
        spec = graph_node.spec
        # values come back to this process when they are held in memory (cache: memory)
        folder = None
        if isinstance(self.store, Cache) and not self._holds(graph_node):
            folder = str(self.store.folder)
        setup_inputs = {p: self._refs(v) for p, v in broadcast.items() if p in spec.setup_inputs}
        other_inputs = {
            p: self._refs(v) for p, v in broadcast.items() if p not in spec.setup_inputs
        }
        in_process = self.backend == "sequential" or self.jobs == 1 or len(todo) == 1
        # The setup's state depends on its own inputs and parameters only: tuning a
        # parameter of the frame function reuses a worker's factorization.
        setup_key = key_of(
            {
                "node": spec.name,
                "version": spec.version,
                "code": code_digests(spec.setup),
                "setup_params": {n: graph_node.params.get(n) for n in spec.setup_params},
                "setup_inputs": {
                    p: broadcast[p].digest() for p in spec.setup_inputs if p in broadcast
                },
            }
        )

        def batches_of(frames: list[int], size: int) -> list[Batch]:
            return [
                Batch(
                    node=graph_node.name,
                    variant=spec.name,
                    spec=spec,
                    setup_key=setup_key,
                    params=graph_node.params,
                    setup_inputs=setup_inputs,
                    broadcast=other_inputs,
                    frames=[
                        (f, result_keys[f], {p: self._ref(v.keys[f]) for p, v in mapped.items()})  # type: ignore[union-attr]
                        for f in frames[start : start + size]
                    ],
                    folder=folder,
                )
                for start in range(0, len(frames), size)
            ]

        bar = progress_bar(graph_node.name, len(todo), self.progress)

        def collect(batches: list[Batch], mode: str) -> Outcome | None:
            return self._collect(graph_node, batches, mode, result_keys, manifests, summary, bar)

        with warnings.catch_warnings(), contextlib.ExitStack() as stack:
            # joblib warns that it cancelled the other batches after a failure: intended
            warnings.filterwarnings("ignore", message=".*tasks which were still being processed")
            stack.callback(bar.close)
            # One BLAS thread for every frame computed in this process, set here in the main
            # thread: a cap set by a worker thread does not reliably reach the others.
            stack.enter_context(single_threaded())
            if in_process:
                collect(batches_of(todo, len(todo)), "main")
                return
            # small batches, so that the threads or processes finish together
            size = max(1, min(THREAD_BATCH, math.ceil(len(todo) / (self.jobs * 8))))
            if self.backend == "fork" and forks.AVAILABLE and folder is not None:
                # forked once the first frame has built the setup state here (and timed a
                # frame); values go through the cache folder (without one, or held in
                # memory: threads)
                first = collect(batches_of(todo[:1], 1), "main")
                assert first is not None  # the first frame ran (or raised)
                size = forks.batch_frames(first.seconds, len(todo) - 1, self.jobs)
                if size:
                    collect(batches_of(todo[1:], size), "fork")
                else:
                    collect(batches_of(todo[1:], len(todo) - 1), "main")
                return
            if self.backend in ("threading", "fork"):
                # threads of this process: no start-up, the setup state shared
                collect(batches_of(todo, size), "threads")
                return
            if not self.adaptive or self.backend not in STARTUP_SECONDS:
                # every frame on the workers (a loky pool, or a cluster): a few batches each
                size = max(1, math.ceil(len(todo) / (self.jobs * 4)))
                collect(batches_of(todo, size), "pool" if self.backend == "loky" else "joblib")
                return
            # Time the first frame here: worker processes only pay off when the time they
            # would save exceeds their start-up and their own setup.
            first = collect(batches_of(todo[:1], 1), "main")
            todo = todo[1:]
            assert first is not None  # the first frame ran (or raised)
            plan = self._plan(first, len(todo))
            if plan is None:
                collect(batches_of(todo, len(todo)), "main")
                return
            mode, size = plan
            collect(batches_of(todo, size), mode)

    def _plan(self, first: Outcome, count: int) -> tuple[str, int] | None:
        """How to run the ``count`` frames left once the first one took ``first.seconds``
        (its setup ``first.setup_seconds``): None (here, in one batch), or the mode
        ("shared": the main process with ``jobs - 1`` loky workers; "joblib": the dask
        cluster) and the frames per batch.

        A worker joins after its start-up (none if the pool is alive) and its own build
        of the setup state; from then on it shares the frames left. It pays when that
        saves ``MIN_GAIN``.
        """
        remaining = first.seconds * count  # (a frame's seconds exclude the setup)
        if self.backend == "dask":
            saved = remaining * (1 - 1 / self.jobs)
            if saved < STARTUP_SECONDS["dask"] + first.setup_seconds:
                return None
            return "joblib", max(1, math.ceil(count / (self.jobs * 4)))
        startup = 0.0 if self._pool is not None and self._pool.alive else STARTUP_SECONDS["loky"]
        helpers = self.jobs - 1
        delay = startup + first.setup_seconds
        saved = 0.0 if remaining <= delay else (remaining - delay) * helpers / (1 + helpers)
        if saved < MIN_GAIN:
            return None
        per_frame = max(remaining / count, 1e-6)
        size = max(1, min(math.ceil(BATCH_SECONDS / per_frame), math.ceil(count / (4 * self.jobs))))
        return "shared", size

    def _collect(
        self,
        graph_node: GraphNode,
        batches: list[Batch],
        mode: str,
        result_keys: Mapping[int, str],
        manifests: dict[int, dict[str, Any]],
        summary: NodeSummary,
        bar: Any,
    ) -> Outcome | None:
        spec = graph_node.spec
        last = None
        for outcomes in self._execute(batches, mode):
            for outcome in outcomes:
                if outcome.error is not None:
                    raise FrameError(
                        self._failure_message(graph_node, outcome.frame, outcome),
                        node=graph_node.name,
                        frame=outcome.frame,
                        details=outcome.details,
                    )
                manifest = outcome.manifest
                if manifest is None:  # --no-cache: the values came back
                    assert outcome.values is not None
                    manifest = manifest_of(partial(self._keep, graph_node), outcome.values)
                    self.store.store(result_keys[outcome.frame], manifest, node=spec.name)
                manifests[outcome.frame] = manifest
                summary.computed += 1
                summary.setup_seconds = max(summary.setup_seconds, outcome.setup_seconds)
                bar.update(1)
                last = outcome
        return last

    def _execute(self, batches: list[Batch], mode: str) -> Iterator[list[Outcome]]:
        """Outcomes of ``batches`` by ``mode``: "main" (in this process), "threads" (``jobs``
        threads of this process), "fork" (this process and ``jobs - 1`` forked ones),
        "shared" (this process and loky workers), "pool" (loky workers only), "joblib"
        (dask through joblib)."""
        if mode == "main":
            for batch in batches:
                yield run_batch(batch)
            return
        if mode == "threads":
            yield from run_threads(batches, self.jobs)
            return
        if mode == "fork":
            yield from forks.run_forked(batches, self.jobs, run_batch)
            return
        if mode in ("shared", "pool"):
            if self._pool is None:
                self._pool = WorkerPool(self.jobs)
            yield from self._pool.share(batches, main=mode == "shared", run=run_batch)
            return
        import joblib

        if self.backend == "dask":
            self._start_dask()
        n_jobs = -1 if self.backend == "dask" else self.jobs
        backend = None if self.backend == "dask" else self.backend
        parallel = joblib.Parallel(n_jobs=n_jobs, backend=backend, return_as="generator_unordered")
        generator = parallel(joblib.delayed(run_batch)(b) for b in batches)
        try:
            yield from generator
        finally:
            close = getattr(generator, "close", None)
            if close is not None:
                close()

    def _release_pool(self) -> None:
        """Kill the loky workers, if any (before a whole node computes; at the end)."""
        if self._pool is not None:
            self._pool.release()

    # Explanations --------------------------------------------------------------------

    def _previous(self, name: str) -> dict[str, Any] | None:
        if isinstance(self.store, Cache):
            return self.store.explain_record(name)
        return None

    def _record(self, name: str, ingredients: Mapping[str, Any]) -> None:
        if isinstance(self.store, Cache):
            with contextlib.suppress(OSError):
                self.store.write_explain_record(name, ingredients)

    def _failure_message(
        self, graph_node: GraphNode, frame: int | None, outcome: Outcome, *, loading: str = ""
    ) -> str:
        if outcome.input_error:  # the input's own refusal says it all, on one line
            return str(outcome.error)
        if loading:  # a whole node's lazy Frames output failed to produce a frame
            at = f" producing frame {frame} of its output {loading!r}"
        else:
            at = f" at frame {frame}" if frame is not None else ""
        lines = [f"node {graph_node.name} ({graph_node.variant}) failed{at}: {outcome.error}"]
        if outcome.where:
            lines.append(f"  raised at {outcome.where}")
        files = self._input_files(graph_node.name)
        if files:
            lines.append("  input files: " + ", ".join(files))
        if frame is not None and not loading:
            lines.append("  frames finished before it are cached: a rerun resumes from there")
        return "\n".join(lines)


def _value_keys(manifest: Mapping[str, Any]) -> set[str]:
    """The content keys a result's manifest names: its values and its files."""
    keys: set[str] = set()
    for entry in manifest["ports"].values():
        keys.update(entry["keys"].values() if entry["kind"] == "frames" else [entry["key"]])
    for entries in manifest.get("files", {}).values():
        keys.update(str(entry[1]) for entry in entries)
    return keys


def _as_frames(value: Any, what: str) -> Frames[Any]:
    """A ``Frames`` from a Frames, a ``{frame: value}`` mapping or a list (frames 0..)."""
    if isinstance(value, Frames):
        return value
    if isinstance(value, Mapping):
        return Frames({int(f): v for f, v in value.items()})
    if isinstance(value, (list, tuple)):
        return Frames(dict(enumerate(value)))
    raise NodeError(
        f"{what} takes frames: a Frames, a {{frame: value}} dict or a list, "
        f"got {type(value).__name__}",
        node=what,
    )


def _common_frames(mapped: Sequence[FramesValue], selection: FrameSelection | None) -> list[int]:
    """The frames every mapped input has, and the selection selects, ascending."""
    if not mapped:
        return []
    common = set(mapped[0].keys)
    for value in mapped[1:]:
        common &= set(value.keys)
    return selection.select(common) if selection is not None else sorted(common)


__all__ = [
    "BACKENDS",
    "FrameError",
    "NodeError",
    "NodeSummary",
    "RunError",
    "RunResult",
    "dask_backend",
    "explain_change",
    "format_summary",
    "run",
]
