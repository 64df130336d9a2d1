"""The cache folder's own tree, fuzzed: links, forged markers, grown and forged entries.

Random changes (hypothesis) to a real cache folder: symbolic links to a folder outside it
in every place ebdt reads or writes, markers that hold anything, entries grown, cut,
flipped or nested deeply (with a valid checksum), FIFOs and stray files named as ebdt
names its own. Whatever is drawn, ``info``, ``verify``, ``load``, ``prune`` and ``clear``
end without a traceback and without blocking; a load returns the value stored or a miss;
nothing outside the folder changes; after ``clear`` no entry is left.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from ebdt.runner import verify  # noqa: E402
from ebdt.runner.cache import Cache, CacheMissError, NotACacheError  # noqa: E402

SETTINGS = settings(
    max_examples=int(os.environ.get("EBDT_FUZZ_EXAMPLES", "25")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
VALUES = [np.arange(12.0).reshape(3, 4), {"a": [1, 2.5, "x"], "b": None}, "text", [np.ones(3)]]
PLACES = ["x", "explain", "runs", "staging", "drops", "sub", "entry", "ebdt-cache.json"]


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` with its bytes (links not followed)."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


def make_victim(folder: Path, cache: Cache, key: str) -> None:
    """Files outside the cache named as ebdt names its own (and one real entry copy)."""
    (folder / "stage-abcdefgh").mkdir(parents=True)
    (folder / "stage-abcdefgh" / "kept.txt").write_text("mine")
    for name in ("a.tmp", ".0123456789abcdef.tmp", "node.json", "20250101T000000-1.keys"):
        (folder / name).write_text("mine")
    (folder / f"{key}.entry").write_bytes(cache.path(key).read_bytes())
    old = time.time() - 7200
    for path in folder.rglob("*"):
        os.utime(path, (old, old))


def place(cache: Cache, keys: list[str], where: str) -> Path:
    """The path in the cache that a change of kind ``where`` affects."""
    if where == "sub":
        return cache.folder / keys[0][:2]
    if where == "entry":
        return cache.path(keys[0])
    return cache.folder / where


def remove(path: Path) -> None:
    if path.is_symlink() or path.is_file() or path.is_fifo():
        path.unlink()
    elif path.is_dir():
        for child in sorted(path.rglob("*"), reverse=True):
            child.rmdir() if child.is_dir() and not child.is_symlink() else child.unlink()
        path.rmdir()


changes = st.one_of(
    st.tuples(st.just("link"), st.sampled_from(PLACES), st.booleans()),
    st.tuples(st.just("marker"), st.binary(max_size=64) | st.just(b'{"format": "ebdt-cache"}')),
    st.tuples(st.just("grow"), st.integers(0, 3), st.integers(0, 1 << 38)),
    st.tuples(st.just("flip"), st.integers(0, 3), st.integers(0, 4000), st.integers(1, 255)),
    st.tuples(st.just("deep"), st.integers(0, 3), st.integers(100, 50_000)),
    st.tuples(st.just("fifo"), st.sampled_from(["entry", "explain/node.json", "runs/x"])),
    st.tuples(
        st.just("stray"),
        st.sampled_from(["runs/20250101T000000-7.keys", "explain/node.json", "entry", "ab/x.tmp"]),
        st.binary(max_size=200),
    ),
)


def apply(cache: Cache, keys: list[str], victim: Path, change: tuple) -> None:
    """Make one drawn change to the cache folder."""
    kind = change[0]
    if kind == "link":
        path = place(cache, keys, change[1])
        if path.exists() or path.is_symlink():
            remove(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        target = victim if change[2] else victim / "node.json"
        path.symlink_to(target)
    elif kind == "marker":
        remove(cache.folder / "ebdt-cache.json")
        (cache.folder / "ebdt-cache.json").write_bytes(change[1])
    elif kind in ("grow", "flip", "deep"):
        path = cache.path(keys[change[1]])
        if not path.is_file() or path.is_symlink():
            return
        if kind == "grow":
            os.truncate(path, change[2])
        elif kind == "flip":
            data = bytearray(path.read_bytes())
            data[change[2] % len(data)] ^= change[3]
            path.write_bytes(bytes(data))
        else:
            document = b"[" * change[2] + b"]" * change[2]
            cache._write_entry(
                keys[change[1]], [len(document).to_bytes(8, "little"), document], "forged", "value"
            )
    elif kind == "fifo":
        path = cache.path(keys[0]) if change[1] == "entry" else cache.folder / change[1]
        if path.parent.is_symlink():
            return
        if path.exists() or path.is_symlink():
            remove(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        os.mkfifo(path)
    else:
        path = cache.path(keys[0]) if change[1] == "entry" else cache.folder / change[1]
        if path.parent.is_symlink() or path.is_symlink():
            return
        if path.exists():
            remove(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(change[2])


@SETTINGS
@given(drawn=st.lists(changes, min_size=1, max_size=5))
def test_the_cache_tree_fuzzed(tmp_path_factory, drawn):
    root = tmp_path_factory.mktemp("fuzz")
    cache = Cache(root / "c")
    cache.create()
    keys = [cache.put(value, node="toy") for value in VALUES]
    cache.record_run(keys)
    cache.write_explain_record("node", {"node": "toy"})
    victim = root / "victim"
    make_victim(victim, cache, keys[1])
    before = snapshot(victim)
    for change in drawn:
        apply(cache, keys, victim, change)
    fresh = Cache(cache.folder)  # as a new process sees it
    start = time.perf_counter()
    try:
        fresh.info()
    except NotACacheError:
        assert not fresh.is_cache()
    verify.verify_entries(fresh)
    for key, value in zip(keys, VALUES, strict=True):
        try:
            loaded = fresh.load(key)
        except CacheMissError:
            continue
        assert repr(loaded) == repr(value)
    fresh.explain_record("node")
    if fresh.is_cache():
        fresh.prune(keep_runs=0)
        fresh.clear()
        assert fresh.entries() == []
    assert time.perf_counter() - start < 10
    assert snapshot(victim) == before
