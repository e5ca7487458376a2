"""What each rendered training view shows — scene type, objects, depth noise, camera — and the env that renders it.

View k of a :class:`~benchmarks.datagen.config.DatagenConfig` is episode k of ``cfg.seed`` in the env of its
:class:`ViewPlan`, drawn from its own generator ``default_rng([seed, k, PLAN_STREAM])`` (the env's episode
streams are untouched): scene ``cfg.scenes[k % len(scenes)]``; with probability ``procedural_fraction`` the
objects of ``procedural:<s>`` (s uniform in 1..``procedural_seeds``) instead of ``cfg.object_set``; with
probability ``noise_fraction`` GIGA-style depth noise (``sim.DepthNoise()``: Gamma(1000) gain, 1 mm Gaussian);
the camera jittered around the env's default (``camera="jitter"``) or one of ``cameras`` fixed poses
(``"cycle"``, v1). :class:`ViewEnvs` builds the env of a plan, sharing every object set's built assets between
envs so no mesh is loaded twice in a process.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from benchmarks.datagen.config import DatagenConfig
from sim import CameraConfig, DepthNoise, look_at_camera

#: Stream id of the view plan's generator.
PLAN_STREAM = 7
ENV_IDS = {"pile": "GraspFoM-Clutter-v0", "packed": "GraspFoM-Packed-v0"}
#: Height [m] of the point the default camera is taken to look at (the middle of a pile).
TARGET_HEIGHT = 0.03


@dataclass(frozen=True)
class ViewPlan:
    """Attributes: scene ("pile" / "packed"), object_set (set string), noise (depth noise on),
    T_world_cam (OpenCV camera pose, or None for the env's default view)."""

    scene: str
    object_set: str
    noise: bool
    T_world_cam: np.ndarray | None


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


def jittered_camera(rng: np.random.Generator, position_sigma: float, target_sigma: float) -> np.ndarray:
    """The default camera (``sim.CameraConfig()``) with its eye and its look-at point (where its optical axis
    meets the plane z = :data:`TARGET_HEIGHT`) moved by N(0, σ²) per axis [m]."""
    T = CameraConfig().T_world_cam
    eye, forward = T[:3, 3], T[:3, 2]
    target = eye + forward * (TARGET_HEIGHT - eye[2]) / forward[2]
    return look_at_camera(eye + rng.normal(scale=position_sigma, size=3), target + rng.normal(scale=target_sigma, size=3))


def view_plan(cfg: DatagenConfig, view: int) -> ViewPlan:
    """The plan of view ``view`` (module docstring)."""
    rng = np.random.default_rng([cfg.seed, view, PLAN_STREAM])
    procedural = rng.random() < cfg.procedural_fraction
    seed = 1 + int(rng.integers(cfg.procedural_seeds))
    noise = bool(rng.random() < cfg.noise_fraction)
    if cfg.camera == "jitter":
        T = jittered_camera(rng, cfg.camera_jitter, cfg.target_jitter)
    else:
        T = camera_poses(cfg.cameras)[view % cfg.cameras]
    return ViewPlan(cfg.scenes[view % len(cfg.scenes)], f"procedural:{seed}" if procedural else cfg.object_set,
                    noise, T)


class ViewEnvs:
    """Builds the env of each :class:`ViewPlan` (one open at a time), the object sets' assets built once."""

    def __init__(self, cfg: DatagenConfig) -> None:
        self.cfg = cfg
        self._sets: dict[str, tuple[Any, ...]] = {}
        self._env: gym.Env | None = None

    def assets(self, object_set: str) -> tuple[Any, ...]:
        """Every asset of ``object_set`` (or of ``cfg.objects`` in it), built on first use."""
        if object_set not in self._sets:
            from envs.objects import resolve_object_set

            pool = resolve_object_set(object_set)
            self._sets[object_set] = tuple(pool.get(n) for n in self._names(object_set, pool.names))
        return self._sets[object_set]

    def _names(self, object_set: str, names: tuple[str, ...]) -> tuple[str, ...]:
        return self.cfg.objects if self.cfg.objects is not None and object_set == self.cfg.object_set else names

    def env(self, plan: ViewPlan) -> gym.Env:
        """A fresh env rendering ``plan`` (the previous one is closed)."""
        import gymnasium

        import graspfom  # noqa: F401  (registers the env ids)

        self.close()
        cfg = self.cfg
        kwargs: dict[str, Any] = dict(object_set=self.assets(plan.object_set), num_objects=cfg.num_objects,
                                      width=cfg.width, height=cfg.height, robot=cfg.robot)
        if self.cfg.objects is not None and plan.object_set == self.cfg.object_set:
            kwargs["objects"] = self.cfg.objects  # every listed object in every scene, as v1
        if plan.T_world_cam is not None:
            kwargs["T_world_cam"] = plan.T_world_cam
        if plan.noise:
            kwargs["depth_noise"] = DepthNoise()
        self._env = gymnasium.make(ENV_IDS[plan.scene], **kwargs)
        return self._env

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None
