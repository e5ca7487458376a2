"""Moving the hand: the Panda arm (IK waypoints → joint servos) or the floating hand (mocap weld).

Both drivers expose the same operations so the execution stages (``sim.execute``) are shared:

- ``plan(targets)``: waypoint references for a list of ``T_world_tcp`` poses and their residuals;
- ``reference(refs, s)``: the reference at path parameter s ∈ [0, 1] (piecewise linear through refs);
- ``apply(ref)``: writes the reference to the actuators (arm) or the mocap body (floating);
- ``tcp_target(ref)``: the tcp pose a reference stands for (forward kinematics for the arm);
- ``park()``: puts the hand out of the camera's view (teleport; velocities zeroed).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from graspfom.grasp import rotation_angle_between
from sim.ik import PandaIK, default_seeds, shared_ik
from sim.robot import ARM_JOINTS, FINGER_JOINTS, PANDA_DQ_MAX, PARK_Q
from sim.scene import FLOATING_PARK


def _mat2quat(R: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return q


def _slerp(R0: np.ndarray, R1: np.ndarray, s: float) -> np.ndarray:
    q0, q1 = _mat2quat(R0), _mat2quat(R1)
    if q0 @ q1 < 0:
        q1 = -q1
    dot = float(np.clip(q0 @ q1, -1.0, 1.0))
    if dot > 0.9995:
        q = q0 + s * (q1 - q0)
    else:
        th = math.acos(dot)
        q = (math.sin((1 - s) * th) * q0 + math.sin(s * th) * q1) / math.sin(th)
    q /= np.linalg.norm(q)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


class HandDriver:
    """Shared parts: the tcp site, finger joints, the gripper actuator."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model, self.data = model, data
        self.tcp_site = model.site("tcp").id
        self.finger_qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in FINGER_JOINTS])
        self.finger_dadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in FINGER_JOINTS])
        self.gripper_act = model.actuator("gripper").id
        self.hand_body = model.body("hand").id

    def tcp_pose(self) -> np.ndarray:
        """Current ``T_world_tcp`` (4, 4) of the simulated hand."""
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[self.tcp_site].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[self.tcp_site]
        return T

    def set_gripper(self, half_opening: float) -> None:
        """Commands the half opening [m] (negative = squeeze past closed)."""
        self.data.ctrl[self.gripper_act] = half_opening

    def opening(self) -> float:
        """Distance between the inner finger faces [m]."""
        return float(self.data.qpos[self.finger_qadr].sum())

    def set_fingers(self, half_opening: float) -> None:
        """Teleports both fingers to ``half_opening`` and commands it."""
        self.data.qpos[self.finger_qadr] = half_opening
        self.data.qvel[self.finger_dadr] = 0.0
        self.set_gripper(half_opening)


def plan_joint_refs(ik: PandaIK, targets: list[np.ndarray], q_start: np.ndarray | None, pos_tol: float,
                    rot_tol: float) -> tuple[list[np.ndarray], list[tuple[float, float]]]:
    """The arm's plan of ``targets`` (``T_world_tcp``, in order), each IK seeded with the previous solution
    (the first with :func:`sim.ik.default_seeds` of ``q_start``); returns (7,) joint refs and residuals.
    Kinematics only (the IK model holds the robot and the table), so the same targets always plan the same."""
    refs, res = [], []
    q_prev = q_start
    for T in targets:
        r = ik.solve_robust(T, default_seeds(q_prev), pos_tol, rot_tol)
        refs.append(r.q)
        res.append((r.pos_err, r.rot_err))
        q_prev = r.q
    return refs, res


class ArmDriver(HandDriver):
    """Panda arm: references are (7,) joint angles tracked by the position servos."""

    is_arm = True

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().__init__(model, data)
        self.qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in ARM_JOINTS])
        self.dadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in ARM_JOINTS])
        self.act = np.array([model.actuator(j).id for j in ARM_JOINTS])
        self.ik = shared_ik()

    def current(self) -> np.ndarray:
        return self.data.qpos[self.qadr].copy()

    def plan(self, targets: list[np.ndarray], q_start: np.ndarray | None, pos_tol: float,
             rot_tol: float) -> tuple[list[np.ndarray], list[tuple[float, float]]]:
        """IK of each target in order, each seeded with the previous solution; returns refs, residuals."""
        return plan_joint_refs(self.ik, targets, q_start, pos_tol, rot_tol)

    def reference(self, refs: list[np.ndarray], s: float) -> np.ndarray:
        x = min(max(s, 0.0), 1.0) * (len(refs) - 1)
        i = min(int(x), len(refs) - 2) if len(refs) > 1 else 0
        if len(refs) == 1:
            return refs[0]
        f = x - i
        return (1.0 - f) * refs[i] + f * refs[i + 1]

    def duration(self, refs: list[np.ndarray], speed: float) -> float:
        """Min-jerk duration keeping peak joint speed at ``speed`` × the Panda limits."""
        path = sum(np.abs(b - a) for a, b in zip(refs[:-1], refs[1:]))
        return float(np.max(1.875 * path / (speed * PANDA_DQ_MAX))) if len(refs) > 1 else 0.0

    def apply(self, ref: np.ndarray) -> None:
        self.data.ctrl[self.act] = ref

    def tcp_target(self, ref: np.ndarray) -> np.ndarray:
        """``T_world_tcp`` (4, 4) the hand reaches when it tracks ``ref`` exactly (forward kinematics)."""
        return self.ik.fk(ref)

    def shake_offset(self, ref: np.ndarray, t: float) -> np.ndarray:
        """Shake: joint 1 ±0.12 rad and joint 7 ±0.4 rad at 2 Hz."""
        out = ref.copy()
        w = math.sin(2 * math.pi * 2.0 * t)
        out[0] += 0.12 * w
        out[6] += 0.4 * w
        return out

    def park(self) -> None:
        self.data.qpos[self.qadr] = PARK_Q
        self.data.qvel[self.dadr] = 0.0
        self.apply(PARK_Q)


