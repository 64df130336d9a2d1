"""Decimal text to floats (``ebdt.nodes.io.numbers``): the same answer on numpy 1 and 2,
checked against Python's own ``float`` of each word; and the readers built on it naming
the line of a word that is no number."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ebdt.nodes import io
from ebdt.nodes.io.numbers import first_bad_word, parse_floats
from ebdt.nodes.types import MeshError

finite = st.floats(allow_nan=False, allow_infinity=False)
spelled = st.one_of(
    finite.map(repr),
    finite.map(lambda x: f"{x:.17e}"),
    finite.map(lambda x: f"{x:.3f}"),
    st.integers(-(10**12), 10**12).map(str),
)
gaps = st.sampled_from([" ", "  ", "\t", "\n", " \r\n", "\n\n"])
bad_words = st.sampled_from(["zero", "1e", "1_0", "--1", "0x", "1.2.3", "e5", "1,5", "."])


def _joined(words: list[str], separators: list[str]) -> bytes:
    return "".join(w + s for w, s in zip(words, separators, strict=True)).encode()


@given(st.lists(st.tuples(spelled, gaps), max_size=30))
def test_numbers_are_parsed_as_python_reads_each_word(pairs):
    words = [w for w, _ in pairs]
    values = parse_floats(_joined(words, [s for _, s in pairs]))
    assert values is not None
    assert values.dtype == np.float64
    assert values.tolist() == [float(w) for w in words]  # bit for bit


@given(st.lists(spelled, max_size=10), bad_words, st.lists(spelled, max_size=10))
def test_a_word_that_is_no_number_is_found(before, bad, after):
    words = [*before, bad, *after]
    text = " ".join(words).encode()
    assert parse_floats(text) is None
    assert first_bad_word(text) == len(before)


def test_all_numbers_have_no_bad_word():
    assert first_bad_word(b"1 -2.5e3\n nan inf -inf\t.5") is None


@pytest.mark.parametrize("bad", ["zero", "1_0", "1e", "1,5"])
def test_an_obj_vertex_that_is_no_number_names_its_line(tmp_path, bad):
    path = tmp_path / "bad.obj"
    path.write_text(f"# a cube corner\nv 0 0 0\nv 1 0 0\nv 0 1 {bad}\nf 1 2 3\n")
    with pytest.raises(MeshError, match=rf"bad.obj line 4: bad vertex 'v 0 1 {bad}'"):
        io.read_obj_vertices(path)


@pytest.mark.parametrize("bad", ["zero", "1_0", "1e"])
def test_a_ply_number_that_is_no_number_names_its_line(tmp_path, bad):
    path = tmp_path / "bad.ply"
    header = (
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
    path.write_text(header + f"0 0 0\n1 0 0\n0 1 {bad}\n3 0 1 2\n")
    with pytest.raises(MeshError, match=rf"bad.ply line 12: not a number in '0 1 {bad}'"):
        io.read_mesh(path)
