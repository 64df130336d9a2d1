"""The node API: plain typed functions registered under dotted names.

A node is an ordinary function; its signature is its interface::

    @node("evaluate.truth", version=1)
    def evaluate_truth(
        result: Frames[Vertices],              # input port (positional parameter)
        truth: Frames[Vertices],
        *,
        align: Annotated[bool, "remove the best translation first"] = True,  # parameter
    ) -> Metrics:                              # output port "out"
        ...

- Positional parameters are **input ports**, typed by their annotation.
- Keyword-only parameters are **parameters**: ``Annotated[type, "one-line doc"]`` with a
  default (no default = required in the graph). A keyword-only ``frame: int`` (no
  ``Annotated``) is not a parameter: the runner passes the frame number.
- The return annotation is the output port ``out``; several outputs are declared with
  ``outputs={"name": Type, ...}`` and returned as a dict.
- A node with any input annotated ``Frame[T]`` is **per-frame**: it is mapped over the
  frames of those ports (each a ``Frames[T]`` in the graph); other inputs are broadcast;
  each output ``T`` is collected into ``Frames[T]``.
- ``setup=`` (per-frame nodes only) splits one-time work from per-frame work, as in
  ``DeformationTransfer(source, target).transfer(frame)``: the setup function's ports and
  parameters join the node's; it runs once per worker process (memoized in-process under
  the node's key, never pickled to disk) and its result is passed as the frame
  function's first argument.
- ``sink=True`` marks a node that writes files (its parameters of type ``OutputPath``);
  it returns a ``dict`` of what it wrote. A sink that writes files of names it only
  knows as it runs (one per frame) says which names it may write with ``writes=``: a
  function of its parameters giving ``{OutputPath parameter: [glob pattern, ...]}``, so
  that a file of such a name that ebdt did not write is refused before any work.

Decorating registers the function and returns it unchanged, so every algorithm stays
testable with numpy arrays alone, without a graph or a cache.

**The registry.** ``registry()`` first imports the node modules that applications and
plugins declare (entry points, ``$EBDT_PLUGINS``: see ``ebdt.runner.plugins``);
``get(name)`` imports only the module that defines ``name`` (all of them if it is not
found there). ``scoped_registry()`` keeps the nodes registered inside a
``with`` block out of the global registry, so that test nodes never show in
``ebdt nodes`` or the catalogue.
"""

from __future__ import annotations

import contextlib
import difflib
import inspect
import types
import typing
from collections.abc import Callable, Iterator, Mapping, MutableMapping
from dataclasses import dataclass, field
from typing import Annotated, Any, get_args, get_origin

from . import codec
from .types import frames_of, per_frame_element, type_name

CACHE_POLICIES = ("persist", "recompute", "memory")
"""How a node's results are kept: ``persist`` (values in the cache folder), ``recompute``
(only manifests: values written, dropped at the end of a run, recomputed on demand) or
``memory`` (only manifests: values held in the run's memory, never written, released once
the nodes that read them have run, recomputed on demand by a later run)."""

REQUIRED = inspect.Parameter.empty
"""Default of a parameter that the graph must set."""

FRAME_ARGUMENT = "frame"
"""Name of the keyword-only argument through which a per-frame node gets its frame number."""


class NodeDefinitionError(TypeError):
    """A node function's signature does not follow the node API."""


class UnknownNodeError(KeyError):
    """No node is registered under the requested name."""

    def __init__(self, name: str, suggestions: list[str]) -> None:
        alternatives = " or ".join(repr(s) for s in suggestions)
        hint = f" (did you mean {alternatives}?)" if suggestions else ""
        super().__init__(f"unknown node {name!r}{hint}")
        self.name, self.suggestions = name, suggestions

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class Port:
    """An input or output of a node: its name and its (graph-level) port type."""

    name: str
    type: Any
    mapped: bool = False  # a per-frame input: Frames[T] in the graph, one T in the call
    optional: bool = False  # has a default: the graph may leave it unwired

    @property
    def type_name(self) -> str:
        return type_name(self.type)


@dataclass(frozen=True)
class Param:
    """A parameter of a node: type, default (``REQUIRED`` if none) and one-line doc."""

    name: str
    type: Any
    default: Any
    doc: str

    @property
    def required(self) -> bool:
        return self.default is REQUIRED


