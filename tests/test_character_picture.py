"""bench/character_picture.py: the two eyes it makes and the eye error it prints."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from ebdt_tools import load_bench
from scipy.spatial.transform import Rotation

BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))  # the script imports bench/contacts.py beside it
try:
    picture = load_bench("character_picture")
finally:
    sys.path.remove(str(BENCH))
    sys.modules.pop("contacts", None)  # a bare name other tests must not find


def _scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A body triangle and a tetrahedron piece (vertices 3-6, faces last), rest only."""
    body = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 4.0, 0.0]])
    piece = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])
    rest = np.vstack([body, piece + [2.0, 2.0, 5.0]])
    faces = np.array([[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 4], [4, 6, 5]])
    return rest, faces, np.arange(3, 7)


def test_both_eyes_follow_the_pieces_rigid_motion() -> None:
    rest, faces, piece = _scene()
    turns = [Rotation.identity(), Rotation.from_rotvec([0.3, -0.5, 0.9])]
    moves = [np.zeros(3), np.array([1.0, -2.0, 0.5])]
    posed = np.array([r.apply(rest) + t for r, t in zip(turns, moves, strict=True)])
    new_rest, new_posed, new_faces, eyes = picture.two_eyes(rest, posed, piece, faces, 3)
    shift = np.array([picture.EYE_GAP * np.sqrt(3.0), 0.0, 0.0])  # tetrahedron radius sqrt 3
    np.testing.assert_allclose(new_rest[eyes[0]], rest[piece] - shift)
    np.testing.assert_allclose(new_rest[eyes[1]], rest[piece] + shift)
    for i, (r, t) in enumerate(zip(turns, moves, strict=True)):
        np.testing.assert_allclose(new_posed[i], r.apply(new_rest) + t, atol=1e-9)
    np.testing.assert_array_equal(new_faces[5:], faces[1:] + 4)  # the copy: vertices 7-10
    assert list(eyes[1]) == [7, 8, 9, 10]


def test_eye_error_ignores_the_bodys_offset_and_measures_an_eyes() -> None:
    rest, _, piece = _scene()
    body = np.arange(3)
    moved = rest + [3.0, 0.0, 0.0]  # the whole result shifted: no eye error
    assert picture.eye_error({0: moved}, {0: rest}, body, [piece]) < 1e-12
    off = moved.copy()
    off[piece] += [0.0, 0.0, 0.25]  # one eye 0.25 off its truth
    assert abs(picture.eye_error({0: off}, {0: rest}, body, [piece]) - 0.25) < 1e-12
