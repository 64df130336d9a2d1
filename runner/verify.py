"""``ebdt cache verify``: read again and recompute what a cache folder holds; say what differs.

Two levels, as far as the folder allows:

- **Entries** (always): each entry (or a sample of them) is read whole: its header, size
  and checksum; a value's or a file's key is recomputed from its bytes (they are
  content-addressed), and a value is decoded and encoded again, which must give the same
  bytes. A forged entry with a valid checksum is caught here unless it is a result.
- **Results** (with a graph): a result's key hashes its ingredients, which only the graph
  can rebuild. The graph is run into a fresh folder (per-frame nodes on a sample of its
  frames) and every result found in both folders must name the same values.

Nothing is deleted: the findings are printed, and ``ebdt cache clear`` (or deleting the
entries named) is the user's decision.
"""

from __future__ import annotations

import random
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ebdt.runner import codec
from ebdt.runner.store import BadEntryError, Cache, CacheMissError, EntryInfo, digest


@dataclass(frozen=True)
class Finding:
    """One entry whose bytes or value is not what it should be."""

    key: str
    node: str
    problem: str

    def __str__(self) -> str:
        return f"{self.key} ({self.node}): {self.problem}"


def sample_of(items: Sequence[Any], count: int | None, seed: int | None = None) -> list[Any]:
    """``count`` of ``items`` chosen at random, in their order (all if ``count`` is None)."""
    if count is None or count >= len(items):
        return list(items)
    chosen = sorted(random.Random(seed).sample(range(len(items)), count))
    return [items[i] for i in chosen]


def verify_entries(
    cache: Cache, sample: int | None = None, seed: int | None = None
) -> tuple[int, list[Finding]]:
    """(entries checked, findings) over every entry of ``cache`` or a sample of them."""
    entries = sample_of(cache.entries(), sample, seed)
    findings = []
    for entry in entries:
        problem = entry_problem(cache, entry)
        if problem:
            findings.append(Finding(entry.key, entry.node, problem))
    return len(entries), findings


def entry_problem(cache: Cache, entry: EntryInfo) -> str:
    """What is wrong with one entry ("" if nothing is)."""
    try:
        header, payload = cache.read_entry(entry.key)
    except BadEntryError as error:
        return str(error)
    except OSError as error:
        return f"cannot be read: {error.strerror or error}"
    kind = header.get("kind")
    if kind in ("value", "file") and (content := digest(payload)) != entry.key:
        return f"its bytes hash to {content}: not the {kind} its key names"
    if kind == "file":
        return ""
    try:
        value = codec.loads(payload)
    except codec.CodecError as error:
        return str(error)
    if kind == "value" and digest(codec.dumps(value)) != entry.key:
        return "its value, encoded again, gives other bytes"
    if kind == "result" and not _is_manifest(value):
        return "not a result manifest"
    return ""


def _is_manifest(value: Any) -> bool:
    ports = value.get("ports") if isinstance(value, dict) else None
    return isinstance(ports, dict) and all(isinstance(p, dict) for p in ports.values())


def verify_results(
    cache: Cache, graph: Any, sample: int | None = None, seed: int | None = None
) -> tuple[int, list[Finding]]:
    """(results compared, findings): ``graph`` (a loaded ``Graph``) is run into a fresh
    folder, per-frame nodes on ``sample`` of its frames, and each of its results that
    ``cache`` also holds must name the same values (or files)."""
    from ebdt.runner.scheduler import run

    frames = graph.frames if graph.frames is not None else None
    chosen = sample_of(frames, sample, seed) if frames is not None else None
    compared, findings = 0, []
    with tempfile.TemporaryDirectory(prefix="ebdt-verify-") as folder:
        fresh = Cache(folder)
        run(graph, cache=folder, frames=chosen, write=False, keep_all=True, progress=False)
        for entry in fresh.entries():
            if entry.kind != "result" or not cache.contains(entry.key):
                continue
            compared += 1
            try:
                cached = cache.load(entry.key)
            except CacheMissError:
                continue
            problem = _manifest_difference(cache, cached, fresh, fresh.load(entry.key))
            if problem:
                findings.append(Finding(entry.key, entry.node, problem))
    return compared, findings


def _manifest_difference(cache: Cache, cached: Any, fresh: Cache, recomputed: Any) -> str:
    """How a cached result differs from the recomputed one ("" if it does not)."""
    if not _is_manifest(cached):
        return "not a result manifest"
    differences = []
    for port, entry in recomputed["ports"].items():
        other = cached["ports"].get(port)
        if other == entry:
            continue
        if not isinstance(other, dict) or entry.get("kind") != "value":
            differences.append(f"output {port!r} differs from the recomputed one")
            continue
        differences.append(f"output {port!r}: {_value_difference(cache, other, fresh, entry)}")
    if cached.get("files") != recomputed.get("files"):
        differences.append("the files it wrote differ from the recomputed ones")
    return "; ".join(differences)


def _value_difference(cache: Cache, cached: dict, fresh: Cache, recomputed: dict) -> str:
    """How a cached value differs from the recomputed one, measured when both can be read."""
    try:
        old, new = cache.load(cached.get("key", "")), fresh.load(recomputed["key"])
    except CacheMissError:
        return "its cached value differs from the recomputed one (not kept, not compared)"
    try:
        gap = float(np.max(np.abs(np.asarray(old, float) - np.asarray(new, float))))
    except (TypeError, ValueError):
        return "its cached value differs from the recomputed one"
    return f"its cached value differs from the recomputed one by up to {gap:.3g}"
