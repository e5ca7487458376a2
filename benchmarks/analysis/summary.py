"""Run summaries and paired comparisons, computed from a run folder's rows (never from live state).

Definitions (VGN/GIGA, pooled over all episodes of a run):
- grasp success rate (GSR) = successful attempts / attempts, with a Wilson 95 % interval;
- declutter rate (DR) = Σ cleared / Σ objects at episode start, with a Wilson interval;
- first-grasp success = success of each episode's first attempt — every policy sees the same first
  scene of an episode, so this is the paired quantity compared with McNemar's exact test.
"""

from __future__ import annotations

from collections import Counter
from typing import Any, Iterable, Mapping

import numpy as np

from benchmarks.analysis.stats import bootstrap_mean_interval, paired_bootstrap_difference, wilson_interval
from benchmarks.run.rows import METRIC_KEYS, AttemptRow, EpisodeRow, attempt_rows, episode_rows

#: Rows as read from a run folder, or already typed.
AttemptRows = Iterable[AttemptRow | Mapping[str, Any]]
EpisodeRows = Iterable[EpisodeRow | Mapping[str, Any]]


def rows_by_episode(rows: list[AttemptRow]) -> dict[tuple[int, int], list[AttemptRow]]:
    """(seed, episode) → its attempt rows in attempt order."""
    out: dict[tuple[int, int], list[AttemptRow]] = {}
    for r in rows:
        out.setdefault((r.key.seed, r.key.episode), []).append(r)
    for v in out.values():
        v.sort(key=lambda r: r.attempt)
    return out


