"""Trust in the cache folder (issue 21): commands act only on what ebdt wrote, no link is
followed, entries are read with bounded work, and runs that share a folder hold.

Each test builds its own truth: files it wrote itself outside or inside the folder (their
bytes must be unchanged), sizes and times measured here, exit statuses of real runs.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from test_cli_transfer import cli as cli_in  # ebdt ARGS in-process

from ebdt.runner.cache import Cache, CacheMissError

BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))
from cache_stress import stress, write_creature  # noqa: E402

sys.path.remove(str(BENCH))

FRAMES = 4


@pytest.fixture(scope="module")
def creature(tmp_path_factory):
    """The synthetic creature as files: source reference and frames, target, examples."""
    return write_creature(tmp_path_factory.mktemp("creature"), frames=FRAMES, examples=[0, 2])


def transfer_args(folder: Path, method: str, out: Path, cache: Path) -> list[str]:
    args = ["transfer", "--source-ref", folder / "source_ref.obj"]
    args += ["--source", str(folder / "source" / "frame_*.obj"), "--target", folder / "target.obj"]
    args += ["--method", method, "--out", out, "--cache", cache]
    if method != "dt":
        args += ["--examples", folder / "examples"]
    return [str(a) for a in args]


def cli(*args: str | Path) -> tuple[int, str, str]:
    """``ebdt ARGS`` in-process: (exit status, stdout, stderr)."""
    return cli_in(*args, cwd=Path.cwd())


def tree(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (links not followed) by relative path, with its bytes."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


def real_cache(folder: Path) -> tuple[Cache, str]:
    """A cache folder holding one value entry, one run record and one explain record."""
    cache = Cache(folder)
    cache.create()
    key = cache.put(np.arange(5.0), node="toy.x")
    cache.record_run([key])
    cache.write_explain_record("node", {"node": "toy.x"})
    return cache, key


def victim(folder: Path) -> dict[str, bytes]:
    """A folder outside any cache with files named as ebdt names its own (a temporary
    file, an explain record, a run record, a staging folder, an entry); returns its tree."""
    (folder / "stage-abcdefgh").mkdir(parents=True)
    (folder / "stage-abcdefgh" / "precious.txt").write_text("mine")
    (folder / "a.tmp").write_text("mine")
    (folder / ".0123456789abcdef.tmp").write_text("mine")
    (folder / "s.json").write_text('{"mine": 1}')
    (folder / "node.json").write_text('{"format": "ebdt-explain", "version": 1}\n{}')
    (folder / "20250101T000000-1.keys").write_text("ab" * 16)
    old = time.time() - 7200  # older than prune's hour for temporary files
    for path in folder.rglob("*"):
        os.utime(path, (old, old))
    return tree(folder)


# ------------------------------------------------------------------------------------
# Commands act only on what ebdt wrote


def test_clear_and_prune_leave_foreign_files_in_a_marked_folder(tmp_path):
    """A folder with a marker, holding files ebdt never wrote in a folder of its own and
    in explain/: clear and prune delete none of them (on main: both deleted)."""
    folder = tmp_path / "marked"
    Cache(folder).create()
    (folder / "b").mkdir()
    (folder / "b" / "r.tmp").write_text("mine")
    (folder / "explain").mkdir()
    (folder / "explain" / "s.json").write_text('{"mine": true}')
    old = time.time() - 7200
    os.utime(folder / "b" / "r.tmp", (old, old))
    before = tree(folder)
    assert cli("cache", "prune", "--cache", folder)[0] == 0
    assert cli("cache", "clear", "--cache", folder)[0] == 0
    after = tree(folder)
    assert after.pop("ebdt-cache.lock", b"") == b""  # ebdt's own (runs share the folder by it)
    assert after == before


@pytest.mark.parametrize("link", ["x", "explain", "staging", "runs", "ab"])
def test_links_inside_a_cache_are_never_followed(tmp_path, link):
    """``c/x -> victim`` (and ``explain``, ``staging``, ``runs``, an entry folder):
    clear, prune and info leave the victim's files as they were (on main: deleted)."""
    cache, _ = real_cache(tmp_path / "c")
    victim(tmp_path / "victim")
    key = "ab" + "0" * 30  # an entry in the victim, named and headed as ebdt's
    cache.store(key, [1, 2, 3])
    shutil.copy(cache.path(key), tmp_path / "victim" / f"{key}.entry")
    cache.discard(key)
    before = tree(tmp_path / "victim")
    if (cache.folder / link).exists():
        shutil.rmtree(cache.folder / link)
    (cache.folder / link).symlink_to(tmp_path / "victim", target_is_directory=True)
    assert cli("cache", "info", "--cache", cache.folder)[0] == 0
    assert cli("cache", "prune", "--keep-runs", "0", "--cache", cache.folder)[0] == 0
    assert cli("cache", "clear", "--cache", cache.folder)[0] == 0
    assert tree(tmp_path / "victim") == before
    assert (cache.folder / link).is_symlink()  # not ebdt's: left alone


