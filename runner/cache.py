"""Content-addressed result store and the cache keys of node results.

**Keys.** A node result's key is the xxh3-128 hash of the canonical JSON of its
*ingredients*: registered name and version; the code it runs (``ebdt.runner.codehash``:
one digest per function, class and constant of the ``ebdt`` namespace or of the node's
own package that the node uses, comments and docstrings left out; the framework
``ebdt.runner`` counts only through ``FORMAT``); the versions of the third-party
libraries that code imports (``library_versions``);
the canonical parameters; the keys of the inputs (Merkle); the bytes of the files named
by ``InputFile`` / ``InputGlob`` parameters (glob expanded, sorted); and, for per-frame
nodes, the frame.

**Entries.** A node result (a whole node, or one frame of a per-frame node) is a small
manifest stored at its key, naming for each output port the *content key* of the value
(the hash of its serialized bytes), stored once per content. So when a recomputed
result comes out identical (a comment edited, a loader given one more file), everything
downstream of it stays cached.

Each entry is ``<cache>/<key[:2]>/<key>.joblib``: one header line of JSON (format, the
xxh3-128 checksum of the payload, the producing node) followed by the ``joblib.dump``
payload. Written to a temporary file in the same folder then ``os.replace``d (atomic, so
two runs may share a folder and Ctrl-C never leaves a partial entry); the checksum is
verified on every read and a corrupted or truncated entry is deleted and reported as a
miss (``load`` never returns it). Hits refresh the entry's mtime (``prune --older-than``
counts from the last use).

**Bookkeeping.** ``<cache>/explain/<graph node>.json``: the ingredients of the node's last
key, to explain the next run. ``<cache>/runs/*.keys``: the keys each run used, so that
``prune`` can keep what the last runs need.
"""

from __future__ import annotations

import ast
import contextlib
import glob
import importlib.metadata
import io
import json
import os
import sys
import tempfile
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import joblib
import numpy as np
import xxhash

FORMAT = 2
"""Version of the entry format and of the runner's semantics; part of every key."""

_MAGIC = "ebdt-cache"
_CHUNK = 1 << 20
TEMP_SUFFIX = ".tmp"


class CacheMissError(KeyError):
    """No valid entry for a key (absent, or corrupted and deleted)."""


def digest(data: bytes | str) -> str:
    """xxh3-128 hex digest of bytes (or of UTF-8 text)."""
    if isinstance(data, str):
        data = data.encode()
    return xxhash.xxh3_128_hexdigest(data)


def canonical(value: Any) -> str:
    """Canonical JSON: sorted keys, no spaces; tuples as lists; arrays by content hash."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=_json_default)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return {"array": array_digest(value)}
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot hash a parameter of type {type(value).__name__}")


def array_digest(array: np.ndarray) -> str:
    """Hash of an array's dtype, shape and bytes (C order)."""
    h = xxhash.xxh3_128()
    h.update(f"{array.dtype.str}{array.shape}".encode())
    h.update(np.ascontiguousarray(array).tobytes())
    return h.hexdigest()


def key_of(ingredients: Mapping[str, Any]) -> str:
    """The key of a result: hash of the canonical JSON of its ingredients."""
    return digest(canonical(ingredients))


def sub_key(key: str, *parts: Any) -> str:
    """A derived key, e.g. of one output port of a node result, or of one frame."""
    return digest(canonical([key, *parts]))


_IMPORTS: dict[str, frozenset[str]] = {}
_VERSIONS: dict[str, str] = {}


def library_versions(code: Iterable[str]) -> dict[str, str]:
    """``{distribution: version}`` of the third-party libraries the given code imports.

    ``code`` holds qualified names of functions (the keys of ``code_digests``). The
    modules defining them are read for their imports; every top-level package that is
    neither the standard library nor followed code (``ebdt``) counts, by the version of
    the distribution that provides it, so a node that uses trimesh is keyed by trimesh's
    version and a node that does not is not.
    """
    modules = {name.rpartition(".")[0] for name in code} | set(code)
    packages: set[str] = set()
    for module in modules:
        packages |= _third_party_imports(module)
    provided = _distributions()
    versions = {}
    for package in sorted(packages):
        for distribution in provided.get(package, [package]):
            if distribution not in _VERSIONS:
                try:
                    _VERSIONS[distribution] = importlib.metadata.version(distribution)
                except importlib.metadata.PackageNotFoundError:
                    _VERSIONS[distribution] = "absent"
            versions[distribution] = _VERSIONS[distribution]
    return {name: version for name, version in sorted(versions.items()) if version != "absent"}


