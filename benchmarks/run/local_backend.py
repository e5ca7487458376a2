"""Local sweep backend: one worker process per core, each with one env and one policy.

Workers are started with the ``spawn`` method (a fresh interpreter: no inherited GL context or torch
thread pool). The parent hands out one episode at a time and watches each worker: a worker that dies,
or that reports no finished attempt within ``attempt_timeout_s``, is killed and replaced, and its
episode is recorded as failed with the reason; the sweep goes on. A worker whose parent dies (a killed
sweep) exits after the episode it is running instead of lingering as an orphan.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import sys
from collections import deque
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Mapping

import gymnasium as gym

from benchmarks.run.episode import EpisodeRows, MetricsFn, run_episode
from benchmarks.run.rows import EpisodeKey
from graspfom.runtime import worker_threads
from graspfom.policy import Policy


#: How often an idle worker checks that the sweep's parent process is still alive [s].
PARENT_CHECK_S = 1.0


@dataclass(frozen=True)
class WorkerSpec:
    """Everything a worker needs to build its env and policy (picklable)."""

    env_id: str
    env_kwargs: Mapping[str, Any]
    policy: str
    policy_overrides: Mapping[str, Any]
    config_hash: str
    metrics: bool = True
    torch_threads: int = 1

    def episode_key(self, seed: int, episode: int) -> EpisodeKey:
        return EpisodeKey(self.env_id, self.policy, self.config_hash, seed, episode)


@dataclass(frozen=True)
class WorkerReport:
    """What a backend reports per episode: its rows, or why no worker could run it (``error``)."""

    seed: int
    episode: int
    rows: EpisodeRows | None = None
    error: str = ""


def build_worker(spec: WorkerSpec) -> tuple[gym.Env, Policy, MetricsFn | None]:
    """(env, policy, metrics_fn) for ``spec`` — used by every backend, in the worker process."""
    import graspfom  # noqa: F401  (registers the env ids)
    from benchmarks.policies import make_policy

    env = gym.make(spec.env_id, **dict(spec.env_kwargs))
    policy = make_policy(spec.policy, spec.policy_overrides, env=env)
    torch = sys.modules.get("torch")  # only model policies import it: heuristic workers start without it
    if torch is not None:
        torch.set_num_threads(spec.torch_threads)
    metrics_fn = None
    if spec.metrics:
        from benchmarks.run.offline import make_metrics_fn

        metrics_fn = make_metrics_fn(env)
    return env, policy, metrics_fn


def _worker_main(spec: WorkerSpec, tasks: "mp.Queue", results: "mp.Queue", worker_id: int) -> None:
    try:
        env, policy, metrics_fn = build_worker(spec)
    except Exception:
        results.put(("fatal", worker_id, None, traceback.format_exc()))
        return
    results.put(("ready", worker_id, None, None))
    parent = mp.parent_process()
    while True:
        try:
            task = tasks.get(timeout=PARENT_CHECK_S)
        except queue.Empty:
            if parent is not None and not parent.is_alive():
                break  # the sweep's parent died (killed, crashed): exit instead of waiting forever as an orphan
            continue
        if task is None:
            break
        seed, episode = task
        try:
            rows = run_episode(env, policy, spec.episode_key(seed, episode), metrics_fn,
                               on_attempt=lambda n: results.put(("progress", worker_id, task, n)))
            results.put(("done", worker_id, task, rows))
        except Exception:
            results.put(("error", worker_id, task, traceback.format_exc()))
    env.close()
    _exit_now(results)


def _exit_now(results: "mp.Queue") -> None:
    """Ends the worker once its results are in the pipe, without the interpreter's teardown.

    Everything a worker leaves behind is written by then (rows sent, caches written atomically, the env
    closed); what remains is finalising every imported module, which took 0.4 s (heuristic policy) and
    1.0 s (torch loaded) after the sweep's last episode, measured, and the sweep's parent waits for it.
    """
    results.close()
    results.join_thread()  # the feeder thread has handed every message to the pipe
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


class LocalPool:
    """Runs episodes on ``workers`` processes; iterate :meth:`run` to receive outcomes as they finish."""

    def __init__(self, spec: WorkerSpec, workers: int = 2, attempt_timeout_s: float = 300.0,
                 start_timeout_s: float = 600.0) -> None:
        if workers < 1:
            raise ValueError(f"`workers` must be >= 1, got {workers}")
        self.spec, self.workers = spec, workers
        self.attempt_timeout_s, self.start_timeout_s = attempt_timeout_s, start_timeout_s
        self._ctx = mp.get_context("spawn")
        self._results: mp.Queue = self._ctx.Queue()
        self._procs: dict[int, tuple[mp.Process, mp.Queue]] = {}
        self._next_id = 0
        self._ready: set[int] = set()

    def _start(self) -> int:
        wid = self._next_id
        self._next_id += 1
        tasks = self._ctx.Queue()
        proc = self._ctx.Process(target=_worker_main, args=(self.spec, tasks, self._results, wid), daemon=True)
        with worker_threads(self.spec.torch_threads):
            proc.start()
        self._procs[wid] = (proc, tasks)
        return wid

    def _kill(self, wid: int) -> None:
        proc, _ = self._procs.pop(wid)
        if proc.is_alive():
            proc.kill()
        proc.join(timeout=10)

    def _assign(self, wid: int, task: tuple[int, int], busy: dict, grace_s: float) -> None:
        self._procs[wid][1].put(task)
        busy[wid] = (task, time.monotonic() + grace_s)

    def run(self, episodes: list[tuple[int, int]], on_progress: Callable[[], None] | None = None
            ) -> Iterator[WorkerReport]:
        """Yields one :class:`WorkerReport` per (seed, episode), in completion order."""
        pending = deque(episodes)
        busy: dict[int, tuple[tuple[int, int], float]] = {}  # worker id → (task, deadline)
        try:
            for _ in range(min(self.workers, len(pending))):
                self._assign(self._start(), pending.popleft(), busy, self.start_timeout_s)
            while busy:
                messages = []
                try:
                    messages.append(self._results.get(timeout=0.5))
                    while True:
                        messages.append(self._results.get_nowait())
                except queue.Empty:
                    pass
                for kind, wid, _, payload in messages:
                    if kind == "fatal":
                        raise RuntimeError(f"a worker could not build its env/policy:\n{payload}")
                    if kind == "ready":
                        self._ready.add(wid)
                    elif wid in busy and kind == "progress":
                        busy[wid] = (busy[wid][0], time.monotonic() + self.attempt_timeout_s)
                        if on_progress:
                            on_progress()
                    elif wid in busy and kind in ("done", "error"):
                        (seed, ep), _ = busy.pop(wid)
                        if pending:  # the next episode first: the worker runs while the caller stores the rows
                            self._assign(wid, pending.popleft(), busy, self.attempt_timeout_s)
                        if kind == "done":
                            yield WorkerReport(seed, ep, rows=payload)
                        else:
                            yield WorkerReport(seed, ep, error=f"episode raised: {payload}")
                now = time.monotonic()
                for w, ((seed, ep), deadline) in list(busy.items()):
                    proc = self._procs[w][0]
                    if proc.is_alive() and now <= deadline:
                        continue
                    if w not in self._ready:  # it never built its env: a setup problem, not an episode's
                        raise RuntimeError(f"a worker exited with code {proc.exitcode} before it was ready "
                                           "(its traceback is on stderr); no episode was run")
                    why = (f"worker exited with code {proc.exitcode}" if not proc.is_alive()
                           else f"no attempt finished within {self.attempt_timeout_s:.0f} s; worker killed")
                    busy.pop(w)
                    self._kill(w)
                    yield WorkerReport(seed, ep, error=why)
                    if pending:
                        self._assign(self._start(), pending.popleft(), busy, self.start_timeout_s)
        finally:
            self.close()

    def close(self) -> None:
        for wid in list(self._procs):
            proc, tasks = self._procs[wid]
            if proc.is_alive():
                tasks.put(None)
        for wid in list(self._procs):
            proc, _ = self._procs.pop(wid)
            proc.join(timeout=10)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)