def test_clear_removes_what_ebdt_wrote(tmp_path):
    """The other side of the above: what ebdt wrote is all removed by clear."""
    cache, key = real_cache(tmp_path / "c")
    (cache.folder / "staging" / "stage-abcdefgh").mkdir(parents=True)
    assert cache.clear() == 1
    left = {p.name for p in cache.folder.iterdir()} - {"ebdt-cache.lock"}
    assert left == {"ebdt-cache.json"}


def test_writes_never_go_through_a_link(tmp_path):
    """An explain record, an entry or a run record whose folder is a link is not written
    there (on main: written into the link's target)."""
    cache, _ = real_cache(tmp_path / "c")
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "node.json").write_text("mine")
    for name in ("explain", "runs"):
        shutil.rmtree(cache.folder / name)
        (cache.folder / name).symlink_to(outside)
    key = "cd" * 16
    (cache.folder / "cd").symlink_to(outside)
    with pytest.raises(OSError, match="symbolic link"):
        cache.write_explain_record("node", {"x": 1})
    with pytest.raises(OSError, match="symbolic link"):
        cache.store(key, 1)
    with pytest.raises(OSError, match="symbolic link"):
        cache.record_run([key])
    assert tree(outside) == {"node.json": b"mine"}


def test_a_run_writes_nothing_through_a_linked_explain_folder(creature, tmp_path):
    """``ebdt transfer`` with ``<cache>/explain -> victim`` leaves the victim's
    ``transfer.json`` as it was (on main: replaced by the run's record) and succeeds."""
    cache = tmp_path / "c"
    Cache(cache).create()
    outside = tmp_path / "victim"
    outside.mkdir()
    (outside / "transfer.json").write_text("mine")
    (cache / "explain").symlink_to(outside)
    status, _, err = cli(*transfer_args(creature, "dt", tmp_path / "out", cache))
    assert status == 0, err
    assert tree(outside) == {"transfer.json": b"mine"}
    assert len(list((tmp_path / "out").glob("frame_*.obj"))) == FRAMES


def test_a_folder_removed_during_a_run_comes_back_with_its_marker(tmp_path):
    """The next write after the folder is removed makes it again, marked: every command
    accepts it (on main: remade without the marker, then refused)."""
    cache, _ = real_cache(tmp_path / "c")
    shutil.rmtree(cache.folder)
    key = cache.put({"a": 1})
    assert cache.is_cache() and cache.load(key) == {"a": 1}
    status, out, err = cli("cache", "info", "--cache", cache.folder)
    assert status == 0 and "1 entries" in out, err


def test_a_marker_must_be_ebdts_and_no_link(tmp_path):
    """A marker that holds something else, or is a link to a real one, makes no cache."""
    real, _ = real_cache(tmp_path / "real")
    forged = tmp_path / "forged"
    forged.mkdir()
    (forged / "ebdt-cache.json").write_text("not json")
    linked = tmp_path / "linked"
    linked.mkdir()
    (linked / "ebdt-cache.json").symlink_to(real.folder / "ebdt-cache.json")
    for folder in (forged, linked):
        assert not Cache(folder).is_cache()
        status, _, err = cli("cache", "clear", "--cache", folder)
        assert status == 2 and "not an ebdt cache" in err


# ------------------------------------------------------------------------------------
# Entries read with bounded work


def measured(action):
    """(result or exception, seconds, peak bytes allocated) of ``action()``."""
    tracemalloc.start()
    start = time.perf_counter()
    try:
        outcome = action()
    except Exception as error:  # noqa: BLE001  (the test inspects it)
        outcome = error
    seconds = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return outcome, seconds, peak


@pytest.mark.parametrize("size", [1 << 30, 200 << 30])
def test_a_grown_entry_is_a_miss_read_in_bounded_work(tmp_path, size):
    """An entry grown to 1 GB or 200 GB (a sparse file, its header kept) is a miss in
    under 2 s with under 200 MB allocated, and deleted (on main: 200 GB gives
    _ArrayMemoryError; 1 GB is read whole, 1 GB allocated)."""
    cache = Cache(tmp_path / "c")
    cache.create()
    key = cache.put(np.arange(1000.0))
    os.truncate(cache.path(key), size)
    assert cache.path(key).stat().st_size == size
    outcome, seconds, peak = measured(lambda: cache.load(key))
    assert isinstance(outcome, CacheMissError), outcome
    assert seconds <= 2.0 and peak <= 200 << 20, (seconds, peak)
    assert not cache.path(key).exists()


