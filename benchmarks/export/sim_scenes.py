"""The scenes of a sweep as a GraspNet-1B-layout dataset, so a GraspNet-trained model runs on them unchanged.

    export_scenes(ExportConfig(env_id="GraspFoM-Clutter-v0", episodes=20, seed=0), "runs/export")
    # python -m benchmarks.cli export --env GraspFoM-Clutter-v0 --episodes 20 --seed 0 --out runs/export

Episode k of seed s (the scene every sweep with that seed starts episode k from) becomes
``scenes/scene_%04d`` with scene id k, holding **one image, annId 0: the episode's first observation**
(later observations depend on the policy's grasps, so they are not part of the scene). Objects keep
their real GraspNet-1B id where they have one (the default YCB set: all of them); an object without
one gets ``88 + i``, i its rank in the sorted names of the object set's objects without an id, so ids
are the same in every export of that set. ``export.json`` lists the mapping (id → name), and per scene
the seed, episode and objects. ``models/%03d/`` hold the *simulated* meshes and their SDFs — the XML
poses refer to them (they are not GraspNet's scans). The camera folder is ``realsense`` unless told
otherwise; the default sim camera scaled to 1280×720 (``--env-kwarg width=1280 --env-kwarg height=720``)
has RealSense-like intrinsics (fx 927.2 px). The table frame is the world (table top z = 0).

Score a model's predictions on it (``dump/scene_%04d/<camera>/0000.npy``) with
``python -m benchmarks.cli eval-graspnet --root OUT --dump DUMP --scenes 0-19 --images 1``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np

from assets.graspnet_dataset import CAMERAS, DEPTH_SCALE, NUM_OBJECTS
from benchmarks.export.graspnet_layout import GraspNetImage, write_camera, write_image, write_model, write_scene_objects
from envs.objects import ObjectPool
from graspfom.grasp import invert_transform
from graspfom.validation import check_choice, check_int

#: Scene ids GraspNet-1B's tools accept (0..189): at most this many episodes per export.
MAX_SCENES = 190


@dataclass(frozen=True)
class ExportConfig:
    """Attributes:
    env_id: a registered GraspFoM env id. env_kwargs: its ``gymnasium.make`` kwargs.
    episodes: episodes 0..episodes−1 of ``seed`` become scenes 0..episodes−1 (at most 190).
    seed: the sweep seed whose scenes are exported.
    camera: the camera folder name (``realsense`` or ``kinect``; the images are the sim camera's either way).
    """

    env_id: str = "GraspFoM-Clutter-v0"
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    episodes: int = 10
    seed: int = 0
    camera: str = "realsense"

    def __post_init__(self) -> None:
        check_int("ExportConfig", "episodes", self.episodes, minimum=1, maximum=MAX_SCENES)
        check_int("ExportConfig", "seed", self.seed, minimum=0)
        check_choice("ExportConfig", "camera", self.camera, CAMERAS)
        object.__setattr__(self, "env_kwargs", dict(self.env_kwargs))


def export_object_ids(pool: ObjectPool) -> dict[str, int]:
    """Object name → exported id: its GraspNet-1B id, else 88 + its rank among the set's id-less names."""
    ids = {name: int(i) for i, name in pool.graspnet_ids().items()}
    without = sorted(n for n in pool.names if n not in ids)
    ids.update({name: NUM_OBJECTS + rank for rank, name in enumerate(without)})
    return ids


def _image(obs: Mapping[str, np.ndarray], info: Mapping[str, Any], names: tuple[str, ...],
           ids: Mapping[str, int]) -> tuple[GraspNetImage, list[int]]:
    """The GraspNet image of an observation and the scene slots it shows (objects not removed)."""
    present = [slot for slot, o in sorted(info["objects"].items()) if not o["removed"]]
    T_cam_world = invert_transform(np.asarray(obs["T_world_cam"], dtype=np.float64))
    mask = np.asarray(obs["mask"], dtype=np.int64)
    lut = np.full(max(len(names), int(mask.max(initial=0))) + 1, -1, dtype=np.int64)
    for slot in present:
        lut[slot + 1] = ids[names[slot]]
    image = GraspNetImage(
        rgb=np.asarray(obs["rgb"]), depth=np.asarray(obs["depth"]), object_mask=lut[mask],
        intrinsics=np.asarray(obs["intrinsics"], dtype=np.float64),
        object_ids=tuple(ids[names[s]] for s in present), object_names=tuple(names[s] for s in present),
        T_cam_obj=np.stack([T_cam_world @ np.asarray(info["objects"][s]["T_world_obj"]) for s in present])
        if present else np.zeros((0, 4, 4)))
    return image, present


def export_scenes(config: ExportConfig, out: str | Path,
                  on_scene: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Writes the dataset into ``out`` and returns the manifest also written to ``out/export.json``."""
    import graspfom  # noqa: F401  (registers the env ids)

    out = Path(out)
    env = gym.make(config.env_id, **config.env_kwargs)
    try:
        base = env.unwrapped
        ids = export_object_ids(base.pool)
        models: dict[int, str] = {}
        scenes = []
        for k in range(config.episodes):
            obs, info = env.reset(seed=config.seed, options={"episode": k})
            names = tuple(a.name for a in base.scene_assets)
            image, present = _image(obs, info, names, ids)
            write_scene_objects(out, k, image.object_ids)
            write_camera(out, k, config.camera, image.intrinsics, np.asarray(obs["T_world_cam"], np.float64)[None])
            write_image(out, k, config.camera, 0, image)
            for slot in present:
                if ids[names[slot]] not in models:
                    models[ids[names[slot]]] = names[slot]
                    write_model(out, ids[names[slot]], base.scene_assets[slot])
            scenes.append({"scene_id": k, "seed": config.seed, "episode": k, "objects": list(image.object_ids)})
            if on_scene is not None:
                on_scene(k)
    finally:
        env.close()
    manifest = {
        "format": "GraspNet-1B layout, one image (annId 0) per scene: the episode's first observation",
        "config": asdict(config), "camera": config.camera, "depth_scale": DEPTH_SCALE,
        "objects": {str(i): {"name": n, "graspnet_id": i < NUM_OBJECTS} for i, n in sorted(models.items())},
        "scenes": scenes,
        "evaluate": f"python -m benchmarks.cli eval-graspnet --root {out} --dump DUMP --camera {config.camera} "
                    f"--scenes 0-{config.episodes - 1} --images 1",
    }
    (out / "export.json").write_text(json.dumps(manifest, indent=2, default=str))
    return manifest
