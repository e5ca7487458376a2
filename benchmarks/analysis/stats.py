"""Statistics for success rates and paired comparisons (numpy and the standard library, seeded).

- :func:`wilson_interval`: 95 % (or any level) interval of a binomial proportion.
- :func:`bootstrap_mean_interval`: percentile bootstrap of a mean.
- :func:`mcnemar_exact`: exact two-sided McNemar test on paired binary outcomes.
- :func:`paired_bootstrap_difference`: interval of the difference of two paired success rates.

No scipy: a sweep's parent process imports this module before it starts its workers, and ``scipy.stats`` alone
took ~0.55 s there; the normal quantile (``statistics.NormalDist``) and the binomial tail (exact integers) agree
with scipy's to 1e-15 and 3e-14 relative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Interval:
    """A point estimate with its confidence interval (same units as the estimate)."""

    estimate: float
    low: float
    high: float
    level: float = 0.95

    def as_dict(self) -> dict[str, float]:
        return {"estimate": self.estimate, "low": self.low, "high": self.high, "level": self.level}


def _z(level: float) -> float:
    if not 0.0 < level < 1.0:
        raise ValueError(f"`level` must be in (0, 1), got {level}")
    return NormalDist().inv_cdf(0.5 + level / 2.0)


def wilson_interval(successes: int, trials: int, level: float = 0.95) -> Interval:
    """Wilson score interval of ``successes / trials``; (nan, 0, 1) when there are no trials."""
    if trials < 0 or not 0 <= successes <= max(trials, 0):
        raise ValueError(f"need 0 <= successes <= trials, got successes={successes}, trials={trials}")
    if trials == 0:
        return Interval(float("nan"), 0.0, 1.0, level)
    z = _z(level)
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    # the interval always contains p; the clamp removes rounding (centre − half is ~1e-17, not 0, at p = 0)
    return Interval(p, max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half)), level)


def bootstrap_mean_interval(
    values: npt.ArrayLike, rng: np.random.Generator, resamples: int = 2000, level: float = 0.95
) -> Interval:
    """Percentile bootstrap interval of the mean of ``values`` (NaNs dropped)."""
    x = np.asarray(values, dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return Interval(float("nan"), float("nan"), float("nan"), level)
    _z(level)
    idx = rng.integers(0, x.size, size=(resamples, x.size))
    means = x[idx].mean(axis=1)
    alpha = (1.0 - level) / 2.0
    return Interval(float(x.mean()), float(np.quantile(means, alpha)), float(np.quantile(means, 1 - alpha)), level)


@dataclass(frozen=True)
class PairedComparison:
    """Paired difference in success between runs A and B over the same episodes/attempt slots.

    Attributes:
        n: number of pairs.
        a_only: pairs where A succeeded and B failed; ``b_only`` the reverse.
        difference: success rate of A minus that of B, with its paired bootstrap interval.
        p_value: exact two-sided McNemar p-value (1.0 when there are no discordant pairs).
    """

    n: int
    a_only: int
    b_only: int
    difference: Interval
    p_value: float

    @property
    def significant(self) -> bool:
        """True when the interval of the difference excludes 0 and McNemar rejects at 1 − level."""
        d = self.difference
        return bool((d.low > 0 or d.high < 0) and self.p_value < 1.0 - d.level)


def mcnemar_exact(a_only: int, b_only: int) -> float:
    """Exact two-sided McNemar p-value from the discordant counts (binomial test at p = 0.5)."""
    n = a_only + b_only
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(a_only, b_only) + 1))  # exact integers: P = tail / 2^n
    return float(min(1.0, 2 * tail / 2**n))  # int / int: no overflow however many pairs


def paired_bootstrap_difference(
    a: npt.ArrayLike, b: npt.ArrayLike, rng: np.random.Generator, resamples: int = 5000, level: float = 0.95
) -> PairedComparison:
    """Compares paired binary outcomes ``a[i]`` vs ``b[i]`` (1 = success)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired outcomes must be 1-D of equal length, got {a.shape} and {b.shape}")
    if a.size and not (np.isin(a, (0.0, 1.0)).all() and np.isin(b, (0.0, 1.0)).all()):
        raise ValueError("paired outcomes must be 0/1")
    a_only = int(((a == 1) & (b == 0)).sum())
    b_only = int(((a == 0) & (b == 1)).sum())
    if a.size == 0:
        diff = Interval(float("nan"), float("nan"), float("nan"), level)
    else:
        _z(level)
        d = a - b
        idx = rng.integers(0, d.size, size=(resamples, d.size))
        boots = d[idx].mean(axis=1)
        alpha = (1.0 - level) / 2.0
        diff = Interval(float(d.mean()), float(np.quantile(boots, alpha)), float(np.quantile(boots, 1 - alpha)), level)
    return PairedComparison(int(a.size), a_only, b_only, diff, mcnemar_exact(a_only, b_only))
