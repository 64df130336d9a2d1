"""Outputs apart from computation: what a sink writes is cached; ``--out`` only copies it.

A sink node (``sink=True``) names where it writes through its ``OutputPath`` parameters.
What it writes depends on its inputs and on the *names* of those paths, never on the
folder they are in, so:

- its cache key takes each ``OutputPath`` by its last component (``key_params``);
- it runs with every ``OutputPath`` redirected into a private staging folder
  (``stage``), and the files it wrote there are stored in the cache by content
  (``collect``): ``{param: [[relative path, content key, size], ...]}`` in its manifest;
- once the whole run has succeeded, ``materialize`` copies the cached files to their
  destinations: every file is first written next to its destination under a temporary
  name, and only when all of them are written are they renamed into place, so a failed
  run changes nothing. A destination that already holds the same bytes is left alone.

A rerun into another output folder therefore recomputes nothing: the sinks are cache
hits, and their files are copied out again, byte for byte.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

from ebdt.runner.cache import TEMP_SUFFIX, file_digest
from ebdt.runner.types import OutputPath, path_kind


class FileStore(Protocol):
    """What ``collect`` and ``materialize`` need of a store (``Cache`` / ``MemoryStore``)."""

    def put_file(self, source: str | os.PathLike[str], *, node: str = "") -> str: ...

    def read_file(self, key: str, destination: Any) -> None: ...


def output_params(spec_params: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, str]:
    """``{parameter: path}`` of the ``OutputPath`` parameters that are set."""
    return {
        name: str(values[name])
        for name, param in spec_params.items()
        if path_kind(param.type) is OutputPath and values.get(name) is not None
    }


def key_params(spec_params: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """The parameters as they enter a cache key: ``OutputPath`` values by their last
    component only (what a sink writes does not depend on where it is written)."""
    outputs = output_params(spec_params, values)
    return {n: (Path(outputs[n]).name if n in outputs else v) for n, v in values.items()}


@contextlib.contextmanager
def staging(parent: Path | None) -> Iterator[Path]:
    """A fresh, private folder (under ``parent`` if given), removed afterwards."""
    if parent is not None:
        parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=parent, prefix="stage-") as folder:
        yield Path(folder)


def stage(outputs: Mapping[str, str], root: Path) -> dict[str, str]:
    """``{parameter: staged path}``: each output path moved to ``root/<parameter>/<name>``."""
    staged = {}
    for name, path in outputs.items():
        (root / name).mkdir(parents=True, exist_ok=True)
        staged[name] = str(root / name / Path(path).name)
    return staged


def collect(store: FileStore, root: Path, node: str) -> dict[str, list[list[Any]]]:
    """Store every file written under ``root/<parameter>/`` by content.

    Returns ``{parameter: [[path relative to root/<parameter>, content key, size], ...]}``,
    sorted by path.
    """
    found: dict[str, list[list[Any]]] = {}
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        files = sorted(p for p in folder.rglob("*") if p.is_file())
        found[folder.name] = [
            [p.relative_to(folder).as_posix(), store.put_file(p, node=node), p.stat().st_size]
            for p in files
        ]
    return found


def relative(value: Any, root: Path) -> Any:
    """A sink's returned value with paths under ``root`` made relative to it (recursively
    through dicts and lists), so that the cached value names no staging folder."""
    prefix = str(root) + os.sep
    if isinstance(value, (str, Path)) and str(value).startswith(prefix):
        return str(value)[len(prefix) :]
    if isinstance(value, Mapping):
        return {k: relative(v, root) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [relative(v, root) for v in value]
    return value


def destination(outputs: Mapping[str, str], parameter: str, path: str) -> Path:
    """Where the file ``path`` (relative to ``<parameter>/``) of a sink goes."""
    return Path(outputs[parameter]).parent / path


def localize(value: Any, outputs: Mapping[str, str]) -> Any:
    """A cached sink value (paths relative to the staging root) with its destinations."""
    if isinstance(value, str):
        parameter, sep, rest = value.partition("/")
        if sep and parameter in outputs:
            return str(destination(outputs, parameter, rest))
        return value
    if isinstance(value, Mapping):
        return {k: localize(v, outputs) for k, v in value.items()}
    if isinstance(value, list):
        return [localize(v, outputs) for v in value]
    return value


def planned(
    files: Mapping[str, Sequence[Sequence[Any]]], outputs: Mapping[str, str]
) -> list[tuple[Path, str]]:
    """``[(destination, content key)]`` of a sink's cached files."""
    return [
        (destination(outputs, parameter, entry[0]), str(entry[1]))
        for parameter, entries in files.items()
        if parameter in outputs
        for entry in entries
    ]


def materialize(store: FileStore, items: Sequence[tuple[Path, str]]) -> list[Path]:
    """Copy cached files to their destinations, all or nothing; returns the destinations.

    Every file is written under a temporary name in its destination's folder first; if
    any write fails, the temporary files are removed and the error is raised, leaving
    every destination as it was. Then all are renamed into place. Destinations that
    already hold the same bytes are not rewritten (their times stay as they were).
    """
    pending: list[tuple[str, Path]] = []
    try:
        for path, key in items:
            if path.is_file() and file_digest(path) == key:
                continue
            path.parent.mkdir(parents=True, exist_ok=True)
            descriptor, temporary = tempfile.mkstemp(
                dir=path.parent, prefix=f".{path.name}-", suffix=TEMP_SUFFIX
            )
            pending.append((temporary, path))
            with os.fdopen(descriptor, "wb") as handle:
                store.read_file(key, handle)
    except BaseException:
        for temporary, _ in pending:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
        raise
    for temporary, path in pending:
        os.replace(temporary, path)
    return [path for path, _ in items]
