"""Run summaries and paired comparisons, computed from a run folder's rows (never from live state).

Definitions (VGN/GIGA, pooled over all episodes of a run):
- grasp success rate (GSR) = successful attempts / attempts, with a Wilson 95 % interval;
- declutter rate (DR) = Σ cleared / Σ objects at episode start, with a Wilson interval;
- first-grasp success = success of each episode's first attempt — every policy sees the same first
  scene of an episode, so this is the paired quantity compared with McNemar's exact test.
"""

from __future__ import annotations

from collections import Counter
from typing import Iterable, Mapping

import numpy as np

from benchmarks.analysis.stats import bootstrap_mean_interval, paired_bootstrap_difference, wilson_interval

METRIC_COLUMNS = ("ap", "ap08", "ap04", "cd_mm", "f1", "nc")


def _rows_by_episode(rows: Iterable[Mapping]) -> dict[tuple[int, int], list[Mapping]]:
    out: dict[tuple[int, int], list[Mapping]] = {}
    for r in rows:
        out.setdefault((int(r["seed"]), int(r["episode"])), []).append(r)
    for v in out.values():
        v.sort(key=lambda r: int(r.get("attempt", 0)))
    return out


def memory_trend(episodes: Iterable[Mapping]) -> list[dict]:
    """Resident memory of each worker process over a run, from the episode rows' ``host_*`` fields.

    One dict per ``host_pid`` (rows in the order they were written): ``episodes``, ``first_mb``,
    ``half_mb`` (at the middle episode), ``last_mb``, ``max_mb`` and ``slope_mb_per_100``: the least-squares
    growth per 100 episodes over the second half. The first half fills the per-object caches (meshes,
    hulls, SDFs, grasp labels of each object the first time it appears), so a leak shows as a slope in
    the second half, not as the climb before it. NaN with fewer than 6 episodes. A resumed run mixes
    processes; each pid is its own line. Rows without ``host_rss_mb`` (older runs) are ignored.
    """
    by_pid: dict[int, list[float]] = {}
    for e in episodes:
        if e.get("host_rss_mb") is not None and e.get("host_pid") is not None:
            by_pid.setdefault(int(e["host_pid"]), []).append(float(e["host_rss_mb"]))
    out = []
    for pid, rss in by_pid.items():
        tail = np.asarray(rss[len(rss) // 2:])
        slope = float(np.polyfit(np.arange(len(tail)), tail, 1)[0] * 100) if len(rss) >= 6 else float("nan")
        out.append({"pid": pid, "episodes": len(rss), "first_mb": rss[0], "half_mb": rss[len(rss) // 2],
                    "last_mb": rss[-1], "max_mb": max(rss), "slope_mb_per_100": slope})
    return out


def summarize(attempts: list[Mapping], episodes: list[Mapping], rng: np.random.Generator) -> dict:
    """The summary dict of one run (what ``summary.json`` holds)."""
    n_att = len(attempts)
    n_succ = sum(r["outcome"] == "success" for r in attempts)
    objects = sum(int(e["objects"]) for e in episodes)
    cleared = sum(int(e["cleared"]) for e in episodes)
    summary: dict = {
        "episodes": len(episodes),
        "attempts": n_att,
        "successes": n_succ,
        "episodes_failed": sum(bool(e.get("error")) for e in episodes),
        "grasp_success_rate": wilson_interval(n_succ, n_att).as_dict(),
        "declutter_rate": wilson_interval(cleared, objects).as_dict(),
        "attempts_per_episode": bootstrap_mean_interval([e["attempts"] for e in episodes], rng).as_dict(),
        "outcomes": dict(sorted(Counter(r["outcome"] for r in attempts).items())),
        "lost_objects": sum(int(e.get("lost", 0)) for e in episodes),
    }
    firsts = [rows[0]["outcome"] == "success" for rows in _rows_by_episode(attempts).values() if rows]
    summary["first_grasp_success"] = wilson_interval(sum(firsts), len(firsts)).as_dict()
    for col in METRIC_COLUMNS:
        vals = [r[col] for r in attempts if r.get(col) is not None]
        if vals:
            summary[col] = bootstrap_mean_interval(vals, rng).as_dict()
    timing_cols = sorted({k for r in attempts for k in r if k.startswith("t_")})
    summary["time_s"] = {k: float(np.mean([r[k] for r in attempts if k in r])) for k in timing_cols}
    return summary


def compare_runs(a_attempts: list[Mapping], a_episodes: list[Mapping], b_attempts: list[Mapping],
                 b_episodes: list[Mapping], rng: np.random.Generator) -> dict:
    """Paired comparison of run A against run B over the episodes both ran.

    Returns first-grasp success (McNemar exact + paired bootstrap of the difference) and the paired
    bootstrap of the per-episode cleared fraction.
    """
    a_first = {k: v[0]["outcome"] == "success" for k, v in _rows_by_episode(a_attempts).items() if v}
    b_first = {k: v[0]["outcome"] == "success" for k, v in _rows_by_episode(b_attempts).items() if v}
    a_ep = {(int(e["seed"]), int(e["episode"])): e for e in a_episodes}
    b_ep = {(int(e["seed"]), int(e["episode"])): e for e in b_episodes}
    shared = sorted(set(a_ep) & set(b_ep))
    first_a = np.array([float(a_first.get(k, False)) for k in shared])
    first_b = np.array([float(b_first.get(k, False)) for k in shared])
    first = paired_bootstrap_difference(first_a, first_b, rng)

    def cleared_fraction(e: Mapping) -> float:
        return int(e["cleared"]) / max(int(e["objects"]), 1)

    da = np.array([cleared_fraction(a_ep[k]) for k in shared])
    db = np.array([cleared_fraction(b_ep[k]) for k in shared])
    dr = bootstrap_mean_interval(da - db, rng, resamples=5000).as_dict()
    return {
        "paired_episodes": len(shared),
        "first_grasp": {"a_only": first.a_only, "b_only": first.b_only, "p_value_mcnemar": first.p_value,
                        "difference": first.difference.as_dict(), "significant": first.significant},
        "declutter_difference": dr,
    }
