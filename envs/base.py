"""The closed-loop declutter env: observe → one grasp per step → outcome → re-observe (VGN/GIGA protocol).

Seeds. ``reset(seed=s)`` starts seed ``s`` at episode 0 (``options={"episode": k}`` jumps to episode k);
every later ``reset()`` without a seed moves on to the next episode of the same seed. Episode k of
seed s draws *all* its randomness from ``graspfom.seeding.EpisodeStreams(s, k)``: the object choice
and layout from ``.layout``, depth noise from ``.sensor`` (one Generator for the whole episode). The
sim is deterministic, so ``.physics`` is reserved (no physics perturbation in v0). A ``reset()``
before any seed draws ``s`` once from ``self.np_random`` (seeded by Gymnasium from OS entropy).

Episode. After a ``success`` the lifted object is removed; the scene then settles and is observed
again. Objects that leave the table or the workspace (knocked off, or left in the hand by a failed
attempt) are removed and counted as *lost*, never silently dropped. ``terminated`` when no object is
left on the table; ``truncated`` after ``max_consecutive_failures`` failures in a row (VGN: 2) or
``max_attempts`` attempts. Reward 1.0 for ``success``, else 0.0.

``info["timings"]`` is an :class:`envs.episode.Timings` mapping (stage → wall-clock seconds; two
compare equal when they time the same stages, so Gymnasium's determinism checks hold).

Info values keep one type per key (vector envs stack them): ``lifted_slot`` and ``graspnet_id`` are
-1 when there is none, ``lifted_name`` is ``""``, ``grasp_world`` is all zeros (not a pose) when the grasp
could not be posed. ``aimed_slot`` / ``aimed_name`` name the object the grasp aimed at (the one nearest its
centre before the hand moved; -1 / ``""`` when the row was unusable), whatever the outcome: what a failure
was a failure on.

Version history: v0 — initial release; recalibrated before any protocol was published (the Panda hand's
70 N grip, settling without sleep until the scene has been at rest for 0.2 s, see ``sim``). Published
results name a versioned protocol, which fixes the physics they were measured with.
"""

from __future__ import annotations

import os
import time
from typing import Any, ClassVar

import cv2
import gymnasium as gym
import numpy as np
from gymnasium.error import ResetNeeded

from assets.types import ObjectAsset
from envs import spaces as env_spaces
from envs.config import EnvConfig, config_from_kwargs
from envs.episode import EpisodeTracker, Timings
from envs.objects import ObjectPool, choose_objects, resolve_object_set
from graspfom.grasp import ROW_SIZE
from graspfom.seeding import EpisodeStreams
from sim import AttemptResult, Outcome, SimConfig, Simulator
from sim.camera import has_rendered

RESET_OPTIONS = ("episode",)
#: What ``reset`` / ``step`` return besides the reward and flags: the observation dict and the info dict.
Obs = dict[str, Any]
Info = dict[str, Any]

#: Set in a child process forked from a parent that had already rendered (see ``_note_fork``).
_FORKED_AFTER_RENDERING = False


def _note_fork() -> None:
    """Runs in every forked child: OpenGL (EGL / Mesa llvmpipe) state does not survive ``fork``.

    A renderer built from the inherited context hangs, so ``reset`` raises an actionable error instead.
    """
    global _FORKED_AFTER_RENDERING
    _FORKED_AFTER_RENDERING = has_rendered()


os.register_at_fork(after_in_child=_note_fork)


