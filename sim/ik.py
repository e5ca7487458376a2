"""Inverse kinematics of the Panda's ``tcp`` site with mink (offline waypoint solves).

The IK model holds only the robot and the table (objects play no part in reachability and would only
add free dofs), so it is compiled once per process and shared by every :class:`Simulator`.

Per solve: ``FrameTask(tcp)`` + ``PostureTask`` (cost 1e-3, towards the ready pose: keeps the elbow up
without capping accuracy), limits ``ConfigurationLimit``, ``VelocityLimit`` (Panda joint speeds, which
bound each iteration's step to ``dq_max · dt``) and ``CollisionAvoidanceLimit`` between the arm links
and the table; QP solver ``daqp``. Iterates until the residual is below 0.1 mm / 1 mrad or the
iteration cap; residuals are measured by forward kinematics.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from graspfom.grasp import DEFAULT_GRIPPER, rotation_angle_between
from sim.robot import ARM_JOINTS, PANDA_DQ_MAX, READY_Q, add_panda
from sim.scene import PANDA_BASE, TABLE_HALF

#: Arm links kept clear of the table by the IK (the hand is not: driving it into the table is a
#: ``collision`` outcome to be observed in physics, not hidden by the planner).
AVOID_GEOMS = tuple(f"link{i}_geom" for i in range(2, 8))
SOLVER = "daqp"
#: A solve whose error shrank by less than 2 % over this many iterations is abandoned.
STALL_ITERS = 15


@dataclass(frozen=True)
class IKResult:
    """One IK solve.

    Attributes:
        q: (7,) arm joint angles [rad].
        pos_err: |p_tcp − p_target| [m]; rot_err: geodesic angle between the orientations [rad].
        iterations: solver iterations used.
    """

    q: np.ndarray
    pos_err: float
    rot_err: float
    iterations: int

    def within(self, pos_tol: float, rot_tol: float) -> bool:
        return self.pos_err <= pos_tol and self.rot_err <= rot_tol


@functools.lru_cache(maxsize=1)
def _ik_model() -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    hx, hy, hz = TABLE_HALF
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz], pos=[0, 0, -hz])
    add_panda(spec, PANDA_BASE, DEFAULT_GRIPPER, grip_force=20.0)
    return spec.compile()


class PandaIK:
    """Offline IK of the ``tcp`` site (one instance per thread; not thread-safe).

    Args:
        dt: integration step of each iteration [s] (with the velocity limit it bounds the step size).
        max_iters: iteration cap per solve.
        posture_cost: weight of the posture task (<= 1e-3 keeps sub-millimetre accuracy).
    """

    def __init__(self, dt: float = 0.05, max_iters: int = 150, posture_cost: float = 1e-3) -> None:
        model = _ik_model()
        self.model = model
        self.dt, self.max_iters = dt, max_iters
        self.cfg = mink.Configuration(model)
        self._qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in ARM_JOINTS])
        self._site = model.site("tcp").id
        self.frame = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1.0)
        self.posture = mink.PostureTask(model, cost=posture_cost)
        q_ready = self.cfg.q.copy()
        q_ready[self._qadr] = READY_Q
        self.posture.set_target(q_ready)
        self.limits = [
            mink.ConfigurationLimit(model),
            mink.VelocityLimit(model, {j: float(v) for j, v in zip(ARM_JOINTS, PANDA_DQ_MAX)}),
            mink.CollisionAvoidanceLimit(model, geom_pairs=[(list(AVOID_GEOMS), ["table"])],
                                         minimum_distance_from_collisions=0.01,
                                         collision_detection_distance=0.12),
        ]

    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_world_tcp`` (4, 4) at arm angles ``q`` (7,)."""
        full = self.cfg.q.copy()
        full[self._qadr] = q
        self.cfg.update(full)
        return self._tcp()

    def _tcp(self) -> np.ndarray:
        d = self.cfg.data
        T = np.eye(4)
        T[:3, :3] = d.site_xmat[self._site].reshape(3, 3)
        T[:3, 3] = d.site_xpos[self._site]
        return T

    def solve(self, T_world_tcp: np.ndarray, q_seed: np.ndarray, pos_tol: float = 1e-4,
              rot_tol: float = 1e-3, posture: bool = True) -> IKResult:
        """Solves from ``q_seed`` (7,) towards ``T_world_tcp`` (4, 4); stops early below the tolerances.

        ``posture=False`` drops the posture task (a final refinement without its pull).
        """
        full = self.cfg.q.copy()
        full[self._qadr] = np.clip(q_seed, self.model.jnt_range[:7, 0], self.model.jnt_range[:7, 1])
        self.cfg.update(full)
        self.frame.set_target(mink.SE3.from_matrix(np.asarray(T_world_tcp, dtype=np.float64)))
        tasks = [self.frame, self.posture] if posture else [self.frame]
        it = 0
        pos_err, rot_err = self._errors(T_world_tcp)
        mark, mark_it = pos_err + 0.1 * rot_err, 0
        while it < self.max_iters and not (pos_err <= pos_tol and rot_err <= rot_tol):
            v = mink.solve_ik(self.cfg, tasks, self.dt, SOLVER, damping=1e-3, limits=self.limits)
            self.cfg.integrate_inplace(v, self.dt)
            it += 1
            pos_err, rot_err = self._errors(T_world_tcp)
            if it - mark_it >= STALL_ITERS:  # stalled (out of reach or at a limit): stop early
                err = pos_err + 0.1 * rot_err
                if err > 0.98 * mark:
                    break
                mark, mark_it = err, it
        return IKResult(self.cfg.q[self._qadr].copy(), pos_err, rot_err, it)

    def _errors(self, T_target: np.ndarray) -> tuple[float, float]:
        T = self._tcp()
        return (float(np.linalg.norm(T[:3, 3] - T_target[:3, 3])),
                float(rotation_angle_between(T[:3, :3], T_target[:3, :3])))

    def solve_robust(self, T_world_tcp: np.ndarray, seeds: list[np.ndarray], pos_tol: float,
                     rot_tol: float) -> IKResult:
        """Tries each seed in turn; returns the first solve within tolerance, else the best one."""
        best: IKResult | None = None
        for seed in seeds:
            res = self.solve(T_world_tcp, seed)
            if res.within(pos_tol, rot_tol):
                return res
            if best is None or res.pos_err + 0.1 * res.rot_err < best.pos_err + 0.1 * best.rot_err:
                best = res
        if best is None:
            raise ValueError("solve_robust needs at least one seed, got an empty list")
        if best.pos_err < 0.02:  # near miss: refine without the posture pull
            refined = self.solve(T_world_tcp, best.q, posture=False)
            if refined.pos_err + 0.1 * refined.rot_err < best.pos_err + 0.1 * best.rot_err:
                return IKResult(refined.q, refined.pos_err, refined.rot_err, best.iterations + refined.iterations)
        return best


_LOCAL = threading.local()


def shared_ik() -> PandaIK:
    """The calling thread's :class:`PandaIK` (created on first use)."""
    ik = getattr(_LOCAL, "ik", None)
    if ik is None:
        ik = PandaIK()
        _LOCAL.ik = ik
    return ik


def default_seeds(q_prev: np.ndarray | None = None) -> list[np.ndarray]:
    """Seeds for a fresh solve: the previous solution (if any), the ready pose, and two wrist variants."""
    seeds = [] if q_prev is None else [np.asarray(q_prev, dtype=np.float64)]
    seeds.append(READY_Q.copy())
    for dq7 in (np.pi / 2, -np.pi / 2):
        s = READY_Q.copy()
        s[6] += dq7
        seeds.append(s)
    return seeds
