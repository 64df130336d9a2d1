"""One gate for every path ebdt writes, checked before any work with links resolved.

Every destination goes through ``check``: ``--out`` and the files and folders the sinks
name (``outputs.check_graph``), ``--report`` and ``--summary-json`` (the command line), a
sweep's folder and its points (``sweep.plan``), and the copy-out itself, file by file,
before anything is written (``outputs.materialize``). A cache folder can use it too.

Refused (``WriteRefusedError``, exit status 2, one line naming the path and the input):

- a folder that *is* the folder of an input file, or *contains* an input file. It may
  lie in a folder that holds inputs: ``shot/out`` beside ``shot/markers.txt`` is fine;
- a file that is an input file, after following links;
- a file in an output folder that ebdt's manifest there does not list (ebdt did not
  write it), unless ``overwrite`` (``--overwrite``);
- a folder that cannot be created or written.

**Temporary files.** ebdt writes each file as ``.<name>-<pid>-XXXXXXXX.tmp`` beside it
(``temporary``) and renames it into place. A run killed meanwhile leaves them behind;
``remove_stale`` deletes those whose process is no longer alive, and the
``.<name>-XXXXXXXX.tmp`` of earlier versions for the names it is given, never other files.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from ebdt.runner.cache import expand_files
from ebdt.runner.errors import GraphError
from ebdt.runner.types import InputFile, InputGlob, path_kind

TEMP_SUFFIX = ".tmp"
BEFORE_WORK = "nothing was run"
"""What a refusal before any work says happened (the copy-out says "nothing was written")."""

_UMASK = os.umask(0o022)
os.umask(_UMASK)

_TEMPORARY = re.compile(r"\.(?P<name>.+)-(?P<pid>\d+)-[a-z0-9_]{8}\.tmp")
_OLD_TEMPORARY = re.compile(r"\.(?P<name>.+)-[a-z0-9_]{8}\.tmp")  # no pid: ebdt before this


class WriteRefusedError(GraphError):
    """ebdt will not write ``path`` (given as ``option``): printed ``OPTION PATH: why``."""

    def __init__(self, option: str, path: str | os.PathLike[str], message: str) -> None:
        super().__init__(f"{option} {path}".strip(), None, message)


@dataclass(frozen=True)
class Target:
    """A path ebdt is about to write.

    path : the file, or the folder ebdt writes its own files into (``folder=True``)
    option : how the user named it, for messages: ``--out``, ``--report``, ...
    """

    path: Path
    option: str
    folder: bool = False


@dataclass(frozen=True)
class Owned:
    """An output folder and what ebdt's manifest there lists (paths relative to it)."""

    folder: Path
    listed: frozenset[str]
    manifest: Path


def graph_inputs(nodes: Iterable[Any]) -> list[Path]:
    """The files named by the ``InputFile`` / ``InputGlob`` parameters of graph nodes
    (globs expanded), resolved (symbolic links followed), sorted."""
    found: list[Path] = []
    for graph_node in nodes:
        for name, param in graph_node.spec.params.items():
            kind = path_kind(param.type)
            value = graph_node.params.get(name)
            if kind in (InputFile, InputGlob) and value:
                found += [Path(f).resolve() for f in expand_files(value, kind is InputGlob)]
    return sorted(set(found))


def check(
    targets: Iterable[Target],
    inputs: Sequence[Path],
    *,
    owned: Owned | None = None,
    overwrite: bool = False,
    outcome: str = BEFORE_WORK,
) -> None:
    """Refuse (``WriteRefusedError``) any target that could clobber an input or a file ebdt
    did not write (in ``owned``; allowed with ``overwrite``), or cannot be written.

    ``inputs`` are resolved input files (``graph_inputs``); ``outcome`` ends each message.
    """
    inputs_at = {path: path for path in inputs}
    folders = {path.parent for path in inputs}
    foreign: list[Target] = []
    for target in targets:
        resolved = target.path.resolve()
        if target.folder:
            _check_folder(target, resolved, inputs, folders, outcome)
            continue
        if resolved in inputs_at:
            link = "" if resolved == target.path.absolute() else " (through a link)"
            raise WriteRefusedError(
                target.option,
                target.path,
                f"is an input file of the graph{link}: {resolved}; {outcome}",
            )
        if owned is not None and not overwrite and _foreign(target.path, owned):
            foreign.append(target)
    if foreign:
        first, more = foreign[0], len(foreign) - 1
        also = f" (and {more} more)" if more else ""
        raise WriteRefusedError(
            first.option,
            first.path,
            f"is not a file ebdt wrote ({owned.manifest if owned else ''} does not list it)"
            f"{also}: move it away, or pass --overwrite to replace it; {outcome}",
        )


