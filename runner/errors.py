"""The errors of the framework, in a module that imports nothing heavy (the command line
catches them before it has loaded anything else)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ebdt.runner.results import NodeSummary


@dataclass(frozen=True)
class Where:
    """Where a value came from: a file and line, or a ``--set`` argument (no line)."""

    file: str
    line: int | None = None
    folder: Path | None = None  # base folder for relative paths set there
    text: str | None = None  # a parameter value as written, if YAML read it as non-text

    def __str__(self) -> str:
        return f"{self.file}:{self.line}" if self.line is not None else self.file


class PicklableError(Exception):
    """An error that survives pickling (a worker process sends it back to the parent):
    it is rebuilt from its arguments and attributes, whatever its ``__init__`` takes."""

    def __reduce__(self) -> tuple[Any, ...]:
        return _rebuilt, (type(self), self.args, dict(vars(self)))


def _rebuilt(cls: type[PicklableError], args: tuple[Any, ...], state: dict[str, Any]) -> Any:
    error = cls.__new__(cls)
    error.args = args
    error.__dict__.update(state)
    return error


class GraphError(PicklableError):
    """A graph cannot be loaded or is invalid; printed as ``FILE:LINE: message``.

    Attributes
    ----------
    file, line, message : the first problem (``line`` is None for ``--set`` errors)
    problems : list of ``(Where, message)``, every problem found
    """

    def __init__(
        self,
        file: str | os.PathLike[str],
        line: int | None,
        message: str,
        *,
        more: Sequence[Any] = (),
    ) -> None:
        self.file, self.line, self.message = str(file), line, message
        self.problems: list[tuple[Where, str]] = [(Where(str(file), line), message), *more]
        super().__init__(str(self))

    @classmethod
    def at(cls, where: Where, message: str) -> GraphError:
        """The error of one problem at ``where``."""
        return cls(where.file, where.line, message)

    @classmethod
    def collect(cls, problems: list[tuple[Where, str]]) -> GraphError:
        """One error reporting several problems (the first one gives file, line, message)."""
        (first, message), rest = problems[0], problems[1:]
        return cls(first.file, first.line, message, more=rest)

    def __str__(self) -> str:
        return "\n".join(f"{where}: {message}" for where, message in self.problems)


class InputError(ValueError):
    """An input's data is refused: a mesh, a markers file, a frame file.

    Its message names the file (and line, frame or face), says what is wrong and what to do
    in the tool the file came from; the run prints it as is, on one line, without the node,
    the source line or the traceback that a failure of the code itself gets (``RunError``).
    Node packages subclass it for their own refusals (a malformed mesh, a correspondence
    that does not fit).
    """


class RunError(PicklableError):
    """A node failed while running (exit status 1); ``details`` holds the traceback."""

    def __init__(self, message: str, *, node: str, details: str = "") -> None:
        super().__init__(message)
        self.node, self.details = node, details
        self.summary: dict[str, NodeSummary] = {}  # what the run did before failing


class NodeError(RunError):
    """A whole node raised."""


class FrameError(RunError):
    """A per-frame node raised on one frame."""

    def __init__(self, message: str, *, node: str, frame: int, details: str = "") -> None:
        super().__init__(message, node=node, details=details)
        self.frame = frame