@dataclass(frozen=True)
class NodeSpec:
    """Everything the runner knows about a registered node."""

    name: str
    version: int
    function: Callable[..., Any]
    inputs: dict[str, Port]
    outputs: dict[str, Port]
    params: dict[str, Param]
    setup: Callable[..., Any] | None = None
    sink: bool = False
    writes: Callable[[Mapping[str, Any]], Mapping[str, list[str]]] | None = None
    cache: str = "persist"  # or "recompute" / "memory": manifests kept, values recomputed
    doc: str = ""
    setup_inputs: tuple[str, ...] = ()
    setup_params: tuple[str, ...] = ()
    wants_frame: bool = False
    modules: tuple[str, ...] = field(default=())

    @property
    def per_frame(self) -> bool:
        return any(p.mapped for p in self.inputs.values())

    @property
    def mapped_inputs(self) -> list[str]:
        return [n for n, p in self.inputs.items() if p.mapped]

    def run_whole(self, inputs: Mapping[str, Any], params: Mapping[str, Any]) -> dict[str, Any]:
        """Call a whole node; returns {output name: value}."""
        return self._as_outputs(self.function(**inputs, **params))

    def prepare(self, inputs: Mapping[str, Any], params: Mapping[str, Any]) -> Any:
        """Run the setup of a per-frame node (``None`` when it has none)."""
        if self.setup is None:
            return None
        return self.setup(
            **{n: inputs[n] for n in self.setup_inputs if n in inputs},
            **{n: params[n] for n in self.setup_params if n in params},
        )  # a parameter left out takes its default (handy when calling nodes by hand)

    def run_frame(
        self, state: Any, inputs: Mapping[str, Any], params: Mapping[str, Any], frame: int
    ) -> dict[str, Any]:
        """Call a per-frame node for one frame; mapped inputs are single frame values."""
        own_inputs = {n: v for n, v in inputs.items() if n not in self.setup_inputs}
        own_params = {n: v for n, v in params.items() if n not in self.setup_params}
        if self.wants_frame:
            own_params[FRAME_ARGUMENT] = frame
        args = (state,) if self.setup is not None else ()
        return self._as_outputs(self.function(*args, **own_inputs, **own_params))

    def _as_outputs(self, result: Any) -> dict[str, Any]:
        if list(self.outputs) == ["out"]:
            return {"out": result}
        if not isinstance(result, Mapping) or set(result) != set(self.outputs):
            got = sorted(result) if isinstance(result, Mapping) else type(result).__name__
            raise TypeError(
                f"node {self.name} must return a dict with {sorted(self.outputs)}, got {got}"
            )
        return dict(result)


class Registry(MutableMapping[str, NodeSpec]):
    """Registered nodes by name: the global ones, overlaid by the active scoped registries.

    ``node()`` registers into the innermost active scope, or globally when none is active;
    a lookup sees every active scope and the global nodes. A scope adds names: a name
    registered anywhere visible cannot be registered again by another function.
    """

    def __init__(self) -> None:
        self.nodes: dict[str, NodeSpec] = {}  # the global registry
        self._scopes: list[dict[str, NodeSpec]] = []
        self._global_only = 0

    def _layers(self) -> list[dict[str, NodeSpec]]:
        """Innermost first; the global registry last."""
        return [self.nodes] if self._global_only else [*reversed(self._scopes), self.nodes]

    def __getitem__(self, name: str) -> NodeSpec:
        for layer in self._layers():
            if name in layer:
                return layer[name]
        raise KeyError(name)

    def __setitem__(self, name: str, spec: NodeSpec) -> None:
        self._layers()[0][name] = spec

    def __delitem__(self, name: str) -> None:
        del self._layers()[0][name]

    def __iter__(self) -> Iterator[str]:
        return iter(dict.fromkeys(n for layer in reversed(self._layers()) for n in layer))

    def __len__(self) -> int:
        return len(set().union(*self._layers()))

    @contextlib.contextmanager
    def scoped(self, nodes: Mapping[str, NodeSpec] | None = None) -> Iterator[dict[str, NodeSpec]]:
        """A new innermost scope (starting with ``nodes``) while the block lasts."""
        scope = dict(nodes or {})
        self._scopes.append(scope)
        try:
            yield scope
        finally:
            self._scopes = [s for s in self._scopes if s is not scope]

    @contextlib.contextmanager
    def global_only(self) -> Iterator[None]:
        """Register into (and look up in) the global registry only, even inside a scope:
        discovery imports a module once per process, so its nodes must outlive scopes."""
        self._global_only += 1
        try:
            yield
        finally:
            self._global_only -= 1


