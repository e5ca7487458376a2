"""A finished run as it would have been had its policy declined low-scored grasps, without running it again.

A policy that sends no grasp ends the episode (``policy proposed no grasp``). With a floor τ on the score of the
grasp that is sent (the approach filter's ``min_score``) everything before an episode's first attempt scoring
below τ is unchanged — the same scenes, grasps and outcomes, env and policy being deterministic — and nothing comes
after it. So the run with the floor is the run without it, each episode cut before that attempt: exact
(:func:`declined`; a sweep with ``approach_filter.min_score`` reproduces it row for row).

Grasp success rate (GSR) and the cleared fraction move in opposite directions along τ: attempts on leftovers the
policy does not trust lift less often than its confident ones but still clear objects. Two policies compared by
GSR alone are compared at whatever decline behaviour each has (the oracle declines objects its labels hold no
grasp for); :func:`decline_curve` and ``graspfom-bench decline RUN`` tabulate both along τ, and
:func:`floor_at_declutter` (``graspfom-bench decline RUN --at-declutter-of REF``) reads the run at another run's
declutter rate: the highest floor that still clears as large a share of the objects as REF does, and the grasp
success there — two policies' GSR compared at the same declutter rate.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from benchmarks.analysis.report import format_interval
from benchmarks.analysis.stats import wilson_interval
from benchmarks.analysis.summary import AttemptRows, EpisodeRows, rows_by_episode
from benchmarks.run.rows import AttemptRow, EpisodeRow, attempt_rows, episode_rows
from graspfom.grasp.group import COLUMNS

#: The episode end the env reports when a policy sends no grasp.
NO_GRASP = "policy proposed no grasp"

#: Floors tabulated when none are given (GraspFoM's scores; other policies score on their own scales).
DEFAULT_FLOORS = (0.0, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1)


def attempt_score(row: AttemptRow) -> float:
    """The score column of the grasp an attempt executed (as ranked when it was sent)."""
    return float(row.grasp[COLUMNS["score"].start])


def declined(attempts: AttemptRows, episodes: EpisodeRows, min_score: float
             ) -> tuple[list[AttemptRow], list[EpisodeRow]]:
    """The rows of the run had its policy sent no grasp scoring below ``min_score``.

    Each episode is cut before its first attempt whose grasp scored below it; a cut episode ends with
    ``policy proposed no grasp``, its counts those of the attempts kept (``cleared`` less the successes cut;
    ``lost``, which the attempt rows do not attribute, stays the whole episode's). Episodes without such an
    attempt, and failed episodes, are unchanged.

    Raises:
        ValueError: ``min_score`` is not a finite number.
    """
    if not np.isfinite(min_score):
        raise ValueError(f"`min_score` must be a finite number, got {min_score!r}")
    by_episode = rows_by_episode(attempt_rows(attempts))
    kept_rows: list[AttemptRow] = []
    out_episodes: list[EpisodeRow] = []
    for e in episode_rows(episodes):
        rows = by_episode.get((e.key.seed, e.key.episode), [])
        cut = next((i for i, r in enumerate(rows) if attempt_score(r) < min_score), None)
        if cut is None or e.error:
            kept_rows += rows
            out_episodes.append(e)
            continue
        kept, dropped = rows[:cut], rows[cut:]
        kept_rows += kept
        out_episodes.append(dataclasses.replace(
            e, attempts=len(kept), successes=sum(r.success for r in kept),
            cleared=e.cleared - sum(r.success for r in dropped), terminated=False, truncated=False,
            end_reason=NO_GRASP))
    return kept_rows, out_episodes


def decline_curve(attempts: AttemptRows, episodes: EpisodeRows, floors: Sequence[float] = DEFAULT_FLOORS
                  ) -> list[dict[str, Any]]:
    """One row per floor τ of :func:`declined`'s run: ``min_score``, ``attempts``, ``successes``, ``gsr`` and
    ``declutter_rate`` (Wilson 95 % intervals, as :func:`~benchmarks.analysis.summary.summarize` gives them),
    ``cleared_mean`` (the per-episode cleared fraction) and ``declined`` (episodes the floor cut)."""
    attempts, episodes = attempt_rows(attempts), episode_rows(episodes)
    out = []
    for tau in floors:
        rows, eps = declined(attempts, episodes, float(tau))
        successes = sum(r.success for r in rows)
        out.append({
            "min_score": float(tau), "attempts": len(rows), "successes": successes,
            "gsr": wilson_interval(successes, len(rows)).as_dict(),
            "declutter_rate": wilson_interval(sum(e.cleared for e in eps), sum(e.objects for e in eps)).as_dict(),
            "cleared_mean": float(np.mean([e.cleared_fraction for e in eps])) if eps else float("nan"),
            "declined": sum(cut.attempts < whole.attempts for cut, whole in zip(eps, episodes)),
        })
    return out


def decline_table(label: str, curve: Sequence[dict[str, Any]]) -> str:
    """Markdown table of one run's :func:`decline_curve`."""
    lines = [f"{label}: the same run had its policy declined grasps scoring below min_score",
             "", "| min_score | attempts | GSR % [95 % CI] | DR % [95 % CI] | episodes cut |", "|---|---|---|---|---|"]
    for row in curve:
        lines.append(f"| {row['min_score']:g} | {row['attempts']} | {format_interval(row['gsr'])} | "
                     f"{format_interval(row['declutter_rate'])} | {row['declined']} |")
    return "\n".join(lines)


def _declutter(episodes: Sequence[EpisodeRow]) -> float:
    """Cleared objects over objects of the episodes (0 when they hold none)."""
    objects = sum(e.objects for e in episodes)
    return sum(e.cleared for e in episodes) / objects if objects else 0.0


def floor_at_declutter(attempts: AttemptRows, episodes: EpisodeRows, target: float) -> dict[str, Any]:
    """The run at the declutter rate ``target`` (a share in [0, 1], e.g. another run's): the highest floor τ among
    the run's own attempt scores (and 0) whose :func:`declined` run still clears at least ``target`` of the objects
    (the declutter rate only falls as τ rises), as a :func:`decline_curve` row; a run that clears less than
    ``target`` without declining gives the lowest of them (it cuts nothing).

    Raises:
        ValueError: ``target`` is not in [0, 1].
    """
    if not 0.0 <= target <= 1.0:
        raise ValueError(f"`target` (a declutter rate) must be in [0, 1], got {target!r}")
    attempts, episodes = attempt_rows(attempts), episode_rows(episodes)
    candidates = np.unique(np.r_[[attempt_score(r) for r in attempts], 0.0])  # the lowest cuts nothing
    lo, hi = 0, len(candidates) - 1  # candidates[lo] keeps the target (or cuts nothing); find the last that does
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if _declutter(declined(attempts, episodes, float(candidates[mid]))[1]) >= target:
            lo = mid
        else:
            hi = mid - 1
    return decline_curve(attempts, episodes, [float(candidates[lo])])[0]


def matched_table(label: str, row: dict[str, Any], reference: str, reference_row: dict[str, Any]) -> str:
    """Markdown: a run at a reference run's declutter rate (:func:`floor_at_declutter`) beside the reference."""
    return "\n".join([
        f"{label} at the declutter rate of {reference}", "",
        "| run | min_score | attempts | GSR % [95 % CI] | DR % [95 % CI] | episodes cut |", "|---|---|---|---|---|---|",
        f"| {reference} | – | {reference_row['attempts']} | {format_interval(reference_row['gsr'])} | "
        f"{format_interval(reference_row['declutter_rate'])} | – |",
        f"| {label} | {row['min_score']:.4g} | {row['attempts']} | {format_interval(row['gsr'])} | "
        f"{format_interval(row['declutter_rate'])} | {row['declined']} |"])


def as_run(attempts: AttemptRows, episodes: EpisodeRows) -> dict[str, Any]:
    """The run as it is, as a :func:`decline_curve` row (its floor the lowest score it sent: nothing is cut)."""
    scores = [attempt_score(r) for r in attempt_rows(attempts)]
    return decline_curve(attempts, episodes, [min(scores, default=0.0)])[0]