def memory_trend(episodes: EpisodeRows) -> list[dict[str, float]]:
    """Resident memory of each worker process over a run, from the episode rows' ``host_*`` fields.

    One dict per ``host_pid`` (rows in the order they were written): ``episodes``, ``first_mb``,
    ``half_mb`` (at the middle episode), ``last_mb``, ``max_mb`` and ``slope_mb_per_100``: the least-squares
    growth per 100 episodes over the second half. The first half fills the per-object caches (meshes,
    hulls, SDFs, grasp labels of each object the first time it appears), so a leak shows as a slope in
    the second half, not as the climb before it. NaN with fewer than 6 episodes. A resumed run mixes
    processes; each pid is its own line. Rows without ``host_rss_mb`` (older runs) are ignored.
    """
    by_pid: dict[int, list[float]] = {}
    for e in episodes:  # only the machine facts are read: rows of any age, even partial ones, will do
        pid, rss = (e.host_pid, e.host_rss_mb) if isinstance(e, EpisodeRow) else (e.get("host_pid"), e.get("host_rss_mb"))
        if rss is not None and pid is not None:
            by_pid.setdefault(int(pid), []).append(float(rss))
    out = []
    for pid, rss in by_pid.items():
        tail = np.asarray(rss[len(rss) // 2:])
        slope = float(np.polyfit(np.arange(len(tail)), tail, 1)[0] * 100) if len(rss) >= 6 else float("nan")
        out.append({"pid": pid, "episodes": len(rss), "first_mb": rss[0], "half_mb": rss[len(rss) // 2],
                    "last_mb": rss[-1], "max_mb": max(rss), "slope_mb_per_100": slope})
    return out


#: What the largest contact of a ``collision`` attempt was, read from its reason (the wording of
#: ``sim.outcome.describe_contacts``: ``(<robot body> on <slot k [(the aimed object)] | the table> <f> N, ...)``).
COLLISION_KINDS = ("hand on the aimed object", "hand on another object", "arm on an object", "on the table",
                   "not named")


def collision_kind(reason: str) -> str:
    """The :data:`COLLISION_KINDS` entry of a ``collision`` reason's first (largest) contact pair; "not named"
    for reasons that list none (runs made before the pairs were named)."""
    start, end = reason.find(" ("), reason.rfind(")")
    if start < 0 or end < start:
        return "not named"
    body, _, what = reason[start + 2:end].split(", ")[0].partition(" on ")
    if what.startswith("the table"):
        return "on the table"
    if not what.startswith("slot "):
        return "not named"
    if body.startswith("link"):  # the Panda's arm links; the hand, its fingers and the floating mount are the hand
        return "arm on an object"
    return "hand on the aimed object" if "(the aimed object)" in what else "hand on another object"


def summarize(attempts: AttemptRows, episodes: EpisodeRows, rng: np.random.Generator) -> dict[str, Any]:
    """The summary dict of one run (what ``summary.json`` holds)."""
    attempts, episodes = attempt_rows(attempts), episode_rows(episodes)
    n_att = len(attempts)
    n_succ = sum(r.success for r in attempts)
    objects = sum(e.objects for e in episodes)
    cleared = sum(e.cleared for e in episodes)
    summary: dict[str, Any] = {
        "episodes": len(episodes),
        "attempts": n_att,
        "successes": n_succ,
        "episodes_failed": sum(bool(e.error) for e in episodes),
        "grasp_success_rate": wilson_interval(n_succ, n_att).as_dict(),
        "declutter_rate": wilson_interval(cleared, objects).as_dict(),
        "attempts_per_episode": bootstrap_mean_interval([e.attempts for e in episodes], rng).as_dict(),
        "outcomes": dict(sorted(Counter(r.outcome for r in attempts).items())),
        "lost_objects": sum(e.lost for e in episodes),
    }
    firsts = [rows[0].success for rows in rows_by_episode(attempts).values() if rows]
    summary["first_grasp_success"] = wilson_interval(sum(firsts), len(firsts)).as_dict()
    for col in METRIC_KEYS:
        vals = [r.metrics[col] for r in attempts if r.metrics.get(col) is not None]
        if vals:
            summary[col] = bootstrap_mean_interval(vals, rng).as_dict()
    stages = sorted({k for r in attempts for k in r.timings})
    summary["time_s"] = {f"t_{k}": float(np.mean([r.timings[k] for r in attempts if k in r.timings]))
                         for k in stages}
    return summary


def per_object(attempts: AttemptRows) -> dict[str, dict[str, Any]]:
    """Object name → ``{"attempts", "successes", "outcomes"}`` over the attempts that aimed at it (``AttemptRow
    .aimed_name``), the objects with most failures first; rows without a name (unusable grasps, runs written
    before the name was recorded) are left out."""
    table: dict[str, Counter] = {}
    for r in attempt_rows(attempts):
        if r.aimed_name:
            table.setdefault(r.aimed_name, Counter())[r.outcome] += 1
    rows = {name: {"attempts": sum(c.values()), "successes": c.get("success", 0),
                   "outcomes": dict(sorted(c.items()))} for name, c in table.items()}
    return dict(sorted(rows.items(), key=lambda kv: (kv[1]["successes"] - kv[1]["attempts"], kv[0])))


def compare_runs(a_attempts: AttemptRows, a_episodes: EpisodeRows, b_attempts: AttemptRows,
                 b_episodes: EpisodeRows, rng: np.random.Generator) -> dict[str, Any]:
    """Paired comparison of run A against run B over the episodes both ran.

    Returns first-grasp success (McNemar exact + paired bootstrap of the difference) and the paired
    bootstrap of the per-episode cleared fraction.
    """
    a_first = {k: v[0].success for k, v in rows_by_episode(attempt_rows(a_attempts)).items() if v}
    b_first = {k: v[0].success for k, v in rows_by_episode(attempt_rows(b_attempts)).items() if v}
    a_ep = {(e.key.seed, e.key.episode): e for e in episode_rows(a_episodes)}
    b_ep = {(e.key.seed, e.key.episode): e for e in episode_rows(b_episodes)}
    shared = sorted(set(a_ep) & set(b_ep))
    first_a = np.array([float(a_first.get(k, False)) for k in shared])
    first_b = np.array([float(b_first.get(k, False)) for k in shared])
    first = paired_bootstrap_difference(first_a, first_b, rng)
    da = np.array([a_ep[k].cleared_fraction for k in shared])
    db = np.array([b_ep[k].cleared_fraction for k in shared])
    dr = bootstrap_mean_interval(da - db, rng, resamples=5000).as_dict()
    return {
        "paired_episodes": len(shared),
        "first_grasp": {"a_only": first.a_only, "b_only": first.b_only, "p_value_mcnemar": first.p_value,
                        "difference": first.difference.as_dict(), "significant": first.significant},
        "declutter_difference": dr,
    }
