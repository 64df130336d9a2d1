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


# -- β chosen by leaving one key frame out (beta_rule="loo") ---------------------------


def test_loo_beta_minimizes_the_analytic_two_key_case():
    # One patch, 1-D features a and b. Leaving one key out leaves one key, whose cardinal
    # weight is s = exp(−β d²), d = |a − b|; it predicts s·b for a and s·a for b.
    # (a − s b)² + (b − s a)² is least at s = 2ab / (a² + b²): β = −ln(s) / d².
    for a, b in ((1.0, 2.0), (0.3, 0.5), (-0.2, -0.9)):
        key_features = np.array([[[a]], [[b]]])  # (K=2, P=1, D=1)
        s = 2 * a * b / (a * a + b * b)
        expected = -np.log(s) / (a - b) ** 2
        assert wts.loo_beta(key_features)[0] == pytest.approx(expected, rel=1e-6)


def test_loo_beta_is_deterministic_and_within_its_bounds():
    rng = np.random.default_rng(5)
    key_features = rng.normal(scale=0.3, size=(3, 12, 15))
    beta = wts.loo_beta(key_features)
    np.testing.assert_array_equal(beta, wts.loo_beta(key_features.copy()))
    spread = wts.automatic_beta(key_features)
    assert (beta >= spread / 16 * (1 - 1e-12)).all() and (beta <= 16 * spread * (1 + 1e-12)).all()
    # no factor of the search grid does better than the chosen β, patch by patch
    chosen = wts.loo_error(key_features, beta)
    for factor in wts.LOO_SCALES:
        assert (chosen <= wts.loo_error(key_features, spread * factor) * (1 + 1e-9)).all()


def test_loo_weights_stay_cardinal_and_bounded():
    features = random_features(30, seed=7)
    out = wts.rbf(features, examples_at(0, 11, 23), beta_rule="loo")
    for j, key in enumerate([0, 11, 23]):
        expected = np.zeros((6, 3))
        expected[:, j] = 1.0
        np.testing.assert_allclose(out[key], expected, atol=1e-9)
    for w in out.values():
        assert (w >= 0).all() and (w <= 1).all() and (w.sum(axis=1) <= 1 + 1e-12).all()


def test_loo_keeps_the_spread_beta_where_it_cannot_choose():
    single = np.zeros((1, 2, 3))  # one key frame: nothing to leave out
    np.testing.assert_array_equal(wts.loo_beta(single), wts.automatic_beta(single))
    same = np.ones((3, 1, 2))  # coinciding keys: the error does not depend on β
    np.testing.assert_array_equal(wts.loo_beta(same), wts.automatic_beta(same))


def test_unknown_beta_rule_is_named():
    with pytest.raises(wts.WeightsError, match="beta_rule"):
        wts.rbf(random_features(5), examples_at(1, 3), beta_rule="guess")


def test_frames_beta_reproduces_a_frame_exactly_when_it_can():
    # One patch, 1-D: a key at 1 and a frame at x. The key's weight exp(−β (x − 1)²)
    # reproduces x exactly (zero error) at β = −ln(x) / (x − 1)².
    for x in (0.5, 0.8):
        key_features = np.array([[[1.0]]])  # (K=1, P=1, D=1)
        features = np.array([[[1.0]], [[x]]])  # the key frame and the frame
        expected = -np.log(x) / (x - 1.0) ** 2
        beta = wts.frames_beta(features, key_features)[0]
        assert beta == pytest.approx(expected, rel=1e-6)
        assert wts.reproduction_error(features, key_features, np.array([beta]))[0] < 1e-12


def test_frames_weights_are_deterministic_cardinal_and_bounded():
    features = random_features(30, seed=8)
    keys = examples_at(0, 11, 23)
    out = wts.rbf(features, keys, beta_rule="frames")
    again = wts.rbf(features, keys, beta_rule="frames")
    for n in out.numbers:
        np.testing.assert_array_equal(out[n], again[n])
    for j, key in enumerate([0, 11, 23]):
        expected = np.zeros((6, 3))
        expected[:, j] = 1.0
        np.testing.assert_allclose(out[key], expected, atol=1e-9)
    for w in out.values():
        assert (w >= 0).all() and (w <= 1).all() and (w.sum(axis=1) <= 1 + 1e-12).all()
    stacked = np.stack([features[n] for n in features.numbers])
    key_features = np.stack([features[k] for k in (0, 11, 23)])
    beta = wts.frames_beta(stacked, key_features)
    spread = wts.automatic_beta(key_features)
    assert (beta >= spread / 16 * (1 - 1e-12)).all() and (beta <= 16 * spread * (1 + 1e-12)).all()
    chosen = wts.reproduction_error(stacked, key_features, beta)
    for factor in wts.LOO_SCALES:
        assert (
            chosen <= wts.reproduction_error(stacked, key_features, spread * factor) + 1e-12
        ).all()


@pytest.mark.parametrize("rule", ["loo", "frames"])
def test_data_chosen_beta_passes_the_stage_invariants_on_the_creature(rule):
    import dataclasses
    import functools

    from ebdt.nodes.weights import checks
    from ebdt.runner.node import registry

    spec = registry()["weights.rbf"]
    chosen = dataclasses.replace(spec, function=functools.partial(spec.function, beta_rule=rule))
    checks.are_bounded_and_sum_to_at_most_one(chosen)
    checks.are_cardinal_at_the_key_frames(chosen)
