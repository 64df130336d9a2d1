"""Fuzzing the one parser of parameters (hypothesis): ``--set`` values and graph YAML with
numbers, nesting and aliases, and frame selections.

Each property has an independent truth: Python's ``float``/``int`` of a YAML 1.2 number,
the size and depth of a generated document counted by the test, ``range`` arithmetic.
"""

from __future__ import annotations

import math
import os
import re
import time

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from ebdt.runner.graph import GraphError, load_graph, parse_frames  # noqa: E402
from ebdt.runner.yaml12 import MAX_DEPTH, MAX_NODES, YamlError, format_value, parse_value  # noqa: E402

SETTINGS = settings(
    max_examples=int(os.environ.get("EBDT_FUZZ_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
GRAPHS = settings(SETTINGS, max_examples=max(1, SETTINGS.max_examples // 4))
"""Fewer examples where each loads a graph (its nodes checked: a second each)."""

# Any character a Python string may hold, lone surrogates (undecodable file names) too.
CHARACTERS = st.characters(codec=None, exclude_categories=())
SCALARS = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**30), max_value=10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(CHARACTERS, max_size=20)
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.text(CHARACTERS, max_size=8) | st.integers(-99, 99), inner, max_size=4)
    ),
    max_leaves=20,
)


def same(a, b) -> bool:
    """Equal values, NaN equal to NaN and -0.0 told from 0.0, types kept."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return (math.isnan(a) and math.isnan(b)) or (
            a == b and math.copysign(1, a) == math.copysign(1, b)
        )
    if isinstance(a, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return list(a) == list(b) and all(same(a[k], b[k]) for k in a)
    return a == b


@SETTINGS
@given(VALUES)
def test_written_values_read_back_exactly(value):
    text = format_value(value)
    assert "\n" not in text  # one --set argument, one line
    assert same(parse_value(text), value)


DIGITS = st.text("0123456789", min_size=1, max_size=12)
SIGN = st.sampled_from(["", "+", "-"])


@st.composite
def yaml12_floats(draw) -> str:
    """A YAML 1.2 core float: ``[-+]? ( . d+ | d+ ( . d* )? ) ( [eE] [-+]? d+ )?``, not
    an integer."""
    sign = draw(SIGN)
    if draw(st.booleans()):
        mantissa = "." + draw(DIGITS)
    else:
        mantissa = (
            draw(DIGITS)
            + draw(st.sampled_from(["", "."]))
            + draw(st.text("0123456789", max_size=6))
        )
    exponent = draw(st.sampled_from(["", "e", "E"]))
    if exponent:
        exponent += draw(SIGN) + draw(st.text("0123456789", min_size=1, max_size=3))
    hypothesis.assume("." in mantissa or exponent)
    return sign + mantissa + exponent


@SETTINGS
@given(yaml12_floats())
def test_yaml_1_2_floats_are_floats(text):
    value = parse_value(text)
    assert type(value) is float and same(value, float(text))


@SETTINGS
@given(SIGN, DIGITS)
def test_decimal_integers_stay_integers(sign, digits):
    value = parse_value(sign + digits)
    assert type(value) is int and value == int(sign + digits, 10)  # 017 is 17, not octal


@SETTINGS
@given(st.text(CHARACTERS, max_size=60))
def test_any_text_is_a_value_or_one_line_error(text):
    try:
        parse_value(text)
    except YamlError as error:
        assert "\n" not in error.message and len(error.message) < 300


def nested(depth: int, kinds: list[bool]) -> str:
    """A value nested ``depth`` levels: lists and mappings as ``kinds`` say."""
    text = "1"
    for level in range(depth - 1):
        text = f"[{text}]" if kinds[level % len(kinds)] else f"{{k: {text}}}"
    return text


@SETTINGS
@given(st.integers(1, 3 * MAX_DEPTH), st.lists(st.booleans(), min_size=1, max_size=5))
def test_nesting_is_bounded(depth, kinds):
    text = nested(depth, kinds)
    if depth <= MAX_DEPTH:  # (a mapping's keys are one level below it, as its values)
        parse_value(text)
    else:
        with pytest.raises(YamlError, match="nested more than"):
            parse_value(text)


def alias_document(levels: int, fan: int) -> tuple[str, int]:
    """``levels`` anchored lists each holding ``fan`` aliases of the one before; and the
    document's nodes once its aliases are expanded, counted here."""
    lines = [f"a0: &a0 [{', '.join(['x'] * fan)}]"]
    size = {0: 1 + fan}
    for i in range(1, levels + 1):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * fan)}]")
        size[i] = 1 + fan * size[i - 1]
    total = 1 + sum(1 + size[i] for i in size)  # the root, each key and its list
    return "{" + ", ".join(lines) + "}", total