_REGISTRY = Registry()


def node(
    name: str,
    *,
    version: int = 1,
    outputs: Mapping[str, Any] | None = None,
    setup: Callable[..., Any] | None = None,
    sink: bool = False,
    writes: Callable[[Mapping[str, Any]], Mapping[str, list[str]]] | None = None,
    cache: str = "persist",
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Register ``function`` as node ``name`` (dotted: ``stage.variant``); see module doc.

    ``cache="recompute"`` keeps only the node's manifests in the cache folder: its values
    (or a sink's files) are dropped when the run ends and recomputed when a later run
    needs them, for outputs cheaper to recompute than to store; ``cache="memory"`` never
    writes them: they live in the run's memory until the nodes that read them have run
    (``CACHE_POLICIES``).
    """
    if cache not in CACHE_POLICIES:
        raise NodeDefinitionError(f"{name}: cache must be one of {CACHE_POLICIES}, not {cache!r}")
    if writes is not None and not sink:
        raise NodeDefinitionError(f"{name}: writes= is for sinks (sink=True)")

    def register(function: Callable[..., Any]) -> Callable[..., Any]:
        spec = _build_spec(name, version, function, outputs, setup, sink, cache, writes)
        previous = _REGISTRY.get(name)
        if previous is not None and previous.function.__qualname__ != function.__qualname__:
            raise NodeDefinitionError(f"node {name!r} is registered twice")
        from ebdt.runner.stages import check_node  # the stage's contract (runner/stages.py)

        check_node(spec)
        _REGISTRY[name] = spec
        return function

    return register


def get(name: str) -> NodeSpec:
    """The node registered as ``name``; ``UnknownNodeError`` otherwise, with suggestions
    and the node modules that failed to import.

    Only the module that defines ``name`` is imported (``plugins.locate``), so loading a
    graph imports the nodes it uses; an unknown name imports every node module first
    (``plugins.discover``), for the suggestions.
    """
    from ebdt.runner import plugins  # (it imports this module)

    for find in (lambda: None, lambda: plugins.locate(name), plugins.discover):
        find()
        try:
            return _REGISTRY[name]
        except KeyError:
            pass
    close = difflib.get_close_matches(name, list(_REGISTRY), n=3, cutoff=0.5)
    error = UnknownNodeError(name, close)
    if note := plugins.note():
        error.args = (f"{error.args[0]}; note: {note}",)
    raise error


def registry() -> dict[str, NodeSpec]:
    """Every registered node by name, sorted (after discovering the node modules)."""
    from ebdt.runner import plugins  # (it imports this module)

    plugins.discover()
    return dict(sorted(_REGISTRY.items()))


def scoped_registry(
    nodes: Mapping[str, NodeSpec] | None = None,
) -> contextlib.AbstractContextManager[dict[str, NodeSpec]]:
    """A registry of its own for the nodes registered inside a ``with`` block::

        with scoped_registry() as toy_nodes:
            import my_toy_nodes              # registers into toy_nodes only
        with scoped_registry(toy_nodes):     # a fresh scope starting with them
            run(graph)                       # sees them and the global nodes

    Once the block ends its nodes are gone from ``get``, ``registry()``, ``ebdt nodes``
    and the catalogue. The tests' fixtures give every test such a scope.
    """
    return _REGISTRY.scoped(nodes)


def _build_spec(
    name: str,
    version: int,
    function: Callable[..., Any],
    outputs: Mapping[str, Any] | None,
    setup: Callable[..., Any] | None,
    sink: bool,
    cache: str = "persist",
    writes: Callable[[Mapping[str, Any]], Mapping[str, list[str]]] | None = None,
) -> NodeSpec:
    if "." not in name:
        raise NodeDefinitionError(f"node name {name!r} must be dotted: stage.variant")
    inputs: dict[str, Port] = {}
    params: dict[str, Param] = {}
    setup_inputs: tuple[str, ...] = ()
    setup_params: tuple[str, ...] = ()
    if setup is not None:
        s_inputs, s_params, _ = _signature(name, setup, skip_first=False)
        if any(p.mapped for p in s_inputs.values()):
            raise NodeDefinitionError(f"{name}: setup inputs cannot be Frame[...]")
        inputs.update(s_inputs)
        params.update(s_params)
        setup_inputs, setup_params = tuple(s_inputs), tuple(s_params)
    f_inputs, f_params, wants_frame = _signature(name, function, skip_first=setup is not None)
    for clash in (f_inputs.keys() & inputs.keys()) | (f_params.keys() & params.keys()):
        raise NodeDefinitionError(f"{name}: {clash!r} is declared by both setup and frame function")
    inputs.update(f_inputs)
    params.update(f_params)
    per_frame = any(p.mapped for p in inputs.values())
    if setup is not None and not per_frame:
        raise NodeDefinitionError(f"{name}: setup= is for per-frame nodes (a Frame[...] input)")

    if outputs is None:
        returned = typing.get_type_hints(function, include_extras=True).get("return", Any)
        outputs = {"out": returned}
    out_ports = {n: Port(n, frames_of(t) if per_frame else t) for n, t in outputs.items()}
    for port in out_ports.values():  # the cache stores data only: refuse what it cannot hold
        reason = codec.check_encodable(port.type)
        if reason is not None:
            raise NodeDefinitionError(f"{name}: output {port.name!r} cannot be cached: {reason}")
    doc = inspect.getdoc(function) or ""
    modules = tuple(dict.fromkeys(f.__module__ for f in (function, setup) if f is not None))
    return NodeSpec(
        name=name,
        version=version,
        function=function,
        inputs=inputs,
        outputs=out_ports,
        params=params,
        setup=setup,
        sink=sink,
        writes=writes,
        cache=cache,
        doc=doc.split("\n\n")[0].replace("\n", " "),
        setup_inputs=setup_inputs,
        setup_params=setup_params,
        wants_frame=wants_frame,
        modules=modules,
    )


def _without_none(annotation: Any) -> Any:
    """``T`` for ``T | None`` / ``Optional[T]``; other annotations unchanged."""
    if get_origin(annotation) in (typing.Union, types.UnionType):
        rest = [a for a in get_args(annotation) if a is not type(None)]
        if len(rest) == 1:
            return rest[0]
    return annotation


def _signature(
    name: str, function: Callable[..., Any], *, skip_first: bool
) -> tuple[dict[str, Port], dict[str, Param], bool]:
    hints = typing.get_type_hints(function, include_extras=True)
    inputs: dict[str, Port] = {}
    params: dict[str, Param] = {}
    wants_frame = False
    parameters = list(inspect.signature(function).parameters.values())
    if skip_first:
        parameters = parameters[1:]
    for p in parameters:
        annotation = hints.get(p.name, Any)
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD):
            if p.default is None:  # an optional port `x: T | None = None` carries a T
                annotation = _without_none(annotation)
            element = per_frame_element(annotation)
            mapped = element is not None
            port_type = frames_of(element) if mapped else annotation
            optional = p.default is not p.empty
            inputs[p.name] = Port(p.name, port_type, mapped=mapped, optional=optional)
        elif p.kind is p.KEYWORD_ONLY:
            if p.name == FRAME_ARGUMENT and get_origin(annotation) is not Annotated:
                wants_frame = True
                continue
            if get_origin(annotation) is not Annotated or not isinstance(
                get_args(annotation)[1], str
            ):
                raise NodeDefinitionError(
                    f"{name}: parameter {p.name!r} needs Annotated[type, 'one-line doc']"
                )
            value_type, doc = get_args(annotation)[0], get_args(annotation)[1]
            params[p.name] = Param(p.name, value_type, p.default, doc)
        else:
            raise NodeDefinitionError(f"{name}: *args/**kwargs are not allowed in nodes")
    return inputs, params, wants_frame
