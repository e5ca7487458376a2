"""Videos of a run's first episodes, re-played from its config (same seeds → same scenes and outcomes)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium

import graspfom  # noqa: F401  (registers the env ids)
from benchmarks.policies import make_policy
from benchmarks.run.episode import run_episode
from benchmarks.run.records import read_jsonl
from benchmarks.run.rows import EpisodeKey, attempt_rows
from envs.wrappers import RecordAttemptVideo


def record_run_videos(run_dir: str | Path, out: str | Path, episodes: int) -> list[Path]:
    """Re-runs episodes 0..episodes−1 of the sweep in ``run_dir`` with recording; returns the mp4 paths.

    The outcomes are re-derived, not read: they equal the logged rows because episodes are deterministic
    in (seed, index); each video's outcomes are checked against ``attempts.jsonl``.
    """
    run_dir = Path(run_dir)
    stored = json.loads((run_dir / "config.json").read_text())
    cfg, config_hash = stored["config"], stored["config_hash"]
    logged: dict[int, list[str]] = {}
    for row in attempt_rows(read_jsonl(run_dir / "attempts.jsonl")):
        logged.setdefault(row.key.episode, []).append(row.outcome)
    env = RecordAttemptVideo(gymnasium.make(cfg["env_id"], render_mode="rgb_array_list", **cfg["env_kwargs"]),
                             Path(out), name_prefix=run_dir.name)
    policy = make_policy(cfg["policy"], cfg["policy_overrides"], env=env)
    try:
        for k in sorted(logged)[:episodes]:
            env.episode_id = k - 1  # files are named after the sweep's episode index
            rows = run_episode(env, policy, EpisodeKey(cfg["env_id"], cfg["policy"], config_hash, cfg["seed"], k))
            replayed = [r.outcome for r in rows.attempts]
            if k in logged and replayed != logged[k]:
                raise RuntimeError(f"episode {k} replayed with outcomes {replayed}, logged {logged[k]}")
    finally:
        env.close()
    return list(env.written)
