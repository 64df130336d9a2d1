"""Stage contracts: every variant of every stage conforms, passes its invariants, swaps in.

The variants are read from the registry (built-in nodes and any plugin registered when the
test runs), never from a list here:

- one parametrized test per stage runs every registered variant through the stage's
  invariants (``ebdt.runner.stages.check_stage``: known answers on small cases, e.g. a
  blend reproduces the examples at the key frames, a transfer onto an identical target
  is the identity, a reconstruction of a mesh's own gradients is that mesh);
- every variant validates in place of every node of its stage on every packaged graph;
- contract violations are refused at registration with a message naming node, port,
  expected and found types; and wrong plugin variants fail the invariants (the checks
  are not tautologies).
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Callable, Iterator
from typing import Annotated, Any

import numpy as np
import pytest

from ebdt.nodes.geometry import gradients
from ebdt.nodes.types import Features, Gradients, Mesh, Segmentation, Vertices, Weights
from ebdt.runner import node as node_api
from ebdt.runner import stages
from ebdt.runner.graph import GraphError, load_graph, packaged_graphs
from ebdt.runner.node import NodeDefinitionError, node
from ebdt.runner.types import Frame, Frames

CONTRACTS = stages.contracts()


# --------------------------------------------------------------------------- every stage


@pytest.mark.parametrize("stage", sorted(CONTRACTS))
def test_every_variant_passes_the_stage_invariants(stage: str) -> None:
    passed = stages.check_stage(stage)  # raises StageCheckError naming variant and check
    assert set(passed) == set(stages.variants(stage))
    assert all(passed.values()), f"a variant of {stage} was checked by no invariant: {passed}"


def test_every_built_in_node_has_a_stage_contract_with_invariants() -> None:
    built_in = {
        name: spec
        for name, spec in node_api.registry().items()
        if spec.function.__module__.startswith("ebdt.nodes.")
    }
    missing = sorted({stages.stage_of(n) for n in built_in} - set(CONTRACTS))
    assert not missing, f"stages without a contract: {missing}"
    for name, spec in built_in.items():
        role = CONTRACTS[stages.stage_of(name)].role_of(spec)
        assert stages.invariants(stages.stage_of(name), role.name), f"{name}: no invariant"


def _missing_parameters_only(error: GraphError) -> bool:
    """Whether every problem is a required parameter left unset (the graph's input files)."""
    return all(re.search(r"needs parameter '\w+'", message) for _, message in error.problems)


def _swaps() -> list[tuple[str, str, str]]:
    """(packaged graph, graph node, variant) for every variant of each node's stage and role.

    Open families (pictures, metrics, writers) are left out: their members take different
    data by design and do not stand in for one another.
    """
    out = []
    for file_name in packaged_graphs():
        graph_name = file_name.removesuffix(".yaml")
        try:
            graph = load_graph(graph_name)
        except GraphError as error:
            assert _missing_parameters_only(error), str(error)
            graph = load_graph(graph_name, missing_ok=True)
        for graph_node in graph.nodes.values():
            contract = CONTRACTS.get(stages.stage_of(graph_node.spec.name))
            if contract is None:
                continue
            role = contract.role_of(graph_node.spec)
            if role.open:
                continue
            for variant, spec in stages.variants(contract.name).items():
                if contract.role_of(spec) == role:
                    out.append((graph_name, graph_node.name, variant))
    return out


@pytest.mark.parametrize(("graph", "graph_node", "variant"), _swaps())
def test_every_variant_swaps_in_on_every_packaged_graph(
    graph: str, graph_node: str, variant: str
) -> None:
    try:
        swapped = load_graph(graph, [f"{graph_node}.node={variant}"])
    except GraphError as error:  # only the graph's input files (or the variant's) unset
        assert _missing_parameters_only(error), str(error)
    else:
        assert swapped.nodes[graph_node].spec.name == variant


@pytest.mark.parametrize("variant", ["blend.polar_exp", "blend.linear", "blend.displacement"])
@pytest.mark.parametrize("graph", ["demo", "ebdt", "pyun"])
def test_blend_variants_swap_in_one_line(graph: str, variant: str) -> None:
    try:
        swapped = load_graph(graph, [f"blend.node={variant}"])
    except GraphError as error:
        assert _missing_parameters_only(error), str(error)
        swapped = load_graph(graph, [f"blend.node={variant}"], missing_ok=True)
    assert swapped.nodes["blend"].spec.name == variant
    assert swapped.nodes["reconstruct"].inputs["gradients"].node == "blend"


# --------------------------------------------------------------------------- plugins


@pytest.fixture
def register() -> Iterator[Callable[..., Any]]:
    """``register(name, **node_options)(function)``: a node gone again after the test (with
    any stage contract the test declares): registered in a scoped registry where there is
    one, and removed by hand in any case."""
    names: list[str] = []
    contracts = dict(stages._CONTRACTS)
    scoped = getattr(node_api, "scoped_registry", None)

    def add(name: str, **options: Any) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
        names.append(name)
        return node(name, **options)

    with scoped() if scoped is not None else contextlib.nullcontext():
        yield add
        for name in names:
            node_api._REGISTRY.pop(name, None)
    stages._CONTRACTS.clear()
    stages._CONTRACTS.update(contracts)


def test_a_plugin_variant_is_checked_with_the_built_in_ones(register) -> None:
    from ebdt.nodes.blend import prepare_polar_exp, refine_polar_exp  # a correct variant

    @register("blend.test_copy", setup=prepare_polar_exp)
    def copy(state, weights: Frame[Weights], *, frame: int) -> Gradients:
        return refine_polar_exp(state, state.frame(frame), weights, frame)

    passed = stages.check_stage("blend")
    assert "blend.test_copy" in passed and "blend.polar_exp" in passed


def test_a_blend_that_ignores_the_examples_fails_at_the_key_frames(register) -> None:
    def setup(
        target: Mesh,
        transferred: Frames[Vertices],
        examples: Frames[Vertices],
        segmentation: Segmentation,
    ):
        return target, transferred

    @register("blend.test_plain", setup=setup)
    def plain(state, weights: Frame[Weights], *, frame: int) -> Gradients:
        target, transferred = state
        return gradients(target.vertices, transferred[frame], target.faces)

    with pytest.raises(stages.StageCheckError) as failure:
        stages.check_stage("blend")
    message = str(failure.value)
    assert "blend.test_plain: reproduces_the_examples_at_key_frames: key frame" in message
    assert "leaves_plain_transfer_alone" not in message  # that one it does pass
    assert "blend.polar_exp" not in message


def test_weights_that_are_not_cardinal_fail(register) -> None:
    @register("weights.test_uniform")
    def uniform(features: Frames[Features], examples: Frames[Vertices]) -> Frames[Weights]:
        K = len(examples)
        return Frames({n: np.full((len(features[n]), K), 1.0 / K) for n in features})

    with pytest.raises(stages.StageCheckError, match="weights.test_uniform: are_cardinal"):
        stages.check_variant("weights.test_uniform")


# --------------------------------------------------------------------------- conformance


def _blend_setup(
    target: Mesh,
    transferred: Frames[Vertices],
    examples: Frames[Vertices],
    segmentation: Segmentation,
):
    return None


def test_a_wrong_output_type_is_refused_at_registration(register) -> None:
    with pytest.raises(NodeDefinitionError) as refused:

        @register("blend.test_vertices", setup=_blend_setup)
        def vertices(state, weights: Frame[Weights], *, frame: int) -> Vertices: ...

    message = str(refused.value)
    assert "blend.test_vertices" in message and "output 'out'" in message
    assert "must be Frames[Gradients], found Frames[Vertices]" in message
    assert "blend.test_vertices" not in node_api._REGISTRY


@pytest.mark.parametrize(
    ("signature", "expected"),
    [
        ("missing", "input 'segmentation' is missing (expected Segmentation (whole))"),
        ("whole_weights", "input 'weights' must be Frame[Weights] (mapped per frame), found"),
        ("extra_required", "extra input 'mask' (Mesh (whole)) must be optional"),
    ],
)
def test_wrong_inputs_are_refused_with_port_and_types(register, signature, expected) -> None:
    def without_segmentation(
        target: Mesh, transferred: Frames[Vertices], examples: Frames[Vertices]
    ):
        return None

    def with_mask(
        target: Mesh,
        transferred: Frames[Vertices],
        examples: Frames[Vertices],
        segmentation: Segmentation,
        mask: Mesh,
    ):
        return None

    def per_frame(state, weights: Frame[Weights], *, frame: int) -> Gradients: ...

    def whole(state, weights: Frames[Weights], other: Frame[Vertices]) -> Gradients: ...

    setup, function = {
        "missing": (without_segmentation, per_frame),
        "whole_weights": (_blend_setup, whole),
        "extra_required": (with_mask, per_frame),
    }[signature]
    with pytest.raises(NodeDefinitionError, match=re.escape(expected)):
        register(f"blend.test_{signature}", setup=setup)(function)


def test_an_optional_extra_input_and_an_ignored_input_are_allowed(register) -> None:
    def setup(
        target: Mesh,
        transferred: Frames[Vertices],
        examples: Frames[Vertices],
        segmentation: Segmentation,
        mask: Mesh | None = None,
    ):
        return None

    @register("blend.test_extra", setup=setup, outputs={"out": Gradients, "debug": Vertices})
    def extra(state, weights: Frame[Weights], *, frame: int) -> dict: ...

    assert "blend.test_extra" in node_api._REGISTRY


def test_a_stage_declared_late_checks_the_nodes_already_registered(register) -> None:
    @register("teststage.good")
    def good(mesh: Mesh) -> Vertices: ...

    @register("teststage.bad")
    def bad(mesh: Mesh) -> Gradients: ...

    with pytest.raises(NodeDefinitionError, match=r"teststage\.bad.*found Gradients"):
        stages.stage("teststage", inputs={"mesh": Mesh}, outputs={"out": Vertices})
    with pytest.raises(NodeDefinitionError, match=r"teststage\.worse"):

        @register("teststage.worse")
        def worse(other: Mesh) -> Vertices: ...


def test_a_stage_without_contract_takes_any_node(register) -> None:
    @register("testfree.anything")
    def anything(x: int, y: Mesh) -> float: ...

    assert stages.contract("testfree") is None and "testfree.anything" in node_api._REGISTRY


def test_roles_are_matched_by_ports(register) -> None:
    @register("io.test_load_fbx")
    def load_fbx(*, path: Annotated[str, "an FBX file"] = "") -> Mesh: ...

    assert CONTRACTS["io"].role_of(node_api._REGISTRY["io.test_load_fbx"]).name == "load_mesh"
    with pytest.raises(NodeDefinitionError, match=r"fits no role of stage 'io'.*as load_mesh"):

        @register("io.test_number")
        def number() -> float: ...


def test_call_runs_a_per_frame_node_on_the_common_frames() -> None:
    from ebdt.nodes.cases import creature_case

    case = creature_case()
    out = stages.call(
        "reconstruct.poisson",
        {
            "target": case.target,
            "gradients": Frames(
                {1: gradients(case.target.vertices, case.truth[1], case.target.faces)}
            ),
            "placement": case.truth,
        },
    )
    assert out["out"].numbers == [1]
    np.testing.assert_allclose(out["out"][1], case.truth[1], atol=1e-9)