def test_an_entry_cut_short_is_a_miss(tmp_path):
    cache = Cache(tmp_path / "c")
    key = cache.put(np.arange(1000.0))
    data = cache.path(key).read_bytes()
    cache.path(key).write_bytes(data[:-8])
    with pytest.raises(CacheMissError):
        cache.load(key)


def test_a_grown_entry_in_a_run_is_recomputed(creature, tmp_path):
    """Every value entry of a run grown to 200 GB: the next run recomputes them and writes
    the same frames, in bounded time."""
    cache = tmp_path / "c"
    status, _, err = cli(*transfer_args(creature, "dt", tmp_path / "a", cache))
    assert status == 0, err
    for entry in Cache(cache).entries():
        if entry.kind == "value":
            os.truncate(entry.path, 200 << 30)
    start = time.perf_counter()
    status, _, err = cli(*transfer_args(creature, "dt", tmp_path / "b", cache))
    assert status == 0, err
    assert time.perf_counter() - start < 60
    assert tree(tmp_path / "b") == tree(tmp_path / "a")
    assert all(e.size < 1 << 30 for e in Cache(cache).entries())


def forged_entry(cache: Cache, key: str, document: bytes, kind: str = "value") -> None:
    """An entry with a valid header (size, checksum) around a codec payload whose JSON
    document is ``document``."""
    payload = [len(document).to_bytes(8, "little"), document]
    cache._write_entry(key, payload, "forged", kind)


def test_deeply_nested_json_in_an_entry_is_a_miss(tmp_path):
    """A value document nested 100 000 deep, and a header line nested 2000 deep: a miss,
    never a RecursionError (on main: RecursionError)."""
    cache = Cache(tmp_path / "c")
    cache.create()
    deep = b"[" * 100_000 + b"]" * 100_000
    forged_entry(cache, "ef" * 16, deep)
    with pytest.raises(CacheMissError):
        cache.load("ef" * 16)
    header = b"[" * 2000 + b"]" * 2000
    path = cache.path("12" * 16)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(header + b"\n" + b"payload")
    with pytest.raises(CacheMissError):
        cache.load("12" * 16)
    assert cache.entries() == []


def test_a_value_nested_too_deeply_is_refused_when_stored(tmp_path):
    """What could not be read back is not written: a clear CodecError at store time."""
    from ebdt.runner.codec import CodecError

    value: list = []
    for _ in range(300):
        value = [value]
    with pytest.raises(CodecError, match="nested"):
        Cache(tmp_path / "c").put(value)


def test_deeply_nested_explain_records_and_output_manifests_are_ignored(tmp_path):
    """explain/<node>.json and .ebdt-outputs.json nested 100 000 deep are read as absent
    (on main: RecursionError)."""
    from ebdt.runner import outputs

    cache, _ = real_cache(tmp_path / "c")
    deep = "[" * 100_000 + "]" * 100_000
    (cache.folder / "explain" / "node.json").write_text(
        '{"format": "ebdt-explain", "version": 1}\n' + deep
    )
    assert cache.explain_record("node") is None
    out = tmp_path / "out"
    out.mkdir()
    (out / outputs.MANIFEST).write_text('{"files": ' + deep + "}")
    assert outputs.read_manifest(out) == {}


def test_load_json_names_the_file_and_the_depth(tmp_path):
    from ebdt.runner.jsonfile import JSONFileError, load_json

    path = tmp_path / "deep.json"
    path.write_text('{"a": "[[[[", "b": ' + "[" * 70 + "]" * 70 + "}")
    with pytest.raises(JSONFileError, match=r"deep\.json: JSON nested 71 deep \(at most 64\)"):
        load_json(path)
    assert load_json(path, max_depth=71)["a"] == "[[[["
    text = json.dumps({"s": '\\"[[[' * 40, "n": [[[1]]]})  # brackets in strings, escapes
    assert load_json(text, max_depth=4) == json.loads(text)


# ------------------------------------------------------------------------------------
# Runs that share one folder


def test_a_value_is_dropped_only_once_no_run_holds_the_folder(tmp_path):
    """A run's drops wait while another run holds the folder; the last to end does them,
    less what any of them keeps."""
    one, two = Cache(tmp_path / "c"), Cache(tmp_path / "c")
    one.create()
    dropped = one.put(np.arange(3.0))
    shared = one.put(np.arange(4.0))
    with one.session():
        with two.session():
            two.drop([dropped, shared])
        assert two.path(dropped).exists()  # one still holds the folder
        one.drop([], keep=[shared])
        one.drop([dropped], keep=[shared])
    assert not one.path(dropped).exists() and one.load(shared).tolist() == [0, 1, 2, 3]
    assert not list((tmp_path / "c" / "drops").iterdir())


