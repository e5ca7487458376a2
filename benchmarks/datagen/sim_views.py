"""Renders GraspFoM training views with the real envs and writes the sharded data set of :mod:`graspfom.train`.

    python -m benchmarks.datagen --out data/sim --views 4000 --seed 0

View k is episode k of ``--seed`` in the env of its plan (:mod:`benchmarks.datagen.scenes`: pile or packed
scene, ``--object-set`` objects or a procedural set, depth noise or none, a jittered camera). Every visible
object (≥ ``min_points`` pixels) becomes one sample, in the camera frame (OpenCV, metres):

- points / normals (PCA, towards the camera) / rgb of its pixels (:func:`graspfom.observation.object_clouds`);
- per-point targets (:func:`graspfom.model.targets_from_candidates`, definitions in
  :mod:`graspfom.model.targets`) from the annotator's dense labels (:func:`assets.sdf.object_grasp_labels`)
  moved into the camera frame. Each label point's candidates are all its (view, angle, depth) grasps with μ
  from the labels; the valid ones are, with ``hand="physical"``, those an attempt can execute
  (:mod:`benchmarks.datagen.executable`: the physical swept hand free of every object and the table, within
  the Panda's reach, not failed physically); with ``hand="graspnet"`` (v1) those free of the object itself and
  of the scene for the GraspNet box hand (other objects: :func:`graspfom.grasp.annotate.scene_collision_labels`;
  table: exact plane test, :func:`benchmarks.datagen.targets.table_blocked`).
  An observed point takes the targets of its nearest label point within ``label_radius`` (GSNet's
  propagation of graspness to the scene cloud); farther points get zero targets;
- full-shape occupancy samples for the prior: half uniform in the latent cube (γ, β of
  :func:`graspfom.model.normalization_from_points`, widened by ``cube_margin``), half within
  ~``surface_sigma`` of the true surface, and ``thin_samples`` more within ~``thin_sigma`` (thin walls);
  inside the object's mesh (``occupancy``);
- ``anchor_poses``: up to ``anchor_poses`` valid candidate poses of the sample (K-means input).

Cached by the sha256 of every parameter: a folder whose manifest has the same hash is reused and an
interrupted run resumes at the first missing shard; a folder holding other parameters is refused.
``--budget-s`` stops starting shards once the next would end past the budget (resume later); the measured
seconds per view are printed after every shard.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from graspfom.overrides import parse_switch
from assets.cache import cache_root
from assets.types import ObjectAsset
from benchmarks.datagen.config import LEGACY_VALUES, DatagenConfig
from benchmarks.datagen.executable import executable_candidates
from benchmarks.datagen.scenes import ViewEnvs, camera_poses, view_plan
from benchmarks.datagen.shards import build_dataset
from benchmarks.datagen.targets import AssetData, Blocker, object_sample, other_objects_cam, sim_blocked
from graspfom.grasp import invert_transform, transform_points
from graspfom.grasp.approach_check import Obstacles
from graspfom.model import MODEL_PRESETS, ModelConfig
from graspfom.observation import camera_pose, object_clouds
from graspfom.seeding import EpisodeStreams
from graspfom.train.dataset import ObjectSample, read_manifest
from sim import SimConfig

__all__ = ["camera_poses", "config_from_args", "config_parser", "generate", "main", "view_samples"]


def _judge(cfg: DatagenConfig, data: AssetData, asset: ObjectAsset, T_cam_obj: np.ndarray, T_world_cam: np.ndarray,
           others: np.ndarray, obstacles: Obstacles | None, rng: np.random.Generator) -> Blocker:
    """The scene test of one object's label candidates (:data:`benchmarks.datagen.targets.Blocker`)."""
    if cfg.hand == "graspnet":
        def blocked(labels, used, lp_cam, R, depths):
            sub = {k: labels[k][used] for k in ("points", "offsets", "collision", "scores")}
            return sim_blocked(sub, lp_cam, T_cam_obj, T_world_cam, others, R, depths)
        return blocked
    valid = data.candidates(asset, cfg.physical_labels)

    def executable(labels, used, lp_cam, R, depths):
        return executable_candidates(valid.at(used), len(used), len(depths), lp_cam, R, depths, T_world_cam,
                                     obstacles, rng, pose_tests=cfg.pose_tests, fraction_tests=cfg.fraction_tests,
                                     deeper_first=cfg.pose_ties == "deeper",
                                     sim_config=SimConfig())
    return executable


