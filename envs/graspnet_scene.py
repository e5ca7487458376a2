"""``GraspFoM-GraspNetScene-v0``: one GraspNet-1B scene at its annotated poses, seen from its camera.

Frames (graspnet-eval-spec §1.6): the XML pose ``M_j`` of annId ``a`` is ``T_cam_a_obj``; the table
frame is ``T_table_cam_a = cam0_wrt_table @ camera_poses[a]`` with the table top at z = 0. The world
is that table frame, shifted in x/y so the objects' mean origin sits on the workspace centre when
``recentre`` is True (the robot's reach is fixed around it):

    T_world_obj_j = T_world_table @ cam0_wrt_table @ camera_poses[a] @ M_j
    T_world_cam   = T_world_table @ cam0_wrt_table @ camera_poses[a]

The camera gets the scene's ``camK.npy`` (1280×720) scaled to ``width`` × ``height``. Physics then
settles the scene; ``info["layout"]["settle_displacement"]`` gives, per slot, how far each object
moved (translation [m], rotation [rad]) — annotated poses are not exactly at rest.

Version history: v0 — initial release.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from envs.base import GraspEnv
from envs.config import EnvConfig
from envs.objects import ObjectPool, resolve_object_set
from graspfom.errors import ConfigError
from graspfom.validation import check_choice, check_int
from graspfom.grasp import make_transform, orthonormalize, rotation_angle_between
from sim import CameraConfig, SimConfig, Simulator

NUM_SCENES = 190
NUM_ANNS = 256
CAMERAS = ("realsense", "kinect")
#: Hard-coded 1280×720 intrinsics of graspnetAPI (``utils.get_camera_intrinsic``), used without camK.npy.
DEFAULT_K = {"realsense": (927.17, 927.37, 651.32, 349.62), "kinect": (631.55, 631.21, 638.43, 366.50)}


@dataclass(frozen=True)
class GraspNetSceneConfig(EnvConfig):
    """:class:`EnvConfig` plus the scene to load.

    Attributes:
        graspnet_root: a GraspNet-1B download (``scenes/``, ``models/``); required.
        scene_id: 0..189. ann_id: 0..255 (which of the 256 camera poses).
        camera: ``"realsense"`` or ``"kinect"``.
        recentre: shift the scene in x/y so its objects sit on the workspace centre.
        object_set: None (default) loads just the scene's objects, ``"graspnet:<root>?ids=..."``; any
            other set works if it holds the scene's graspnet ids.
    """

    graspnet_root: str | None = None
    scene_id: int = 0
    ann_id: int = 0
    camera: str = "realsense"
    recentre: bool = True
    object_set: object = None

    def __post_init__(self) -> None:
        if self.graspnet_root is None:
            raise ConfigError("GraspNetScene-v0 needs `graspnet_root`, the folder of a GraspNet-1B download")
        if self.object_set is None:  # resolved against the scene's ids by the env
            object.__setattr__(self, "object_set", "graspnet")
        super().__post_init__()
        for name, n in (("scene_id", NUM_SCENES), ("ann_id", NUM_ANNS)):
            check_int("GraspNetSceneConfig", name, getattr(self, name), 0, n - 1)
        check_choice("GraspNetSceneConfig", "camera", self.camera, CAMERAS)

    @property
    def camera_dir(self) -> Path:
        return Path(self.graspnet_root) / "scenes" / f"scene_{int(self.scene_id):04d}" / self.camera


def _require(path: Path, what: str) -> Path:
    if not path.exists():
        raise FileNotFoundError(f"GraspNet-1B {what} not found: {path} (expected the dataset's layout)")
    return path


def read_annotation(path: Path) -> list[tuple[int, np.ndarray]]:
    """(obj_id, ``T_cam_obj`` (4, 4)) per ``<obj>`` of an annotation XML, children read by position."""
    objects = []
    for obj in ET.parse(_require(path, "annotation")).getroot().iter("obj"):
        children = list(obj)
        obj_id = int(children[0].text)
        pos = np.array([float(v) for v in children[3].text.split()])
        w, x, y, z = (float(v) for v in children[4].text.split())
        n = np.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / n, x / n, y / n, z / n
        R = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])
        objects.append((obj_id, make_transform(R, pos)))
    return objects


def _rigid(T: np.ndarray) -> np.ndarray:
    """Re-orthonormalises a float32-rounded dataset pose."""
    return make_transform(orthonormalize(T[:3, :3]), T[:3, 3])


class GraspNetSceneEnv(GraspEnv):
    """A GraspNet-1B scene; the declutter protocol of :class:`envs.base.GraspEnv`."""

    config_cls = GraspNetSceneConfig

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        self._scene = None
        super().__init__(render_mode=render_mode, **kwargs)

    def _load_scene(self) -> None:
        cfg = self.config
        if not Path(cfg.graspnet_root).is_dir():
            raise FileNotFoundError(f"`graspnet_root` {cfg.graspnet_root!r} is not a folder")
        cam_dir = _require(cfg.camera_dir, f"scene {cfg.scene_id} ({cfg.camera})")
        annotation = read_annotation(cam_dir / "annotations" / f"{int(cfg.ann_id):04d}.xml")
        camera_poses = np.load(_require(cam_dir / "camera_poses.npy", "camera_poses.npy"))
        T_table_cam = _rigid(np.load(_require(cam_dir / "cam0_wrt_table.npy", "cam0_wrt_table.npy"))
                             @ camera_poses[int(cfg.ann_id)])
        poses_table = [_rigid(T_table_cam @ M) for _, M in annotation]
        shift = np.eye(4)
        if cfg.recentre and poses_table:
            shift[:2, 3] = -np.mean([T[:2, 3] for T in poses_table], axis=0)
        K_path = cam_dir / "camK.npy"
        if K_path.exists():
            K = np.load(K_path)
            fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
        else:
            fx, fy, cx, cy = DEFAULT_K[cfg.camera]
        camera = CameraConfig(1280, 720, fx, fy, cx, cy, shift @ T_table_cam).scaled(cfg.width, cfg.height)
        self._scene = ([obj_id for obj_id, _ in annotation], [shift @ T for T in poses_table], camera)

    def _object_pool(self) -> ObjectPool:
        self._load_scene()
        ids = self._scene[0]
        spec = self.config.object_set
        if spec == "graspnet":
            spec = f"graspnet:{self.config.graspnet_root}?ids={','.join(str(i) for i in sorted(set(ids)))}"
        pool = resolve_object_set(spec)
        by_id = pool.graspnet_ids()
        missing = sorted(set(ids) - set(by_id))
        if missing:
            raise ConfigError(f"scene {self.config.scene_id} needs graspnet ids {missing}, which object_set "
                              f"{self.config.object_set!r} lacks; it has {sorted(by_id)}")
        self._scene_assets = tuple(pool.get(by_id[i]) for i in ids)
        return pool

    def max_slots(self) -> int:
        return len(self._scene[0])

    def _scene_config(self) -> SimConfig:
        return dataclasses.replace(self._sim_base, camera=self._scene[2])

    def _layout(self, rng: np.random.Generator):
        return self._scene_assets, list(self._scene[1]), {"scene_id": int(self.config.scene_id), "ann_id": int(self.config.ann_id)}

    settled_scenes_cacheable = False  # annotated poses barely move; its info holds per-slot displacements

    def _settle_scene(self, sim: Simulator) -> dict:
        before = [np.array(s.T_world_obj) for s in sim.object_states()]
        speed = float(sim.settle(max_time=self.config.settle_time))
        after = [np.array(s.T_world_obj) for s in sim.object_states()]
        moved = {
            slot: (float(np.linalg.norm(b[:3, 3] - a[:3, 3])), float(rotation_angle_between(b[:3, :3], a[:3, :3])))
            for slot, (b, a) in enumerate(zip(before, after))
        }
        return {"settle_speed": speed, "settle_displacement": moved}
