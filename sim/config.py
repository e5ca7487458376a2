"""Frozen configuration dataclasses of the simulator: camera, depth noise, scene and execution.

Every field is validated in ``__post_init__``; a bad value raises :class:`graspfom.errors.ConfigError`
naming the field, the value and what is allowed. Lengths in metres, times in seconds, forces in newtons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from graspfom.errors import ConfigError
from graspfom.grasp import look_rotation, make_transform
from graspfom.validation import check_choice, check_int, check_number

#: The robots a scene can hold: the Panda arm or the same hand floating on a mocap weld.
#: The Franka Hand's continuous grasping force [N] (Franka Emika, Franka Hand product data: 70 N continuous,
#: 140 N maximum): the default squeeze of each finger. Measured paired on 12 objects x 5 poses x 3 oracle grasps
#: (floating hand): 20 N lifted 86 % (20 slips, the heavy or off-centre grasps: power drill 27 %, sugar box and
#: mustard bottle 67 %), 70 N lifted 97 % (1 slip).
PANDA_HAND_FORCE = 70.0
#: Longest wait at the grasp pose for the hand to arrive before closing [s] (``SimConfig.arrive_timeout``): the
#: arm's slowest servo pole is kp / kv = 10 /s, so 0.6 s leaves e^-6 of an error at the end of the approach.
ARRIVE_TIMEOUT = 0.6
ROBOT_MODES = ("panda", "floating")


def look_at_camera(eye: tuple[float, float, float], target: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   up: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_cam`` of an OpenCV camera (x right, y down, z forward) at ``eye`` looking at ``target``.

    Shape (4, 4). ``up`` is the world direction that appears upward in the image.
    """
    eye_v = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye_v
    # look_rotation(x=z_forward, hint=-up) gives columns (z_fwd, y_down, z_fwd × y_down = -x_right).
    R = look_rotation(z, -np.asarray(up, dtype=np.float64))
    z_f, y_d = R[:, 0], R[:, 1]
    x_r = np.cross(y_d, z_f)
    return make_transform(np.stack([x_r, y_d, z_f], axis=-1), eye_v)


#: Default main camera: 0.6 m from the workspace centre, on the side opposite the robot, 60° down.
DEFAULT_T_WORLD_CAM = look_at_camera((0.30, 0.0, 0.52))