def view_samples(env: gym.Env, view: int, cfg: DatagenConfig, model_cfg: ModelConfig,
                 data: AssetData | None = None) -> list[ObjectSample]:
    """Renders view ``view`` (episode ``view`` of ``cfg.seed`` in ``env``) and builds its samples."""
    obs, info = env.reset(seed=cfg.seed, options={"episode": view})
    rng = EpisodeStreams(cfg.seed, view).policy
    T_world_cam = camera_pose(obs)
    T_cam_world = invert_transform(T_world_cam)
    assets = env.unwrapped.scene_assets
    data = data if data is not None else AssetData(cfg.annotator())
    obstacles = None
    if cfg.hand == "physical":
        on_table = [slot for slot, meta in info["objects"].items() if meta.get("on_table", False)]
        obstacles = Obstacles(np.concatenate([np.zeros((0, 3))] + [
            transform_points(T_cam_world @ np.asarray(info["objects"][s]["T_world_obj"]), data.hand_points(assets[s]))
            for s in on_table]))
    samples = []
    for cloud in object_clouds(obs, min_points=cfg.min_points, max_points=cfg.max_points, rng=rng):
        slot = cloud.label - 1
        meta = info["objects"][slot]
        if not meta.get("on_table", False):
            continue
        T_cam_obj = T_cam_world @ np.asarray(meta["T_world_obj"], dtype=np.float64)
        others = other_objects_cam(assets, info["objects"], T_cam_world, slot, data) if cfg.hand == "graspnet" \
            else np.zeros((0, 3))
        judge = _judge(cfg, data, assets[slot], T_cam_obj, T_world_cam, others, obstacles, rng)
        samples.append(object_sample(cloud, data.source(assets[slot]), T_cam_obj, judge, view, cfg, model_cfg, rng,
                                     index=len(samples)))
    return samples


class _Producer:
    """Renders views of one config in this process (its envs are built once and reused)."""

    def __init__(self, cfg: DatagenConfig) -> None:
        self.cfg, self.model_cfg, self.data = cfg, MODEL_PRESETS[cfg.preset], AssetData(cfg.annotator())
        self.envs = ViewEnvs(cfg)

    def view(self, view: int) -> list[ObjectSample]:
        return view_samples(self.envs.env(view_plan(self.cfg, view)), view, self.cfg, self.model_cfg, self.data)

    def shard(self, bounds: tuple[int, int]) -> tuple[tuple[int, int], list[ObjectSample]]:
        return bounds, [s for v in range(*bounds) for s in self.view(v)]


_WORKER: _Producer | None = None


def _init_worker(cfg: DatagenConfig) -> None:
    global _WORKER
    _WORKER = _Producer(cfg)


def _worker_shard(bounds: tuple[int, int]) -> tuple[tuple[int, int], list[ObjectSample]]:
    assert _WORKER is not None
    return _WORKER.shard(bounds)


