"""Port types: how values flowing between nodes are named, composed and checked.

The runner knows no meshes. Domain types (``Mesh``, ``Vertices``, ...) live in
``ebdt.nodes.types``; here are only the generic pieces:

- ``Frames[T]``: a frame-indexed collection of ``T`` (frame number -> value). At run
  time a ``Frames`` may be *lazy*: each value is loaded when it is accessed and not kept,
  so a whole node that reads every frame of a long animation stays within bounded memory.
- ``Frame[T]``: used only in the annotation of a per-frame node's parameter; it means
  "this port is a ``Frames[T]`` in the graph, and the function receives one ``T``".
  It is ``Annotated[T, PER_FRAME]``, so a static type checker sees a plain ``T``.
- ``PortName``: the marker of a named port type,
  ``Vertices: TypeAlias = Annotated[np.ndarray, PortName("Vertices", "[V,3] float64")]``.
- ``InputFile`` / ``InputGlob``: parameter types of paths whose *bytes* enter the cache
  key, so editing a data file invalidates what reads it.
- ``OutputPath``: a parameter naming where a sink node writes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Annotated, Any, Generic, TypeAlias, TypeVar, get_args, get_origin

T = TypeVar("T")


class Frames(Mapping[int, T], Generic[T]):
    """Frame-indexed values, frame numbers ascending; eager or lazy.

    Parameters
    ----------
    items : mapping int -> T, optional
        Values held in memory.
    loaders : mapping int -> callable() -> T, optional
        Values loaded on access (and not retained): the lazy form used by the runner.
    """

    def __init__(
        self,
        items: Mapping[int, T] | None = None,
        *,
        loaders: Mapping[int, Callable[[], T]] | None = None,
    ) -> None:
        self._items: dict[int, T] = dict(items or {})
        self._loaders: dict[int, Callable[[], T]] = dict(loaders or {})
        overlap = self._items.keys() & self._loaders.keys()
        if overlap:
            raise ValueError(f"frames given twice: {sorted(overlap)}")

    @property
    def numbers(self) -> list[int]:
        """The frame numbers, ascending."""
        return sorted(self._items.keys() | self._loaders.keys())

    def __getitem__(self, number: int) -> T:
        if number in self._items:
            return self._items[number]
        if number in self._loaders:
            return self._loaders[number]()
        raise KeyError(f"no frame {number} (frames: {_span(self.numbers)})")

    def __iter__(self) -> Iterator[int]:
        return iter(self.numbers)

    def __len__(self) -> int:
        return len(self._items) + len(self._loaders)

    def __contains__(self, number: object) -> bool:
        return number in self._items or number in self._loaders

    def select(self, numbers: list[int]) -> Frames[T]:
        """The sub-collection of the given frame numbers (each must exist)."""
        missing = [n for n in numbers if n not in self]
        if missing:
            raise KeyError(f"no frames {missing} (frames: {_span(self.numbers)})")
        return Frames(
            {n: self._items[n] for n in numbers if n in self._items},
            loaders={n: self._loaders[n] for n in numbers if n in self._loaders},
        )

    def __repr__(self) -> str:
        lazy = f", {len(self._loaders)} lazy" if self._loaders else ""
        return f"Frames({_span(self.numbers)}{lazy})"


def frames_of(element: Any) -> Any:
    """The port type ``Frames[element]`` for an element type known only at run time."""
    return Frames[element]


class _PerFrame:
    """The marker that makes ``Annotated[T, PER_FRAME]`` (``Frame[T]``) a per-frame input."""

    def __repr__(self) -> str:
        return "PER_FRAME"

    def __reduce__(self) -> str:
        return "PER_FRAME"  # unpickles as this module's singleton


PER_FRAME = _PerFrame()

Frame: TypeAlias = Annotated[T, PER_FRAME]
"""One frame of a ``Frames[T]`` port (per-frame nodes only); a checker sees a ``T``."""


def per_frame_element(annotation: Any) -> Any | None:
    """``T`` when ``annotation`` is ``Frame[T]`` (a per-frame input), else None.

    ``Frame[Vertices]`` flattens to ``Annotated[np.ndarray, PortName, PER_FRAME]``: the
    element is that annotation without the marker (``Vertices`` again).
    """
    if get_origin(annotation) is not Annotated:
        return None
    metadata = annotation.__metadata__
    if not any(isinstance(meta, _PerFrame) for meta in metadata):
        return None
    rest = tuple(meta for meta in metadata if not isinstance(meta, _PerFrame))
    element = get_args(annotation)[0]
    return Annotated[(element, *rest)] if rest else element


class InputFile(str):
    """A parameter naming one input file; its bytes enter the cache key."""


class InputGlob(str):
    """A parameter naming input files by glob (or a list); their bytes enter the key."""


class OutputPath(str):
    """A parameter naming where a sink node writes (a file or a folder)."""


def path_kind(annotation: Any) -> type | None:
    """InputFile / InputGlob / OutputPath if the annotation (or its Optional/list) is one."""
    if annotation in (InputFile, InputGlob, OutputPath):
        return annotation
    for arg in get_args(annotation):
        kind = path_kind(arg)
        if kind is not None:
            return kind
    return None


class PortName:
    """The ``Annotated`` marker naming a port type: two ports match when their names match.

    ``Vertices: TypeAlias = Annotated[np.ndarray, PortName("Vertices", "[V,3] float64")]``
    lets a node say ``-> Vertices`` while returning a bare array.
    """

    def __init__(self, name: str, doc: str = "") -> None:
        self.name, self.doc = name, doc

    def __eq__(self, other: object) -> bool:
        return isinstance(other, PortName) and other.name == self.name

    def __hash__(self) -> int:
        return hash(self.name)

    def __repr__(self) -> str:
        return self.name


def port_type(name: str, runtime: type = object, doc: str = "") -> Any:
    """``Annotated[runtime, PortName(name, doc)]``, built at run time (plugins, tests).

    A static checker cannot use the result as a type; write the ``TypeAlias`` with
    ``PortName`` where the type is used in annotations that are checked.
    """
    return Annotated[runtime, PortName(name, doc)]


def type_name(annotation: Any) -> str:
    """Human-readable name of a port type: ``Frames[Vertices]``, ``Mesh``, ``Any``."""
    if annotation is Any:
        return "Any"
    element = per_frame_element(annotation)
    if element is not None:
        return f"Frame[{type_name(element)}]"
    origin = get_origin(annotation)
    if origin is Annotated:
        for meta in get_args(annotation)[1:]:
            if isinstance(meta, PortName):
                return meta.name
        return type_name(get_args(annotation)[0])
    if origin is Frames:
        return f"Frames[{type_name(get_args(annotation)[0])}]"
    if origin is not None:
        args = ", ".join(type_name(a) for a in get_args(annotation))
        return f"{getattr(origin, '__name__', str(origin))}[{args}]"
    return getattr(annotation, "__name__", repr(annotation))


def compatible(produced: Any, expected: Any) -> bool:
    """Whether a value of port type ``produced`` may feed a port of type ``expected``."""
    if produced is Any or expected is Any:
        return True
    return type_name(produced) == type_name(expected)


def _span(numbers: list[int]) -> str:
    if not numbers:
        return "none"
    if numbers == list(range(numbers[0], numbers[-1] + 1)) and len(numbers) > 2:
        return f"{numbers[0]}..{numbers[-1]}"
    return ", ".join(map(str, numbers))
