"""Renders GraspFoM training views with the real envs and writes the sharded data set of :mod:`graspfom.train`.

    python -m benchmarks.datagen --out data/sim-seen --views 200 --seed 0

View k is episode k of ``--seed`` in ``GraspFoM-Clutter-v0`` (a fresh pile of ``--num-objects`` objects
from ``--object-set``), seen by camera ``k % cameras`` (:func:`camera_poses`). Every visible object
(≥ ``min_points`` pixels) becomes one sample, in the camera frame (OpenCV, metres):

- points / normals (PCA, towards the camera) / rgb of its pixels (:func:`graspfom.observation.object_clouds`);
- per-point targets (:func:`graspfom.model.targets_from_candidates`, definitions in
  :mod:`graspfom.model.targets`) from the annotator's dense labels (:func:`assets.sdf.object_grasp_labels`)
  moved into the camera frame. Each label point's candidates are all its (view, angle, depth) grasps: μ
  from the labels, collision-free when neither the object itself nor the scene is hit: the other objects'
  surface samples (box test, :func:`graspfom.grasp.annotate.scene_collision_labels`) and the table top
  (exact plane test, :func:`benchmarks.datagen.targets.table_blocked`).
  An observed point takes the targets of its nearest label point within ``label_radius`` (GSNet's
  propagation of graspness to the scene cloud); farther points get zero targets (graspness is
  normalised over the object's label points near the observation);
- full-shape occupancy samples for the prior: half uniform in the latent cube (γ, β of
  :func:`graspfom.model.normalization_from_points`, widened by ``cube_margin``), half within
  ~``surface_sigma`` of the true surface; inside = object SDF < 0;
- ``anchor_poses``: up to ``anchor_poses`` valid candidate poses of the sample (K-means input).

Cached by the sha256 of every parameter: a folder whose manifest has the same hash is reused and an
interrupted run resumes at the first missing shard; a folder holding other parameters is refused.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from assets.cache import cache_root
from benchmarks.datagen.config import DatagenConfig
from benchmarks.datagen.shards import build_dataset
from benchmarks.datagen.targets import AssetData, object_sample, other_objects_cam, sim_blocked
from graspfom.grasp import invert_transform
from graspfom.model import MODEL_PRESETS, ModelConfig
from graspfom.observation import camera_pose, object_clouds
from graspfom.seeding import EpisodeStreams
from graspfom.train.dataset import ObjectSample, read_manifest
from sim import look_at_camera

__all__ = ["camera_poses", "generate", "main", "make_envs", "view_samples"]


def camera_poses(n: int, distance: float = 0.6, target: tuple[float, float, float] = (0.0, 0.0, 0.03)
                 ) -> list[np.ndarray | None]:
    """Camera 0 is the env's default view (None); camera c ≥ 1 looks at ``target`` from ``distance`` [m]
    at azimuth 2π c / n and elevation 50°, 60° or 70° (c mod 3)."""
    poses: list[np.ndarray | None] = [None]
    for c in range(1, n):
        az, el = 2 * np.pi * c / n, np.deg2rad(50.0 + 10.0 * (c % 3))
        eye = np.asarray(target) + distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        poses.append(look_at_camera(eye, target))
    return poses


def view_samples(env: gym.Env, view: int, cfg: DatagenConfig, model_cfg: ModelConfig,
                 data: AssetData | None = None) -> list[ObjectSample]:
    """Renders view ``view`` (episode ``view`` of ``cfg.seed``) and builds its samples."""
    obs, info = env.reset(seed=cfg.seed, options={"episode": view})
    rng = EpisodeStreams(cfg.seed, view).policy
    T_world_cam = camera_pose(obs)
    T_cam_world = invert_transform(T_world_cam)
    assets = env.unwrapped.scene_assets
    data = data if data is not None else AssetData(cfg.annotator())
    samples = []
    for cloud in object_clouds(obs, min_points=cfg.min_points, max_points=cfg.max_points, rng=rng):
        slot = cloud.label - 1
        meta = info["objects"][slot]
        if not meta.get("on_table", False):
            continue
        T_cam_obj = T_cam_world @ np.asarray(meta["T_world_obj"], dtype=np.float64)
        others = other_objects_cam(assets, info["objects"], T_cam_world, slot, data)

        def blocked(sub, used, lp_cam, R, depths, T_cam_obj=T_cam_obj, others=others):
            return sim_blocked(sub, lp_cam, T_cam_obj, T_world_cam, others, R, depths)

        samples.append(object_sample(cloud, data.source(assets[slot]), T_cam_obj, blocked, view, cfg, model_cfg, rng))
    return samples


def make_envs(cfg: DatagenConfig) -> list[gym.Env]:
    """One env per camera pose."""
    import gymnasium

    import graspfom  # noqa: F401  (registers the env ids)

    kwargs: dict[str, Any] = dict(object_set=cfg.object_set, num_objects=cfg.num_objects, width=cfg.width,
                                  height=cfg.height, robot=cfg.robot)
    if cfg.objects is not None:
        kwargs["objects"] = cfg.objects
    return [gymnasium.make("GraspFoM-Clutter-v0", **kwargs, **({} if T is None else {"T_world_cam": T}))
            for T in camera_poses(cfg.cameras)]


def generate(cfg: DatagenConfig, out: str | Path | None = None, progress: bool = True) -> Path:
    """Generates (or completes) the data set in ``out`` (default: the cache); returns the folder."""
    root = Path(out) if out is not None else cache_root() / "datasets" / cfg.params_hash()
    params = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()}
    model_cfg, data = MODEL_PRESETS[cfg.preset], AssetData(cfg.annotator())
    envs: list[gym.Env] = []

    def produce(view: int) -> list[ObjectSample]:
        if not envs:
            envs.extend(make_envs(cfg))
        return view_samples(envs[view % len(envs)], view, cfg, model_cfg, data)

    bounds = [(a, min(a + cfg.views_per_shard, cfg.views)) for a in range(0, cfg.views, cfg.views_per_shard)]
    try:
        return build_dataset(root, params, cfg.params_hash(), bounds, produce, progress)
    finally:
        for env in envs:
            env.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.datagen", description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=None, help="dataset folder (default: $GRASPFOM_CACHE/datasets/<hash>)")
    for f in dataclasses.fields(DatagenConfig):
        flag = "--" + f.name.replace("_", "-")
        if f.name == "objects":
            parser.add_argument(flag, default=None, help="comma-separated object names (default: sample)")
        else:
            parser.add_argument(flag, type=type(f.default), default=f.default)
    parser.add_argument("--no-progress", action="store_true")
    args = vars(parser.parse_args(argv))
    out, quiet = args.pop("out"), args.pop("no_progress")
    if args["objects"]:
        args["objects"] = tuple(args["objects"].split(","))
    root = generate(DatagenConfig(**args), out, progress=not quiet)
    manifest = read_manifest(root)
    print(f"{root}: {sum(s['samples'] for s in manifest['shards'])} samples in {len(manifest['shards'])} shards")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
