"""The cache folder: checksummed, data-only entries, each bound to its own key.

**Trust.** A cache folder is data, never code. Values are written with
``ebdt.runner.codec`` (JSON plus ``.npy`` arrays read with ``allow_pickle=False``), files
of sink nodes as their raw bytes; reading an entry never unpickles anything. Every entry
names its own key and its payload's size in its header, and its checksum covers the key
and the payload, so an entry copied or moved under another key's name, cut short or grown
is detected and treated as a miss (then recomputed), never returned for that key. Sizes
are checked against the file's real size before anything is allocated. This detects
accidents and copies, not forgery by someone who can write the folder
(``ebdt.runner.verify`` recomputes what it can).

**Layout.** ``<cache>/ebdt-cache.json`` marks the folder as an ebdt cache (its format);
``info``, ``clear`` and ``prune`` refuse a folder without it, and remove only files whose
exact names and headers they recognise, in the subfolders ebdt makes. Each entry is
``<cache>/<key[:2]>/<key>.entry``: one JSON header line (format, key, kind, producing
node, payload size, the xxh3-128 of key + payload) followed by the payload. Every file
operation goes through ``ebdt.runner.nofollow``: no symbolic link under the folder is ever
followed, for reading, writing or deleting. Writes go to a temporary file in the same
folder, then a rename (atomic: Ctrl-C never leaves a partial entry); a folder removed
during a run is made again with its marker. A damaged entry is deleted and reported as a
miss. Hits refresh the entry's modification time (``prune --older-than`` counts from the
last use). Runs share a folder through ``ebdt.runner.sharing``: what one run drops is
deleted only once no run is using the folder.

**Bookkeeping.** ``<cache>/explain/<graph node>.json``: a header line, then the
ingredients of the node's last key, to explain the next run. ``<cache>/runs/*.keys``: the
keys each run used, so that ``prune --keep-runs`` can keep what the last runs need.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import xxhash

from ebdt.runner import codec, nofollow, sharing
from ebdt.runner.jsonfile import load_json
from ebdt.runner.sharing import CacheBusyError

STORE_FORMAT = 4
"""Version of the on-disk layout (``ebdt-cache.json``); 4: entry headers hold the size."""

MARKER = "ebdt-cache.json"
MAGIC = "ebdt-cache"
EXPLAIN_MAGIC = "ebdt-explain"
ENTRY_SUFFIX = ".entry"
KINDS = ("result", "value", "file")
"""Entry kinds: a node result's manifest, a value by content key, a file's bytes."""
STAGING = "staging"
_HEADER_LIMIT = 4096  # bytes of an entry's header line, at most
_MARKER_LIMIT = 4096
_RECORD_LIMIT = 64 << 20  # bytes of a run file or an explain record, at most
_KEY = re.compile(r"^[0-9a-f]{32}$")
_SUBFOLDER = re.compile(r"^[0-9a-f]{2}$")
_ENTRY_FILE = re.compile(r"^([0-9a-f]{32})\.entry$")
_RUN_FILE = re.compile(r"^\d{8}T\d{6}-\d+(-[A-Za-z0-9_.-]+)?\.keys$")
_EXPLAIN_FILE = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*\.json$")
_STAGE = re.compile(r"^stage-[a-z0-9_]{8}$")
_TEMP_FILE = re.compile(rf"^(?:{nofollow.TEMP_NAME}|[A-Za-z0-9_.-]{{1,8}}-[a-z0-9_]{{8}}\.tmp)$")
"""Temporary files: ``nofollow.write_atomic``'s, and ``tempfile.mkstemp``'s of ebdt < 4."""
_BOOKKEEPING = ("explain", "runs", sharing.DROPS)


class CacheMissError(KeyError):
    """No valid entry for a key (absent, damaged, or not this key's)."""


class BadEntryError(ValueError):
    """An entry file that is not a valid entry of its key (the reason is the message)."""


class NotACacheError(OSError):
    """A folder given as a cache that is not one (no ``ebdt-cache.json``)."""


def digest(data: bytes | memoryview | str) -> str:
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
        self._holding = 0  # sessions open in this process

    def __reduce__(self) -> tuple[Any, ...]:
        return (Cache, (str(self.folder),))

    def path(self, key: str) -> Path:
        """Where the entry of ``key`` lives."""
        return self.folder.joinpath(*_entry_parts(key))

    # The folder ----------------------------------------------------------------------

    def is_cache(self) -> bool:
        """Whether the folder carries the ebdt cache marker (a regular file, not a link,
        holding ebdt's JSON)."""
        try:
            marker = load_json(
                nofollow.read_file(self.folder, (MARKER,), _MARKER_LIMIT), max_depth=4
            )
        except (OSError, ValueError):
            return False
        return isinstance(marker, dict) and marker.get("format") == MAGIC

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
        self._mark()

    def _mark(self) -> None:
        """Make the folder (and its parents) and write its marker."""
        self.folder.mkdir(parents=True, exist_ok=True)
        marker = {"format": MAGIC, "version": STORE_FORMAT}
        nofollow.write_atomic(self.folder, (MARKER,), [json.dumps(marker).encode()], mode=0o644)

    def require(self) -> None:
        """Raise ``NotACacheError`` unless the folder is an ebdt cache."""
        if not self.is_cache():
            raise NotACacheError(f"{self.folder} is not an ebdt cache (no {MARKER} in it)")

    def staging_folder(self) -> Path:
        """``<cache>/staging``, made if needed; ``LinkError`` if it is a link."""
        with nofollow.folder(self._root(), (STAGING,), create=True):
            return self.folder / STAGING

    # Sharing the folder between runs ---------------------------------------------------

    @contextlib.contextmanager
    def session(self) -> Iterator[None]:
        """Hold the folder while a run reads it; on leaving, the pending drops are carried
        out if no other run holds it (``ebdt.runner.sharing``)."""
        with sharing.hold(self._root()):
            self._holding += 1
            try:
                yield
            finally:
                self._holding -= 1
        if not self._holding:
            self.collect()

    def drop(self, keys: Iterable[str], keep: Iterable[str] = ()) -> None:
        """Delete the entries of ``keys`` (not those of ``keep``) once no run holds the
        folder: at once if none does, else when the last one ends."""
        keys = set(keys)
        if not keys:
            return
        sharing.request_drop(self._root(), keys, keep)
        if not self._holding:
            self.collect()

    def collect(self) -> int:
        """Carry out the pending drops if no run holds the folder; the count dropped."""
        return sharing.collect(self.folder, self.discard)

    @contextlib.contextmanager
    def _alone(self) -> Iterator[None]:
        """Have the folder to oneself (``CacheBusyError`` while a run holds it), the
        pending drops carried out first."""
        with sharing.alone(self.folder) as free:
            if not free:
                raise CacheBusyError(
                    f"{self.folder} is in use by a run; nothing was touched: try again when it ends"
                )
            sharing.carry_out(self.folder, self.discard)
            yield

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
            self.discard(key)
            raise CacheMissError(key) from None

    def contains(self, key: str) -> bool:
        """Whether ``key`` is held or a valid entry for it exists (a bad one is deleted)."""
        return key in self.held or self._has_entry(key)

    def _has_entry(self, key: str) -> bool:
        """Whether a valid entry for ``key`` is in the folder (a bad one is deleted)."""
        try:
            self._payload(key, KINDS)
        except CacheMissError:
            return False
        self.touch(key)
        return True

    def read_file(self, key: str, destination: IO[bytes]) -> None:
        """Copy the bytes of a file stored by ``put_file`` into ``destination``."""
        destination.write(self._payload(key, ("file",)))

    def touch(self, key: str) -> None:
        """Mark an entry as used now (``prune --older-than`` counts from the last use)."""
        nofollow.touch(self.folder, _entry_parts(key))

    def _payload(self, key: str, kinds: tuple[str, ...]) -> memoryview:
        """The verified payload of ``key``'s entry (a view of a buffer of its own); the
        entry is deleted if invalid (one reached through a link is left alone)."""
        try:
            return self.read_entry(key, kinds)[1]
        except BadEntryError:
            self.discard(key)
            raise CacheMissError(key) from None
        except OSError:  # absent, or reached through a link (LinkError): not ours
            raise CacheMissError(key) from None

    def read_entry(
        self, key: str, kinds: tuple[str, ...] = KINDS
    ) -> tuple[dict[str, Any], memoryview]:
        """The header and verified payload of ``key``'s entry, deleting nothing:
        ``BadEntryError`` says what is wrong with it, ``OSError`` that there is none."""
        if not _KEY.match(key):
            raise FileNotFoundError(key)
        descriptor = nofollow.open_file(self.folder, _entry_parts(key))
        try:
            return _read_entry(descriptor, key, kinds)
        finally:
            os.close(descriptor)

    def discard(self, key: str) -> None:
        """Remove the entry of ``key`` from the folder (if there is one; a held value stays)."""
        if _KEY.match(key):
            nofollow.remove(self.folder, _entry_parts(key))

    def release(self, key: str) -> None:
        """Forget the held value of ``key`` (its entry in the folder, if any, stays)."""
        self.held.pop(key, None)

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
            "size": sum(len(memoryview(chunk).cast("B")) for chunk in payload),
            "xxh3": _checksum(key, payload),
        }
        self._write(_entry_parts(key), (json.dumps(header) + "\n").encode(), *payload)

    def _write(self, parts: tuple[str, ...], *chunks: bytes | memoryview) -> None:
        nofollow.write_atomic(self._root(), parts, chunks)

    def _root(self) -> Path:
        """The folder, made again with its marker if it was removed (during a run)."""
        if not os.path.isdir(self.folder):
            self._mark()
        return self.folder

    # Bookkeeping ---------------------------------------------------------------------

    def explain_record(self, graph_node: str) -> dict[str, Any] | None:
        """The ingredients recorded for a graph node by the previous run (or None)."""
        name = f"{graph_node}.json"
        if not _EXPLAIN_FILE.match(name):
            return None
        try:
            data = nofollow.read_file(self.folder, ("explain", name), _RECORD_LIMIT)
        except OSError:
            return None
        head, _, body = data.partition(b"\n")
        if not _is_explain_header(head):
            return None
        try:
            record = load_json(body, source=str(self.folder / "explain" / name))
        except ValueError:
            return None
        return record if isinstance(record, dict) else None

    def write_explain_record(self, graph_node: str, record: Mapping[str, Any]) -> None:
        """Record the ingredients of a graph node's key, for the next run's ``--explain``."""
        name = f"{graph_node}.json"
        if not _EXPLAIN_FILE.match(name):
            return
        head = json.dumps({"format": EXPLAIN_MAGIC, "version": 1})
        text = json.dumps(record, sort_keys=True, indent=1, default=str)
        self._write(("explain", name), f"{head}\n{text}".encode())

    def record_run(self, keys: Iterable[str], label: str = "") -> None:
        """Remember the keys a run used (for ``prune --keep-runs``)."""
        stamp = time.strftime("%Y%m%dT%H%M%S")
        name = f"{stamp}-{os.getpid()}-{label}.keys" if label else f"{stamp}-{os.getpid()}.keys"
        if _RUN_FILE.match(name):
            self._write(("runs", name), "\n".join(sorted(set(keys))).encode())

    # Management ----------------------------------------------------------------------

    def entries(self) -> list[EntryInfo]:
        """Every entry in the folder: regular files named ``<2 hex>/<key>.entry`` in real
        folders (no links), with a header that names that key."""
        found: list[EntryInfo] = []
        for sub in self._subfolders():
            for name, status in nofollow.listing(self.folder, (sub,)):
                match = _ENTRY_FILE.match(name)
                if not match or match[1][:2] != sub or not nofollow.is_file(status):
                    continue
                header = self._header(match[1])
                if header is None:
                    continue
                node, kind = str(header.get("node") or "?"), str(header.get("kind") or "?")
                path = self.folder / sub / name
                found.append(EntryInfo(match[1], path, status.st_size, status.st_mtime, node, kind))
        return found

    def _subfolders(self) -> list[str]:
        """The entry folders ``<2 hex>`` (real folders, not links)."""
        return [
            name
            for name, status in nofollow.listing(self.folder, ())
            if _SUBFOLDER.match(name) and nofollow.is_folder(status)
        ]

    def _header(self, key: str) -> dict[str, Any] | None:
        """The header of ``key``'s entry, if it is one that names that key."""
        try:
            line = nofollow.read_file(self.folder, _entry_parts(key), _HEADER_LIMIT)
        except OSError:
            return None
        header = _parse_header(line.partition(b"\n")[0])
        return header if header is not None and header.get("key") == key else None

    def temporary_files(self) -> list[Path]:
        """Leftover temporary files (of interrupted writes, or of writes in progress):
        names ebdt gives them, in the folders ebdt writes."""
        found = []
        for parts in [(), *((s,) for s in self._subfolders()), *((b,) for b in _BOOKKEEPING)]:
            for name, status in nofollow.listing(self.folder, parts):
                if _TEMP_FILE.match(name) and nofollow.is_file(status):
                    found.append(self.folder.joinpath(*parts, name))
        return found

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
        """Delete every entry and record (nothing else); returns the entries deleted.
        ``CacheBusyError`` while a run uses the folder."""
        self.require()
        with self._alone():
            entries = self.entries()
            for entry in entries:
                self.discard(entry.key)
            for path in self.temporary_files():
                self._remove(path)
            for path in self._explain_files() + self._run_files():
                self._remove(path)
            for name, status in nofollow.listing(self.folder, (STAGING,)):
                if _STAGE.match(name) and nofollow.is_folder(status):
                    nofollow.remove_tree(self.folder, (STAGING, name))
            for sub in [*self._subfolders(), *_BOOKKEEPING, STAGING]:  # folders left empty
                nofollow.remove_folder(self.folder, (sub,))
        return len(entries)

    def prune(self, older_than_days: float | None = None, keep_runs: int | None = None) -> int:
        """Delete entries unused for ``older_than_days`` and/or unused by the last
        ``keep_runs`` runs (entries used since the last recorded run are kept: a run may
        be going on), plus temporary files older than an hour; returns the count.
        ``CacheBusyError`` while a run uses the folder."""
        self.require()
        if older_than_days is not None and not older_than_days >= 0:  # NaN fails too
            raise ValueError(f"older_than_days must be >= 0, got {older_than_days}")
        if keep_runs is not None and keep_runs < 0:
            raise ValueError(f"keep_runs must be >= 0, got {keep_runs}")
        with self._alone():
            return self._prune(older_than_days, keep_runs)

    def _prune(self, older_than_days: float | None, keep_runs: int | None) -> int:
        now = time.time()
        keep: set[str] | None = None
        newest = now
        if keep_runs is not None:
            runs = self._run_files()
            newest = max((r.stat(follow_symlinks=False).st_mtime for r in runs), default=0.0)
            keep = set()
            for run_file in runs[-keep_runs:] if keep_runs > 0 else []:
                keep.update(self._run_keys(run_file) or [])
            for run_file in runs[: max(len(runs) - keep_runs, 0)]:
                self._remove(run_file)
        removed = 0
        for entry in self.entries():
            old = older_than_days is not None and now - entry.mtime > older_than_days * 86400
            unused = keep is not None and entry.key not in keep and entry.mtime <= newest
            if old or unused:
                self.discard(entry.key)
                removed += 1
        for temporary in self.temporary_files():
            with contextlib.suppress(OSError):
                if now - temporary.stat(follow_symlinks=False).st_mtime > 3600:
                    self._remove(temporary)
        return removed

    def _remove(self, path: Path) -> None:
        """Remove a file this cache listed (by its path under the folder; no link followed)."""
        nofollow.remove(self.folder, path.relative_to(self.folder).parts)

    def _explain_files(self) -> list[Path]:
        """The explain records: ``explain/<node>.json`` files with ebdt's header line."""
        return [
            self.folder / "explain" / name
            for name, status in nofollow.listing(self.folder, ("explain",))
            if _EXPLAIN_FILE.match(name)
            and nofollow.is_file(status)
            and _is_explain_header(self._first_line(("explain", name)))
        ]

    def _first_line(self, parts: tuple[str, ...]) -> bytes:
        try:
            return nofollow.read_file(self.folder, parts, _HEADER_LIMIT).partition(b"\n")[0]
        except OSError:
            return b""

    def _run_files(self) -> list[Path]:
        """The run records: ``runs/*.keys`` files named as ebdt names them and holding
        only keys, oldest first."""
        return [
            self.folder / "runs" / name
            for name, status in nofollow.listing(self.folder, ("runs",))
            if _RUN_FILE.match(name)
            and nofollow.is_file(status)
            and self._run_keys(self.folder / "runs" / name) is not None
        ]

    def _run_keys(self, path: Path) -> list[str] | None:
        """The keys a run file lists (None: it holds something else, or is unreadable)."""
        try:
            data = nofollow.read_file(self.folder, ("runs", path.name), _RECORD_LIMIT)
        except OSError:
            return None
        lines = data.split()
        if not all(_KEY.match(line.decode("latin-1")) for line in lines):
            return None
        return [line.decode() for line in lines]


