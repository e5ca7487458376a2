"""Attempts per minute of full sweeps (arm, IK, RGB + depth + mask, strict outcome, offline metrics).

    python -m benchmarks.speed.sweep_speed --policies topdown antipodal oracle --episodes 6
    python -m benchmarks.speed.sweep_speed --policies topdown graspfom --episodes 6 --before-after

For each policy: the same episodes with 1 and with 2 worker processes, wall time including worker
start-up, and the ratio measured in the same run; the median policy time per observation on one worker, and
over the episodes' first observations (``first obs``: the full scene, e.g. Clutter-v0's 5 objects);
``step share`` is the attempts' own physics, IK and rendering (``t_step``) over the workers' wall time (1.0
would mean resets, policy, metrics and start-up cost nothing). Warm caches first (SDFs, labels) so the first policy does not pay for them: ``--warmup``
runs one episode of each policy beforehand.

``--repeats N`` measures each pair N times, one worker and two alternated (so a drift of the machine falls on
both), and prints the median rate of each, the ratio of the medians and, in brackets, the median ratio of the N
pairs with its range (the step shares and the policy time are the fastest run's): on this 2-core machine
one 20-episode pair reads between 1.68× and 2.02× for the same code, so a single pair cannot show a 5 % change.

``--before-after`` measures every policy twice in the same run: *before* with this wave's throughput
switches off — every scene dropped and settled again (``scene_cache=False``), the numeric and render
thread pools left at one thread per core in each worker (``OMP/OPENBLAS/MKL/LP_NUM_THREADS`` = cores), and
GraspFoM's meshes extracted on the dense grid (``mesh_coarse=1``) — and *after* with the defaults.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from graspfom.runtime import THREAD_VARS
from benchmarks.run.sweep import SweepConfig, run_sweep


@dataclass(frozen=True)
class Measured:
    """One sweep: wall time [s] (worker start-up included), attempts, the sum of their ``t_step`` [s], the
    median ``t_policy`` [s] per observation and over the episodes' first observations (the full scene, every
    object of the episode still there)."""

    wall_s: float
    attempts: int
    step_s: float
    policy_s: float
    first_policy_s: float

    @property
    def per_min(self) -> float:
        return 60.0 * self.attempts / self.wall_s


@contextmanager
def _thread_pools(threads: int | None) -> Iterator[None]:
    """Sets every :data:`THREAD_VARS` to ``threads`` for the workers started inside (None: leave them)."""
    saved = {v: os.environ.get(v) for v in THREAD_VARS}
    if threads is not None:
        os.environ.update({v: str(threads) for v in THREAD_VARS})
    try:
        yield
    finally:
        for v, value in saved.items():
            if value is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = value


def measure(policy: str, episodes: int, workers: int, metrics: bool, seed: int, env_kwargs: dict,
            overrides: dict | None = None, threads: int | None = None) -> Measured:
    cfg = SweepConfig(policy=policy, episodes=episodes, seed=seed, metrics=metrics, env_kwargs=env_kwargs,
                      policy_overrides=dict(overrides or {}))
    with tempfile.TemporaryDirectory() as tmp, _thread_pools(threads):
        t0 = time.perf_counter()
        summary = run_sweep(cfg, Path(tmp) / "run", workers=workers, progress=False)
        wall = time.perf_counter() - t0
        rows = [json.loads(line) for line in (Path(tmp) / "run" / "attempts.jsonl").read_text().splitlines()]
    policy = [float(r.get("t_policy") or 0.0) for r in rows]
    first = [float(r.get("t_policy") or 0.0) for r in rows if r.get("attempt") == 0]
    return Measured(wall, int(summary["attempts"]), sum(float(r.get("t_step") or 0.0) for r in rows),
                    statistics.median(policy or [0.0]), statistics.median(first or [0.0]))


def _settings(policy: str, before: bool) -> tuple[dict, dict, int | None]:
    """env kwargs, policy overrides and thread-pool size of the *before* or *after* setting."""
    if not before:
        return {}, {}, None
    return {"scene_cache": False}, ({"mesh_coarse": 1} if policy == "graspfom" else {}), os.cpu_count() or 2


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", nargs="+", default=["topdown", "antipodal", "random", "oracle", "graspfom"])
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--seed", type=int, default=100)
    p.add_argument("--no-metrics", action="store_true")
    p.add_argument("--warmup", action="store_true")
    p.add_argument("--repeats", type=int, default=1,
                   help="measure each 1-worker / 2-worker pair this many times, alternated; medians are printed")
    p.add_argument("--before-after", action="store_true", help="measure with this wave's switches off and on")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    metrics = not args.no_metrics
    if args.warmup:
        for policy in args.policies:
            measure(policy, 1, 1, metrics, args.seed, {})
    settings = ("before", "after") if args.before_after else ("after",)
    print(f"{'policy':<10} {'setting':<7} {'attempts':>8} {'1 worker /min':>14} {'2 workers /min':>15} {'ratio':>6} "
          f"{'step share 1w':>14} {'2w':>5} {'policy s/obs 1w':>16} {'first obs':>9}")
    for policy in args.policies:
        per_min = {}
        for name in settings:
            env_kwargs, overrides, threads = _settings(policy, name == "before")
            pairs = [(measure(policy, args.episodes, 1, metrics, args.seed, env_kwargs, overrides, threads),
                      measure(policy, args.episodes, 2, metrics, args.seed, env_kwargs, overrides, threads))
                     for _ in range(args.repeats)]
            one = min((p[0] for p in pairs), key=lambda m: m.wall_s)
            two = min((p[1] for p in pairs), key=lambda m: m.wall_s)
            one_rate = statistics.median(p[0].per_min for p in pairs)
            two_rate = statistics.median(p[1].per_min for p in pairs)
            ratios = sorted(p[1].per_min / p[0].per_min for p in pairs)
            per_min[name] = (one_rate, two_rate)
            spread = ""
            if len(pairs) > 1:
                spread = f"  (pairs {ratios[0]:.2f}–{ratios[-1]:.2f}, median {statistics.median(ratios):.2f})"
            print(f"{policy:<10} {name:<7} {one.attempts:>8} {one_rate:>14.1f} {two_rate:>15.1f} "
                  f"{two_rate / one_rate:>6.2f} {one.step_s / one.wall_s:>14.2f} "
                  f"{two.step_s / (2 * two.wall_s):>5.2f} {one.policy_s:>16.3f} {one.first_policy_s:>9.3f}{spread}")
        if len(per_min) == 2:
            (b1, b2), (a1, a2) = per_min["before"], per_min["after"]
            print(f"{policy:<10} {'after/before':<7} {'':>8} {a1 / b1:>14.2f} {a2 / b2:>15.2f}")


if __name__ == "__main__":
    main()