def _check_folder(
    target: Target, resolved: Path, inputs: Sequence[Path], folders: Collection[Path], outcome: str
) -> None:
    if resolved in folders:
        source = next(p for p in inputs if p.parent == resolved)
        raise WriteRefusedError(
            target.option,
            target.path,
            f"is the folder of the input file {source}: write it somewhere else; {outcome}",
        )
    for source in inputs:
        if source.is_relative_to(resolved):
            raise WriteRefusedError(
                target.option,
                target.path,
                f"contains the input file {source}: write it somewhere else; {outcome}",
            )
    existing = resolved
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise WriteRefusedError(target.option, target.path, f"cannot be made: {existing} is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise WriteRefusedError(
            target.option, target.path, f"cannot be written: {existing} is not writable"
        )


def _foreign(path: Path, owned: Owned) -> bool:
    """Whether ``path`` is a file (or a link) in ``owned``'s folder that its manifest does
    not list (a folder in the way is the copy-out's to refuse)."""
    if not (path.is_symlink() or path.is_file()):
        return False
    folder = owned.folder.resolve()
    place = path.parent.resolve() / path.name  # the link itself, not what it points to
    if not place.is_relative_to(folder):
        return False
    return place.relative_to(folder).as_posix() not in owned.listed


def temporary(folder: Path, name: str) -> tuple[int, str]:
    """A new temporary file for ``folder/name``: (open descriptor, its path), with the
    mode ``open()`` would give it (the user's umask; ``mkstemp`` alone makes 0600, so a
    colleague or a render farm could not read the outputs renamed from it)."""
    descriptor, path = tempfile.mkstemp(
        dir=folder, prefix=f".{name}-{os.getpid()}-", suffix=TEMP_SUFFIX
    )
    os.fchmod(descriptor, 0o666 & ~_UMASK)
    return descriptor, path


@contextlib.contextmanager
def atomic(path: Path) -> Iterator[IO[bytes]]:
    """A binary file that replaces ``path`` whole on a clean exit, or vanishes.

    Written as a ``temporary`` beside ``path`` (stale ones of killed runs removed first),
    with the mode ``open()`` would give it, then renamed into place: a link at ``path``
    is replaced, never written through.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(path.parent, [path.name])
    descriptor, name = temporary(path.parent, path.name)
    try:
        with os.fdopen(descriptor, "wb") as handle:
            yield handle
        os.replace(name, path)
    except BaseException:
        Path(name).unlink(missing_ok=True)
        raise


def remove_stale(folder: Path, names: Collection[str] = ()) -> list[Path]:
    """Delete the temporary files that killed ebdt processes left in ``folder``.

    Removed: ``.<name>-<pid>-XXXXXXXX.tmp`` whose process is gone (never this process's
    own: another thread of it may be writing one), and ``.<name>-XXXXXXXX.tmp`` for a
    ``name`` in ``names`` (the files ebdt writes there). Nothing else; returns what was
    removed.
    """
    removed = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            match = _TEMPORARY.fullmatch(entry.name)
            old = _OLD_TEMPORARY.fullmatch(entry.name)
            stale = (match is not None and not _alive(int(match["pid"]))) or (
                match is None and old is not None and old["name"] in names
            )
            if stale and entry.is_file(follow_symlinks=False):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(entry.path)
                    removed.append(Path(entry.path))
    return removed


def _alive(pid: int) -> bool:
    """Whether process ``pid`` (this one included) runs on this machine."""
    if pid == os.getpid():
        return True
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    except (OverflowError, ValueError, OSError):
        return False
    return True