class GraspEnv(gym.Env):
    """Base class of every GraspFoM scene type; subclasses define the layout (and its settling).

    Args:
        render_mode: None, ``"rgb_array"`` (a third-person view) or ``"rgb_array_list"`` (every frame
            of the last attempt's motion plus the view after it; recording costs render time).
        **kwargs: the fields of the subclass's config (see :class:`envs.config.EnvConfig`), or
            ``config=`` a ready config. Unknown names raise ``ConfigError`` listing the valid ones.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "rgb_array_list"], "render_fps": 25}
    config_cls: ClassVar[type[EnvConfig]] = EnvConfig
    #: Whether ``_settle_scene``'s result may come from the settled-scene cache (its info must be str → float).
    settled_scenes_cacheable: ClassVar[bool] = True

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.config = config_from_kwargs(self.config_cls, kwargs)
        self._sim_base = self.config.sim_config()
        self.pool: ObjectPool = self._object_pool()
        self._extra_names = tuple(c.name for c in self._sim_base.extra_cameras)
        self.observation_space = env_spaces.observation_space(
            self._sim_base.camera, self._sim_base.extra_cameras, self.max_slots()
        )
        self.action_space = env_spaces.action_space()
        self._sim: Simulator | None = None
        self._assets: tuple[ObjectAsset, ...] = ()
        self._tracker: EpisodeTracker | None = None
        self._sensor_rng: np.random.Generator | None = None
        self._T_world_cam: np.ndarray | None = None
        self._seed: int | None = None
        self._episode = -1
        self._frames: list[np.ndarray] = []
        self._physics: str | None = None  # the scene's physics fingerprint (the scene cache's key), once

    # ------------------------------------------------------------------ subclass hooks
    def _object_pool(self) -> ObjectPool:
        pool = resolve_object_set(self.config.object_set)
        return pool.subset(self.config.objects) if self.config.objects is not None else pool

    def max_slots(self) -> int:
        """Most objects a scene of this env holds (the mask's upper bound)."""
        return len(self.config.objects) if self.config.objects is not None else self.config.num_objects

    def _episode_objects(self, rng: np.random.Generator) -> tuple[ObjectAsset, ...]:
        if self.config.objects is not None:
            return tuple(self.pool.get(n) for n in self.pool.names)
        return choose_objects(self.pool, self.config.num_objects, rng)

    def _layout(self, rng: np.random.Generator) -> tuple[tuple[ObjectAsset, ...], list[np.ndarray], dict]:
        """Objects, their initial ``T_world_obj`` and layout info, from the layout Generator."""
        raise NotImplementedError

    def _scene_config(self) -> SimConfig:
        return self._sim_base

    def _settle_scene(self, sim: Simulator) -> dict[str, float]:
        """Brings a fresh scene to rest; returns what settling measured."""
        return {"settle_speed": float(sim.settle(max_time=self.config.settle_time))}

    def _settled(self, assets: tuple[ObjectAsset, ...], poses: list[np.ndarray]) -> dict[str, float]:
        """Settles the fresh scene, or restores its settled state from the scene cache (``scene_cache``)."""
        if not (self.config.scene_cache and self.settled_scenes_cacheable):
            return self._settle_scene(self._sim)
        from envs import scene_cache

        if self._physics is None:
            from sim.fingerprint import physics_fingerprint

            self._physics = physics_fingerprint(self._scene_config())
        key = scene_cache.scene_key(type(self).__name__, assets, poses, self._physics, self._scene_config(),
                                    self.config.settle_time)
        info = scene_cache.load_settled(key, self._sim)
        if info is None:
            info = self._settle_scene(self._sim)
            scene_cache.save_settled(key, self._sim, info)
        return info

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Obs, Info]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: {list(RESET_OPTIONS)}")
        if seed is not None:
            self._seed, default_episode = int(seed), 0
        elif self._seed is None:
            self._seed, default_episode = int(self.np_random.integers(0, 2**31 - 1)), 0
        else:
            default_episode = self._episode + 1
        self._episode = int(options.get("episode", default_episode))
        streams = EpisodeStreams(self._seed, self._episode)

        if _FORKED_AFTER_RENDERING:
            raise RuntimeError(
                "this process was forked from one that had already rendered, and OpenGL does not survive fork; "
                "create async vector envs with gymnasium.make_vec(..., vectorization_mode='async', "
                "vector_kwargs={'context': 'spawn'}) (or 'forkserver')"
            )
        t0 = time.perf_counter()
        self._close_sim()
        assets, poses, layout_info = self._layout(streams.layout)
        self._assets = assets
        self._sim = Simulator(assets, poses, self._scene_config())
        t1 = time.perf_counter()
        layout_info.update(self._settled(assets, poses))
        t2 = time.perf_counter()
        self._tracker = EpisodeTracker(
            [(o.name, o.graspnet_id, o.com) for o in assets], self.config.workspace_size,
            self.config.max_consecutive_failures, self.config.max_attempts,
        )
        layout_info["pruned_slots"] = self._tracker.prune(self._sim)
        self._sensor_rng = streams.sensor
        obs = self._observe()
        t3 = time.perf_counter()
        self._frames = [self._render_view()] if self.render_mode == "rgb_array_list" else []
        info = {
            "seed": self._seed,
            "episode_index": self._episode,
            "layout": layout_info,
            "timings": Timings({"build": t1 - t0, "settle": t2 - t1, "observe": t3 - t2}),
        }
        info.update(self._tracker.info(self._sim))
        return obs, info

    def step(self, action: np.ndarray) -> tuple[Obs, float, bool, bool, Info]:
        if self._sim is None or self._tracker is None:
            raise ResetNeeded("call reset() before step()")
        if self._tracker.done:
            raise ResetNeeded("the episode has ended (terminated or truncated); call reset() before step()")
        grasp = np.asarray(action, dtype=np.float64)
        if grasp.shape != (ROW_SIZE,):
            raise ValueError(f"action must be one grasp row of shape ({ROW_SIZE},), got {grasp.shape}")
        record = self.render_mode == "rgb_array_list"
        t0 = time.perf_counter()
        result = self._sim.execute(grasp, self._T_world_cam, record=record)
        t1 = time.perf_counter()
        success = result.outcome is Outcome.SUCCESS
        if success and result.lifted_slot is not None:
            self._sim.remove_object(result.lifted_slot)
        speed = float(self._sim.settle(max_time=self.config.settle_time))
        t2 = time.perf_counter()
        lost = self._tracker.record(self._sim, success, result.lifted_slot)
        terminated, truncated = self._tracker.terminated, self._tracker.truncated
        obs = self._observe()
        t3 = time.perf_counter()
        if record:
            size = (self.config.render_width, self.config.render_height)
            self._frames.extend(
                f.copy() if f.shape[1::-1] == size else cv2.resize(f, size, interpolation=cv2.INTER_AREA)
                for f in result.frames
            )
            self._frames.append(self._render_view())
        reward = 1.0 if success else 0.0
        info = self._attempt_info(result, lost, speed, reward)
        info["timings"] = Timings({**info["timings"], "execute": t1 - t0, "settle": t2 - t1, "observe": t3 - t2,
                                   "step": t3 - t0})
        info.update({"seed": self._seed, "episode_index": self._episode})
        info.update(self._tracker.info(self._sim))
        return obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | list[np.ndarray] | None:
        if self.render_mode == "rgb_array":
            return self._render_view()
        if self.render_mode == "rgb_array_list":
            frames, self._frames = self._frames, []
            return frames
        return None

    def close(self) -> None:
        self._close_sim()
        super().close()

    # ------------------------------------------------------------------ ground truth for oracles
    @property
    def sim(self) -> Simulator:
        """The current scene's simulator (after ``reset``); for ground-truth oracles and tests."""
        if self._sim is None:
            raise ResetNeeded("the env has no scene yet; call reset() first")
        return self._sim

    @property
    def T_world_cam(self) -> np.ndarray:
        """(4, 4) pose of the camera of the last observation (actions are in its frame)."""
        if self._T_world_cam is None:
            raise ResetNeeded("the env has no observation yet; call reset() first")
        return self._T_world_cam.copy()

    @property
    def sim_config(self) -> SimConfig:
        """The ``SimConfig`` this env's attempts run with (robot, camera, noise, ``sim_options``); scene
        types may add scene-building fields (the pile's temporary walls) on top."""
        return self._sim_base

    @property
    def scene_assets(self) -> tuple[ObjectAsset, ...]:
        """The assets of the current scene, by slot."""
        return self._assets

    # ------------------------------------------------------------------ helpers
    def _observe(self) -> Obs:
        obs = self._sim.observe(self._sensor_rng)
        self._T_world_cam = np.array(obs.T_world_cam, dtype=np.float64, copy=True)
        return env_spaces.to_observation(obs, self._extra_names)

    def _render_view(self) -> np.ndarray:
        return np.array(self._sim.render_view(self.config.render_width, self.config.render_height), copy=True)

    def _attempt_info(self, result: AttemptResult, lost: list[int], speed: float, reward: float) -> dict[str, Any]:
        slot = result.lifted_slot
        asset = self._assets[slot] if slot is not None else None
        return {
            "outcome": result.outcome.value,
            "reason": str(result.reason),
            "lifted_slot": -1 if slot is None else int(slot),
            "graspnet_id": -1 if asset is None or asset.graspnet_id is None else int(asset.graspnet_id),
            "lifted_name": "" if asset is None else asset.name,
            "lifted_slots": tuple(int(s) for s in result.lifted_slots),
            "aimed_slot": -1 if result.aimed_slot is None else int(result.aimed_slot),
            "aimed_name": "" if result.aimed_slot is None else self._assets[result.aimed_slot].name,
            "reward_success": reward,
            "width_clipped": bool(result.width_clipped),
            "flipped": bool(result.flipped),
            "ik_residual": {k: (float(v[0]), float(v[1])) for k, v in result.ik_residual.items()},
            "grasp_world": np.zeros((4, 4)) if result.grasp_world is None
            else np.array(result.grasp_world, dtype=np.float64, copy=True),
            "lost_slots": list(lost),
            "settle_speed": speed,
            "timings": {f"sim_{k}": float(v) for k, v in result.timings.items()},
        }

    def _close_sim(self) -> None:
        if self._sim is not None:
            self._sim.close()
            self._sim = None
