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
(the hash of its encoded bytes), stored once per content. So when a recomputed result
comes out identical (a comment edited, a loader given one more file), everything
downstream of it stays cached. The folder itself, its data-only entries and how they are
checked are in ``ebdt.runner.store``.
"""

from __future__ import annotations

import glob
import importlib.metadata
import importlib.util
import json
import os
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import xxhash

from ebdt.runner.nofollow import TEMP_SUFFIX
from ebdt.runner.store import (
    Cache,
    CacheMissError,
    EntryInfo,
    MemoryStore,
    NotACacheError,
    digest,
)

FORMAT = 3
"""Version of the entry format and of the runner's semantics; part of every key."""

_CHUNK = 1 << 20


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
    data = np.ascontiguousarray(array).reshape(-1).view(np.uint8)
    h.update(memoryview(data))  # type: ignore[arg-type]  # its bytes, no copy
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
    versions = {}
    for package in sorted(packages):
        for distribution in _providers(package):
            if distribution not in _VERSIONS:
                try:
                    _VERSIONS[distribution] = importlib.metadata.version(distribution)
                except importlib.metadata.PackageNotFoundError:
                    _VERSIONS[distribution] = "absent"
            versions[distribution] = _VERSIONS[distribution]
    return {name: version for name, version in sorted(versions.items()) if version != "absent"}


def _third_party_imports(module: str) -> frozenset[str]:
    """Top-level packages that ``module``'s source imports, less stdlib and ``ebdt``
    (``codehash.module_imports``: parsed once, kept beside the module's ``.pyc``)."""
    if module not in _IMPORTS:
        from ebdt.runner.codehash import module_imports  # (codehash imports this module)

        found = module_imports(module) or []
        _IMPORTS[module] = frozenset(
            name for name in found if name not in sys.stdlib_module_names and name != "ebdt"
        )
    return _IMPORTS[module]


_DISTRIBUTIONS: dict[str, list[str]] | None = None


def _providers(package: str) -> list[str]:
    """The distributions that provide top-level ``package``: the one of the same name
    when there is one (numpy, scipy, ...), else the one beside it that lists it in its
    ``top_level.txt`` (``yaml`` -> PyYAML), else found in every installed distribution's
    file list (a scan of 0.2 s, done once)."""
    if package in _VERSIONS and _VERSIONS[package] != "absent":
        return [package]
    try:
        _VERSIONS[package] = importlib.metadata.version(package)
        return [package]
    except importlib.metadata.PackageNotFoundError:
        pass
    if package not in _NEIGHBOURS:
        _NEIGHBOURS[package] = _provider_beside(package)
    found = _NEIGHBOURS[package]
    return [found] if found else _distributions().get(package, [package])


_NEIGHBOURS: dict[str, str | None] = {}


def _provider_beside(package: str) -> str | None:
    """The distribution installed in the same folder as ``package`` whose
    ``top_level.txt`` names it, or whose files hold it (None: not found that way)."""
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError, AttributeError):
        return None
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    if spec is not None and spec.origin and not locations:
        locations = [spec.origin]  # a single-module distribution (six.py)
    folders = [os.path.dirname(os.path.abspath(location)) for location in locations]
    beside = [d for f in folders for d in importlib.metadata.distributions(path=[f])]
    for distribution in beside:  # most distributions list their packages here
        if package in (distribution.read_text("top_level.txt") or "").split():
            return str(distribution.metadata["Name"])
    for distribution in beside:  # else their files (RECORD) say it, until one does
        if any(file.parts[:1] == (package,) for file in distribution.files or []):
            return str(distribution.metadata["Name"])
    return None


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


__all__ = [
    "FORMAT",
    "TEMP_SUFFIX",
    "Cache",
    "CacheMissError",
    "EntryInfo",
    "MemoryStore",
    "NotACacheError",
    "array_digest",
    "canonical",
    "digest",
    "expand_files",
    "file_digest",
    "key_of",
    "library_versions",
    "sub_key",
]
