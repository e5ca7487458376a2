"""Success-rate intervals and paired tests against known answers."""

import numpy as np
import pytest

from benchmarks.analysis.stats import bootstrap_mean_interval, mcnemar_exact, paired_bootstrap_difference, wilson_interval


def test_wilson_known_values():
    # 8/10 at 95 %: the textbook Wilson interval is (0.4902, 0.9433).
    iv = wilson_interval(8, 10)
    assert iv.estimate == 0.8
    assert iv.low == pytest.approx(0.4902, abs=1e-4) and iv.high == pytest.approx(0.9433, abs=1e-4)
    zero = wilson_interval(0, 20)
    assert zero.low == 0.0 and zero.high == pytest.approx(0.1611, abs=1e-4)
    assert np.isnan(wilson_interval(0, 0).estimate)
    for n in (3, 7, 100):  # the bounds hold the estimate exactly at 0 % and 100 % (no rounding past it)
        assert wilson_interval(0, n).low == 0.0 and wilson_interval(n, n).high == 1.0


@pytest.mark.parametrize("s,n", [(-1, 3), (4, 3)])
def test_wilson_bad_counts(s, n):
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(s, n)


def test_mcnemar_exact_known_values():
    # 10 discordant pairs all in A's favour: p = 2 * 0.5**10.
    assert mcnemar_exact(10, 0) == pytest.approx(2 * 0.5**10)
    assert mcnemar_exact(3, 3) == 1.0
    assert mcnemar_exact(0, 0) == 1.0
    # 7 vs 2: two-sided binomial p = 2 * P(X <= 2 | n=9) = 0.1797.
    assert mcnemar_exact(7, 2) == pytest.approx(0.1796875)


@pytest.mark.parametrize("a,b", [(23, 12), (31, 15), (500, 430), (3000, 2900), (2000, 0)])
def test_mcnemar_and_wilson_agree_with_scipy_at_any_size(a, b):
    from scipy import stats  # the reference; the module itself does without scipy

    assert mcnemar_exact(a, b) == pytest.approx(min(1.0, 2 * stats.binom.cdf(min(a, b), a + b, 0.5)), rel=1e-12,
                                                abs=1e-300)
    z = stats.norm.ppf(0.975)
    n, k = a + b, a
    centre = (k + z**2 / 2) / (n + z**2)
    half = z * np.sqrt(k * (n - k) / n + z**2 / 4) / (n + z**2)
    interval = wilson_interval(k, n)
    assert (interval.low, interval.high) == pytest.approx((centre - half, centre + half), rel=1e-12)


def test_paired_difference_detects_a_real_gap_and_not_a_null_one():
    rng = np.random.default_rng(0)
    a = np.ones(60)
    b = np.ones(60)
    b[:20] = 0  # A wins 20 pairs, never loses
    cmp = paired_bootstrap_difference(a, b, rng)
    assert (cmp.a_only, cmp.b_only, cmp.n) == (20, 0, 60)
    assert cmp.difference.estimate == pytest.approx(20 / 60)
    assert cmp.difference.low > 0 and cmp.significant
    same = paired_bootstrap_difference(a, a, np.random.default_rng(0))
    assert same.difference.estimate == 0 and same.p_value == 1.0 and not same.significant


def test_paired_needs_equal_binary_arrays():
    with pytest.raises(ValueError, match="equal length"):
        paired_bootstrap_difference([1, 0], [1], np.random.default_rng(0))
    with pytest.raises(ValueError, match="0/1"):
        paired_bootstrap_difference([1, 2], [1, 0], np.random.default_rng(0))


def test_bootstrap_mean_contains_mean_and_is_seeded():
    x = np.random.default_rng(1).normal(2.0, 1.0, 200)
    a = bootstrap_mean_interval(x, np.random.default_rng(5))
    b = bootstrap_mean_interval(x, np.random.default_rng(5))
    assert a == b and a.low < x.mean() < a.high and a.high - a.low < 0.5