def test_clear_and_prune_wait_for_no_run(tmp_path):
    cache, key = real_cache(tmp_path / "c")
    with Cache(cache.folder).session():
        status, _, err = cli("cache", "clear", "--cache", cache.folder)
        assert status == 1 and "in use by a run" in err
    assert cache.load(key).tolist() == [0, 1, 2, 3, 4]
    assert cache.clear() == 1


@pytest.mark.slow
def test_runs_sharing_a_folder_all_succeed(creature, tmp_path):
    """Four mixed runs (dt, ebdt, pyun, ebdt) at once on one folder: every run succeeds
    (on main: a round of four failed 3 times in 3, CacheMissError or "a cached output file
    vanished")."""
    held, failures = stress(creature, tmp_path, rounds=1, runs=4)
    assert failures == [] and held == 4, failures


def test_the_stress_bench_reports_its_count(creature, tmp_path):
    """``bench/cache_stress.py`` prints how many runs held (here one run)."""
    bench = BENCH / "cache_stress.py"
    done = subprocess.run(
        [sys.executable, bench, "--rounds", "1", "--runs", "1", "--data", creature],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "held 1 of 1 runs" in done.stdout


# ------------------------------------------------------------------------------------
# ebdt cache verify, and the folder given positionally


def dt_overrides(folder: Path) -> list[str]:
    """The ``--set`` values that make the packaged ``dt`` graph the run ``transfer_args``
    starts with ``--method dt``."""
    return [
        "--set",
        f"load_source_ref.params.path={folder / 'source_ref.obj'}",
        "--set",
        f"load_source.params.pattern={folder / 'source' / 'frame_*.obj'}",
        "--set",
        f"load_target.params.path={folder / 'target.obj'}",
    ]


def test_verify_finds_forged_values_and_with_the_graph_forged_results(creature, tmp_path):
    """A value entry rewritten with another value's bytes (checksum made valid) is found by
    ``ebdt cache verify DIR``; a result manifest pointing at another frame's value is found
    only by recomputing it (``--graph``), which measures the difference."""
    folder = tmp_path / "c"
    assert cli(*transfer_args(creature, "dt", tmp_path / "out", folder))[0] == 0
    status, out, _ = cli("cache", "verify", folder)
    assert status == 0 and " 0 not as written" in out
    cache = Cache(folder)
    entries = cache.entries()
    transfers = [e for e in entries if e.node == "transfer.sumner" and e.kind == "result"]
    manifests = {e.key: cache.load(e.key) for e in transfers}
    first, second = (manifests[e.key]["ports"]["out"]["key"] for e in transfers[:2])
    vertices = {k: cache.load(k) for k in (first, second)}
    gap = float(np.max(np.abs(vertices[first] - vertices[second])))
    assert gap > 0
    # a result forged: its frame now names the other frame's vertices
    forged = manifests[transfers[0].key]
    forged["ports"]["out"]["key"] = second
    cache.store(transfers[0].key, forged, node="transfer.sumner")
    status, out, _ = cli("cache", "verify", folder)
    assert status == 0, "a forged result with a valid checksum is not visible without the graph"
    status, out, err = cli("cache", "verify", folder, "--graph", "dt", *dt_overrides(creature))
    assert status == 1, err
    assert transfers[0].key in out and f"by up to {gap:.3g}" in out
    assert sum(line.startswith("  ") for line in out.splitlines()) == 1
    # a value forged: the other frame's bytes under its key, checksum made valid
    _, payload = cache.read_entry(second)
    cache._write_entry(first, [bytes(payload)], "transfer.sumner", "value")
    status, out, _ = cli("cache", "verify", "--cache", folder)
    assert status == 1 and f"{first} (transfer.sumner): its bytes hash to {second}" in out


def test_cache_commands_take_the_folder_positionally(tmp_path):
    cache, _ = real_cache(tmp_path / "c")
    positional = cli("cache", "info", cache.folder, "--json")  # (DIR right after the action)
    named = cli("cache", "info", "--json", "--cache", cache.folder)
    assert positional[0] == named[0] == 0 and positional[1] == named[1]
    assert json.loads(positional[1])["entries"] == 1
    status, _, err = cli("cache", "info", cache.folder, "--cache", tmp_path)
    assert status == 2 and "two cache folders" in err
