"""qcar_gym.evaluation.statistics: the interquartile mean and the stratified bootstrap."""

from __future__ import annotations

import numpy as np
import pytest

from qcar_gym.evaluation.statistics import iqm, stratified_bootstrap


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 100.0]) == pytest.approx(4.5)
    assert iqm([3.0]) == 3.0
    assert iqm([1.0, np.nan, 1.0]) == 1.0  # NaNs are left out


def test_iqm_needs_a_finite_score():
    with pytest.raises(ValueError, match="at least one finite"):
        iqm([np.nan])


def test_the_interval_holds_the_estimate_and_narrows_with_more_data():
    rng = np.random.default_rng(0)
    small = rng.normal(1.05, 0.02, 20)
    large = rng.normal(1.05, 0.02, 2000)
    a = stratified_bootstrap(small, [0] * 20, statistic="mean")
    b = stratified_bootstrap(large, [0] * 2000, statistic="mean")
    assert a.low < a.value < a.high and b.low < b.value < b.high
    assert (b.high - b.low) < 0.25 * (a.high - a.low)  # ~ 1/sqrt(100)
    assert a.value == pytest.approx(small.mean())
    # about 1.96 standard errors either side
    assert (b.high - b.low) / 2 == pytest.approx(1.96 * 0.02 / np.sqrt(2000), rel=0.2)


def test_strata_keep_their_weight():
    """Two strata of constant scores: every resample keeps 3 of each, so the mean never moves;
    without strata it would."""
    scores = [1.0, 1.0, 1.0, 2.0, 2.0, 2.0]
    stratified = stratified_bootstrap(scores, ["a", "a", "a", "b", "b", "b"], statistic="mean")
    pooled = stratified_bootstrap(scores, [0] * 6, statistic="mean")
    assert (stratified.low, stratified.value, stratified.high) == (1.5, 1.5, 1.5)
    assert pooled.high - pooled.low > 0.3


def test_the_bootstrap_is_deterministic_for_a_seed():
    scores = np.linspace(1.0, 1.2, 30)
    strata = [i % 3 for i in range(30)]
    first = stratified_bootstrap(scores, strata, seed=3)
    assert first == stratified_bootstrap(scores, strata, seed=3)
    assert first != stratified_bootstrap(scores, strata, seed=4)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"scores": [1.0, 2.0], "strata": [0]}, "same length"),
        ({"scores": [1.0, np.inf], "strata": [0, 0]}, "finite"),
        ({"scores": [1.0], "strata": [0], "statistic": "median"}, "allowed"),
        ({"scores": [1.0], "strata": [0], "resamples": 1}, "at least 2"),
        ({"scores": [1.0], "strata": [0], "confidence": 1.0}, r"\(0, 1\)"),
    ],
)
def test_bad_input_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        stratified_bootstrap(**kwargs)