@SETTINGS
@given(st.integers(0, 12), st.integers(1, 12))
def test_aliases_count_as_what_they_stand_for(levels, fan):
    text, total = alias_document(levels, fan)
    start = time.perf_counter()
    if total <= MAX_NODES:
        value = parse_value(text)
        assert len(value) == levels + 1
    else:
        with pytest.raises(YamlError, match="alias"):
            parse_value(text)
    assert time.perf_counter() - start < 5


@GRAPHS
@given(st.integers(0, 12), st.integers(1, 12))
def test_alias_documents_in_a_set_are_one_line(levels, fan):
    text, total = alias_document(levels, fan)
    override = f"weights.params.beta={text}"
    with pytest.raises(GraphError) as caught:
        load_graph("demo", [override], missing_ok=True)
    message = str(caught.value)
    assert "\n" not in message and "weights.params.beta" in message and len(message) < 300
    assert ("alias" in message) == (total > MAX_NODES)


@GRAPHS
@given(st.integers(0, 12), st.integers(1, 12), st.integers(1, 2 * MAX_DEPTH))
def test_graph_files_with_aliases_and_nesting(tmp_path_factory, levels, fan, depth):
    text, total = alias_document(levels, fan)
    path = tmp_path_factory.mktemp("g") / "g.yaml"
    path.write_text(
        "nodes:\n  c:\n    node: synthetic.creature\n"
        f"    params: {{seed: {nested(depth, [True])}, x: {text}}}\n"
    )
    with pytest.raises(GraphError) as caught:
        load_graph(path, missing_ok=True)
    message = str(caught.value)  # a line per problem, each naming the file and line
    assert all(line.startswith(f"{path}:") for line in message.splitlines()), message
    if depth + 4 > MAX_DEPTH:  # root, nodes, c, params: 4 levels above the value
        assert "nested more than" in message
    elif 11 + depth + total > MAX_NODES:  # 11 nodes besides the two values
        assert "alias" in message
    else:  # the document is read; the values are wrong for the node
        assert "parameter" in message


@SETTINGS
@given(
    st.integers(-(10**17), 10**17),
    st.integers(0, 10**17),
    st.integers(1, 10**9),
    st.lists(st.integers(-(10**18), 10**18), max_size=20),
)
def test_frame_ranges_are_lazy_and_exact(start, length, step, probes):
    selection = parse_frames(f"{start}:{start + length}:{step}")
    stop = start + length
    for number in [*probes, start, stop, stop - (length % step), start - 1, stop + 1]:
        expected = start <= number <= stop and (number - start) % step == 0
        assert (number in selection) == expected
    assert len(selection) == length // step + 1
    assert selection.select(probes) == sorted({n for n in probes if n in selection})


@SETTINGS
@given(st.text(CHARACTERS, max_size=30))
def test_frames_text_is_a_selection_or_value_error(text):
    try:
        selection = parse_frames(text)
    except ValueError as error:
        assert str(error).startswith("frames:") and "\n" not in str(error)
        return
    if text.strip().startswith("["):  # a YAML list (0x10 is 16): read as YAML does
        return
    numbers = re.findall(r"[-+]?[0-9]+", text)
    assert numbers and all(int(n) in selection or ":" in text for n in numbers)