def _entry_parts(key: str) -> tuple[str, str]:
    """An entry's path under the folder, as components."""
    return (key[:2], f"{key}{ENTRY_SUFFIX}")


def _is_explain_header(line: bytes) -> bool:
    try:
        header = load_json(line, max_depth=2)
    except ValueError:
        return False
    return isinstance(header, dict) and header.get("format") == EXPLAIN_MAGIC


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


def _read_entry(
    descriptor: int, key: str, kinds: tuple[str, ...]
) -> tuple[dict[str, Any], memoryview]:
    """The header and payload of the entry file open at ``descriptor``, read straight
    into a new buffer (the GIL is released while the system reads; no copy);
    ``BadEntryError`` unless it is a valid entry of ``key`` of one of ``kinds``.

    Nothing is allocated before the header's payload size is checked against the file's
    real size, so a grown or truncated entry costs one small read. The buffer is placed so
    that the first array of the payload starts on a 64-byte boundary
    (``codec.data_offset``): the decoded arrays are then aligned views of it."""
    size = os.fstat(descriptor).st_size
    head = os.pread(descriptor, min(size, 8192), 0)
    end = head.find(b"\n", 0, _HEADER_LIMIT)
    header = _parse_header(head[:end]) if end >= 0 else None
    if header is None:
        raise BadEntryError("no entry header")
    if header.get("key") != key:
        raise BadEntryError(f"its header names another key ({str(header.get('key'))[:40]})")
    if header.get("kind") not in kinds:
        raise BadEntryError(f"an entry of kind {str(header.get('kind'))[:20]!r}")
    length = header.get("size")
    if type(length) is not int or end + 1 + length != size:
        raise BadEntryError(f"{size} bytes where its header says {end + 1}+{length}")
    first = codec.data_offset(head[end + 1 :])
    buffer = np.empty(length + 64, np.uint8)
    shift = 0 if first is None else -(buffer.ctypes.data + first) % 64
    view = memoryview(buffer)[shift : shift + length]  # type: ignore[arg-type]
    done = 0
    while done < length:
        count = os.preadv(descriptor, [view[done:]], end + 1 + done)
        if not count:
            raise BadEntryError("cut short while being read")
        done += count
    if header.get("xxh3") != _checksum(key, view):
        raise BadEntryError("its checksum does not match its bytes")
    return header, view


def _parse_header(line: bytes) -> dict[str, Any] | None:
    try:
        header = load_json(line, max_depth=4)
    except ValueError:
        return None
    if not isinstance(header, dict) or header.get("format") != MAGIC:
        return None
    return header


class MemoryStore:
    """The in-memory stand-in for ``Cache`` used with ``--no-cache`` (values as they are)."""

    def __init__(self) -> None:
        self.values: dict[str, Any] = {}

    def session(self) -> contextlib.AbstractContextManager[None]:
        """A run's hold on the store (nothing to hold in memory)."""
        return contextlib.nullcontext()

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
