"""The cache folder: checksummed, data-only entries, each bound to its own key.

**Trust.** A cache folder is data, never code. Values are written with
``ebdt.runner.codec`` (JSON plus ``.npy`` arrays read with ``allow_pickle=False``), files
of sink nodes as their raw bytes; reading an entry never unpickles anything. Every entry
names its own key in its header, and its checksum covers the key and the payload, so an
entry copied or moved under another key's name is detected and treated as a miss (then
recomputed), never returned for that key.

**Layout.** ``<cache>/ebdt-cache.json`` marks the folder as an ebdt cache (its format);
``info``, ``clear`` and ``prune`` refuse a folder without it, and remove only files whose
names and headers they recognise. Each entry is ``<cache>/<key[:2]>/<key>.entry``: one
JSON header line (format, key, kind, producing node, the xxh3-128 of key + payload)
followed by the payload. Writes go to a temporary file in the same folder, then
``os.replace`` (atomic: two runs may share a folder, and Ctrl-C never leaves a partial
entry). A damaged entry is deleted and reported as a miss. Hits refresh the entry's
modification time (``prune --older-than`` counts from the last use).

**Bookkeeping.** ``<cache>/explain/<graph node>.json``: the ingredients of the node's
last key, to explain the next run. ``<cache>/runs/*.keys``: the keys each run used, so
that ``prune --keep-runs`` can keep what the last runs need.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import xxhash

from ebdt.runner import codec

STORE_FORMAT = 3
"""Version of the on-disk layout (``ebdt-cache.json``)."""

MARKER = "ebdt-cache.json"
MAGIC = "ebdt-cache"
ENTRY_SUFFIX = ".entry"
TEMP_SUFFIX = ".tmp"
_CHUNK = 1 << 20
_KEY = re.compile(r"^[0-9a-f]{32}$")
_RUN_FILE = re.compile(r"^\d{8}T\d{6}-\d+(-[A-Za-z0-9_.-]+)?\.keys$")
_EXPLAIN_FILE = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*\.json$")


class CacheMissError(KeyError):
    """No valid entry for a key (absent, damaged, or not this key's)."""


class NotACacheError(OSError):
    """A folder given as a cache that is not one (no ``ebdt-cache.json``)."""


def digest(data: bytes | str) -> str:
    """xxh3-128 hex digest of bytes (or of UTF-8 text)."""
    if isinstance(data, str):
        data = data.encode()
    return xxhash.xxh3_128_hexdigest(data)


@dataclass
class EntryInfo:
    """One cache entry, as listed by ``Cache.entries``."""

    key: str
    path: Path
    size: int
    mtime: float
    node: str
    kind: str  # "result" (a manifest), "value" (content-addressed) or "file"


class Cache:
    """A cache folder of data-only entries (see the module documentation)."""

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder).resolve()
        self.held: dict[str, Any] = {}
        """Values kept in this process's memory only, by content key (``hold``)."""

    def __reduce__(self) -> tuple[Any, ...]:
        return (Cache, (str(self.folder),))

    def path(self, key: str) -> Path:
        """Where the entry of ``key`` lives."""
        return self.folder / key[:2] / f"{key}{ENTRY_SUFFIX}"

    # The folder ----------------------------------------------------------------------

    def is_cache(self) -> bool:
        """Whether the folder carries the ebdt cache marker."""
        return (self.folder / MARKER).is_file()

    def create(self) -> None:
        """Make the folder a cache: create it, or mark it when it is empty.

        Raises ``NotACacheError`` for a folder that holds other things and no marker
        (nothing is written into it).
        """
        if self.is_cache():
            return
        if self.folder.is_dir() and any(self.folder.iterdir()):
            time.sleep(0.5)  # another run may be making this folder a cache right now
            if self.is_cache():
                return
        if self.folder.exists() and (not self.folder.is_dir() or any(self.folder.iterdir())):
            if any(self.folder.glob("[0-9a-f][0-9a-f]/*.joblib")):
                raise NotACacheError(
                    f"{self.folder} is a cache of an older ebdt (pickled entries, which are no "
                    f"longer read): delete it (rm -r {self.folder}) or choose another --cache"
                )
            raise NotACacheError(
                f"{self.folder} is not an ebdt cache (no {MARKER}) and is not empty: "
                "choose another --cache folder"
            )
        self.folder.mkdir(parents=True, exist_ok=True)
        marker = {"format": MAGIC, "version": STORE_FORMAT}
        self._write(self.folder / MARKER, json.dumps(marker).encode())

    def require(self) -> None:
        """Raise ``NotACacheError`` unless the folder is an ebdt cache."""
        if not self.is_cache():
            raise NotACacheError(f"{self.folder} is not an ebdt cache (no {MARKER} in it)")

    # Reading -------------------------------------------------------------------------

    def load(self, key: str) -> Any:
        """The value stored under ``key``; ``CacheMissError`` if absent or not valid.

        Its arrays are views of the entry's bytes, read once into a buffer of their own
        (writable; the read and the checksum run without holding the GIL for long)."""
        if key in self.held:
            return self.held[key]
        payload = self._payload(key, ("result", "value"))
        try:
            return codec.loads(payload)
        except codec.CodecError:
            self._discard(self.path(key))
            raise CacheMissError(key) from None

    def contains(self, key: str) -> bool:
        """Whether ``key`` is held or a valid entry for it exists (a bad one is deleted)."""
        return key in self.held or self._has_entry(key)

    def _has_entry(self, key: str) -> bool:
        """Whether a valid entry for ``key`` is in the folder (a bad one is deleted)."""
        try:
            self._payload(key, ("result", "value", "file"))
        except CacheMissError:
            return False
        self.touch(key)
        return True

    def read_file(self, key: str, destination: IO[bytes]) -> None:
        """Copy the bytes of a file stored by ``put_file`` into ``destination``."""
        destination.write(self._payload(key, ("file",)))

    def touch(self, key: str) -> None:
        """Mark an entry as used now (``prune --older-than`` counts from the last use)."""
        with contextlib.suppress(OSError):
            os.utime(self.path(key))

    def header(self, path: Path) -> dict[str, Any] | None:
        """The header of an entry file (None if it is not an entry)."""
        try:
            with open(path, "rb") as handle:
                return _parse_header(handle.readline(4096))
        except OSError:
            return None

    def _payload(self, key: str, kinds: tuple[str, ...]) -> memoryview:
        """The verified payload of ``key``'s entry (a view of a ``bytearray`` holding the
        whole entry: no copy); the entry is deleted if invalid."""
        path = self.path(key)
        try:
            data, end = _read_entry(path)
        except (FileNotFoundError, NotADirectoryError, IsADirectoryError):
            raise CacheMissError(key) from None
        if end < 0:
            self._discard(path)
            raise CacheMissError(key)
        header = _parse_header(bytes(data[:end]))
        payload = data[end + 1 :]
        valid = (
            header is not None
            and header.get("key") == key
            and header.get("kind") in kinds
            and header.get("xxh3") == _checksum(key, payload)
        )
        if not valid:
            self._discard(path)
            raise CacheMissError(key)
        return payload

    def discard(self, key: str) -> None:
        """Remove the entry of ``key`` from the folder (if there is one; a held value stays)."""
        self._discard(self.path(key))

    def release(self, key: str) -> None:
        """Forget the held value of ``key`` (its entry in the folder, if any, stays)."""
        self.held.pop(key, None)

    def _discard(self, path: Path) -> None:
        with contextlib.suppress(OSError):
            path.unlink()

    # Writing -------------------------------------------------------------------------

    def store(self, key: str, value: Any, *, node: str = "", kind: str = "result") -> None:
        """Write ``value`` under ``key`` (data only; atomically)."""
        self._write_entry(key, codec.dump_chunks(value), node, kind)

    def put(self, value: Any, *, node: str = "") -> str:
        """Store ``value`` under its content key (the hash of its encoded bytes).

        Identical values share one entry, and a recomputed result that comes out the same
        keeps its key, so what depends on it stays cached (early cutoff).
        """
        payload = codec.dump_chunks(value)
        key = _digest_chunks(payload)
        if not self._has_entry(key):  # held is not written: a persisted value must be
            self._write_entry(key, payload, node, "value")
        return key

    def hold(self, value: Any) -> str:
        """Keep ``value`` in memory under its content key (the key ``put`` would give it),
        writing nothing (``cache: memory``); ``load`` returns that very object."""
        key = _digest_chunks(codec.dump_chunks(value))
        self.held[key] = value
        return key

    def put_file(self, source: str | os.PathLike[str], *, node: str = "") -> str:
        """Store a file's bytes as they are under their content key; returns it."""
        payload = Path(source).read_bytes()
        key = digest(payload)
        if not self._has_entry(key):
            self._write_entry(key, [payload], node, "file")
        return key

    def _write_entry(
        self, key: str, payload: list[bytes | memoryview], node: str, kind: str
    ) -> None:
        """Write an entry whose payload is the concatenation of the chunks ``payload``."""
        header = {
            "format": MAGIC,
            "version": STORE_FORMAT,
            "key": key,
            "kind": kind,
            "node": node,
            "xxh3": _checksum(key, payload),
        }
        self._write(self.path(key), (json.dumps(header) + "\n").encode(), *payload)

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

    # Bookkeeping ---------------------------------------------------------------------

    def explain_record(self, graph_node: str) -> dict[str, Any] | None:
        """The ingredients recorded for a graph node by the previous run (or None)."""
        try:
            record = json.loads((self.folder / "explain" / f"{graph_node}.json").read_text())
        except (OSError, ValueError):
            return None
        return record if isinstance(record, dict) else None

    def write_explain_record(self, graph_node: str, record: Mapping[str, Any]) -> None:
        """Record the ingredients of a graph node's key, for the next run's ``--explain``."""
        text = json.dumps(record, sort_keys=True, indent=1, default=str)
        self._write(self.folder / "explain" / f"{graph_node}.json", text.encode())

    def record_run(self, keys: Iterable[str], label: str = "") -> None:
        """Remember the keys a run used (for ``prune --keep-runs``)."""
        stamp = time.strftime("%Y%m%dT%H%M%S")
        name = f"{stamp}-{os.getpid()}-{label}.keys" if label else f"{stamp}-{os.getpid()}.keys"
        self._write(self.folder / "runs" / name, "\n".join(sorted(set(keys))).encode())

    # Management ----------------------------------------------------------------------

    def entries(self) -> list[EntryInfo]:
        """Every entry in the folder: files named ``<2 hex>/<key>.entry`` with a header."""
        found: list[EntryInfo] = []
        if not self.folder.is_dir():
            return found
        for sub in sorted(self.folder.iterdir()):
            if not sub.is_dir() or not re.fullmatch(r"[0-9a-f]{2}", sub.name):
                continue
            for path in sorted(sub.glob(f"*{ENTRY_SUFFIX}")):
                key = path.name[: -len(ENTRY_SUFFIX)]
                if not _KEY.match(key) or key[:2] != sub.name or not path.is_file():
                    continue
                header = self.header(path)
                if header is None:
                    continue
                stat = path.stat()
                node, kind = str(header.get("node") or "?"), str(header.get("kind") or "?")
                found.append(EntryInfo(key, path, stat.st_size, stat.st_mtime, node, kind))
        return found

    def temporary_files(self) -> list[Path]:
        """Leftover temporary files (of interrupted writes, or of writes in progress)."""
        if not self.folder.is_dir():
            return []
        return sorted(p for p in self.folder.glob(f"*/*{TEMP_SUFFIX}") if p.is_file())

    def info(self) -> dict[str, Any]:
        """Folder, number of entries, total size and per-node counts and sizes."""
        self.require()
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
        """Delete every entry and record (nothing else); returns the entries deleted."""
        self.require()
        entries = self.entries()
        for entry in entries:
            entry.path.unlink(missing_ok=True)
        for path in self.temporary_files():
            path.unlink(missing_ok=True)
        for path in self._named_files("explain", _EXPLAIN_FILE) + self._run_files():
            path.unlink(missing_ok=True)
        staging = self.folder / "staging"
        if staging.is_dir():
            for stage in staging.glob("stage-*"):
                shutil.rmtree(stage, ignore_errors=True)
        for sub in self.folder.iterdir():  # folders left empty
            if sub.is_dir() and (
                re.fullmatch(r"[0-9a-f]{2}", sub.name) or sub.name in ("explain", "runs", "staging")
            ):
                with contextlib.suppress(OSError):
                    sub.rmdir()
        return len(entries)

    def prune(self, older_than_days: float | None = None, keep_runs: int | None = None) -> int:
        """Delete entries unused for ``older_than_days`` and/or unused by the last
        ``keep_runs`` runs (entries used since the last recorded run are kept: a run may
        be going on), plus temporary files older than an hour; returns the count."""
        self.require()
        if older_than_days is not None and not older_than_days >= 0:  # NaN fails too
            raise ValueError(f"older_than_days must be >= 0, got {older_than_days}")
        if keep_runs is not None and keep_runs < 0:
            raise ValueError(f"keep_runs must be >= 0, got {keep_runs}")
        now = time.time()
        keep: set[str] | None = None
        newest = now
        if keep_runs is not None:
            runs = self._run_files()
            newest = max((r.stat().st_mtime for r in runs), default=0.0)
            keep = set()
            for run_file in runs[-keep_runs:] if keep_runs > 0 else []:
                keep.update(_run_keys(run_file))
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
            with contextlib.suppress(OSError):
                if now - temporary.stat().st_mtime > 3600:
                    temporary.unlink()
        return removed

    def _named_files(self, folder: str, pattern: re.Pattern[str]) -> list[Path]:
        base = self.folder / folder
        if not base.is_dir():
            return []
        return sorted(p for p in base.iterdir() if p.is_file() and pattern.match(p.name))

    def _run_files(self) -> list[Path]:
        return self._named_files("runs", _RUN_FILE)


