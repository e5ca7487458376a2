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
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np

from benchmarks.run.rows import AttemptRow, EpisodeKey, EpisodeRow
from graspfom.errors import PolicyError
from graspfom.policy import Policy, PolicyOutput
from graspfom.seeding import EpisodeStreams

#: The offline-metrics hook: (obs, policy output, env info before the step) → named floats, logged in the
#: observation's attempt row (:func:`benchmarks.run.offline.make_metrics_fn` builds the standard one).
MetricsFn = Callable[[Mapping[str, np.ndarray], PolicyOutput, Mapping[str, Any]], Mapping[str, float]]


@dataclass
class EpisodeRows:
    """What one episode produced: its attempt rows, in order, and its episode row."""

    attempts: list[AttemptRow]
    episode: EpisodeRow


def _none_if_negative(value: Any) -> int | None:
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


def run_episode(
    env: gym.Env,
    policy: Policy,
    key: EpisodeKey,
    metrics_fn: MetricsFn | None = None,
    on_attempt: Callable[[int], None] | None = None,
) -> EpisodeRows:
    """Runs one episode to its end and returns its rows (:mod:`benchmarks.run.rows`).

    The episode row's counts (objects after pruning, cleared, lost, pruned, the end reason) are the
    env's own ``info["episode"]`` at the end. ``on_attempt(n)`` is called after the n-th attempt. A
    :class:`graspfom.errors.PolicyError` from the policy (a remote server that died, went silent or
    replied malformed) ends the episode: its row keeps the attempts made, ``truncated`` is set,
    ``end_reason`` is "policy failed: <first line>" and ``error`` the whole message.
    """
    t_start = time.perf_counter()
    obs, info = env.reset(seed=key.seed, options={"episode": key.episode})
    t_reset = time.perf_counter() - t_start
    attempts: list[AttemptRow] = []
    end_reason = error = ""
    terminated = truncated = False
    try:
        policy.reset(EpisodeStreams(key.seed, key.episode).policy)
    except PolicyError as e:
        error = str(e)
    while not (error or terminated or truncated):
        t0 = time.perf_counter()
        try:
            out = policy(obs)
        except PolicyError as e:
            error = str(e)
            break
        t_policy = time.perf_counter() - t0
        if len(out.grasps) == 0:
            end_reason = "policy proposed no grasp"  # VGN: the round ends, no attempt is counted
            break
        t0 = time.perf_counter()
        metrics = dict(metrics_fn(obs, out, info)) if metrics_fn is not None else {}
        t_metrics = time.perf_counter() - t0
        action = np.asarray(out.grasps.array[0], dtype=np.float64)
        obs, reward, terminated, truncated, info = env.step(action)
        timings = {"policy": t_policy, **{f"policy_{k}": float(v) for k, v in out.timings.items()},
                   **({"metrics": t_metrics} if metrics_fn is not None else {}),
                   **{str(k): float(v) for k, v in info.get("timings", {}).items()}}
        attempts.append(AttemptRow(
            key, attempt=len(attempts), outcome=str(info.get("outcome")), reason=str(info.get("reason", "")),
            reward=float(reward), grasp=tuple(action.tolist()), graspnet_id=_none_if_negative(info.get("graspnet_id")),
            lifted_slot=_none_if_negative(info.get("lifted_slot")), aimed_name=str(info.get("aimed_name", "")),
            num_grasps=len(out.grasps), timings=timings,
            metrics=metrics,
        ))
        if on_attempt is not None:
            on_attempt(len(attempts))
    stats = info["episode"]
    _release_free_heap()
    if error:  # the episode is cut short, recorded as failed (error) with the attempts it made
        truncated, end_reason = True, "policy failed: " + error.splitlines()[0]
    row = EpisodeRow(
        key, attempts=len(attempts), successes=sum(int(r.success) for r in attempts),
        objects=int(stats["objects"]), cleared=int(stats["cleared"]), lost=int(stats["lost"]),
        pruned=int(stats["pruned"]), terminated=bool(terminated), truncated=bool(truncated),
        end_reason=end_reason or str(stats["end_reason"]), error=error,
        t_episode=time.perf_counter() - t_start, t_reset=t_reset, host_pid=os.getpid(), host_rss_mb=round(_rss_mb(), 1),
    )
    return EpisodeRows(attempts, row)
