"""Does offline GraspNet AP predict a physical lift? Statistics and the plot, from run rows.

Per observation: each attempt row holds the AP of the ranked list the policy returned for that observation
(``ap``, graspnetAPI's definition, 0..1) and whether its top grasp lifted the object. Over every attempt of
every run given (and over first attempts only, the paired quantity), :func:`ap_success_stats` reports a
logistic fit P(success) = σ(a + b · AP) (Newton's method, standard errors from the Fisher information),
Spearman's ρ with a bootstrap 95 % interval, and the success rate per AP quintile. Per run: mean AP against
GSR, with Spearman's ρ across runs (few runs: read the ρ, not its p-value).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from benchmarks.analysis.stats import Interval
from benchmarks.run.rows import AttemptRow


def logistic_fit(x: np.ndarray, y: np.ndarray, iters: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """(coefficients (a, b), standard errors) of P(y = 1) = σ(a + b x) by Newton's method (IRLS)."""
    X = np.stack([np.ones_like(x), x], axis=1)
    w = np.zeros(2)
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-(X @ w)))
        H = X.T @ (X * (p * (1 - p))[:, None]) + 1e-9 * np.eye(2)
        step = np.linalg.solve(H, X.T @ (y - p))
        w += step
        if np.abs(step).max() < 1e-10:
            break
    p = 1.0 / (1.0 + np.exp(-(X @ w)))
    cov = np.linalg.inv(X.T @ (X * (p * (1 - p))[:, None]) + 1e-9 * np.eye(2))
    return w, np.sqrt(np.diag(cov))


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rank correlation (average ranks for ties)."""
    from scipy.stats import rankdata

    rx, ry = rankdata(x), rankdata(y)
    if rx.std() == 0 or ry.std() == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


@dataclass(frozen=True)
class APSuccess:
    """What :func:`ap_success_stats` found over ``n`` observations (module docstring)."""

    n: int
    success_rate: float
    slope: float
    slope_se: float
    intercept: float
    rho: Interval
    quintiles: list[tuple[float, float, float, int]]  # (AP low, AP high, success rate, n)


def ap_success_stats(ap: Sequence[float], success: Sequence[bool], rng: np.random.Generator,
                     resamples: int = 2000) -> APSuccess:
    """Logistic fit, Spearman's ρ (bootstrap 95 %) and per-quintile success of ``success`` against ``ap``."""
    x, y = np.asarray(ap, dtype=float), np.asarray(success, dtype=float)
    if len(x) < 3:
        raise ValueError(f"need at least 3 observations with an AP, got {len(x)}")
    (a, b), (_, se) = logistic_fit(x, y)
    rho = spearman(x, y)
    idx = rng.integers(0, len(x), size=(resamples, len(x)))
    boots = np.array([spearman(x[i], y[i]) for i in idx])
    boots = boots[np.isfinite(boots)]
    lo, hi = (np.percentile(boots, [2.5, 97.5]) if len(boots) else (float("nan"), float("nan")))
    edges = np.quantile(x, np.linspace(0, 1, 6))
    bins = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, 4)
    quint = [(float(edges[k]), float(edges[k + 1]), float(y[bins == k].mean()) if np.any(bins == k) else float("nan"),
              int(np.sum(bins == k))) for k in range(5)]
    return APSuccess(len(x), float(y.mean()), float(b), float(se), float(a), Interval(rho, float(lo), float(hi)), quint)


def _pairs(attempts: Sequence[AttemptRow], first_only: bool) -> tuple[list[float], list[bool]]:
    seen: set[tuple[int, int]] = set()
    ap, ok = [], []
    for r in sorted(attempts, key=lambda r: (r.key.seed, r.key.episode, r.attempt)):
        ep = (r.key.seed, r.key.episode)
        if first_only and ep in seen:
            continue
        seen.add(ep)
        if r.metrics.get("ap") is not None:
            ap.append(float(r.metrics["ap"]))
            ok.append(bool(r.success))
    return ap, ok


def ap_success_section(labels: Sequence[str], runs: Sequence[Sequence[AttemptRow]], plot: Path,
                       rng: np.random.Generator) -> list[str]:
    """Markdown lines (and ``plot``) relating AP to physical success over ``runs``; [] without AP values."""
    pooled = {flag: tuple(sum(v, []) for v in zip(*[_pairs(r, flag) for r in runs])) for flag in (False, True)}
    if len(pooled[False][0]) < 3:
        return []
    lines = ["| observations | n | success % | logistic slope per AP unit (± s.e.) | Spearman ρ [95 % CI] | "
             "success % by AP quintile (low → high) |", "|---|---|---|---|---|---|"]
    fits = {}
    for flag, name in ((False, "every attempt"), (True, "first attempts")):
        ap, ok = pooled[flag]
        if len(ap) < 3:
            continue
        st = fits[flag] = ap_success_stats(ap, ok, rng)
        q = " / ".join(f"{100 * s:.0f}" if np.isfinite(s) else "–" for _, _, s, _ in st.quintiles)
        lines.append(f"| {name} | {st.n} | {100 * st.success_rate:.1f} | {st.slope:.2f} ± {st.slope_se:.2f} | "
                     f"{st.rho.estimate:.2f} [{st.rho.low:.2f}, {st.rho.high:.2f}] | {q} |")
    per_run = []
    for label, rows in zip(labels, runs):
        ap, ok = _pairs(rows, False)
        if ap:
            per_run.append((label, float(np.mean(ap)), float(np.mean([r.success for r in rows])) if rows else 0.0))
    if len(per_run) >= 3:
        rho = spearman(np.array([p[1] for p in per_run]), np.array([p[2] for p in per_run]))
        lines += ["", f"Across {len(per_run)} runs, mean AP against GSR: Spearman ρ = {rho:.2f}."]
    _plot(fits.get(False), pooled[False], per_run, plot)
    return lines + ["", f"![AP vs success]({plot.name})"]


def _plot(fit: APSuccess | None, pooled: tuple[list[float], list[bool]], per_run, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    ax = axes[0]
    if fit is not None:
        for lo, hi, s, n in fit.quintiles:
            ax.plot([100 * lo, 100 * hi], [100 * s, 100 * s], color="C0", lw=2)
        xs = np.linspace(0, max(pooled[0]), 100)
        ax.plot(100 * xs, 100 / (1 + np.exp(-(fit.intercept + fit.slope * xs))), color="C1", label="logistic fit")
        ax.legend(fontsize=7)
    ax.set_xlabel("offline AP of the observation's ranked list (×100)")
    ax.set_ylabel("physical success % (per AP quintile)")
    ax.set_ylim(0, 100)
    ax = axes[1]
    for label, ap, gsr in per_run:
        ax.scatter(100 * ap, 100 * gsr)
        ax.annotate(label, (100 * ap, 100 * gsr), fontsize=6)
    ax.set_xlabel("mean AP of a run (×100)")
    ax.set_ylabel("GSR %")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