def _third_party_imports(module: str) -> frozenset[str]:
    """Top-level packages that ``module``'s source imports, less stdlib and ``ebdt``."""
    if module in _IMPORTS:
        return _IMPORTS[module]
    found: set[str] = set()
    loaded = sys.modules.get(module)
    origin = getattr(loaded, "__file__", None)
    if origin and origin.endswith(".py") and os.path.isfile(origin):
        try:
            tree = ast.parse(Path(origin).read_bytes())
        except SyntaxError:
            tree = ast.Module(body=[], type_ignores=[])
        for statement in ast.walk(tree):
            if isinstance(statement, ast.Import):
                found.update(alias.name.split(".")[0] for alias in statement.names)
            elif isinstance(statement, ast.ImportFrom) and statement.module and not statement.level:
                found.add(statement.module.split(".")[0])
    result = frozenset(
        name for name in found if name not in sys.stdlib_module_names and name != "ebdt"
    )
    _IMPORTS[module] = result
    return result


_DISTRIBUTIONS: dict[str, list[str]] | None = None


def _distributions() -> dict[str, list[str]]:
    global _DISTRIBUTIONS
    if _DISTRIBUTIONS is None:
        _DISTRIBUTIONS = dict(importlib.metadata.packages_distributions())
    return _DISTRIBUTIONS


_FILE_MEMO: dict[tuple[str, int, int], str] = {}


def file_digest(path: str | os.PathLike[str]) -> str:
    """Hash of a file's bytes ("missing" if it does not exist)."""
    try:
        stat = os.stat(path)
    except OSError:
        return "missing"
    memo_key = (os.fspath(path), stat.st_mtime_ns, stat.st_size)
    if memo_key not in _FILE_MEMO:
        h = xxhash.xxh3_128()
        with open(path, "rb") as handle:
            while chunk := handle.read(_CHUNK):
                h.update(chunk)
        _FILE_MEMO[memo_key] = h.hexdigest()
    return _FILE_MEMO[memo_key]


def expand_files(value: Any, is_glob: bool) -> list[str]:
    """The files a path parameter names: a glob (or a list of globs) expanded, sorted;
    for a mapping of paths (e.g. ``dict[int, InputFile]``: frame -> file), its values in
    key order."""
    if value is None:
        return []
    if isinstance(value, Mapping):
        value = [value[k] for k in sorted(value, key=str)]
    items = value if isinstance(value, list) else [value]
    files: list[str] = []
    for item in items:
        item = str(item)
        if is_glob and glob.has_magic(item):
            files += sorted(glob.glob(item, recursive=True))
        else:
            files.append(item)
    return files


# --------------------------------------------------------------------------------------
# The store


@dataclass
class EntryInfo:
    """One cache entry, as listed by ``Cache.entries``."""

    key: str
    path: Path
    size: int
    mtime: float
    node: str
    kind: str  # "result" (a manifest at a result key) or "value" (content-addressed)