@dataclass(frozen=True, eq=False)
class CameraConfig:
    """A pinhole RGB-D camera fixed in the world (OpenCV convention).

    Defaults: GraspNet-1B's RealSense D435 intrinsics (1280×720) scaled to 640×360.

    Attributes:
        width, height: image size [px].
        fx, fy: focal lengths [px]; cx, cy: principal point [px] (0-indexed pixel centres).
        T_world_cam: (4, 4) camera pose, OpenCV axes (x right, y down, z forward).
        name: camera name; must be unique among the main and extra cameras.
        znear, zfar: clipping range [m]; depth outside it reads 0 (no return).
    """

    width: int = 640
    height: int = 360
    fx: float = 463.6
    fy: float = 463.6
    cx: float = 325.7
    cy: float = 174.8
    T_world_cam: np.ndarray = field(default_factory=lambda: DEFAULT_T_WORLD_CAM.copy())
    name: str = "main"
    znear: float = 0.05
    zfar: float = 3.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            check_int("CameraConfig", name, getattr(self, name), 16, 4096)
        for name in ("fx", "fy"):
            check_number("CameraConfig", name, getattr(self, name), 0.0, 1e5)
        for name, size in (("cx", self.width), ("cy", self.height)):
            check_number("CameraConfig", name, getattr(self, name), 0.0, size, low_inclusive=True,
                         high_inclusive=True)
        check_number("CameraConfig", "znear", self.znear, 0.0, 1.0)
        check_number("CameraConfig", "zfar", self.zfar, 0.0, 100.0)
        if self.zfar <= self.znear:
            raise ConfigError(f"CameraConfig.zfar must exceed znear ({self.znear}), got {self.zfar!r}")
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ConfigError(f"CameraConfig.name must be an identifier string, got {self.name!r}")
        T = np.array(self.T_world_cam, dtype=np.float64, copy=True)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ConfigError(f"CameraConfig.T_world_cam must be a finite (4, 4) matrix, got shape {T.shape}")
        R = T[:3, :3]
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0 or np.abs(T[3] - [0, 0, 0, 1]).max() > 0:
            raise ConfigError("CameraConfig.T_world_cam must be a rigid transform (orthonormal R, last row 0 0 0 1)")
        T.setflags(write=False)
        object.__setattr__(self, "T_world_cam", T)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    def _key(self) -> tuple:
        return (self.width, self.height, float(self.fx), float(self.fy), float(self.cx), float(self.cy),
                self.T_world_cam.tobytes(), self.name, float(self.znear), float(self.zfar))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, CameraConfig) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def as_dict(self) -> dict:
        """JSON-able description (for config hashes and logs)."""
        return {"width": self.width, "height": self.height, "fx": float(self.fx), "fy": float(self.fy),
                "cx": float(self.cx), "cy": float(self.cy), "T_world_cam": self.T_world_cam.tolist(),
                "name": self.name, "znear": float(self.znear), "zfar": float(self.zfar)}

    @property
    def intrinsics(self) -> np.ndarray:
        """K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], float64 (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> "CameraConfig":
        """The same camera at another resolution (intrinsics scaled per axis)."""
        sx, sy = width / self.width, height / self.height
        return CameraConfig(width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                            (self.cy + 0.5) * sy - 0.5, self.T_world_cam, self.name, self.znear, self.zfar)


@dataclass(frozen=True)
class DepthNoise:
    """GIGA / Dex-Net style depth corruption, drawn from the *sensor* Generator.

    ``z' = z · g + n`` with ``g ~ Gamma(k, 1/k)`` (mean 1; off when ``gamma_shape`` is None) and
    ``n ~ N(0, sigma_m²)``; then each valid pixel is dropped to 0 with probability ``dropout``.

    Attributes:
        sigma_m: additive Gaussian standard deviation [m].
        dropout: per-pixel probability of no return, in [0, 1).
        gamma_shape: shape k of the multiplicative Gamma noise (GIGA uses 1000), or None.
    """

    sigma_m: float = 0.001
    dropout: float = 0.0
    gamma_shape: float | None = 1000.0

    def __post_init__(self) -> None:
        check_number("DepthNoise", "sigma_m", self.sigma_m, 0.0, 0.1, low_inclusive=True, high_inclusive=True)
        check_number("DepthNoise", "dropout", self.dropout, 0.0, 1.0, low_inclusive=True)
        if self.gamma_shape is not None:
            check_number("DepthNoise", "gamma_shape", self.gamma_shape, 0.0, 1e9)


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a scene and an attempt, apart from the objects.

    Attributes:
        robot: ``"panda"`` (7-DoF arm, IK, reachability) or ``"floating"`` (the same hand on a mocap weld).
        timestep: physics step [s].
        camera: the main RGB-D camera; extra_cameras: further views (unique names).
        depth_noise: None (exact depth, default) or a :class:`DepthNoise`.
        walls: None, or ``(half_x, half_y, height, (cx, cy))`` of a temporary box around the pile [m].
        lift_height: lift after closing [m]; hold_time: hold at the top [s]; shake: shake after holding.
        tug: the stricter test of Isaac-based labellers (GraspDataGen): after the hold (and shake), the held
            object is pulled with 1 g × its mass for 0.5 s in each of 5 directions (up, and tilted upward
            towards ±x and ±y); the attempt succeeds only if the object is still between the fingers
            (:data:`sim.execute.TUG_DIRECTIONS`). Off by default (the default test is lift + hold).
        success_height: rise above the start an object needs to count as lifted [m].
        grip_force: bounded squeeze force of each finger [N] (default: the Panda hand's, :data:`PANDA_HAND_FORCE`).
        width_margin: extra opening beyond the grasp width before the approach [m].
        pregrasp_distance: stand-off along the approach axis before moving in [m].
        arrive_timeout: longest wait at the grasp pose, after the approach, for the hand to reach it before
            the fingers close [s] (:data:`ARRIVE_TIMEOUT`, the ``arrive`` stage of :mod:`sim.execute`).
            0 closes at once, as every attempt did before the arrival wait: the arm was then up to 1 cm short.
        collision_force: normal force [N] of a robot-scene contact, before the fingers close, that voids the attempt.
        ik_pos_tol, ik_rot_tol: IK residual above which a pose is ``unreachable`` [m], [rad].
        noslip_iterations: MuJoCo noslip solver iterations from closing to the end of the hold/shake
            (removes creep in held objects; off otherwise, as it doubles the step cost in clutter).
        settle_tol: object speed below which the scene is at rest [m/s].
        sleep: MuJoCo island sleeping. An object (with what rests on it) whose velocities stay below 1 mm/s
            (``mjOption.sleep_tolerance`` 1e-3, weighted by each dof's length) for 10 steps stops being
            integrated until an awake body touches it, its pose is set, or a force is applied. The arm never
            sleeps. It leaves resting objects where they are and cuts the step cost of an attempt in a resting
            pile by ~2.5x; ``False`` integrates every object every step.
    """

    robot: str = "panda"
    timestep: float = 0.002
    camera: CameraConfig = field(default_factory=CameraConfig)
    extra_cameras: tuple[CameraConfig, ...] = ()
    depth_noise: DepthNoise | None = None
    walls: tuple | None = None
    lift_height: float = 0.15
    hold_time: float = 1.0
    shake: bool = False
    tug: bool = False
    success_height: float = 0.10
    grip_force: float = PANDA_HAND_FORCE
    width_margin: float = 0.02
    pregrasp_distance: float = 0.10
    arrive_timeout: float = ARRIVE_TIMEOUT
    collision_force: float = 30.0
    ik_pos_tol: float = 0.002
    ik_rot_tol: float = math.radians(1.0)
    noslip_iterations: int = 2
    settle_tol: float = 0.005
    sleep: bool = True

    def __post_init__(self) -> None:
        check_choice("SimConfig", "robot", self.robot, ROBOT_MODES)
        check_number("SimConfig", "timestep", self.timestep, 0.0, 0.02)
        if not isinstance(self.camera, CameraConfig):
            raise ConfigError(f"SimConfig.camera must be a CameraConfig, got {type(self.camera).__name__}")
        extra = tuple(self.extra_cameras)
        if not all(isinstance(c, CameraConfig) for c in extra):
            raise ConfigError("SimConfig.extra_cameras must hold CameraConfig instances only")
        names = [self.camera.name] + [c.name for c in extra]
        if len(set(names)) != len(names):
            raise ConfigError(f"SimConfig camera names must be unique, got {names}")
        object.__setattr__(self, "extra_cameras", extra)
        if self.depth_noise is not None and not isinstance(self.depth_noise, DepthNoise):
            raise ConfigError(f"SimConfig.depth_noise must be None or a DepthNoise, got {self.depth_noise!r}")
        if self.walls is not None:
            object.__setattr__(self, "walls", _check_walls(self.walls))
        for name in ("lift_height", "success_height", "width_margin", "pregrasp_distance", "collision_force",
                     "ik_pos_tol", "ik_rot_tol", "settle_tol"):
            check_number("SimConfig", name, getattr(self, name), low=0.0)
        check_number("SimConfig", "grip_force", self.grip_force, 0.0, 200.0, high_inclusive=True)
        check_number("SimConfig", "hold_time", self.hold_time, low=0.0, low_inclusive=True)
        check_number("SimConfig", "arrive_timeout", self.arrive_timeout, 0.0, 5.0, low_inclusive=True,
                     high_inclusive=True)
        if self.success_height > self.lift_height:
            raise ConfigError(f"SimConfig.success_height must not exceed lift_height ({self.lift_height}), got "
                              f"{self.success_height!r}")
        for name in ("shake", "tug", "sleep"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"SimConfig.{name} must be a bool, got {getattr(self, name)!r}")
        check_int("SimConfig", "noslip_iterations", self.noslip_iterations, 0, 50)

    def as_dict(self) -> dict:
        """JSON-able description of every field (for config hashes and logs)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, CameraConfig):
                v = v.as_dict()
            elif f.name == "extra_cameras":
                v = [c.as_dict() for c in v]
            elif isinstance(v, DepthNoise):
                v = {"sigma_m": v.sigma_m, "dropout": v.dropout, "gamma_shape": v.gamma_shape}
            elif f.name == "walls" and v is not None:
                v = [v[0], v[1], v[2], list(v[3])]
            out[f.name] = v
        return out

    @property
    def cameras(self) -> tuple[CameraConfig, ...]:
        """The main camera followed by the extra ones."""
        return (self.camera,) + self.extra_cameras


def _check_walls(walls: tuple) -> tuple[float, float, float, tuple[float, float]]:
    try:
        hx, hy, h, centre = walls
        cx, cy = (float(c) for c in centre)
    except (TypeError, ValueError):
        raise ConfigError(f"SimConfig.walls must be (half_x, half_y, height, (cx, cy)), got {walls!r}") from None
    for name, v in (("half_x", hx), ("half_y", hy), ("height", h)):
        check_number("SimConfig.walls", name, v, 0.0, 2.0)
    for name, v in (("cx", cx), ("cy", cy)):
        check_number("SimConfig.walls", name, v)
    return (float(hx), float(hy), float(h), (cx, cy))
