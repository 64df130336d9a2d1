"""The cache store and the ingredients of keys (the code's: ``test_codehash.py``)."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from ebdt.runner.cache import (
    Cache,
    CacheMissError,
    array_digest,
    canonical,
    expand_files,
)


def test_store_and_load_round_trip(tmp_path):
    cache = Cache(tmp_path)
    value = {"V": np.arange(12.0).reshape(4, 3), "name": "x"}
    cache.store("ab" * 16, value, node="toy.x")
    loaded = cache.load("ab" * 16)
    assert loaded["name"] == "x" and np.array_equal(loaded["V"], value["V"])
    assert cache.path("ab" * 16) == tmp_path / "ab" / f"{'ab' * 16}.entry"
    assert [e.node for e in cache.entries()] == ["toy.x"]
    with pytest.raises(CacheMissError):
        cache.load("cd" * 16)


def test_content_keys_are_shared_by_equal_values(tmp_path):
    cache = Cache(tmp_path)
    first = cache.put(np.ones((3, 3)))
    assert cache.put(np.ones((3, 3))) == first
    assert cache.put(np.ones((3, 3), dtype=np.float32)) != first
    assert len(cache.entries()) == 2


@pytest.mark.parametrize(
    "damage",
    [
        lambda data: data[:-7],  # truncated
        lambda data: data[:-3] + bytes([data[-3] ^ 1]) + data[-2:],  # one bit flipped
        lambda data: b"garbage\n" + data,  # bad header
        lambda data: b"",  # empty
    ],
)
def test_damaged_entries_are_deleted_never_returned(tmp_path, damage):
    cache = Cache(tmp_path)
    key = cache.put(np.arange(100.0))
    path = cache.path(key)
    path.write_bytes(damage(path.read_bytes()))
    assert not cache.contains(key)
    assert not path.exists()
    key = cache.put(np.arange(100.0))
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(CacheMissError):
        cache.load(key)
    assert not path.exists()


def test_concurrent_writers_of_one_key(tmp_path):
    cache = Cache(tmp_path)
    value = np.random.default_rng(0).standard_normal((200, 3))

    def write() -> None:
        for _ in range(20):
            cache.store("ef" * 16, value)
            assert np.array_equal(cache.load("ef" * 16), value)

    threads = [threading.Thread(target=write) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert np.array_equal(cache.load("ef" * 16), value)
    assert not cache.temporary_files()


def test_array_digest_sees_dtype_and_shape():
    a = np.zeros(6)
    assert array_digest(a) != array_digest(a.reshape(2, 3))
    assert array_digest(a) != array_digest(a.astype(np.float32))
    assert array_digest(a) == array_digest(np.zeros(6))
    assert canonical({"b": 1, "a": (1, 2)}) == '{"a":[1,2],"b":1}'


def test_expand_files_sorts_globs(tmp_path):
    for name in ("b.txt", "a.txt", "c.dat"):
        (tmp_path / name).write_text(name)
    assert expand_files(str(tmp_path / "*.txt"), True) == [
        str(tmp_path / "a.txt"),
        str(tmp_path / "b.txt"),
    ]
    assert expand_files([str(tmp_path / "c.dat")], True) == [str(tmp_path / "c.dat")]
    assert expand_files(None, False) == []


def test_an_entry_under_another_keys_name_is_a_miss(tmp_path):
    """Each entry names its key, and the checksum covers key and payload: a valid entry
    copied or moved under another key's name is never returned for it."""
    cache = Cache(tmp_path)
    one, two = "11" * 16, "22" * 16
    cache.store(one, {"frame": 1})
    cache.store(two, {"frame": 2})
    a, b = cache.path(one), cache.path(two)
    data_a, data_b = a.read_bytes(), b.read_bytes()
    a.write_bytes(data_b)
    b.write_bytes(data_a)
    for key in (one, two):
        with pytest.raises(CacheMissError):
            cache.load(key)
    assert not cache.contains(one) and not cache.contains(two)


def test_a_folder_becomes_a_cache_only_when_empty(tmp_path):
    from ebdt.runner.cache import NotACacheError

    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(NotACacheError, match="not an ebdt cache"):
        Cache(tmp_path).create()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
    fresh = Cache(tmp_path / "new")
    fresh.create()
    assert fresh.is_cache()
    fresh.create()  # again: nothing to do


def test_management_refuses_a_folder_that_is_not_a_cache(tmp_path):
    from ebdt.runner.cache import NotACacheError

    (tmp_path / "ab").mkdir()
    (tmp_path / "ab" / "photo.jpg").write_bytes(b"\xff\xd8")
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "notes.keys").write_text("x")
    for action in (Cache(tmp_path).clear, Cache(tmp_path).prune, Cache(tmp_path).info):
        with pytest.raises(NotACacheError):
            action()
    assert (tmp_path / "ab" / "photo.jpg").exists() and (tmp_path / "runs" / "notes.keys").exists()


def test_clear_and_prune_remove_only_what_they_recognise(tmp_path):
    cache = Cache(tmp_path / "c")
    cache.create()
    key = cache.put(np.arange(3.0))
    cache.record_run([key])
    foreign = [
        cache.path(key).parent / "holiday.jpg",  # in an entry folder
        cache.folder / "README.txt",
        cache.folder / "runs" / "binary.keys",  # not text
    ]
    for path in foreign:
        path.write_bytes(b"\x00\xff\xfe binary")
    assert cache.prune(keep_runs=0) == 1  # the entry no recorded run kept
    assert cache.clear() == 0
    assert all(path.exists() for path in foreign)
    assert not cache.entries() and cache.is_cache()
    with pytest.raises(ValueError):
        cache.prune(older_than_days=float("nan"))
    with pytest.raises(ValueError):
        cache.prune(older_than_days=-5)


def test_library_versions_follow_imports_inside_functions_without_a_full_scan():
    """A module that imports trimesh inside its functions is keyed by trimesh's version;
    one importing yaml by PyYAML's, found beside the package (its top_level.txt), not by
    scanning every installed distribution's files."""
    import subprocess
    import sys

    script = """
import importlib.metadata, json
from ebdt.runner import cache
from ebdt.runner.codehash import module_imports
imports = module_imports("ebdt.nodes.io.meshes")
versions = cache.library_versions(["ebdt.nodes.io.meshes.read_mesh", "ebdt.runner.graph_yaml.x"])
print(json.dumps([imports, versions, cache._DISTRIBUTIONS is None,
                  importlib.metadata.version("PyYAML"), importlib.metadata.version("trimesh")]))
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    imports, versions, no_scan, pyyaml, trimesh = json.loads(done.stdout.splitlines()[-1])
    assert "trimesh" in imports
    assert versions.get("trimesh") == trimesh and versions.get("PyYAML") == pyyaml
    assert no_scan