class Cache:
    """A cache folder of checksummed joblib entries (see the module documentation)."""

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder).resolve()

    def __reduce__(self) -> tuple[Any, ...]:
        return (Cache, (str(self.folder),))

    def path(self, key: str) -> Path:
        """Where the entry of ``key`` lives."""
        return self.folder / key[:2] / f"{key}.joblib"

    # Reading -----------------------------------------------------------------------

    def load(self, key: str) -> Any:
        """The value stored under ``key``; ``CacheMissError`` if absent or corrupted."""
        path = self.path(key)
        try:
            handle = open(path, "rb")  # noqa: SIM115 (closed by the with below)
        except FileNotFoundError:
            raise CacheMissError(key) from None
        with handle:
            if not self._verify(handle):
                self._discard(path)
                raise CacheMissError(key)
            try:
                value = joblib.load(handle)
            except Exception:
                self._discard(path)
                raise CacheMissError(key) from None
        return value

    def contains(self, key: str) -> bool:
        """Whether a valid entry exists (checksum verified; a bad entry is deleted)."""
        path = self.path(key)
        try:
            handle = open(path, "rb")  # noqa: SIM115 (closed by the with below)
        except FileNotFoundError:
            return False
        with handle:
            valid = self._verify(handle)
        if not valid:
            self._discard(path)
            return False
        self.touch(key)
        return True

    def header(self, path: Path) -> dict[str, Any] | None:
        """The header of an entry file (None if unreadable)."""
        try:
            with open(path, "rb") as handle:
                return _parse_header(handle.readline(4096))
        except OSError:
            return None

    def touch(self, key: str) -> None:
        """Mark an entry as used now (``prune --older-than`` counts from the last use)."""
        with contextlib.suppress(OSError):
            os.utime(self.path(key))

    def _verify(self, handle: io.BufferedReader) -> bool:
        header = _parse_header(handle.readline(4096))
        if header is None:
            return False
        start = handle.tell()
        h = xxhash.xxh3_128()
        while chunk := handle.read(_CHUNK):
            h.update(chunk)
        handle.seek(start)
        return h.hexdigest() == header.get("xxh3")

    def _discard(self, path: Path) -> None:
        with contextlib.suppress(OSError):
            path.unlink()

    # Writing -----------------------------------------------------------------------

    def store(self, key: str, value: Any, *, node: str = "", kind: str = "result") -> None:
        """Write ``value`` under ``key`` atomically (temporary file, then rename)."""
        buffer = io.BytesIO()
        joblib.dump(value, buffer)
        payload = buffer.getbuffer()
        header = {
            "format": _MAGIC,
            "version": FORMAT,
            "xxh3": digest(payload),
            "node": node,
            "kind": kind,
        }
        self._write(self.path(key), (json.dumps(header) + "\n").encode(), payload)

    def put(self, value: Any, *, node: str = "") -> str:
        """Store ``value`` under its content key (the hash of its serialized bytes).

        Identical values share one entry, and a recomputed result that comes out the same
        keeps its key, so what depends on it stays cached (early cutoff).
        """
        buffer = io.BytesIO()
        joblib.dump(value, buffer)
        payload = buffer.getbuffer()
        key = digest(payload)
        if self.contains(key):
            return key
        header = {"format": _MAGIC, "version": FORMAT, "xxh3": key, "node": node, "kind": "value"}
        self._write(self.path(key), (json.dumps(header) + "\n").encode(), payload)
        return key

    def put_file(self, source: str | os.PathLike[str], *, node: str = "") -> str:
        """Store a file's bytes as they are (no serialization) under their content key.

        The written files of sink nodes live in the cache like this, so writing to an
        output folder only copies them out (``read_file``).
        """
        h = xxhash.xxh3_128()
        with open(source, "rb") as handle:
            while chunk := handle.read(_CHUNK):
                h.update(chunk)
        key = h.hexdigest()
        if self.contains(key):
            return key
        header = {"format": _MAGIC, "version": FORMAT, "xxh3": key, "node": node, "kind": "file"}
        path = self.path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        descriptor, temporary = tempfile.mkstemp(
            dir=path.parent, prefix=path.stem[:8] + "-", suffix=TEMP_SUFFIX
        )
        try:
            with os.fdopen(descriptor, "wb") as handle, open(source, "rb") as data:
                handle.write((json.dumps(header) + "\n").encode())
                while chunk := data.read(_CHUNK):
                    handle.write(chunk)
            os.replace(temporary, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
            raise
        return key

    def read_file(self, key: str, destination: IO[bytes]) -> None:
        """Copy the bytes of a file stored by ``put_file`` into ``destination``.

        Raises ``CacheMissError`` when the entry is absent or its checksum does not match
        (the entry is then deleted; what was copied must be discarded by the caller).
        """
        path = self.path(key)
        try:
            handle = open(path, "rb")  # noqa: SIM115 (closed by the with below)
        except FileNotFoundError:
            raise CacheMissError(key) from None
        with handle:
            header = _parse_header(handle.readline(4096))
            if header is None or header.get("kind") != "file" or header.get("xxh3") != key:
                self._discard(path)
                raise CacheMissError(key)
            h = xxhash.xxh3_128()
            while chunk := handle.read(_CHUNK):
                h.update(chunk)
                destination.write(chunk)
        if h.hexdigest() != key:
            self._discard(path)
            raise CacheMissError(key)

    def _write(self, path: Path, *chunks: bytes | memoryview) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        descriptor, temporary = tempfile.mkstemp(
            dir=path.parent, prefix=path.stem[:8] + "-", suffix=TEMP_SUFFIX
        )
        try:
            with os.fdopen(descriptor, "wb") as handle:
                for chunk in chunks:
                    handle.write(chunk)
            os.replace(temporary, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
            raise

    # Bookkeeping -------------------------------------------------------------------

    def explain_record(self, graph_node: str) -> dict[str, Any] | None:
        """The ingredients recorded for a graph node by the previous run (or None)."""
        try:
            return json.loads((self.folder / "explain" / f"{graph_node}.json").read_text())  # type: ignore[no-any-return]
        except (OSError, ValueError):
            return None

    def write_explain_record(self, graph_node: str, record: Mapping[str, Any]) -> None:
        """Record the ingredients of a graph node's key, for the next run's ``--explain``."""
        text = json.dumps(record, sort_keys=True, indent=1, default=_json_default)
        self._write(self.folder / "explain" / f"{graph_node}.json", text.encode())

    def record_run(self, keys: Iterable[str], label: str = "") -> None:
        """Remember the keys a run used (for ``prune --keep-runs``)."""
        stamp = time.strftime("%Y%m%dT%H%M%S")
        name = f"{stamp}-{os.getpid()}-{label}.keys" if label else f"{stamp}-{os.getpid()}.keys"
        self._write(self.folder / "runs" / name, "\n".join(sorted(set(keys))).encode())

    # Management --------------------------------------------------------------------

    def entries(self) -> list[EntryInfo]:
        """Every entry in the folder (temporary files excluded)."""
        found = []
        if not self.folder.is_dir():
            return found
        for sub in sorted(self.folder.iterdir()):
            if not sub.is_dir() or len(sub.name) != 2:
                continue
            for path in sorted(sub.glob("*.joblib")):
                try:
                    stat = path.stat()
                except OSError:
                    continue
                header = self.header(path) or {}
                node = str(header.get("node") or "?")
                kind = str(header.get("kind") or "?")
                found.append(EntryInfo(path.stem, path, stat.st_size, stat.st_mtime, node, kind))
        return found

    def temporary_files(self) -> list[Path]:
        """Leftover temporary files (of interrupted writes, or of writes in progress)."""
        if not self.folder.is_dir():
            return []
        return sorted(self.folder.glob(f"*/*{TEMP_SUFFIX}"))

    def info(self) -> dict[str, Any]:
        """Folder, number of entries, total size and per-node counts and sizes."""
        per_node: dict[str, dict[str, int]] = {}
        entries = self.entries()
        for entry in entries:
            record = per_node.setdefault(entry.node, {"entries": 0, "bytes": 0})
            record["entries"] += 1
            record["bytes"] += entry.size
        return {
            "folder": str(self.folder),
            "entries": len(entries),
            "bytes": sum(e.size for e in entries),
            "runs": len(self._run_files()),
            "nodes": dict(sorted(per_node.items())),
        }

    def clear(self) -> int:
        """Delete every entry and record; returns the number of entries deleted."""
        import shutil

        count = len(self.entries())
        if self.folder.is_dir():
            for sub in self.folder.iterdir():
                if sub.is_dir() and (len(sub.name) == 2 or sub.name in ("explain", "runs")):
                    shutil.rmtree(sub, ignore_errors=True)
        return count

    def prune(self, older_than_days: float | None = None, keep_runs: int | None = None) -> int:
        """Delete entries unused for ``older_than_days`` and/or unused by the last
        ``keep_runs`` runs (entries used since the last recorded run are kept: a run may
        be going on), plus temporary files older than an hour; returns the count."""
        now = time.time()
        keep: set[str] | None = None
        newest = now
        if keep_runs is not None:
            runs = self._run_files()
            # entries used after the last recorded run belong to a run still going on
            newest = max((r.stat().st_mtime for r in runs), default=0.0)
            keep = set()
            for run_file in runs[-keep_runs:] if keep_runs > 0 else []:
                keep.update(run_file.read_text().split())
            for run_file in runs[: max(len(runs) - keep_runs, 0)]:
                run_file.unlink(missing_ok=True)
        removed = 0
        for entry in self.entries():
            old = older_than_days is not None and now - entry.mtime > older_than_days * 86400
            unused = keep is not None and entry.key not in keep and entry.mtime <= newest
            if old or unused:
                entry.path.unlink(missing_ok=True)
                removed += 1
        for temporary in self.temporary_files():
            try:
                if now - temporary.stat().st_mtime > 3600:
                    temporary.unlink()
            except OSError:
                pass
        return removed

    def _run_files(self) -> list[Path]:
        folder = self.folder / "runs"
        return sorted(folder.glob("*.keys")) if folder.is_dir() else []


class MemoryStore:
    """The in-memory stand-in for ``Cache`` used with ``--no-cache``."""

    def __init__(self) -> None:
        self.values: dict[str, Any] = {}

    def load(self, key: str) -> Any:
        """The value under ``key``; ``CacheMissError`` if absent."""
        try:
            return self.values[key]
        except KeyError:
            raise CacheMissError(key) from None

    def contains(self, key: str) -> bool:
        """Whether ``key`` holds a value."""
        return key in self.values

    def store(self, key: str, value: Any, *, node: str = "") -> None:
        """Keep ``value`` under ``key``."""
        self.values[key] = value

    def put(self, value: Any, *, node: str = "") -> str:
        """Keep ``value`` under a new key (no content hashing in memory); returns it."""
        key = f"memory-{len(self.values)}-{id(value):x}"
        self.values[key] = value
        return key

    def put_file(self, source: str | os.PathLike[str], *, node: str = "") -> str:
        """Keep a file's bytes under their content key; returns it."""
        data = Path(source).read_bytes()
        key = digest(data)
        self.values[key] = data
        return key

    def read_file(self, key: str, destination: IO[bytes]) -> None:
        """Copy the bytes kept by ``put_file`` into ``destination``."""
        destination.write(self.load(key))


def _parse_header(line: bytes) -> dict[str, Any] | None:
    try:
        header = json.loads(line)
    except ValueError:
        return None
    if not isinstance(header, dict) or header.get("format") != _MAGIC:
        return None
    return header
