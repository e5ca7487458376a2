"""Episodes per minute of GraspFoM-Clutter-v0 with a simple policy: 1 env vs 2 async envs.

    python -m benchmarks.speed.env_speed [--episodes 4] [--num-objects 5] [--robot panda] [--width 640 --height 360]

The policy is :func:`envs.topdown_baseline.mask_grasp` (top-down grasp of the highest visible object from depth
and mask; it needs nothing but the observation, so it runs in vector envs). Prints the episode rate
of each mode and, for the single env, the share of wall time spent in physics (layout settling,
attempt stepping, settling after it), scene building, rendering (observations), IK and the policy.
Both modes time from after one warm-up reset (worker start-up, hull loading and GL contexts are
excluded). Speed is printed, never asserted; on a shared machine run it while the cores are idle.
"""

from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import graspfom  # noqa: E402,F401  (registers the ids)
from envs.topdown_baseline import mask_grasp  # noqa: E402
from graspfom.registration import register_envs  # noqa: E402

ENV_ID = "GraspFoM-Clutter-v0"


def _kwargs(args: argparse.Namespace) -> dict:
    return {"num_objects": args.num_objects, "robot": args.robot, "width": args.width, "height": args.height}


def run_single(args: argparse.Namespace) -> tuple[float, dict[str, float], dict[str, int]]:
    """Runs ``args.episodes`` episodes in one env; returns (episodes/min, seconds per share, counts)."""
    env = gymnasium.make(ENV_ID, **_kwargs(args))
    shares: dict[str, float] = defaultdict(float)
    counts = {"attempts": 0, "successes": 0, "objects": 0, "cleared": 0}
    env.reset(seed=args.seed + 10_000)  # warm-up: loads the objects' hulls, the GL context
    start = time.perf_counter()
    for episode in range(args.episodes):
        obs, info = env.reset(seed=args.seed, options={"episode": episode})
        t = info["timings"]
        shares["physics"] += t["settle"]
        shares["build"] += t["build"]
        shares["render"] += t["observe"]
        done = False
        while not done:
            t0 = time.perf_counter()
            action = mask_grasp(obs)
            shares["policy"] += time.perf_counter() - t0
            obs, _, terminated, truncated, info = env.step(action)
            t = info["timings"]
            ik = t.get("sim_ik", 0.0)
            shares["ik"] += ik
            shares["physics"] += t["execute"] - ik + t["settle"]
            shares["render"] += t["observe"]
            done = terminated or truncated
        for key in counts:
            counts[key] += info["episode"][key]
    elapsed = time.perf_counter() - start
    env.close()
    shares["other"] = max(elapsed - sum(shares.values()), 0.0)
    return 60.0 * args.episodes / elapsed, dict(shares), counts


def run_async(args: argparse.Namespace, num_envs: int = 2) -> float:
    """Episodes/min of ``num_envs`` async envs running ``args.episodes`` episodes each."""
    # spawn: this process rendered in run_single, and OpenGL state does not survive fork
    envs = gymnasium.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="async",
                              vector_kwargs={"context": "spawn"}, **_kwargs(args))
    envs.reset(seed=[args.seed + 10_000 + i for i in range(num_envs)])  # warm-up: workers started and loaded
    start = time.perf_counter()
    obs, _ = envs.reset(seed=[args.seed + i for i in range(num_envs)])
    finished = np.zeros(num_envs, dtype=int)
    while finished.min() < args.episodes:
        actions = np.stack([mask_grasp({k: v[i] for k, v in obs.items()}) for i in range(num_envs)])
        obs, _, terminated, truncated, _ = envs.step(actions)
        finished += terminated | truncated
    elapsed = time.perf_counter() - start
    envs.close()
    return 60.0 * int(finished.sum()) / elapsed


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4, help="episodes per env")
    parser.add_argument("--num-objects", type=int, default=5)
    parser.add_argument("--robot", default="panda", choices=["panda", "floating"])
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=360)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    register_envs()

    rate1, shares, counts = run_single(args)
    total = sum(shares.values())
    print(f"{ENV_ID} robot={args.robot} objects={args.num_objects} camera={args.width}x{args.height}")
    print(f"1 env:        {rate1:6.2f} episodes/min   ({counts['attempts']} attempts, {counts['successes']} successes, "
          f"{counts['cleared']}/{counts['objects']} cleared)")
    print("  time share: " + ", ".join(f"{k} {100 * v / total:.0f}%" for k, v in sorted(shares.items(), key=lambda kv: -kv[1])))
    rate2 = run_async(args)
    print(f"2 async envs: {rate2:6.2f} episodes/min   (x{rate2 / rate1:.2f} of 1 env)")


if __name__ == "__main__":
    main()
