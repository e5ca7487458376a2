"""Success-rate sweeps: N episodes of one env + policy, resumable, on local processes or Ray.

    summary = run_sweep(SweepConfig(env_id="GraspFoM-Clutter-v0", policy="topdown", episodes=20),
                        out="runs/topdown", workers=2)

Episode k of a sweep with seed s always resets with ``reset(seed=s, options={"episode": k})``, which
draws the scene from ``EpisodeStreams(s, k)``: every policy and ablation sees the same scenes, whatever
the number of workers or the backend.

A run grows: the episode count is not part of its identity (:meth:`SweepConfig.identity`), so the same
command with ``episodes=200`` on a finished 100-episode run adds episodes 100–199, paired with every other
run's 100–199; its summary covers every episode the folder holds.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from benchmarks.run.records import RunStore
from benchmarks.analysis.summary import summarize
from benchmarks.run.local_backend import LocalPool, WorkerReport, WorkerSpec
from benchmarks.run.rows import EpisodeKey, EpisodeRow
from graspfom.validation import check_int

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class SweepConfig:
    """Everything that determines a sweep's rows; all but ``episodes`` is its identity (hashed into the folder).

    Attributes:
        env_id: a registered GraspFoM env id.
        env_kwargs: keyword arguments for ``gymnasium.make``.
        policy: a name registered in ``benchmarks.policies``.
        policy_overrides: ``key=value`` overrides of the policy's config (ablations).
        episodes: number of episodes (indices 0..episodes−1).
        seed: sweep seed; with the episode index it fixes each episode's scene.
        metrics: compute offline metrics (AP, recon) for each observation.
    """

    env_id: str = "GraspFoM-Clutter-v0"
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    policy: str = "graspfom"
    policy_overrides: Mapping[str, Any] = field(default_factory=dict)
    episodes: int = 10
    seed: int = 0
    metrics: bool = True

    def __post_init__(self) -> None:
        check_int("SweepConfig", "episodes", self.episodes, minimum=1)
        check_int("SweepConfig", "seed", self.seed, minimum=0)
        object.__setattr__(self, "env_kwargs", dict(self.env_kwargs))
        object.__setattr__(self, "policy_overrides", dict(self.policy_overrides))

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def identity(self) -> dict[str, Any]:
        """What defines the run's episodes, without how many there are (the run folder's config) and without
        the env's ``scene_cache`` switch (which never changes a row)."""
        out = self.as_dict()
        del out["episodes"]
        out["env_kwargs"] = {k: v for k, v in out["env_kwargs"].items() if k != "scene_cache"}
        return out


def _failed_episode_row(cfg: SweepConfig, config_hash: str, report: WorkerReport) -> EpisodeRow:
    key = EpisodeKey(cfg.env_id, cfg.policy, config_hash, report.seed, report.episode)
    return EpisodeRow(key, attempts=0, successes=0, objects=0, cleared=0, truncated=True,
                      end_reason="worker failure", error=report.error)


def _reports(cfg: SweepConfig, spec: WorkerSpec, todo: list[tuple[int, int]], workers: int, backend: str,
              address: str | None, attempt_timeout_s: float) -> Iterator[WorkerReport]:
    if backend == "local":
        yield from LocalPool(spec, workers=workers, attempt_timeout_s=attempt_timeout_s).run(todo)
    elif backend == "ray":
        from benchmarks.run.ray_backend import run_on_ray

        yield from run_on_ray(spec, todo, workers=workers, address=address)
    else:
        raise ValueError(f"unknown backend {backend!r}; available: {list(BACKENDS)}")


def run_sweep(
    config: SweepConfig,
    out: str | Path,
    workers: int = 2,
    backend: str = "local",
    address: str | None = None,
    attempt_timeout_s: float = 300.0,
    progress: bool = True,
) -> dict[str, Any]:
    """Runs (or resumes) the sweep into ``out`` and returns the summary also written to ``summary.json``."""
    store = RunStore(out, config.identity())
    todo = [(config.seed, k) for k in range(config.episodes) if not store.is_done(config.seed, k)]
    spec = WorkerSpec(config.env_id, config.env_kwargs, config.policy, config.policy_overrides,
                      store.config_hash, metrics=config.metrics)
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=config.episodes, initial=config.episodes - len(todo), desc=f"{config.policy}", unit="ep")
    done_rows = store.attempts()
    n_att = len(done_rows)
    n_succ = sum(r.success for r in done_rows)
    for report in _reports(config, spec, todo, workers, backend, address, attempt_timeout_s):
        if report.rows is None:
            store.commit_episode([], _failed_episode_row(config, store.config_hash, report))
        else:
            store.commit_episode(report.rows.attempts, report.rows.episode)
            n_att += len(report.rows.attempts)
            n_succ += sum(r.success for r in report.rows.attempts)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(success=f"{n_succ}/{n_att}")
    if bar is not None:
        bar.close()
    summary = summarize(store.attempts(), store.episodes(), np.random.default_rng(config.seed))
    summary["config"] = config.identity()
    summary["episodes_requested"] = config.episodes
    summary["config_hash"] = store.config_hash
    store.write_summary(summary)
    return summary
