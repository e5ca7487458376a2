"""Attempts per minute of full sweeps (arm, IK, RGB + depth + mask, strict outcome, offline metrics).

    python -m benchmarks.speed.sweep_speed --policies topdown antipodal oracle --episodes 6

For each policy: the same episodes with 1 and with 2 worker processes, wall time including worker
start-up, and the ratio measured in the same run. Warm caches first (SDFs, labels) so the first
policy does not pay for them: ``--warmup`` runs one episode of each policy beforehand.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from benchmarks.run.sweep import SweepConfig, run_sweep


def measure(policy: str, episodes: int, workers: int, metrics: bool, seed: int, env_kwargs: dict) -> tuple[float, int]:
    cfg = SweepConfig(policy=policy, episodes=episodes, seed=seed, metrics=metrics, env_kwargs=env_kwargs)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_sweep(cfg, Path(tmp) / "run", workers=workers, progress=False)
        return time.perf_counter() - t0, int(summary["attempts"])


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", nargs="+", default=["topdown", "antipodal", "random", "oracle", "graspfom"])
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--seed", type=int, default=100)
    p.add_argument("--no-metrics", action="store_true")
    p.add_argument("--warmup", action="store_true")
    args = p.parse_args(argv)
    if args.warmup:
        for policy in args.policies:
            measure(policy, 1, 1, not args.no_metrics, args.seed, {})
    print(f"{'policy':<10} {'attempts':>8} {'1 worker /min':>14} {'2 workers /min':>15} {'ratio':>6}")
    for policy in args.policies:
        t1, n1 = measure(policy, args.episodes, 1, not args.no_metrics, args.seed, {})
        t2, n2 = measure(policy, args.episodes, 2, not args.no_metrics, args.seed, {})
        r1, r2 = 60 * n1 / t1, 60 * n2 / t2
        print(f"{policy:<10} {n1:>8} {r1:>14.1f} {r2:>15.1f} {r2 / r1:>6.2f}")


if __name__ == "__main__":
    main()