class FloatingDriver(HandDriver):
    """Floating hand: references are (4, 4) ``T_world_tcp`` poses for the mocap weld."""

    is_arm = False

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().__init__(model, data)
        self.mocap = int(model.body_mocapid[model.body("hand_target").id])
        jnt = model.joint("hand_free").id
        self.free_qadr = int(model.jnt_qposadr[jnt])
        self.free_dadr = int(model.jnt_dofadr[jnt])
        # The mount frame sits at the hand origin; tcp = mount · T_mount_tcp.
        self.T_tcp_mount = np.eye(4)
        self.T_tcp_mount[:3, 3] = -model.site_pos[self.tcp_site]
        self.park_pose = np.eye(4)
        self.park_pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
        self.park_pose[:3, 3] = FLOATING_PARK
        self.park_pose = self.park_pose @ self.T_tcp_mount  # T_world_mount at park

    def current(self) -> np.ndarray:
        return self.tcp_pose()

    def plan(self, targets: list[np.ndarray], q_start: np.ndarray | None, pos_tol: float,
             rot_tol: float) -> tuple[list[np.ndarray], list[tuple[float, float]]]:
        return [np.asarray(T, dtype=np.float64) for T in targets], [(0.0, 0.0) for _ in targets]

    def reference(self, refs: list[np.ndarray], s: float) -> np.ndarray:
        if len(refs) == 1:
            return refs[0]
        x = min(max(s, 0.0), 1.0) * (len(refs) - 1)
        i = min(int(x), len(refs) - 2)
        f = x - i
        T = np.eye(4)
        T[:3, 3] = (1.0 - f) * refs[i][:3, 3] + f * refs[i + 1][:3, 3]
        T[:3, :3] = _slerp(refs[i][:3, :3], refs[i + 1][:3, :3], f)
        return T

    def duration(self, refs: list[np.ndarray], speed: float) -> float:
        """Min-jerk duration with a peak of ``speed`` m/s (and π·speed rad/s)."""
        if len(refs) < 2:
            return 0.0
        dist = sum(np.linalg.norm(b[:3, 3] - a[:3, 3]) for a, b in zip(refs[:-1], refs[1:]))
        ang = sum(float(rotation_angle_between(a[:3, :3], b[:3, :3])) for a, b in zip(refs[:-1], refs[1:]))
        return float(1.875 * max(dist / speed, ang / (math.pi * speed)))

    def _set_mocap(self, T_world_mount: np.ndarray) -> None:
        self.data.mocap_pos[self.mocap] = T_world_mount[:3, 3]
        self.data.mocap_quat[self.mocap] = _mat2quat(T_world_mount[:3, :3])

    def apply(self, ref: np.ndarray) -> None:
        self._set_mocap(ref @ self.T_tcp_mount)

    def tcp_target(self, ref: np.ndarray) -> np.ndarray:
        """``T_world_tcp`` (4, 4) the hand reaches when it tracks ``ref`` exactly (the reference itself)."""
        return np.asarray(ref, dtype=np.float64)

    def shake_offset(self, ref: np.ndarray, t: float) -> np.ndarray:
        """Shake: ±4 cm along world y and ±0.4 rad about the approach axis at 2 Hz."""
        w = math.sin(2 * math.pi * 2.0 * t)
        out = ref.copy()
        out[1, 3] += 0.04 * w
        c, s = math.cos(0.4 * w), math.sin(0.4 * w)
        out[:3, :3] = ref[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return out

    def park(self) -> None:
        T = self.park_pose
        self.data.qpos[self.free_qadr:self.free_qadr + 3] = T[:3, 3]
        self.data.qpos[self.free_qadr + 3:self.free_qadr + 7] = _mat2quat(T[:3, :3])
        self.data.qvel[self.free_dadr:self.free_dadr + 6] = 0.0
        self._set_mocap(T)


def make_driver(model: mujoco.MjModel, data: mujoco.MjData, robot: str) -> ArmDriver | FloatingDriver:
    """The driver for ``SimConfig.robot``."""
    return ArmDriver(model, data) if robot == "panda" else FloatingDriver(model, data)
