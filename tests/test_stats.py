"""Summary statistics: mean, sample std, Student-t quantiles, paired differences."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.strategies import examples
from warehouse_marl.evaluation.stats import (
    mean,
    paired_difference,
    regularized_incomplete_beta,
    sample_std,
    summarize,
    t_cdf,
    t_quantile,
    t_sf,
)


@pytest.mark.parametrize(
    ("p", "df", "expected"),
    [
        (0.975, 99, 1.984217),
        (0.975, 9, 2.262157),
        (0.975, 1, 12.706205),
        (0.975, 3, 3.182446),
        (0.975, 29, 2.045230),
        (0.95, 10, 1.812461),
        (0.995, 4, 4.604095),
        (0.9995, 1, 636.619249),
        (0.975, 10**6, 1.959966),  # -> the normal 1.959964
    ],
)
def test_t_quantile_known_values(p, df, expected):
    assert t_quantile(p, df) == pytest.approx(expected, abs=1e-6)


def test_t_quantile_symmetry_and_median():
    assert t_quantile(0.5, 7) == 0.0
    assert t_quantile(0.025, 9) == pytest.approx(-2.262157, abs=1e-6)
    with pytest.raises(ValueError):
        t_quantile(1.0, 5)
    with pytest.raises(ValueError):
        t_quantile(0.9, 0)


def test_t_cdf_closed_forms():
    for t in (-30.0, -2.5, -0.3, 0.0, 0.7, 4.0, 100.0):
        assert t_cdf(t, 1) == pytest.approx(0.5 + math.atan(t) / math.pi, abs=1e-13)  # Cauchy
        assert t_cdf(t, 2) == pytest.approx(0.5 + t / (2 * math.sqrt(2 + t * t)), abs=1e-13)
    assert t_sf(1e6, 2) == pytest.approx(0.5 * (1 - 1e6 / math.sqrt(2 + 1e12)), rel=1e-8)


def test_incomplete_beta_closed_forms():
    for x in (0.0, 0.01, 0.3, 0.5, 0.77, 0.999, 1.0):
        assert regularized_incomplete_beta(1, 1, x) == pytest.approx(x, abs=1e-14)
        assert regularized_incomplete_beta(3, 1, x) == pytest.approx(x**3, abs=1e-13)
        assert regularized_incomplete_beta(1, 4, x) == pytest.approx(1 - (1 - x) ** 4, abs=1e-13)
        assert regularized_incomplete_beta(2.5, 0.5, x) + regularized_incomplete_beta(0.5, 2.5, 1 - x) == (
            pytest.approx(1.0, abs=1e-13)
        )


@settings(max_examples=examples(60), deadline=None)
@given(p=st.floats(0.0005, 0.9995), df=st.integers(1, 300))
def test_t_quantile_inverts_cdf(p, df):
    assert t_cdf(t_quantile(p, df), df) == pytest.approx(p, abs=1e-10)


def test_mean_and_sample_std():
    values = [2, 4, 4, 4, 5, 5, 7, 9]
    assert mean(values) == 5.0
    assert sample_std(values) == pytest.approx(math.sqrt(32 / 7))  # ddof=1
    assert sample_std([3.5]) == 0.0
    assert summarize([1, 3]) == {"mean": 2.0, "std": pytest.approx(math.sqrt(2))}
    with pytest.raises(ValueError):
        mean([])


def test_paired_difference_hand_example():
    first, other = [10, 12, 9, 11], [8, 11, 9, 7]
    d = paired_difference(first, other)
    # diffs 2, 1, 0, 4: mean 1.75, squared deviations sum 8.75, var 8.75 / 3
    assert d.n == 4
    assert d.mean == pytest.approx(1.75)
    assert d.std == pytest.approx(math.sqrt(8.75 / 3))  # 1.707825
    assert d.percent == pytest.approx(100 * 1.75 / 10.5)  # of the first mean: 16.67 %
    half = 3.182446 * math.sqrt(8.75 / 3) / 2  # t_{0.975, 3} * s / sqrt(4) = 2.717531
    assert d.ci_low == pytest.approx(1.75 - half, abs=1e-5)
    assert d.ci_high == pytest.approx(1.75 + half, abs=1e-5)
    assert d.confidence == 0.95
    assert d.as_dict()["mean"] == d.mean


def test_paired_difference_sign_is_first_minus_other():
    # The paper: Diff. = STD - DQN, positive when DQN has less traffic.
    assert paired_difference([25.0, 27.0], [20.0, 21.0]).mean == pytest.approx(5.5)
    assert paired_difference([20.0, 21.0], [25.0, 27.0]).percent == pytest.approx(-100 * 5.5 / 20.5)


def test_paired_difference_edge_cases():
    single = paired_difference([3.0], [1.0])
    assert single.mean == 2.0 and single.std == 0.0
    assert math.isnan(single.ci_low) and math.isnan(single.ci_high)
    same = paired_difference([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert same.mean == same.std == same.ci_low == same.ci_high == 0.0
    assert math.isnan(paired_difference([0.0, 0.0], [1.0, 2.0]).percent)
    with pytest.raises(ValueError, match="equal lengths"):
        paired_difference([1.0, 2.0], [1.0])
    with pytest.raises(ValueError):
        paired_difference([], [])