def _run_keys(path: Path) -> list[str]:
    """The keys a run file lists (unreadable bytes and other lines ignored)."""
    try:
        text = path.read_bytes().decode("utf-8", errors="replace")
    except OSError:
        return []
    return [line for line in text.split() if _KEY.match(line)]


def _checksum(key: str, payload: bytes | memoryview | list[bytes | memoryview]) -> str:
    """The xxh3-128 of ``key``, a newline and the payload (bytes, or a list of chunks)."""
    h = xxhash.xxh3_128()
    h.update(key.encode())
    h.update(b"\n")
    for chunk in payload if isinstance(payload, list) else [payload]:
        h.update(chunk)
    return h.hexdigest()


def _digest_chunks(chunks: list[bytes | memoryview]) -> str:
    """``digest`` of the concatenation of ``chunks``."""
    h = xxhash.xxh3_128()
    for chunk in chunks:
        h.update(chunk)
    return h.hexdigest()


def _read_entry(path: Path) -> tuple[memoryview, int]:
    """An entry file's bytes, read straight into a new buffer (the GIL is released while
    the system reads; no copy), and where its header line ends (-1: no header line).

    The buffer is placed so that the first array of the payload starts on a 64-byte
    boundary (``codec.data_offset``): the decoded arrays are then aligned views of it."""
    with open(path, "rb", buffering=0) as handle:
        size = os.fstat(handle.fileno()).st_size
        head = os.pread(handle.fileno(), min(size, 8192), 0)
        end = head.find(b"\n", 0, 4096)
        first = codec.data_offset(head[end + 1 :]) if end >= 0 else None
        buffer = np.empty(size + 64, np.uint8)
        shift = 0 if first is None else -(buffer.ctypes.data + end + 1 + first) % 64
        view = memoryview(buffer)[shift : shift + size]  # type: ignore[arg-type]
        done = 0
        while done < size:
            count = handle.readinto(view[done:])
            if not count:  # entries are replaced whole, never truncated: a bad file
                break
            done += count
    return view[:done], end


def _parse_header(line: bytes) -> dict[str, Any] | None:
    try:
        header = json.loads(line)
    except ValueError:
        return None
    if not isinstance(header, dict) or header.get("format") != MAGIC:
        return None
    return header


class MemoryStore:
    """The in-memory stand-in for ``Cache`` used with ``--no-cache`` (values as they are)."""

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
