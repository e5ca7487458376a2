"""Executing one grasp row: the stages, their monitors, and the strict outcome.

Stages (shared by the arm and the floating hand; wall-clock seconds of each land in ``timings``):

1. ``check``: the row (ValueError on NaN/inf or a wrong shape), the rotation (``invalid`` beyond
   1e-3 of SO(3), else re-orthonormalised), the width (clipped to the opening, recorded), and the
   hand's place (``unreachable`` when the palm would lie below the table top — "behind the table" —
   or the tcp lies outside the workspace above the table).
2. ``ik``: waypoints (above → pre-grasp → approach line → grasp → lift line) solved offline; the grasp
   rotated 180° about its approach axis is tried when the first does not reach within tolerance.
3. ``pregrasp``: open to width + margin, move from the park pose via a pose above the pre-grasp.
4. ``approach``: straight along the approach axis (min-jerk), then ``arrive``: the reference held at the
   grasp pose until the hand has reached it (tcp within :data:`ARRIVE_POS_TOL` / :data:`ARRIVE_ROT_TOL`, at
   most ``SimConfig.arrive_timeout``), as a robot controller waits for "motion finished" before the gripper
   command. The arm's joint servos trail a moving reference (time constant kv / kp ≈ 0.1 s): closing at
   once closed the pads while the hand was still up to 1 cm short and moving, so the squeezed object was
   dragged down into the table and turned between the pads (sugar box, 5 poses × 3 oracle grasps: 7/15
   held; waiting: 15/15). The residual lands in ``details["arrive_mm"]`` / ``["arrive_deg"]``.
5. ``close``: squeeze with the bounded grip force.  6. ``lift``: straight up.  7. ``hold``.  8. ``shake``.
8b. ``tug`` (``SimConfig.tug``): pulls of 1 g × mass on each grasped object, 0.5 s in each of
   :data:`TUG_DIRECTIONS` (GraspDataGen's test), the hand still.
9. ``park``: the robot is teleported out of view (a held object travels with the hand).

:class:`Attempt` moves the hand and times the stages; it touches only the physics (model, data), the
hand driver and the scene's :class:`sim.index.SceneIndex`. :meth:`sim.Simulator.execute` composes it
with the simulator's own state: the snapshot restored after a physics blow-up, the noslip solver while
grasping, the held slot and parking.

Collision threshold: during ``pregrasp`` and ``approach`` the summed normal force of every contact
between a robot geom and the scene (table, objects, walls) is checked each step; above
``SimConfig.collision_force`` (30 N by default: ten times the weight of a 0.3 kg object, far above
the ~1 N of a finger brushing an object) the attempt is ``collision``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from typing import Callable, TypeVar

import mujoco
import numpy as np
import numpy.typing as npt

from graspfom.grasp import DEFAULT_GRIPPER, GraspGroup, check_transform, rotation_angle_between
from sim.config import SimConfig
from sim.drivers import ArmDriver, FloatingDriver, plan_joint_refs
from sim.ik import shared_ik
from sim.index import SceneIndex
from sim.outcome import OutcomeJudge, PhysicsMonitor, Verdict, describe_contacts, nearest_slot
from sim.robot import SQUEEZE_PAST
from sim.scene import TABLE_HALF
from sim.types import AttemptResult, Outcome

APPROACH_WAYPOINTS = 5
LIFT_WAYPOINTS = 4
ABOVE_HEIGHT = 0.30
#: IK tolerance at the ``above`` via point [m], [rad]: the hand only passes through it in free space on its
#: way to the pre-grasp pose, so it needs no millimetre precision (the pre-grasp pose, the approach line, the
#: grasp and the lift line keep ``SimConfig.ik_pos_tol`` / ``ik_rot_tol``).
ABOVE_POS_TOL, ABOVE_ROT_TOL = 0.02, math.radians(5.0)
CLOSE_TIME = 0.35
TRANSIT_SPEED = 0.8  # peak: fraction of the Panda's joint speed limits (arm) / m/s (floating)
APPROACH_SPEED = 0.25  # m/s peak along the approach line
LIFT_SPEED = 0.4  # m/s peak along the lift line
CHUNK = 25  # physics steps between stability checks when the reference is constant
#: The hand counts as arrived at the grasp pose within this tcp position [m] and rotation [rad] error.
ARRIVE_POS_TOL = 0.0005
ARRIVE_ROT_TOL = 0.005

RECORD_DT = 0.04
RECORD_SIZE = (480, 360)
FLIP = np.diag([-1.0, -1.0, 1.0])  # rotation by π about the TCP z (approach) axis
#: Tug test (GraspDataGen, ``scripts/graspgen/grasp_sim.py``): world directions of the five pulls (up, then
#: tilted upward towards ±y and ±x: (0, ±2, 1) and (±2, 0, 1) normalised), each applied for TUG_TIME [s] with a
#: force of TUG_ACCEL [m/s²] × the object's mass at its centre of mass.
TUG_DIRECTIONS = tuple(tuple(float(c) for c in np.asarray(d) / np.linalg.norm(d))
                       for d in ((0, 0, 1), (0, 2, 1), (0, -2, 1), (2, 0, 1), (-2, 0, 1)))
TUG_TIME = 0.5
TUG_ACCEL = 9.81
#: Grasp targets (tcp) beyond the table's extent or higher than 1 m are unreachable in both modes [m].
WORKSPACE_HALF = (TABLE_HALF[0], TABLE_HALF[1], 1.0)

T = TypeVar("T")
#: Renders a third-person RGB frame of the given (width, height) [px].
ViewFn = Callable[[int, int], np.ndarray]


def min_jerk(tau: float) -> float:
    """Minimum-jerk progress s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ for τ ∈ [0, 1]."""
    t = min(max(tau, 0.0), 1.0)
    return t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)


def _line(T_from: np.ndarray, T_to: np.ndarray, n: int) -> list[np.ndarray]:
    out = []
    for i in range(1, n + 1):
        T = T_to.copy()
        T[:3, 3] = T_from[:3, 3] + (T_to[:3, 3] - T_from[:3, 3]) * i / n
        out.append(T)
    return out


def _parse(grasp: npt.ArrayLike, T_world_cam: npt.ArrayLike) -> tuple[GraspGroup, np.ndarray]:
    if isinstance(grasp, GraspGroup):
        if len(grasp) != 1:
            raise ValueError(f"`grasp` must be a single row, got a GraspGroup of {len(grasp)}")
        group = grasp
    else:
        arr = np.asarray(grasp, dtype=np.float64)
        if arr.shape != (17,) and arr.shape != (1, 17):
            raise ValueError(f"`grasp` must have shape (17,), got {arr.shape}")
        group = GraspGroup(arr)
    return group, check_transform("T_world_cam", T_world_cam)


@dataclass(frozen=True)
class WaypointPlan:
    """IK references of one tcp target.

    Attributes:
        stages: ``transit`` / ``approach`` / ``lift`` → driver references (None when the grasp pose is
            out of reach and nothing else was solved).
        residual: pose name (above, pregrasp, grasp, lift) → (position error [m], rotation error [rad]).
        ok: every waypoint within ``SimConfig.ik_pos_tol`` / ``ik_rot_tol``.
    """

    stages: dict[str, list[np.ndarray]] | None
    residual: dict[str, tuple[float, float]]
    ok: bool


@dataclass(frozen=True)
class PreparedGrasp:
    """A checked grasp and the plan it will be executed with.

    Attributes:
        width: the grasp width [m] (clipped to the opening). width_clipped: it was clipped.
        grasp_world: (4, 4) ``T_world_grasp`` (GraspNet gripper axes). flipped: planned rotated 180° about
        the approach axis. plan: the waypoints.
    """

    width: float
    width_clipped: bool
    grasp_world: np.ndarray
    flipped: bool
    plan: WaypointPlan


#: ``planner(targets, q_start, pos_tol, rot_tol) -> (refs, residuals)``: a driver's ``plan``
#: (:func:`sim.drivers.plan_joint_refs` for the arm).
Planner = Callable[[list[np.ndarray], "np.ndarray | None", float, float],
                   tuple[list[np.ndarray], list[tuple[float, float]]]]


def plan_waypoints(T_tcp: np.ndarray, cfg: SimConfig, planner: Planner) -> WaypointPlan:
    """Waypoint references of one tcp target (world frame): above, pregrasp, the approach line, the lift line."""
    approach = T_tcp[:3, 2]
    T_pre = T_tcp.copy()
    T_pre[:3, 3] = T_tcp[:3, 3] - cfg.pregrasp_distance * approach
    T_above = T_pre.copy()
    T_above[2, 3] = max(T_pre[2, 3], ABOVE_HEIGHT)
    T_lift = T_tcp.copy()
    T_lift[2, 3] += cfg.lift_height
    # The grasp pose first (robust seeds): when it is out of reach nothing else is solved.
    key, key_res = planner([T_tcp], None, cfg.ik_pos_tol, cfg.ik_rot_tol)
    if not (key_res[0][0] <= cfg.ik_pos_tol and key_res[0][1] <= cfg.ik_rot_tol):
        zero = (float("nan"), float("nan"))
        return WaypointPlan(None, {"above": zero, "pregrasp": zero, "grasp": key_res[0], "lift": zero}, False)
    targets = [T_above, T_pre] + _line(T_pre, T_tcp, APPROACH_WAYPOINTS) + _line(T_tcp, T_lift, LIFT_WAYPOINTS)
    refs, res = planner(targets, key[0], cfg.ik_pos_tol, cfg.ik_rot_tol)
    ia, ip, ig = 0, 1, 1 + APPROACH_WAYPOINTS
    residual = {"above": res[ia], "pregrasp": res[ip], "grasp": res[ig], "lift": res[-1]}
    worst = max(res[ip:], key=lambda r: r[0] / cfg.ik_pos_tol + r[1] / cfg.ik_rot_tol)  # lift included
    ok = (worst[0] <= cfg.ik_pos_tol and worst[1] <= cfg.ik_rot_tol
          and res[ia][0] <= ABOVE_POS_TOL and res[ia][1] <= ABOVE_ROT_TOL)
    stages = {"transit": refs[: ip + 1], "approach": refs[ip: ig + 1], "lift": refs[ig:]}
    return WaypointPlan(stages, residual, ok)


def placement_problem(T_tcp: np.ndarray) -> str:
    """Why no hand can be sent to the tcp target ``T_tcp`` (world frame) — its palm below the table top, or
    outside the workspace — or "" (the attempt's ``check`` stage)."""
    g = DEFAULT_GRIPPER
    palm = T_tcp[:3, 3] - (g.finger_length + g.finger_thickness / 2) * T_tcp[:3, 2]
    if palm[2] < 0.0:
        return f"hand below the table top (palm centre z = {palm[2]:.3f} m)"
    p = T_tcp[:3, 3]
    if abs(p[0]) > WORKSPACE_HALF[0] or abs(p[1]) > WORKSPACE_HALF[1] or p[2] > WORKSPACE_HALF[2]:
        return (f"tcp {np.round(p, 3).tolist()} m outside the workspace |x| <= {WORKSPACE_HALF[0]}, "
                f"|y| <= {WORKSPACE_HALF[1]}, z <= {WORKSPACE_HALF[2]}")
    return ""


def plan_either_flip(T_tcp: np.ndarray, cfg: SimConfig, planner: Planner) -> tuple[WaypointPlan, bool]:
    """(plan, flipped): the plan of ``T_tcp``, else — when it fails — of the same parallel-jaw grasp rotated
    180° about the approach axis, whichever is within tolerance (the unflipped one when neither is)."""
    first = plan_waypoints(T_tcp, cfg, planner)
    if first.ok:
        return first, False
    T = T_tcp.copy()
    T[:3, :3] = T[:3, :3] @ FLIP
    second = plan_waypoints(T, cfg, planner)
    return (second, True) if second.ok else (first, False)


def tcp_target(grasp: GraspGroup, T_world_frame: np.ndarray) -> tuple[GraspGroup, float | None, bool, np.ndarray]:
    """The attempt's ``check`` of one grasp row (frame of ``T_world_frame``): (the row with its rotation
    re-orthonormalised and its width clipped to the opening, the rotation's orthonormality error when it is beyond
    the tolerance (None: valid), width clipped, the row's ``T_world_tcp``).
    One computation for :meth:`Attempt.prepare` and :func:`attempts_can_start`, so a start check plans the
    target the attempt will (given the same camera pose)."""
    group, rot_check = grasp.checked_rotations()
    group, clipped = group.clipped_widths(DEFAULT_GRIPPER.max_opening)
    invalid = None if bool(rot_check.valid[0]) else float(rot_check.error[0])
    return group, invalid, bool(clipped[0]), T_world_frame @ group.tcp_poses()[0]


def attempts_can_start(grasps: GraspGroup, cfg: SimConfig, T_world_frame: npt.ArrayLike | None = None) -> np.ndarray:
    """(N,) bool: each grasp (frame of ``T_world_frame``; None: the world frame; ``cfg``'s robot) passes the
    attempt's ``check`` and ``ik`` stages — the same rotation test, tcp target (:func:`tcp_target`), placement
    test and waypoint IK (seeds, tolerances, either jaw flip) that :meth:`Attempt.prepare` runs — so executing
    it would end neither ``invalid`` nor ``unreachable``. Kinematics only: the IK model holds the robot and the
    table, never the objects, so a policy may ask this of any grasp it considers."""
    T_wf = np.eye(4) if T_world_frame is None else check_transform("T_world_frame", T_world_frame)
    planner = functools.partial(plan_joint_refs, shared_ik())
    out = np.zeros(len(grasps), dtype=bool)
    for i in range(len(grasps)):
        _, invalid, _, T = tcp_target(grasps[i:i + 1], T_wf)
        if invalid is not None or placement_problem(T):
            continue
        # the floating hand's plan is its targets: any placed grasp starts
        out[i] = cfg.robot == "floating" or plan_either_flip(T, cfg, planner)[0].ok
    return out


class Attempt:
    """One grasp execution: moves the hand through the stages and times them (see the module docstring).

    Args:
        model, data: the scene's physics. driver: the hand driver. index: the scene's ids.
        config: the attempt settings. view: renders a third-person frame; given, frames are recorded
            about every ``RECORD_DT`` simulated seconds and returned in the result.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, driver: ArmDriver | FloatingDriver,
                 index: SceneIndex, config: SimConfig, view: ViewFn | None = None) -> None:
        self.model, self.data, self.drv, self.index, self.cfg = model, data, driver, index, config
        self.view = view
        self.timings: dict[str, float] = {}
        self.details: dict[str, float] = {}  # of the motion itself (the arrival); merged into the result
        self.frames: list[np.ndarray] = []
        self.aimed_slot: int | None = None  # the object nearest the grasp centre before the hand moved
        self.monitor = PhysicsMonitor(model, data)
        self._t_start = time.perf_counter()
        self._t_rec = 0.0

    # ------------------------------------------------------------------ stepping
    def _frame(self) -> None:
        if self.view is not None and self.data.time >= self._t_rec:
            self.frames.append(self.view(*RECORD_SIZE))
            self._t_rec = self.data.time + RECORD_DT

    def run(self, refs: list[np.ndarray], duration: float, *, gripper: float | None = None,
            watch_force: bool = False, shake: bool = False) -> float:
        """Tracks ``refs`` with min-jerk timing over ``duration`` [s]; returns the max robot-scene force [N].

        ``gripper``: half opening to command first [m]; ``watch_force``: stop early above
        ``SimConfig.collision_force``; ``shake``: add the driver's shake offset.
        """
        drv = self.drv
        if gripper is not None:
            drv.set_gripper(gripper)
        dt = self.model.opt.timestep
        steps = max(1, int(math.ceil(duration / dt)))
        f_max = 0.0
        if len(refs) == 1 and not (watch_force or shake or self.view is not None):
            drv.apply(refs[0])  # constant reference: step in chunks, check stability between them
            for done in range(0, steps, CHUNK):
                mujoco.mj_step(self.model, self.data, nstep=min(CHUNK, steps - done))
                if not self.monitor.ok():
                    break
            return f_max
        for i in range(steps):
            t = (i + 1) * dt
            ref = drv.reference(refs, min_jerk(t / duration) if duration > 0 else 1.0)
            drv.apply(drv.shake_offset(ref, t) if shake else ref)
            mujoco.mj_step(self.model, self.data)
            if watch_force:
                f_max = max(f_max, self.monitor.robot_scene_force(self.index.is_robot_geom))
                if f_max > self.cfg.collision_force:
                    break  # the caller checks the physics before calling it a collision
            if i % 25 == 0 and not self.monitor.ok():
                break
            self._frame()
        return f_max

    def timed(self, name: str, fn: Callable[..., T], /, *args: object, **kwargs: object) -> T:
        """``fn(*args, **kwargs)``, its wall-clock seconds added to ``timings[name]``."""
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t0
        return out

    def physics_ok(self) -> bool:
        return self.monitor.ok()

    # ------------------------------------------------------------------ planning
    def plan(self, T_tcp: np.ndarray) -> WaypointPlan:
        """Waypoint references for one tcp target (world frame)."""
        return plan_waypoints(T_tcp, self.cfg, self.drv.plan)

    def prepare(self, grasp: npt.ArrayLike, T_world_cam: npt.ArrayLike) -> PreparedGrasp | AttemptResult:
        """Stages ``check`` and ``ik``: the grasp ready to execute, or the final result when it cannot be.

        Raises ``ValueError`` (naming the field) for a NaN/inf entry or a wrong shape of either input.
        """
        t_start = self._t_start
        group, T_wc = _parse(grasp, T_world_cam)
        checked, invalid, clipped, T_tcp = tcp_target(group, T_wc)
        if invalid is not None:
            return self.result(Verdict(Outcome.INVALID,
                                       f"rotation is not orthonormal within 1e-3 (error {invalid:.3g})"))
        unplanned = PreparedGrasp(float(checked.widths[0]), clipped, T_wc @ checked.poses[0], False,
                                  WaypointPlan(None, {}, False))
        aimed = nearest_slot(self.model, self.data, self.index, unplanned.grasp_world[:3, 3])
        self.aimed_slot = aimed if aimed >= 0 else None
        self.timings["check"] = time.perf_counter() - t_start
        problem = placement_problem(T_tcp)
        if problem:
            return self.result(Verdict(Outcome.UNREACHABLE, problem), unplanned)
        plan, flipped = self.timed("ik", plan_either_flip, T_tcp, self.cfg, self.drv.plan)
        best = dataclasses.replace(unplanned, flipped=flipped, plan=plan)
        if not best.plan.ok:
            cfg = self.cfg
            tol = {k: (cfg.ik_pos_tol, cfg.ik_rot_tol) for k in best.plan.residual}
            tol["above"] = (ABOVE_POS_TOL, ABOVE_ROT_TOL)
            name, (pos, rot) = max(((k, r) for k, r in best.plan.residual.items() if np.isfinite(r[0])),
                                   key=lambda kr: kr[1][0] / tol[kr[0]][0] + kr[1][1] / tol[kr[0]][1])
            return self.result(Verdict(Outcome.UNREACHABLE, f"IK residual at the {name} pose {pos * 1e3:.1f} mm / "
                                       f"{math.degrees(rot):.2f} deg exceeds tolerance (both gripper flips tried)"),
                               best)
        return best

    # ------------------------------------------------------------------ stages
    def move_in(self, grasp: PreparedGrasp) -> Verdict | None:
        """Stages ``pregrasp`` and ``approach``: a ``collision`` verdict, or None (then check :meth:`physics_ok`)."""
        cfg, drv, stages = self.cfg, self.drv, grasp.plan.stages
        half_open = min(grasp.width + cfg.width_margin, DEFAULT_GRIPPER.max_opening) / 2.0
        transit = [drv.current()] + stages["transit"]
        appr = stages["approach"]
        for name, refs, speed, gripper in (("pregrasp", transit, TRANSIT_SPEED, half_open),
                                           ("approach", appr, APPROACH_SPEED, None)):
            f = self.timed(name, self.run, refs, max(0.3, drv.duration(refs, speed)), gripper=gripper,
                           watch_force=True)
            if not self.monitor.ok():
                return None
            if name == "approach" and f <= cfg.collision_force:
                f = self.timed("arrive", self.arrive, appr[-1])
                if not self.monitor.ok():
                    return None
            if f > cfg.collision_force:
                aimed = nearest_slot(self.model, self.data, self.index, grasp.grasp_world[:3, 3])
                parts = describe_contacts(self.model, self.index,
                                          self.monitor.robot_scene_contacts(self.index.is_robot_geom), aimed)
                return Verdict(Outcome.COLLISION, f"robot-scene contact force {f:.0f} N during {name}"
                               + (f" ({parts})" if parts else ""), details={"force": float(f), "aimed_slot": aimed})
        return None

    def arrive(self, ref: np.ndarray) -> float:
        """Holds ``ref`` until the tcp is within the arrival tolerances or ``SimConfig.arrive_timeout`` passed;
        returns the largest robot-scene force seen [N]. The residual goes to :attr:`details`."""
        drv, cfg = self.drv, self.cfg
        drv.apply(ref)
        target = drv.tcp_target(ref)
        f_max, waited = 0.0, 0.0
        while True:
            T = drv.tcp_pose()
            pos = float(np.linalg.norm(T[:3, 3] - target[:3, 3]))
            rot = float(rotation_angle_between(T[:3, :3], target[:3, :3]))
            if (pos <= ARRIVE_POS_TOL and rot <= ARRIVE_ROT_TOL) or waited >= cfg.arrive_timeout - 1e-9:
                break
            mujoco.mj_step(self.model, self.data, nstep=CHUNK)
            waited += CHUNK * self.model.opt.timestep
            f_max = max(f_max, self.monitor.robot_scene_force(self.index.is_robot_geom))
            if f_max > cfg.collision_force or not self.monitor.ok():
                break
            self._frame()
        self.details.update(arrive_mm=1e3 * pos, arrive_deg=math.degrees(rot), arrive_s=waited)
        return f_max

    def grip_and_lift(self, grasp: PreparedGrasp, judge: OutcomeJudge) -> Verdict | None:
        """Stages ``close``, ``lift``, ``hold``, ``shake`` and ``tug``: the judge's verdict, or None when the physics
        went unstable."""
        cfg, drv, stages = self.cfg, self.drv, grasp.plan.stages
        self.timed("close", self.run, [stages["approach"][-1]], CLOSE_TIME, gripper=-SQUEEZE_PAST)
        judge.after_close()
        lift = stages["lift"]
        self.timed("lift", self.run, lift, max(0.3, drv.duration(lift, LIFT_SPEED)))
        judge.after_stage("lift")
        top = [lift[-1]]
        if cfg.hold_time > 0:
            judge.mark_hold_start()
            self.timed("hold", self.run, top, cfg.hold_time)
            judge.after_stage("hold")
            judge.details["hold_slip_m"] = judge.hold_slip()
            judge.details["hold_rot_deg"] = math.degrees(judge.hold_rotation())
        if cfg.shake:
            self.timed("shake", self.run, top, 1.0, shake=True)
            self.timed("shake", self.run, top, 0.25)
            judge.after_stage("shake")
        if cfg.tug:  # only what is still in the hand: an object lost at the lift stays where it fell
            self.timed("tug", self.tug, top, judge.held_now())
            judge.after_stage("tug")
        if not self.monitor.ok():
            return None
        return judge.verdict()

    def tug(self, top: list[np.ndarray], slots: set[int]) -> None:
        """Pulls each object of ``slots`` at its centre of mass along every :data:`TUG_DIRECTIONS` in turn,
        ``TUG_TIME`` each, with ``TUG_ACCEL`` × its mass, the hand holding ``top``; nothing when ``slots`` is empty."""
        if not slots:
            return
        d = self.data
        for direction in TUG_DIRECTIONS:
            for k in slots:
                b = self.index.obj_body[k]
                d.xfrc_applied[b, :3] = TUG_ACCEL * float(self.model.body_subtreemass[b]) * np.asarray(direction)
            try:
                self.run(top, TUG_TIME)
            finally:
                d.xfrc_applied[:] = 0.0

    # ------------------------------------------------------------------ result
    def result(self, verdict: Verdict, grasp: PreparedGrasp | None = None) -> AttemptResult:
        """The :class:`AttemptResult` of ``verdict`` for ``grasp`` (None: the row was unusable), with the
        timings (``total`` until now) and the recorded frames."""
        timings = dict(self.timings)
        timings["total"] = time.perf_counter() - self._t_start
        details = {**self.details, **verdict.details}
        if grasp is None:
            return AttemptResult(verdict.outcome, verdict.reason, timings=timings, details=details)
        return AttemptResult(verdict.outcome, verdict.reason, verdict.held_slot, timings,
                             ik_residual=grasp.plan.residual, width_clipped=grasp.width_clipped,
                             grasp_world=grasp.grasp_world, flipped=grasp.flipped, lifted_slots=verdict.lifted_slots,
                             aimed_slot=self.aimed_slot, details=details, frames=tuple(self.frames))
