"""Env configuration: one frozen dataclass per scene type, built from ``gymnasium.make`` kwargs.

Every id accepts the fields of :class:`EnvConfig` as keyword arguments; scene types add their own
fields by subclassing it (``GraspNetSceneConfig``). ``config_from_kwargs`` rejects an unknown
keyword with the list of valid ones, so a typo fixes itself from the message.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from graspfom.errors import ConfigError
from graspfom.validation import check_choice, check_int, check_number
from assets.types import ObjectAsset
from sim import CameraConfig, DepthNoise, SimConfig
from sim.config import ROBOT_MODES


@dataclass(frozen=True)
class EnvConfig:
    """Options shared by every GraspFoM env id (pass them to ``gymnasium.make`` as kwargs).

    Attributes:
        object_set: an object-set string of ``assets.load_object_set`` (``"ycb"``, ``"ycb:novel"``,
            ``"graspnet:<root>"``, ``"dir:<path>"``, ...) or a sequence of ``assets.types.ObjectAsset``.
        objects: exact object names to use (in this order, no sampling); None samples from the set.
        num_objects: objects per scene when sampling (VGN/GIGA use 5). Ignored when ``objects`` is set.
        robot: ``"panda"`` (7-DoF arm + mink IK) or ``"floating"`` (hand only, as VGN/GIGA).
        width, height: camera resolution [px]; intrinsics are the default ones scaled to it.
        T_world_cam: (4, 4) OpenCV camera pose in the world, or None for the sim's default view.
        depth_noise: None (off), a ``sim.DepthNoise`` or ``(sigma_m, dropout)`` (Gaussian + dropout,
            no Gamma term), drawn from the episode's *sensor* stream.
        render_width, render_height: third-person ``render()`` resolution [px].
        max_consecutive_failures: truncate after this many failed attempts in a row (VGN: 2).
        max_attempts: truncate after this many attempts in total; None = no cap beyond the rule above.
        workspace_size: side of the square workspace centred on the world origin [m] (VGN: 0.30).
            An object whose centre leaves it, or that leaves the table, is counted as lost.
        settle_time: longest simulated time [s] a settle may take after layout and after each attempt.
        sim_options: extra ``sim.SimConfig`` fields (``lift_height``, ``shake``, ``timestep``, ...).
        scene_cache: restore each laid-out scene's settled state from the cache when it was settled before
            (by any policy; :mod:`envs.scene_cache`) instead of settling again. The rows are identical either
            way; False always settles.
    """

    object_set: str | Sequence[ObjectAsset] = "ycb"
    objects: tuple[str, ...] | None = None
    num_objects: int = 5
    robot: str = "panda"
    width: int = 640
    height: int = 360
    T_world_cam: np.ndarray | None = None
    depth_noise: DepthNoise | tuple[float, float] | None = None
    render_width: int = 640
    render_height: int = 480
    max_consecutive_failures: int = 2
    max_attempts: int | None = None
    workspace_size: float = 0.30
    settle_time: float = 2.0
    sim_options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    scene_cache: bool = True

    def __post_init__(self) -> None:
        owner = type(self).__name__
        if not isinstance(self.object_set, str):
            if not isinstance(self.object_set, Sequence) or not self.object_set:
                raise ConfigError(
                    f"{owner}.object_set must be a set string (e.g. 'ycb') or a non-empty sequence of ObjectAsset, "
                    f"got {type(self.object_set).__name__}"
                )
            object.__setattr__(self, "object_set", tuple(self.object_set))
        if self.objects is not None:
            if isinstance(self.objects, str) or not all(isinstance(n, str) for n in self.objects):
                raise ConfigError(f"{owner}.objects must be a list of object names, got {self.objects!r}")
            if not self.objects:
                raise ConfigError(f"{owner}.objects must name at least one object (or be None to sample), got []")
            object.__setattr__(self, "objects", tuple(self.objects))
        check_int(owner, "num_objects", self.num_objects, minimum=1)
        check_choice(owner, "robot", self.robot, ROBOT_MODES)
        for name in ("width", "height", "render_width", "render_height"):
            check_int(owner, name, getattr(self, name), minimum=8)
        if self.T_world_cam is not None:
            T = np.array(self.T_world_cam, dtype=np.float64)
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                raise ConfigError(f"{owner}.T_world_cam must be a finite (4, 4) pose, got shape {T.shape}")
            T.setflags(write=False)
            object.__setattr__(self, "T_world_cam", T)
        if self.depth_noise is not None and not isinstance(self.depth_noise, DepthNoise):
            try:
                sigma, dropout = self.depth_noise
            except (TypeError, ValueError):
                raise ConfigError(
                    f"{owner}.depth_noise must be None, a DepthNoise or (sigma_m, dropout), got {self.depth_noise!r}"
                ) from None
            object.__setattr__(self, "depth_noise", DepthNoise(float(sigma), float(dropout), gamma_shape=None))
        check_int(owner, "max_consecutive_failures", self.max_consecutive_failures, minimum=1)
        if self.max_attempts is not None:
            check_int(owner, "max_attempts", self.max_attempts, minimum=1)
        check_number(owner, "workspace_size", self.workspace_size, low=0.0)
        check_number(owner, "settle_time", self.settle_time, low=0.0)
        if not isinstance(self.scene_cache, bool):
            raise ConfigError(f"{owner}.scene_cache must be True or False, got {self.scene_cache!r}")
        if not isinstance(self.sim_options, Mapping):
            raise ConfigError(f"{owner}.sim_options must be a mapping of SimConfig fields, got {self.sim_options!r}")
        object.__setattr__(self, "sim_options", dict(self.sim_options))

    def camera_config(self) -> CameraConfig:
        """The main camera: the sim's default view (or ``T_world_cam``) at ``width`` × ``height``."""
        camera = CameraConfig() if self.T_world_cam is None else CameraConfig(T_world_cam=self.T_world_cam)
        return camera.scaled(self.width, self.height)

    def sim_config(self, **overrides: Any) -> SimConfig:
        """The ``SimConfig`` of this env: robot, camera, noise, then ``sim_options``, then ``overrides``."""
        fields = {"robot": self.robot, "camera": self.camera_config(), "depth_noise": self.depth_noise}
        fields.update(self.sim_options)
        fields.update(overrides)
        try:
            return SimConfig(**fields)
        except TypeError as e:
            valid = sorted(f.name for f in dataclasses.fields(SimConfig))
            raise ConfigError(f"bad `sim_options` {sorted(self.sim_options)}: {e}; valid SimConfig fields: {valid}") from None


ConfigT = TypeVar("ConfigT", bound=EnvConfig)


def valid_kwargs(config_cls: type[EnvConfig]) -> list[str]:
    """The keyword names ``gymnasium.make`` accepts for an env configured by ``config_cls``."""
    return sorted(f.name for f in dataclasses.fields(config_cls)) + ["config", "render_mode"]


def config_from_kwargs(config_cls: type[ConfigT], kwargs: Mapping[str, Any]) -> ConfigT:
    """Builds ``config_cls`` from make kwargs; ``config=`` may pass a ready instance to override.

    Raises:
        ConfigError: an unknown keyword (the message lists the valid ones) or a bad value.
    """
    kwargs = dict(kwargs)
    base = kwargs.pop("config", None)
    names = {f.name for f in dataclasses.fields(config_cls)}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise ConfigError(
            f"unknown keyword argument(s) {unknown} for {config_cls.__name__}; valid: {valid_kwargs(config_cls)}"
        )
    if base is None:
        return config_cls(**kwargs)
    if not isinstance(base, config_cls):
        raise ConfigError(f"`config` must be a {config_cls.__name__}, got {type(base).__name__}")
    return dataclasses.replace(base, **kwargs)
