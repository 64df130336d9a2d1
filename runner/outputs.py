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

**Nothing is lost.** Before any work, ``check_graph`` passes ``--out`` and every path the
sinks name through the one gate of writes (``write_gate``): an output folder that is or
contains the folder of an input file is refused (one lying in a folder that holds inputs
is fine), and so is a destination that is an input file or cannot be written. The output
folder keeps a manifest of what ebdt wrote there (``.ebdt-outputs.json``): a later run
replaces or removes the files an earlier run wrote (so a shorter rerun leaves no stale
frames), and never replaces a file ebdt did not write: the run stops and names it
(``--overwrite`` allows it). The copy-out checks every file again, links followed, before
it writes any, and first removes the temporary files a killed run left there.
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from ebdt.runner import write_gate
from ebdt.runner.cache import file_digest
from ebdt.runner.jsonfile import load_json
from ebdt.runner.types import OutputPath, path_kind
from ebdt.runner.write_gate import Target

if TYPE_CHECKING:
    from ebdt.runner.graph import Graph

MANIFEST = ".ebdt-outputs.json"
"""The file in an output folder that lists what ebdt wrote there (relative paths)."""


class OutputError(OSError):
    """Outputs that would overwrite inputs, or that cannot be written (nothing written)."""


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


def check_graph(graph: Graph, *, overwrite: bool = False) -> list[Path]:
    """The graph's input files, once every path its sinks write has passed the gate.

    Before any work: ``--out`` and the folders the sinks write into may neither be nor
    contain an input's folder, no file a sink names may be an input or (in ``--out``) a
    file ebdt did not write unless ``overwrite``; ``write_gate.WriteRefusedError`` otherwise.
    A graph without sinks writes nothing: ``[]``.
    """
    destinations = [
        Path(path)
        for graph_node in graph.nodes.values()
        if graph_node.spec.sink
        for path in output_params(graph_node.spec.params, graph_node.params).values()
    ]
    if not destinations:
        return []
    inputs = write_gate.graph_inputs(graph.nodes.values())
    targets = [Target(Path(graph.out), "--out", folder=True)]
    for path in destinations:
        targets.append(Target(output_folder(path), "--out", folder=True))
        if path.suffix:
            targets.append(Target(path, "--out"))
    targets += [Target(path, "--out") for path in _files_sinks_may_write(graph)]
    write_gate.check(targets, inputs, owned=owned(Path(graph.out)), overwrite=overwrite)
    return inputs


def _files_sinks_may_write(graph: Graph) -> list[Path]:
    """The files already in the sinks' output folders whose names match what the sinks
    declare they may write there (``writes=``): one per frame, named only as they run."""
    found = []
    for graph_node in graph.nodes.values():
        if graph_node.spec.writes is None:
            continue
        for param, patterns in graph_node.spec.writes(graph_node.params).items():
            folder = Path(graph_node.params[param])
            with contextlib.suppress(OSError):
                found += [
                    folder / entry.name
                    for entry in os.scandir(folder)
                    if any(fnmatch.fnmatchcase(entry.name, p) for p in patterns)
                ]
    return found


def owned(folder: Path) -> write_gate.Owned:
    """``folder`` and the files its manifest says ebdt wrote there."""
    return write_gate.Owned(folder, frozenset(read_manifest(folder)), folder / MANIFEST)


def output_folder(path: Path) -> Path:
    """The folder an output path writes into: its parent for a file name with a suffix
    (``metrics.json``), the path itself for a folder (``frames``)."""
    return path.parent if path.suffix else path


def materialize(
    store: FileStore,
    items: Sequence[tuple[Path, str]],
    *,
    inputs: Sequence[Path] = (),
    manifest_folder: Path | None = None,
    overwrite: bool = False,
) -> list[Path]:
    """Copy cached files to their destinations, all or nothing; returns the destinations.

    Every destination is checked first: none may be a folder, and every one that would
    change goes through the gate (``write_gate.check``: not an input file after following
    links, and in ``manifest_folder`` not a file ebdt did not write unless ``overwrite``).
    Temporary files killed runs left beside them are removed. Then every file is written
    under a temporary name in its destination's folder; if any of this fails, the
    temporary files are removed and the error is raised, leaving every destination as it
    was. Then all are renamed into place. Destinations that already hold the same bytes
    are not rewritten (their times stay as they were). With ``manifest_folder``, the files
    an earlier run wrote there and this one does not are removed (if unchanged since), and
    the folder's manifest lists this run's files.
    """
    for path, _ in items:
        if path.exists() and not path.is_file():
            raise OutputError(f"cannot write {path}: something that is not a file is in the way")
        for parent in path.parents:
            if parent.exists():
                if not parent.is_dir():
                    raise OutputError(f"cannot write {path}: {parent} is a file")
                break
    changed = [(p, k) for p, k in items if not (p.is_file() and file_digest(p) == k)]
    write_gate.check(
        [Target(path, "--out") for path, _ in changed],
        inputs,
        owned=owned(manifest_folder) if manifest_folder is not None else None,
        overwrite=overwrite,
        outcome="nothing was written",
    )
    folders: dict[Path, set[str]] = {}
    for path, _ in items:
        folders.setdefault(path.parent, set()).add(path.name)
    if manifest_folder is not None:
        folders.setdefault(manifest_folder, set()).add(MANIFEST)
    for folder, names in folders.items():
        write_gate.remove_stale(folder, names)
    pending: list[tuple[str, Path]] = []
    try:
        for path, key in changed:
            path.parent.mkdir(parents=True, exist_ok=True)
            descriptor, temporary = write_gate.temporary(path.parent, path.name)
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
    if manifest_folder is not None:
        _update_manifest(manifest_folder, items)
    return [path for path, _ in items]


def _update_manifest(folder: Path, items: Sequence[tuple[Path, str]]) -> None:
    """Remove what an earlier run wrote into ``folder`` and this one did not (when it is
    unchanged since), then record this run's files."""
    folder = folder.resolve()
    written = {
        path.resolve().relative_to(folder).as_posix(): key
        for path, key in items
        if path.resolve().is_relative_to(folder)
    }
    for relative_path, key in read_manifest(folder).items():
        old = folder / relative_path
        if relative_path in written or not old.is_file() or old.is_symlink():
            continue
        if file_digest(old) == key:  # as ebdt wrote it: superseded
            old.unlink()
    if not written and not (folder / MANIFEST).exists():
        return
    folder.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"format": "ebdt-outputs", "files": dict(sorted(written.items()))}, indent=1)
    descriptor, temporary = write_gate.temporary(folder, MANIFEST)
    with os.fdopen(descriptor, "w") as handle:
        handle.write(text + "\n")
    os.replace(temporary, folder / MANIFEST)


def read_manifest(folder: Path) -> dict[str, str]:
    """``{relative path: content key}`` of the files ebdt last wrote into ``folder``."""
    try:
        data = load_json(folder / MANIFEST)
    except (OSError, ValueError):
        return {}
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, dict):
        return {}
    return {
        str(k): str(v)
        for k, v in files.items()
        if isinstance(k, str) and ".." not in Path(k).parts and not Path(k).is_absolute()
    }