def _pool_map(cfg: DatagenConfig, workers: int):
    """A :data:`benchmarks.datagen.shards.ShardMap` over ``workers`` spawned processes (one thread each)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from graspfom.runtime import worker_threads

    def run(todo: list[tuple[int, int]]):
        with worker_threads(1):
            pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                                       initargs=(cfg,))
            futures = [pool.submit(_worker_shard, b) for b in todo]
        try:
            for f in as_completed(futures):
                yield f.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    return run


def generate(cfg: DatagenConfig, out: str | Path | None = None, progress: bool = True,
             budget_s: float | None = None, workers: int = 1) -> Path:
    """Generates (or completes) the data set in ``out`` (default: the cache); returns the folder.

    ``budget_s``: stop starting shards once the next would end after this many seconds (resumable).
    ``workers`` > 1 renders shards on that many processes; every view's samples depend only on the config
    and the view index (its own seeded streams), so the data set is the same for any number of workers."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    root = Path(out) if out is not None else cache_root() / "datasets" / cfg.params_hash()
    params = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()
              if not (k in LEGACY_VALUES and v == LEGACY_VALUES[k])}
    bounds = [(a, min(a + cfg.views_per_shard, cfg.views)) for a in range(0, cfg.views, cfg.views_per_shard)]
    if workers > 1:
        return build_dataset(root, params, cfg.params_hash(), bounds, lambda view: [], progress, budget_s=budget_s,
                             produce_shards=_pool_map(cfg, workers))
    producer = _Producer(cfg)
    try:
        return build_dataset(root, params, cfg.params_hash(), bounds, producer.view, progress, budget_s=budget_s)
    finally:
        producer.envs.close()


def config_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """The command line of a :class:`DatagenConfig`: one flag per field, ``--legacy``, ``--out``."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--out", default=None, help="dataset folder (default: $GRASPFOM_CACHE/datasets/<hash>)")
    for f in dataclasses.fields(DatagenConfig):  # no argparse defaults: config_from_args sees what was given
        flag = "--" + f.name.replace("_", "-")
        if f.name == "objects":
            parser.add_argument(flag, default=argparse.SUPPRESS, help="comma-separated object names (default: sample)")
        elif isinstance(f.default, tuple):
            parser.add_argument(flag, type=lambda text: tuple(t for t in text.split(",") if t),
                                default=argparse.SUPPRESS, help=f"comma-separated (default {','.join(f.default)})")
        elif isinstance(f.default, bool):
            parser.add_argument(flag, type=lambda text, name=f.name: parse_switch(name, text),
                                default=argparse.SUPPRESS, help=f"on/off (default {'on' if f.default else 'off'})")
        else:
            parser.add_argument(flag, type=type(f.default), default=argparse.SUPPRESS, help=f"default {f.default}")
    parser.add_argument("--legacy", action="store_true", help="the v1 value of every post-v1 field not given")
    return parser


def config_from_args(args: dict[str, Any]) -> DatagenConfig:
    """The :class:`DatagenConfig` of parsed :func:`config_parser` arguments (the config's keys are consumed)."""
    fields = {f.name: f.default for f in dataclasses.fields(DatagenConfig)}
    given = {k: args.pop(k) for k in fields if k in args}
    if given.get("objects"):
        given["objects"] = tuple(given["objects"].split(","))
    values = dict(fields)
    if args.pop("legacy", False):  # a flag given explicitly wins over its v1 value (--legacy --occupancy exact)
        values.update(LEGACY_VALUES)
    values.update(given)
    return DatagenConfig(**values)


def main(argv: list[str] | None = None) -> int:
    parser = config_parser("python -m benchmarks.datagen", __doc__.split("\n")[0])
    parser.add_argument("--budget-s", type=float, default=None, help="stop starting shards after this many seconds")
    parser.add_argument("--workers", type=int, default=1, help="processes rendering shards (same data for any count)")
    parser.add_argument("--no-progress", action="store_true")
    args = vars(parser.parse_args(argv))
    workers = args.pop("workers")
    cfg = config_from_args(args)
    root = generate(cfg, args["out"], progress=not args["no_progress"], budget_s=args["budget_s"], workers=workers)
    manifest = read_manifest(root)
    print(f"{root}: {sum(s['samples'] for s in manifest['shards'])} samples in {len(manifest['shards'])} shards"
          f"{'' if manifest['complete'] else ' (incomplete: rerun to resume)'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
