"""GraspNet-1B images → the same training shards as :mod:`benchmarks.datagen.sim_views` (real RGB-D + official labels).

    python -m benchmarks.datagen.graspnet --root /data/graspnet --out data/graspnet-train --scenes 0-99 \\
        --camera realsense --ann-stride 16

View ``scene · 256 + ann``. Per object visible in the image's ``label`` mask: the camera-frame points,
normals and colours of its pixels (:func:`graspfom.observation.object_clouds` on the depth PNG), the
per-point targets of :mod:`benchmarks.datagen.targets` from the object's ``grasp_label`` file with the
scene's official ``collision_label`` as the scene-collision test, and occupancy samples from its
``textured.sdf`` around the ``nontextured.ply`` vertices; centre of mass = mean model vertex.
SAM 3D latents are not part of these shards (the built-in prior trains on them; an external-prior
model reads latents from :class:`graspfom.model.LatentCache`). Cached like :mod:`benchmarks.datagen.sim_views`.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from assets.cache import cache_key
from assets.graspnet_dataset import CAMERAS, NUM_ANNOTATIONS, GraspNetRoot, GraspNetScene, split_scene_ids
from benchmarks.datagen.config import LEGACY_VALUES, DatagenConfig
from benchmarks.datagen.shards import build_dataset
from benchmarks.datagen.targets import ObjectSource, object_sample
from graspfom.errors import ConfigError
from graspfom.model import MODEL_PRESETS
from graspfom.observation import object_clouds
from graspfom.seeding import EpisodeStreams
from graspfom.validation import check_choice, check_int
from graspfom.train.dataset import ObjectSample

GRASPNET_DATAGEN_VERSION = "graspnet-datagen-v1"


@dataclass(frozen=True)
class GraspNetDatagenConfig:
    """Attributes: scenes (scene ids), camera ("realsense"/"kinect"), anns (annotation ids per scene),
    seed (point subsampling), sample: the per-sample settings shared with the sim generator (its
    ``label_radius``, ``min_points``, ``max_points``, ``num_occupancy``, ``surface_sigma``, ``thin_samples``,
    ``thin_sigma``, ``occupancy_dilation`` (the SDF below it), ``cube_margin``,
    ``anchor_poses``, ``preset``, ``graspness``; its scene/env fields are unused; v1 behaviour by default;
    ``occupancy`` must be "sdf": the dataset's SDFs label the occupancy samples)."""

    scenes: tuple[int, ...]
    camera: str = "realsense"
    anns: tuple[int, ...] = tuple(range(0, NUM_ANNOTATIONS, 16))
    seed: int = 0
    sample: DatagenConfig = DatagenConfig().legacy()

    def __post_init__(self) -> None:
        check_choice("GraspNetDatagenConfig", "camera", self.camera, CAMERAS)
        if self.sample.occupancy != "sdf":
            raise ConfigError(f"GraspNetDatagenConfig.sample.occupancy must be 'sdf' (a GraspNet-1B model is read as "
                              f"its points and its dex-net SDF, which label the occupancy samples), got "
                              f"{self.sample.occupancy!r}")
        if not self.scenes or not self.anns:
            raise ConfigError(f"GraspNetDatagenConfig.scenes and .anns must be non-empty, got {self.scenes!r} and "
                              f"{self.anns!r}")
        for a in self.anns:
            check_int("GraspNetDatagenConfig", "anns", a, 0, NUM_ANNOTATIONS - 1)
        object.__setattr__(self, "scenes", tuple(int(s) for s in self.scenes))
        object.__setattr__(self, "anns", tuple(int(a) for a in self.anns))


class _Objects:
    """Per-process memo of each GraspNet object's :class:`ObjectSource` (by 0-indexed id)."""

    def __init__(self, root: GraspNetRoot) -> None:
        self.root, self._memo = root, {}

    def __call__(self, object_id: int) -> ObjectSource:
        if object_id not in self._memo:
            pts = self.root.model_points(object_id)
            self._memo[object_id] = ObjectSource(f"{object_id:03d}", object_id, pts.mean(axis=0),
                                                 self.root.grasp_label(object_id), self.root.model_sdf(object_id), pts)
        return self._memo[object_id]


def image_samples(scene: GraspNetScene, ann: int, view: int, cfg: GraspNetDatagenConfig,
                  objects: _Objects, collisions: list[np.ndarray]) -> list[ObjectSample]:
    """The samples of one GraspNet-1B image (see the module docstring)."""
    annotation = scene.annotation(ann)
    obs = {"depth": scene.depth(ann), "mask": scene.label(ann), "rgb": scene.rgb(ann),
           "intrinsics": scene.intrinsics}
    rng = EpisodeStreams(cfg.seed, view).policy
    model_cfg = MODEL_PRESETS[cfg.sample.preset]
    sample_cfg = replace(cfg.sample, seed=cfg.seed)  # the thin-wall samples' stream: the view's, as ``rng``
    out = []
    for cloud in object_clouds(obs, min_points=cfg.sample.min_points, max_points=cfg.sample.max_points, rng=rng):
        obj_id = cloud.label - 1
        if obj_id not in annotation.object_ids or obj_id not in scene.object_ids:
            continue
        T_cam_obj = annotation.T_cam_obj[annotation.object_ids.index(obj_id)]
        coll = collisions[scene.object_ids.index(obj_id)]

        def blocked(labels, used, lp_cam, R, depths, coll=coll):
            return coll[used].reshape(len(used), -1)

        out.append(object_sample(cloud, objects(obj_id), T_cam_obj, blocked, view, sample_cfg, model_cfg, rng,
                                 index=len(out)))
    return out


def generate_graspnet(root: str | Path, cfg: GraspNetDatagenConfig, out: str | Path, progress: bool = True) -> Path:
    """Converts ``cfg.scenes`` × ``cfg.anns`` of the GraspNet-1B download at ``root`` into shards in ``out``."""
    gn = GraspNetRoot(root)
    sample = {k: v for k, v in asdict(cfg.sample).items() if not (k in LEGACY_VALUES and v == LEGACY_VALUES[k])}
    params = {**{k: v for k, v in asdict(cfg).items() if k != "sample"}, "sample": sample,
              "root": str(Path(root).resolve())}
    params_hash = cache_key(GRASPNET_DATAGEN_VERSION, params)
    objects = _Objects(gn)
    order = {s: i for i, s in enumerate(cfg.scenes)}
    state: dict[int, tuple[GraspNetScene, list[np.ndarray]]] = {}

    def produce(view: int) -> list[ObjectSample]:
        scene_id, ann = divmod(view, NUM_ANNOTATIONS)
        if ann not in cfg.anns or scene_id not in order:
            return []
        if scene_id not in state:
            state.clear()
            scene = gn.scene(scene_id, cfg.camera)
            state[scene_id] = (scene, scene.collision_labels())
        scene, collisions = state[scene_id]
        return image_samples(scene, ann, view, cfg, objects, collisions)

    bounds = [(s * NUM_ANNOTATIONS + min(cfg.anns), s * NUM_ANNOTATIONS + max(cfg.anns) + 1) for s in cfg.scenes]
    return build_dataset(Path(out), params, params_hash, bounds, produce, progress)


def parse_scenes(text: str) -> tuple[int, ...]:
    """"0-99", "100,101", or a split name ("train", "test_seen", ...)."""
    try:
        return split_scene_ids(text)
    except ValueError:
        pass
    ids: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        ids.extend(range(int(lo), int(hi or lo) + 1))
    return tuple(ids)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.datagen.graspnet", description=__doc__.split("\n")[0])
    parser.add_argument("--root", required=True, help="GraspNet-1B download (models/, scenes/, grasp_label/, ...)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--scenes", default="train", help='"0-99", "0,5,7" or a split name (default: train)')
    parser.add_argument("--camera", default="realsense", choices=list(CAMERAS))
    parser.add_argument("--ann-stride", type=int, default=16, help="use annotations 0, s, 2s, ... (default 16)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    cfg = GraspNetDatagenConfig(parse_scenes(args.scenes), args.camera, tuple(range(0, NUM_ANNOTATIONS, args.ann_stride)),
                                args.seed, DatagenConfig().legacy())
    root = generate_graspnet(args.root, cfg, args.out, progress=not args.no_progress)
    print(f"{root}: written")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
