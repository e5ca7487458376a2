"""AP vs physical success statistics: known answers on synthetic observations."""

import numpy as np

from benchmarks.analysis.ap_success import ap_success_stats, logistic_fit, spearman


def test_logistic_fit_recovers_a_known_slope():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, 4000)
    y = (rng.uniform(size=x.size) < 1 / (1 + np.exp(-(-2.0 + 6.0 * x)))).astype(float)
    (a, b), (sa, sb) = logistic_fit(x, y)
    assert abs(b - 6.0) < 3 * sb and abs(a + 2.0) < 3 * sa


def test_stats_find_a_dependence_and_no_dependence():
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 1, 600)
    dependent = rng.uniform(size=x.size) < x
    st = ap_success_stats(x, dependent, np.random.default_rng(2), resamples=500)
    assert st.rho.low > 0.2 and st.slope > 0 and st.n == 600
    rates = [q[2] for q in st.quintiles]
    assert rates[-1] > rates[0] + 0.4 and sum(q[3] for q in st.quintiles) == 600
    independent = rng.uniform(size=x.size) < 0.5
    st = ap_success_stats(x, independent, np.random.default_rng(3), resamples=500)
    assert abs(st.rho.estimate) < 0.1 and st.rho.high - st.rho.low < 0.2 and st.rho.low < 0.05


def test_spearman_is_rank_based():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    assert spearman(x, x ** 3) == 1.0 and spearman(x, -x) == -1.0
