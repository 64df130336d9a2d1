"""RBF weights (seed Eq. 4–5): cardinality at key frames, Σw ≤ 1, degenerate keys."""

from __future__ import annotations

import numpy as np
import pytest

from ebdt.nodes import weights as wts
from ebdt.runner.types import Frames


def random_features(frames: int, patches: int = 6, seed: int = 0) -> Frames:
    rng = np.random.default_rng(seed)
    return Frames({k: rng.uniform(-0.5, 0.5, (patches, 15)) for k in range(frames)})


def examples_at(*numbers: int) -> Frames:
    return Frames({n: np.zeros((3, 3)) for n in numbers})


def test_key_frames_get_unit_weight_vectors():
    features = random_features(10)
    out = wts.rbf(features, examples_at(2, 7, 9))
    assert out.numbers == list(range(10))
    for j, key in enumerate([2, 7, 9]):
        expected = np.zeros((6, 3))
        expected[:, j] = 1.0
        np.testing.assert_allclose(out[key], expected, atol=1e-9)


def test_weights_are_in_unit_interval_and_sum_at_most_one():
    features = random_features(40, seed=3)
    for beta in (0.0, 0.1, 50.0):
        out = wts.rbf(features, examples_at(0, 13, 27), beta=beta)
        for w in out.values():
            assert np.isfinite(w).all()
            assert (w >= 0).all() and (w <= 1).all()
            assert (w.sum(axis=1) <= 1 + 1e-12).all()


def test_far_from_every_key_means_no_correction():
    features = random_features(3)
    features = Frames({**dict(features.items()), 5: np.full((6, 15), 40.0)})
    out = wts.rbf(features, examples_at(0, 1))
    assert out[5].max() < 1e-12


def test_identical_key_features_are_robust():
    features = random_features(5)
    same = dict(features.items())
    same[3] = same[1].copy()  # two examples whose poses coincide
    out = wts.rbf(Frames(same), examples_at(1, 3))
    for w in out.values():
        assert np.isfinite(w).all() and (w.sum(axis=1) <= 1 + 1e-12).all()
    np.testing.assert_allclose(out[1], 0.5, atol=1e-9)  # shared equally


def test_single_key_frame():
    out = wts.rbf(random_features(4), examples_at(2))
    np.testing.assert_allclose(out[2], 1.0, atol=1e-12)
    assert all(w.shape == (6, 1) for w in out.values())


def test_automatic_beta_from_key_spread():
    # one patch, keys at distances 1 and 3 apart on a line: mean nonzero distance = 2
    key_features = np.array([[[0.0]], [[1.0]], [[3.0]]])  # (K=3, P=1, D=1)
    # pairs: 1, 3, 2 -> mean 2 -> beta = 1/4
    assert wts.automatic_beta(key_features)[0] == pytest.approx(0.25)


def test_missing_key_frame_is_named():
    with pytest.raises(wts.WeightsError, match="frame 12"):
        wts.rbf(random_features(5), examples_at(1, 12))
