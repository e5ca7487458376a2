"""One closed-loop episode: observe → policy → execute the top grasp → log, until the env ends it.

This is the unit of work of every sweep backend (local processes, Ray). It only talks to the env
through the Gymnasium API and to the policy through :class:`graspfom.policy.Policy`.
"""

from __future__ import annotations

import ctypes
import functools
import os
import resource
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from graspfom.policy import Policy, PolicyOutput
from graspfom.seeding import EpisodeStreams

#: Offline metrics of one observation: (obs, policy output, env info before the step) → named floats.
MetricsFn = Callable[[Mapping[str, np.ndarray], PolicyOutput, Mapping[str, Any]], Mapping[str, float]]


@dataclass(frozen=True)
class EpisodeKey:
    """What identifies an episode's rows: env config, policy config, seed, index."""

    env_id: str
    policy: str
    config_hash: str
    seed: int
    episode: int


@dataclass
class EpisodeResult:
    attempts: list[dict] = field(default_factory=list)
    episode: dict = field(default_factory=dict)


def _id_or_none(value: Any) -> int | None:
    """The envs write −1 for "none" (vector envs need a fixed type); rows use null."""
    return None if value is None or int(value) < 0 else int(value)


@functools.lru_cache(maxsize=1)
def _malloc_trim() -> Callable[[int], int] | None:
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None


def _release_free_heap() -> None:
    """Returns freed heap pages to the OS (glibc ``malloc_trim``; a no-op elsewhere).

    Every episode compiles a new MuJoCo model and frees the old one; glibc keeps much of that freed
    memory mapped, so without this a worker's resident size creeps up by fragmentation although its live
    memory is flat (measured: 600 → 640 MiB over 120 episodes untrimmed, 505–525 MiB trimmed).
    """
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


def _rss_mb() -> float:
    """Resident memory of this process now [MiB] (Linux /proc; elsewhere the peak from getrusage)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
        return peak / 2**10 if os.uname().sysname != "Darwin" else peak / 2**20


def _timings(prefix: str, timings: Mapping[str, float]) -> dict[str, float]:
    return {f"t_{prefix}{k}": float(v) for k, v in timings.items()}


def run_episode(
    env: Any,
    policy: Policy,
    key: EpisodeKey,
    metrics_fn: MetricsFn | None = None,
    on_attempt: Callable[[int], None] | None = None,
) -> EpisodeResult:
    """Runs one episode to its end and returns its attempt rows and episode row (design.md schema).

    Besides the schema the episode row has ``t_episode`` (wall seconds) and ``host_pid`` / ``host_rss_mb``
    (the process that ran it and its resident memory [MiB] at the end): machine facts, like the ``t_*``
    timings, that differ between runs of the same episode.
    """
    t_start = time.perf_counter()
    base = {"env_id": key.env_id, "policy": key.policy, "config_hash": key.config_hash, "seed": key.seed,
            "episode": key.episode}
    obs, info = env.reset(seed=key.seed, options={"episode": key.episode})
    policy.reset(EpisodeStreams(key.seed, key.episode).policy)
    objects = int(info.get("num_objects", len(info.get("objects", ()))))
    result = EpisodeResult()
    end_reason = ""
    terminated = truncated = False
    while not (terminated or truncated):
        t0 = time.perf_counter()
        out = policy(obs)
        t_policy = time.perf_counter() - t0
        if len(out.grasps) == 0:
            end_reason = "policy proposed no grasp"  # VGN: the round ends, no attempt is counted
            break
        metrics = dict(metrics_fn(obs, out, info)) if metrics_fn is not None else {}
        action = np.asarray(out.grasps.array[0], dtype=np.float64)
        obs, reward, terminated, truncated, info = env.step(action)
        row = dict(base)
        row.update(
            attempt=len(result.attempts),
            outcome=str(info.get("outcome")),
            reason=str(info.get("reason", "")),
            reward=float(reward),
            grasp=action.tolist(),
            graspnet_id=_id_or_none(info.get("graspnet_id")),
            lifted_slot=_id_or_none(info.get("lifted_slot")),
            num_grasps=len(out.grasps),
            t_policy=t_policy,
            **_timings("policy_", out.timings),
            **_timings("", info.get("timings", {})),
            **metrics,
        )
        result.attempts.append(row)
        if on_attempt is not None:
            on_attempt(len(result.attempts))
    successes = sum(int(r["outcome"] == "success") for r in result.attempts)
    result.episode = dict(base)
    result.episode.update(
        attempts=len(result.attempts),
        successes=successes,
        objects=objects,
        cleared=int(info.get("cleared", successes)),
        lost=int(info.get("lost", 0)),
        terminated=bool(terminated),
        truncated=bool(truncated),
        end_reason=end_reason or str(info.get("end_reason", "")),
        error="",
    )
    _release_free_heap()
    result.episode.update(
        t_episode=time.perf_counter() - t_start,
        host_pid=os.getpid(),
        host_rss_mb=round(_rss_mb(), 1),
    )
    return result
