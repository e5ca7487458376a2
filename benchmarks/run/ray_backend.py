"""Ray backend: the same episodes on a Ray cluster (``pip install "graspfom-bench[ray]"``).

One actor per worker holds one env and one policy, exactly like a local worker process, and runs
:func:`benchmarks.run.episode.run_episode`; rows are identical to the local backend for the same seeds.
An actor that dies or exceeds ``episode_timeout_s`` is killed and replaced, and its episode is
reported as failed.
"""

from __future__ import annotations

import os
import time
from types import ModuleType
from typing import Iterator

from benchmarks.run.episode import EpisodeRows, run_episode
from benchmarks.run.local_backend import WorkerReport, WorkerSpec, build_worker
from graspfom.runtime import THREAD_VARS


def _ray() -> ModuleType:
    try:
        import ray
    except ImportError as e:
        raise ImportError('the Ray backend needs Ray: pip install "graspfom-bench[ray]"') from e
    return ray


class _EpisodeRunner:
    def __init__(self, spec: WorkerSpec) -> None:
        self.spec = spec
        self.env, self.policy, self.metrics_fn = build_worker(spec)

    def run(self, seed: int, episode: int) -> EpisodeRows:
        return run_episode(self.env, self.policy, self.spec.episode_key(seed, episode), self.metrics_fn)


def run_on_ray(spec: WorkerSpec, episodes: list[tuple[int, int]], workers: int = 2, address: str | None = None,
               episode_timeout_s: float = 1800.0) -> Iterator[WorkerReport]:
    """Yields one outcome per episode as actors finish them. Starts a local Ray when ``address`` is None."""
    ray = _ray()
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 **({} if address else {"num_cpus": workers}))
    threads = {v: os.environ.get(v, str(spec.torch_threads)) for v in THREAD_VARS}  # as local workers get them
    Runner = ray.remote(num_cpus=1, runtime_env={"env_vars": threads})(_EpisodeRunner)
    pending = list(reversed(episodes))
    actors = [Runner.remote(spec) for _ in range(min(workers, len(episodes)))]
    inflight: dict = {}  # object ref → (actor, task)


    def submit(actor) -> None:
        task = pending.pop()
        inflight[actor.run.remote(*task)] = (actor, task, time.monotonic())

    try:
        for actor in actors:
            if pending:
                submit(actor)
        while inflight:
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
            for ref in ready:
                actor, (seed, ep), _ = inflight.pop(ref)
                try:
                    yield WorkerReport(seed, ep, rows=ray.get(ref))
                except Exception as e:  # actor died or the episode raised
                    yield WorkerReport(seed, ep, error=f"{type(e).__name__}: {e}")
                    ray.kill(actor)
                    actor = Runner.remote(spec)
                if pending:
                    submit(actor)
            now = time.monotonic()
            for ref, (actor, (seed, ep), t0) in list(inflight.items()):
                if now - t0 > episode_timeout_s:
                    inflight.pop(ref)
                    ray.kill(actor)
                    yield WorkerReport(seed, ep, error=f"episode exceeded {episode_timeout_s:.0f} s on Ray; actor killed")
                    if pending:
                        submit(Runner.remote(spec))
    finally:
        if started_here:
            ray.shutdown()
