"""File operations under a root folder that never follow a symbolic link below it.

A path is given as its components under the root (``("ab", "<key>.entry")``). Each folder
on the way is opened from its parent's descriptor with ``O_NOFOLLOW | O_DIRECTORY``, and
the last component is created, opened, renamed or removed relative to that descriptor, so
a symbolic link (or anything that is not a folder) where a folder is expected raises
``LinkError``, and a link in the last place is never opened (``O_NOFOLLOW``), only ever
replaced or removed itself. The root may itself be a link: the user named it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import shutil
import stat
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

TEMP_PREFIX = "."
TEMP_SUFFIX = ".tmp"
TEMP_NAME = r"\.[0-9a-f]{16}\.tmp"
"""The names ``write_atomic`` gives its temporary files (a regular expression)."""

_FOLDER_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC


class LinkError(OSError):
    """A symbolic link, or something other than a folder, where a folder is expected."""


@contextlib.contextmanager
def folder(root: Path, parts: Sequence[str], *, create: bool = False) -> Iterator[int]:
    """A descriptor of the folder ``root/parts...``, every component opened without
    following a link (``create``: missing folders are made). ``LinkError`` names the
    component that is a link or not a folder; ``FileNotFoundError`` if one is missing."""
    descriptor = os.open(root, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        for index, part in enumerate(parts):
            if create:
                with contextlib.suppress(FileExistsError):
                    os.mkdir(part, dir_fd=descriptor)
            try:
                child = os.open(part, _FOLDER_FLAGS, dir_fd=descriptor)
            except OSError as error:
                if error.errno not in (errno.ELOOP, errno.ENOTDIR):
                    raise
                where = root.joinpath(*parts[: index + 1])
                what = "a symbolic link" if os.path.islink(where) else "not a folder"
                raise LinkError(
                    error.errno, f"{where} is {what} (ebdt never follows links in its folders)"
                ) from None
            os.close(descriptor)
            descriptor = child
        yield descriptor
    finally:
        os.close(descriptor)


def open_file(root: Path, parts: Sequence[str]) -> int:
    """A read-only descriptor of the regular file ``root/parts...`` (never a link, a FIFO
    or a device: ``LinkError``); the caller closes it."""
    with folder(root, parts[:-1]) as parent:
        try:
            descriptor = os.open(
                parts[-1], os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, dir_fd=parent
            )
        except OSError as error:
            if error.errno == errno.ELOOP:
                where = root.joinpath(*parts)
                raise LinkError(error.errno, f"{where} is a symbolic link") from None
            raise
    if not stat.S_ISREG(os.fstat(descriptor).st_mode):
        os.close(descriptor)
        raise LinkError(errno.EINVAL, f"{root.joinpath(*parts)} is not a regular file")
    return descriptor


def read_file(root: Path, parts: Sequence[str], limit: int) -> bytes:
    """The first ``limit`` bytes of the regular file ``root/parts...`` (see ``open_file``)."""
    descriptor = open_file(root, parts)
    try:
        return os.pread(descriptor, limit, 0)
    finally:
        os.close(descriptor)


def write_atomic(
    root: Path, parts: Sequence[str], chunks: Iterable[bytes | memoryview], *, mode: int = 0o600
) -> None:
    """Write ``root/parts...`` whole: a new temporary file beside it, then a rename over
    it (a link in its place is replaced, never written through). Folders are made."""
    with folder(root, parts[:-1], create=True) as parent:
        temporary = f"{TEMP_PREFIX}{secrets.token_hex(8)}{TEMP_SUFFIX}"
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
        descriptor = os.open(temporary, flags, mode, dir_fd=parent)
        try:
            with os.fdopen(descriptor, "wb") as handle:
                for chunk in chunks:
                    handle.write(chunk)
            os.replace(temporary, parts[-1], src_dir_fd=parent, dst_dir_fd=parent)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(temporary, dir_fd=parent)
            raise


def remove(root: Path, parts: Sequence[str]) -> bool:
    """Remove the file ``root/parts...`` (a link is removed itself); False if it is not
    there or its folder cannot be reached without following a link."""
    try:
        with folder(root, parts[:-1]) as parent:
            os.unlink(parts[-1], dir_fd=parent)
    except OSError:
        return False
    return True


def remove_tree(root: Path, parts: Sequence[str]) -> None:
    """Remove the folder ``root/parts...`` and what it holds, following no link."""
    with contextlib.suppress(OSError), folder(root, parts[:-1]) as parent:
        shutil.rmtree(parts[-1], dir_fd=parent)


def remove_folder(root: Path, parts: Sequence[str]) -> None:
    """Remove the folder ``root/parts...`` if it is empty (else leave it)."""
    with contextlib.suppress(OSError), folder(root, parts[:-1]) as parent:
        os.rmdir(parts[-1], dir_fd=parent)


def touch(root: Path, parts: Sequence[str]) -> None:
    """Set the modification time of ``root/parts...`` to now (a link's own, if it is one)."""
    with contextlib.suppress(OSError), folder(root, parts[:-1]) as parent:
        os.utime(parts[-1], dir_fd=parent, follow_symlinks=False)


def listing(root: Path, parts: Sequence[str]) -> list[tuple[str, os.stat_result]]:
    """``(name, lstat)`` of what the folder ``root/parts...`` holds, sorted by name
    (empty if it is missing or reached through a link)."""
    try:
        with folder(root, parts) as descriptor:
            found = []
            for name in sorted(os.listdir(descriptor)):
                with contextlib.suppress(OSError):
                    found.append((name, os.stat(name, dir_fd=descriptor, follow_symlinks=False)))
            return found
    except OSError:
        return []


def is_folder(status: os.stat_result) -> bool:
    """Whether an ``lstat`` result is a real folder (not a link to one)."""
    return stat.S_ISDIR(status.st_mode)


def is_file(status: os.stat_result) -> bool:
    """Whether an ``lstat`` result is a regular file (not a link to one)."""
    return stat.S_ISREG(status.st_mode)
