"""Stage contracts: the ports that every variant of a stage shares, declared once.

A *stage* is the part of a node name before the dot (``blend`` for ``blend.polar_exp``).
Its contract says which ports a graph wires to the stage, so that any variant drops in
with one line (``--set blend.node=blend.linear``), the way Houdini SOPs or ComfyUI nodes
of one family agree on their standard inputs and outputs::

    stage(
        "blend",
        inputs={"target": Mesh, "transferred": Frames[Vertices], "weights": Frame[Weights]},
        outputs={"out": Gradients},
        kind="per-frame",
        doc="refined deformation gradients of every frame",
        checks="ebdt.nodes.blend.checks",
    )

Ports are written as in a node's signature (``ebdt.runner.node``): an input annotated
``Frame[T]`` is mapped over frames (the graph wires a ``Frames[T]``, each call gets one
``T``), any other annotation is passed whole; an output is what one call returns (a
per-frame stage's ``T`` is collected into ``Frames[T]``). ``optional`` names the inputs a
graph may leave unwired.

Every node registered under a stage's name must **conform** (checked when the node is
registered, and for the nodes already registered when the stage is declared):

- it is per-frame or whole as ``kind`` says (and a sink if ``sink`` says so);
- it accepts every stage input with the same type and the same mapping (it may ignore
  it); an input the stage makes optional is optional in the node too;
- any further input is optional (a graph wired for the stage does not wire it), unless
  the contract is ``open`` (see below);
- it produces every stage output with the same type (further outputs are allowed).

A violation raises ``NodeDefinitionError`` naming the node, the port, the expected and the
found types. A node whose stage has no contract is allowed (a plugin may add a stage).

**Families and roles.** Some stages are families whose members need different data: the
pictures (``render.comparison`` takes four animations, ``render.segmentation`` a mesh and
its patches) or the metrics. Their contract is ``open=True``: it fixes the outputs, the
kind and the inputs every member shares (possibly none), and lets a member require more.
Such members do not swap for one another in one line (a picture of patches is no picture
of errors) but still plug into the same places. A stage whose members even produce
different things (``io``: readers of meshes, readers of animations, writers) declares
several ``roles`` (``Role``); a node conforms when it fits one of them, which is then its
role. Roles are matched by structure, not by name, so a plugin's ``io.load_fbx`` is a
mesh reader because it takes nothing and returns a ``Mesh``.

**Invariants.** ``checks=`` names the module holding the stage's invariant checks
(functions registered with ``@invariant(stage)``; imported only by ``check_stage``, so
that the checks neither slow down discovery nor enter any node's cache key).
``check_stage(name)`` runs every registered variant of a stage, built-in or plugin,
through its contract and its invariants, like scikit-learn's ``check_estimator``; ``call``
runs any node by hand on plain values (no graph, no cache).

The module knows nothing about meshes: the contracts and their checks live with the
stages, in ``ebdt.nodes``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, get_args

from ebdt.runner import node as node_api
from ebdt.runner.node import NodeDefinitionError, NodeSpec, Port
from ebdt.runner.types import Frames, frames_of, per_frame_element, type_name

Kind = Literal["per-frame", "whole"]
KINDS: tuple[str, ...] = ("per-frame", "whole")


class StageCheckError(AssertionError):
    """A registered variant of a stage fails its contract or one of its invariants."""


@dataclass(frozen=True)
class Role:
    """The ports of one kind of member of a stage (a stage of one role: the stage itself).

    Attributes
    ----------
    name : the role's name (the stage's name for a stage of one role)
    inputs : port name -> graph-level ``Port`` (``mapped`` for ``Frame[T]`` inputs)
    outputs : port name -> graph-level type (``Frames[T]`` for a per-frame role's ``T``)
    kind : "per-frame" or "whole"
    sink : whether members write files (None: either)
    open : whether members may require inputs beyond ``inputs``
    doc : one line: what the role does
    """

    name: str
    inputs: Mapping[str, Port]
    outputs: Mapping[str, Any]
    kind: Kind
    sink: bool | None = False
    open: bool = False
    doc: str = ""


@dataclass(frozen=True)
class Contract:
    """A stage's contract: its roles, a one-line doc and where its invariants live."""

    name: str
    roles: tuple[Role, ...]
    doc: str = ""
    checks: str | None = None

    def role_of(self, spec: NodeSpec) -> Role:
        """The role ``spec`` fits; ``NodeDefinitionError`` naming every mismatch otherwise."""
        errors = {role.name: conformance_errors(spec, role) for role in self.roles}
        for role in self.roles:
            if not errors[role.name]:
                return role
        if len(self.roles) == 1:
            problems = "; ".join(errors[self.roles[0].name])
            raise NodeDefinitionError(
                f"node {spec.name} does not conform to stage {self.name!r}: {problems}"
            )
        detail = "; ".join(f"as {role}: {', '.join(e)}" for role, e in errors.items())
        raise NodeDefinitionError(
            f"node {spec.name} fits no role of stage {self.name!r} ({', '.join(errors)}): {detail}"
        )


_CONTRACTS: dict[str, Contract] = {}
_INVARIANTS: dict[str, list[tuple[str | None, Callable[[NodeSpec], None]]]] = {}


# --------------------------------------------------------------------------- declaring


def role(
    name: str,
    *,
    inputs: Mapping[str, Any] | None = None,
    outputs: Mapping[str, Any],
    kind: Kind = "whole",
    optional: Iterable[str] = (),
    sink: bool | None = False,
    open: bool = False,
    doc: str = "",
) -> Role:
    """One role of a stage (see the module text); the arguments are those of ``stage``."""
    if kind not in KINDS:
        raise NodeDefinitionError(f"role {name!r}: kind must be one of {KINDS}, got {kind!r}")
    inputs = dict(inputs or {})
    optional = set(optional)
    unknown = optional - set(inputs)
    if unknown:
        raise NodeDefinitionError(f"role {name!r}: optional names no input: {sorted(unknown)}")
    ports = {n: _input_port(n, t, n in optional) for n, t in inputs.items()}
    if any(p.mapped for p in ports.values()) != (kind == "per-frame"):
        raise NodeDefinitionError(
            f"role {name!r}: a per-frame role needs a Frame[...] input and a whole role has "
            f"none (kind {kind!r})"
        )
    per_frame = kind == "per-frame"
    graph_outputs = {n: frames_of(t) if per_frame else t for n, t in outputs.items()}
    return Role(name, ports, graph_outputs, kind, sink, open, doc)


def stage(
    name: str,
    *,
    inputs: Mapping[str, Any] | None = None,
    outputs: Mapping[str, Any] | None = None,
    kind: Kind = "whole",
    optional: Iterable[str] = (),
    sink: bool | None = False,
    open: bool = False,
    doc: str = "",
    roles: Iterable[Role] = (),
    checks: str | None = None,
) -> Contract:
    """Declare the contract of stage ``name`` and check the nodes already registered in it.

    Parameters
    ----------
    name : the stage, the prefix of its nodes' names (no dot)
    inputs : port -> annotation, as in a node's signature (``Frame[T]``: mapped per frame)
    outputs : port -> what one call returns (per-frame: ``T``, collected into ``Frames[T]``)
    kind : "per-frame" or "whole": how its nodes run
    optional : inputs a graph may leave unwired
    sink : whether its nodes write files (None: either)
    open : whether members may require further inputs (families, see the module text)
    doc : one line: what the stage computes
    roles : instead of inputs / outputs / ...: several ``role(...)``; a node fits one
    checks : dotted module of the stage's ``@invariant`` checks (imported by ``check_stage``)

    Returns
    -------
    The ``Contract``. Declaring a stage again with the same ports (a reloaded module)
    replaces it; with other ports it raises ``NodeDefinitionError``.

    Raises
    ------
    NodeDefinitionError
        A bad declaration, or registered nodes of the stage that do not conform (all named).
    """
    if not name or "." in name:
        raise NodeDefinitionError(f"stage name {name!r} must be a node-name prefix, no dot")
    roles = tuple(roles)
    if roles and (inputs is not None or outputs is not None):
        raise NodeDefinitionError(f"stage {name!r}: give either roles= or inputs=/outputs=")
    if not roles:
        if outputs is None:
            raise NodeDefinitionError(f"stage {name!r} needs outputs= (or roles=)")
        roles = (
            role(
                name,
                inputs=inputs,
                outputs=outputs,
                kind=kind,
                optional=optional,
                sink=sink,
                open=open,
                doc=doc,
            ),
        )
    contract = Contract(name, roles, doc, checks)
    previous = _CONTRACTS.get(name)
    if previous is not None and _signature(previous) != _signature(contract):
        raise NodeDefinitionError(f"stage {name!r} is declared twice, with different ports")
    _CONTRACTS[name] = contract
    problems = []
    for spec in list(node_api._REGISTRY.values()):
        if stage_of(spec.name) == name:
            try:
                contract.role_of(spec)
            except NodeDefinitionError as error:
                problems.append(str(error))
    if problems:
        raise NodeDefinitionError("; ".join(problems))
    return contract


def invariant(
    stage_name: str, *, role: str | None = None
) -> Callable[[Callable[[NodeSpec], None]], Callable[[NodeSpec], None]]:
    """Register ``check(spec)`` as an invariant of every variant of ``stage_name``.

    A check runs the variant (``call``) on a small case whose right answer is known
    independently, and raises ``AssertionError`` with a message when the answer is wrong.
    ``role`` restricts it to the members of one role. Returns the function unchanged.
    """

    def register(check: Callable[[NodeSpec], None]) -> Callable[[NodeSpec], None]:
        checks = _INVARIANTS.setdefault(stage_name, [])
        same = (check.__module__, check.__qualname__)  # registered again: a reloaded module
        checks[:] = [(r, c) for r, c in checks if (c.__module__, c.__qualname__) != same]
        checks.append((role, check))
        return check

    return register


# --------------------------------------------------------------------------- conformance


def stage_of(node_name: str) -> str:
    """The stage of a node name: ``blend`` for ``blend.polar_exp``."""
    return node_name.split(".", 1)[0]


def contract(name: str) -> Contract | None:
    """The contract of stage ``name``, or None if it has none (after discovering nodes)."""
    node_api.registry()  # discover: contracts are declared by the stage packages
    return _CONTRACTS.get(name)


def contracts() -> dict[str, Contract]:
    """Every declared stage contract by name (after discovering the node packages)."""
    node_api.registry()
    return dict(sorted(_CONTRACTS.items()))


def check_node(spec: NodeSpec) -> None:
    """Registration hook: ``NodeDefinitionError`` if ``spec`` breaks its stage's contract."""
    declared = _CONTRACTS.get(stage_of(spec.name))
    if declared is not None:
        declared.role_of(spec)


def conformance_errors(spec: NodeSpec, role: Role) -> list[str]:
    """What keeps node ``spec`` from fitting ``role``, one message per port; [] if it fits."""
    errors = []
    node_kind = "per-frame" if spec.per_frame else "whole"
    if node_kind != role.kind:
        errors.append(f"it is {node_kind}, the stage's nodes are {role.kind}")
    if role.sink is not None and spec.sink != role.sink:
        errors.append("it must be a sink (sink=True)" if role.sink else "it must not be a sink")
    for name, expected in role.inputs.items():
        found = spec.inputs.get(name)
        if found is None:
            errors.append(f"input {name!r} is missing (expected {_port_text(expected)})")
        elif (found.mapped, type_name(found.type)) != (expected.mapped, type_name(expected.type)):
            errors.append(
                f"input {name!r} must be {_port_text(expected)}, found {_port_text(found)}"
            )
        elif expected.optional and not found.optional:
            errors.append(f"input {name!r} must be optional (give it a default)")
    if not role.open:
        for name, found in spec.inputs.items():
            if name not in role.inputs and not found.optional:
                errors.append(
                    f"extra input {name!r} ({_port_text(found)}) must be optional: graphs "
                    f"wired for the stage do not wire it"
                )
    for name, expected in role.outputs.items():
        produced = spec.outputs.get(name)
        if produced is None:
            errors.append(f"output {name!r} is missing (expected {type_name(expected)})")
        elif type_name(produced.type) != type_name(expected):
            errors.append(
                f"output {name!r} must be {type_name(expected)}, found {type_name(produced.type)}"
            )
    return errors


# --------------------------------------------------------------------------- checking


def variants(name: str) -> dict[str, NodeSpec]:
    """Every registered node of stage ``name`` (built-in and plugins), by name."""
    return {n: s for n, s in node_api.registry().items() if stage_of(n) == name}


def invariants(name: str, role_name: str | None = None) -> list[Callable[[NodeSpec], None]]:
    """The invariant checks of stage ``name`` (of one role: its own and the stage-wide)."""
    declared = contract(name)
    if declared is not None and declared.checks:
        importlib.import_module(declared.checks)
    return [c for r, c in _INVARIANTS.get(name, []) if r is None or r == role_name]


def check_variant(spec: NodeSpec | str) -> list[str]:
    """Run one node through its stage's contract and invariants.

    Returns
    -------
    The names of the invariants it passed.

    Raises
    ------
    StageCheckError
        Naming the node and the contract violation or the failed invariants (all of them).
    KeyError
        The node's stage has no contract.
    """
    spec = node_api.get(spec) if isinstance(spec, str) else spec
    name = stage_of(spec.name)
    declared = contract(name)
    if declared is None:
        raise KeyError(f"stage {name!r} has no contract (ebdt.runner.stages.stage)")
    try:
        matched = declared.role_of(spec)
    except NodeDefinitionError as error:
        raise StageCheckError(str(error)) from None
    passed, failures = [], []
    for check in invariants(name, matched.name):
        try:
            check(spec)
        except AssertionError as error:
            failures.append(f"{spec.name}: {check.__name__}: {error}")
        except Exception as error:  # the variant (or the check) crashed: a failure too
            failures.append(f"{spec.name}: {check.__name__}: {type(error).__name__}: {error}")
        else:
            passed.append(check.__name__)
    if failures:
        raise StageCheckError("\n".join(failures))
    return passed


def check_stage(name: str) -> dict[str, list[str]]:
    """Run every registered variant of stage ``name`` through its contract and invariants.

    The variants are read from the registry when called, so plugins count as much as the
    built-in nodes.

    Returns
    -------
    variant -> the invariants it passed.

    Raises
    ------
    StageCheckError
        Listing every failing variant and invariant (all variants are run first).
    KeyError
        The stage has no contract, or no registered variant.
    """
    found = variants(name)
    if not found:
        raise KeyError(f"stage {name!r} has no registered nodes")
    passed, failures = {}, []
    for variant, spec in found.items():
        try:
            passed[variant] = check_variant(spec)
        except StageCheckError as error:
            failures.append(str(error))
    if failures:
        raise StageCheckError("\n".join(failures))
    return passed


def call(
    spec: NodeSpec | str,
    inputs: Mapping[str, Any],
    params: Mapping[str, Any] | None = None,
    *,
    frames: Iterable[int] | None = None,
) -> dict[str, Any]:
    """Run a node by hand on plain values, as the runner would (no graph, no cache).

    Parameters
    ----------
    spec : the node (or its registered name)
    inputs : port -> value; a mapped port takes a ``Frames``; unwired optional ports are
        left out
    params : parameter -> value; the others take their defaults
    frames : a per-frame node's frames (default: those common to its mapped inputs)

    Returns
    -------
    output port -> value; a per-frame node's outputs are ``Frames`` of its frames.
    """
    spec = node_api.get(spec) if isinstance(spec, str) else spec
    params = dict(params or {})
    unknown = (set(inputs) - set(spec.inputs)) | (set(params) - set(spec.params))
    if unknown:
        raise TypeError(f"{spec.name} has no port or parameter {sorted(unknown)}")
    if not spec.per_frame:
        return spec.run_whole(inputs, params)
    mapped = {p: inputs[p] for p in spec.mapped_inputs if p in inputs}
    if not mapped:
        raise TypeError(f"{spec.name}: no mapped input given ({spec.mapped_inputs})")
    common = set.intersection(*(set(v) for v in mapped.values()))
    numbers = sorted(common if frames is None else set(frames) & common)
    state = spec.prepare(inputs, params)
    whole = {p: v for p, v in inputs.items() if p not in mapped}
    collected: dict[str, dict[int, Any]] = {p: {} for p in spec.outputs}
    for number in numbers:
        values = {**whole, **{p: v[number] for p, v in mapped.items()}}
        for port, value in spec.run_frame(state, values, params, number).items():
            collected[port][number] = value
    return {port: Frames(values) for port, values in collected.items()}


# --------------------------------------------------------------------------- helpers


def _input_port(name: str, annotation: Any, optional: bool) -> Port:
    element = per_frame_element(annotation)
    mapped = element is not None
    port_type = frames_of(element) if mapped else annotation
    return Port(name, port_type, mapped=mapped, optional=optional)


def _port_text(port: Port) -> str:
    """``Frame[T] (mapped per frame)`` or ``Frames[T] (whole)``: a port as the stage sees it."""
    if port.mapped:
        return f"Frame[{type_name(get_args(port.type)[0])}] (mapped per frame)"
    return f"{type_name(port.type)} (whole)"


def _signature(declared: Contract) -> tuple[Any, ...]:
    """What makes two declarations of a stage the same (ports by type name)."""
    return tuple(
        (
            r.name,
            tuple((n, p.mapped, p.optional, type_name(p.type)) for n, p in r.inputs.items()),
            tuple((n, type_name(t)) for n, t in r.outputs.items()),
            r.kind,
            r.sink,
            r.open,
        )
        for r in declared.roles
    )
