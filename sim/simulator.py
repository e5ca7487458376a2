"""The simulator facade: one MuJoCo scene with objects, a robot (Panda arm or floating hand) and cameras.

    sim = Simulator(objects, T_world_obj, SimConfig())
    sim.settle()
    obs = sim.observe(sensor_rng)               # RGB, depth, mask, K, T_world_cam (OpenCV)
    result = sim.execute(grasp_row, obs.T_world_cam)
    if result.outcome is Outcome.SUCCESS:
        sim.remove_object(result.lifted_slot)

The scene is compiled once and its ids resolved once (:attr:`Simulator.index`); removing objects and
toggling walls change model fields in place (no recompile), so the renderer and IK stay valid for the
whole episode.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Sequence

import mujoco
import numpy as np
import numpy.typing as npt

from assets.types import ObjectAsset
from graspfom.grasp import DEFAULT_GRIPPER, check_transform
from sim.camera import FrameRenderer, apply_depth_noise
from sim.config import SimConfig
from sim.drivers import make_driver
from sim.exceptions import SceneError
from sim.execute import Attempt
from sim.index import SceneIndex
from sim.objects import COLLISION_GROUP
from sim.outcome import OutcomeJudge, Verdict
from sim.scene import TABLE_HALF, build_scene_spec
from sim.types import AttemptResult, CameraView, ObjectState, Observation, Outcome

HIDDEN_GROUP = 5
#: Removed objects wait here (world position of slot k: REMOVED_AT + (k, 0, 0)).
REMOVED_AT = np.array([5.0, 5.0, -5.0])
#: Simulated time [s] every object must stay slower than the settle tolerance for a scene to count as at rest.
SETTLE_WINDOW = 0.2
#: Above this lowest-point height an object no longer counts as ``on_table`` (it is held or flying) [m].
ON_TABLE_MAX_HEIGHT = 0.30


@dataclass(frozen=True)
class Snapshot:
    """Full physics state plus the in-place model edits (removed slots, walls).

    MuJoCo's state vector holds no sleep state, so taking and restoring a snapshot both wake every tree:
    a replay from a snapshot starts exactly as the run after taking it did.
    """

    state: np.ndarray
    removed: frozenset[int]
    walls: bool
    held: int | None


class Simulator:
    """A grasping scene: table top at z = 0, lights, robot parked out of view, objects in slots 0..N−1.

    Args:
        objects: the assets; slot k becomes body ``obj{k}`` and mask value k + 1.
        T_world_obj: one (4, 4) pose per object (file frame → world).
        config: scene and attempt settings (default :class:`SimConfig`).
    """

    def __init__(self, objects: Sequence[ObjectAsset], T_world_obj: Sequence[npt.ArrayLike],
                 config: SimConfig | None = None) -> None:
        self.config = config or SimConfig()
        if not isinstance(self.config, SimConfig):
            raise TypeError(f"config must be a SimConfig, got {type(self.config).__name__}")
        objects = list(objects)
        poses = [check_transform(f"T_world_obj[{i}]", T) for i, T in enumerate(T_world_obj)]
        if len(objects) != len(poses):
            raise SceneError(f"got {len(objects)} objects but {len(poses)} poses; pass one pose per object")
        for i, a in enumerate(objects):
            if not isinstance(a, ObjectAsset):
                raise TypeError(f"objects[{i}] must be an assets.types.ObjectAsset, got {type(a).__name__}")
        self.objects = tuple(objects)
        spec, wall_names = build_scene_spec(objects, poses, self.config)
        self.spec = spec
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.index = SceneIndex.build(self.model, len(objects), wall_names, [c.name for c in self.config.cameras])
        m = self.model
        walls = self.index.wall_geoms
        self._wall_type = m.geom_contype[walls].copy() if len(walls) else None
        self._col_verts = [np.concatenate([p.vertices for p in a.collision], axis=0) for a in self.objects]
        self._obj_geom_state = (m.geom_contype.copy(), m.geom_conaffinity.copy(), m.geom_group.copy(),
                                m.body_gravcomp.copy())
        self.driver = make_driver(self.model, self.data, self.config.robot)
        self._removed: set[int] = set()
        self._walls_on = bool(wall_names)
        self._held: int | None = None
        self._renderer: FrameRenderer | None = None
        self._view_cam = mujoco.MjvCamera()
        self._view_cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._view_cam.lookat[:] = [-0.15, 0.0, 0.15]
        self._view_cam.distance, self._view_cam.azimuth, self._view_cam.elevation = 1.9, 140.0, -28.0
        self.driver.park()
        self.driver.set_fingers(self.model.jnt_range[self.model.joint("finger_left").id, 1])
        mujoco.mj_forward(self.model, self.data)

    @property
    def num_objects(self) -> int:
        return len(self.objects)

    @property
    def held_slot(self) -> int | None:
        """The slot parked in the hand after a success that was not removed, else None."""
        return self._held

    @property
    def removed_slots(self) -> frozenset[int]:
        """Slots taken out with :meth:`remove_object`."""
        return frozenset(self._removed)

    def active_slots(self) -> list[int]:
        """Slots still in the scene (not removed), ascending."""
        return [k for k in range(self.num_objects) if k not in self._removed]

    # ------------------------------------------------------------------ scene edits
    def set_walls(self, enabled: bool) -> None:
        """Enables/disables the temporary walls (collision only, never rendered) without recompiling."""
        if len(self.index.wall_geoms) == 0:
            if enabled:
                raise SceneError("this scene has no walls; set SimConfig.walls to build them")
            return
        bits = self._wall_type if enabled else np.zeros_like(self._wall_type)
        self.model.geom_contype[self.index.wall_geoms] = bits
        self.model.geom_conaffinity[self.index.wall_geoms] = bits
        self._walls_on = bool(enabled)
        mujoco.mj_forward(self.model, self.data)

    def _check_slot(self, slot: int) -> int:
        if isinstance(slot, bool) or not isinstance(slot, (int, np.integer)) or not 0 <= int(slot) < self.num_objects:
            raise SceneError(f"slot must be an int in [0, {self.num_objects}), got {slot!r}")
        return int(slot)

    def remove_object(self, slot: int) -> None:
        """Takes slot ``slot``'s object out of the scene (hidden, no contacts, parked far away; no recompile)."""
        slot = self._check_slot(slot)
        self._removed.add(slot)
        self._apply_removed(slot)
        if self._held == slot:
            self._held = None
        mujoco.mj_forward(self.model, self.data)

    def _apply_removed(self, slot: int) -> None:
        m, d, ix = self.model, self.data, self.index
        geoms = ix.geom_slot == slot
        m.geom_contype[geoms] = 0
        m.geom_conaffinity[geoms] = 0
        m.geom_group[geoms] = HIDDEN_GROUP
        m.body_gravcomp[ix.obj_body[slot]] = 1.0
        a = ix.obj_qadr[slot]
        d.qpos[a:a + 3] = REMOVED_AT + [slot, 0.0, 0.0]
        d.qpos[a + 3:a + 7] = [1.0, 0.0, 0.0, 0.0]
        d.qvel[ix.obj_dadr[slot]:ix.obj_dadr[slot] + 6] = 0.0

    def _write_pose(self, slot: int, T_world_obj: np.ndarray) -> None:
        """Free-joint qpos of ``slot`` = ``T_world_obj`` (the body frame is the file frame), at rest."""
        a, v = self.index.obj_qadr[slot], self.index.obj_dadr[slot]
        self.data.qpos[a:a + 3] = T_world_obj[:3, 3]
        q = np.empty(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(T_world_obj[:3, :3]).reshape(9))
        self.data.qpos[a + 3:a + 7] = q
        self.data.qvel[v:v + 6] = 0.0

    def set_object_pose(self, slot: int, T_world_obj: npt.ArrayLike) -> None:
        """Teleports slot ``slot``'s object to ``T_world_obj`` (4, 4), at rest (kinematics updated)."""
        slot = self._check_slot(slot)
        if slot in self._removed:
            raise SceneError(f"slot {slot} was removed; only objects in the scene can be moved")
        self._write_pose(slot, check_transform("T_world_obj", T_world_obj))
        mujoco.mj_forward(self.model, self.data)

    def set_noslip(self, enabled: bool) -> None:
        """Switches MuJoCo's noslip solver to ``SimConfig.noslip_iterations`` (on) or 0 (off).

        The attempt turns it on from closing to the end of the hold/shake: it removes creep in held
        objects but doubles the step cost in clutter.
        """
        self.model.opt.noslip_iterations = int(self.config.noslip_iterations) if enabled else 0

    # ------------------------------------------------------------------ physics
    def step(self, n: int = 1) -> None:
        """Advances the physics by ``n`` steps (controls unchanged)."""
        mujoco.mj_step(self.model, self.data, nstep=int(n))

    def object_speeds(self) -> np.ndarray:
        """(N,) linear speed [m/s] of each non-removed object (0 for removed ones)."""
        v = np.zeros(self.num_objects)
        dadr = self.index.obj_dadr
        for k in range(self.num_objects):
            if k not in self._removed and k != self._held:
                dv = self.data.qvel[dadr[k]:dadr[k] + 6]
                v[k] = np.linalg.norm(dv[:3]) + 0.05 * np.linalg.norm(dv[3:])
        return v

    def settle(self, max_time: float = 2.0, tol: float | None = None) -> float:
        """Steps until every object has moved slower than ``tol`` [m/s] (default ``SimConfig.settle_tol``) for
        :data:`SETTLE_WINDOW` seconds in a row, or ``max_time`` has passed; returns the final max speed.

        Speed is |v| + 0.05 m · |ω|, checked every 10 steps. One slow instant is not rest: an object just
        starting to tip off an edge is slow too, and is still accelerating when the window ends.
        Sleeping is off while settling (every object awake and integrated): a sleeping object reads speed 0,
        and MuJoCo puts an object to sleep once it has been slow for 10 steps — also an object only just
        starting to tip off a neighbour, which would then be observed frozen mid-fall and fall when the hand
        wakes it (measured: a potted-meat can that moved 22 cm as the oracle's first attempt began).
        """
        tol = self.config.settle_tol if tol is None else float(tol)
        if not (np.isfinite(max_time) and max_time >= 0):
            raise ValueError(f"max_time must be a finite time >= 0 s, got {max_time!r}")
        steps = int(round(max_time / self.model.opt.timestep))
        done, calm, window = 0, 0, int(round(SETTLE_WINDOW / self.model.opt.timestep))
        opt = self.model.opt
        flags = opt.enableflags
        self.wake()
        opt.enableflags = flags & ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        try:
            speed = float(self.object_speeds().max(initial=0.0))
            while done < steps:
                self.step(10)
                done += 10
                speed = float(self.object_speeds().max(initial=0.0))
                calm = calm + 10 if speed < tol else 0
                if calm >= window:
                    break
            mujoco.mj_forward(self.model, self.data)  # poses of the final state (mj_step leaves them one step old)
        finally:
            opt.enableflags = flags
        return speed

    def wake(self) -> None:
        """Wakes every object (see ``SimConfig.sleep``) into the same fully awake state, whatever it was: each
        must then be slow for ``mujoco.mjMINAWAKE`` steps again before it falls asleep.

        Sleeping trees are woken by one kinematics pass with sleeping disabled (the flag is restored after
        it); then every tree's countdown is set to its start, −(mjMINAWAKE + 1), as MuJoCo sets it when a tree
        moves. The same canonical state after snapshots and restores keeps a replay from a snapshot identical.
        """
        opt, d = self.model.opt, self.data
        flags = opt.enableflags
        if not flags & int(mujoco.mjtEnableBit.mjENBL_SLEEP):
            return
        if np.any(d.tree_asleep >= 0):
            opt.enableflags = flags & ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
            try:
                mujoco.mj_kinematics(self.model, d)
            finally:
                opt.enableflags = flags
        d.tree_asleep[:] = -(mujoco.mjMINAWAKE + 1)

    def snapshot(self) -> Snapshot:
        """Full physics state (``mjSTATE_INTEGRATION``) plus removed slots and wall state."""
        self.wake()
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return Snapshot(state, frozenset(self._removed), self._walls_on, self._held)

    def restore(self, snapshot: Snapshot) -> None:
        """Restores a :meth:`snapshot` of this simulator."""
        if not isinstance(snapshot, Snapshot):
            raise TypeError(f"restore needs a Snapshot from this simulator, got {type(snapshot).__name__}")
        contype, conaff, group, gravcomp = self._obj_geom_state
        m = self.model
        objs = self.index.geom_slot >= 0
        m.geom_contype[objs], m.geom_conaffinity[objs], m.geom_group[objs] = contype[objs], conaff[objs], group[objs]
        m.body_gravcomp[:] = gravcomp
        self.wake()
        mujoco.mj_setState(m, self.data, snapshot.state, mujoco.mjtState.mjSTATE_INTEGRATION)
        self._removed = set(snapshot.removed)
        for k in self._removed:
            self._apply_removed(k)
        mujoco.mj_setState(m, self.data, snapshot.state, mujoco.mjtState.mjSTATE_INTEGRATION)
        if len(self.index.wall_geoms):
            self.set_walls(snapshot.walls)
        self._held = snapshot.held
        mujoco.mj_forward(m, self.data)
        self.wake()  # last: mj_forward with sleeping on may move the sleep countdowns

    # ------------------------------------------------------------------ state queries
    def object_pose(self, slot: int) -> np.ndarray:
        """``T_world_obj`` (4, 4) of slot ``slot``."""
        b = self.index.obj_body[self._check_slot(slot)]
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[b].reshape(3, 3)
        T[:3, 3] = self.data.xpos[b]
        return T

    def lowest_point(self, slot: int) -> float:
        """Lowest collision-vertex height of slot ``slot`` above the table top [m]."""
        T = self.object_pose(slot)
        return float((self._col_verts[slot] @ T[:3, :3].T + T[:3, 3])[:, 2].min())

    def _object_contacts(self) -> Iterator[tuple[int, int, int]]:
        """(slot a, slot b, contact index) of every contact between two different objects now."""
        d, idx = self.data, self.index
        for i in range(d.ncon):
            a, b = int(idx.geom_slot[d.contact.geom1[i]]), int(idx.geom_slot[d.contact.geom2[i]])
            if a >= 0 and b >= 0 and a != b:
                yield a, b, i

    def supporting_slots(self) -> dict[int, set[int]]:
        """Slot → the slots resting on it now: objects in contact whose contact normal is within 60° of
        vertical, the one with the higher centre of mass resting on the other."""
        d, idx = self.data, self.index
        out: dict[int, set[int]] = {}
        for a, b, i in self._object_contacts():
            if abs(d.contact.frame[i, 2]) < 0.5:
                continue
            za, zb = d.xipos[idx.obj_body[a], 2], d.xipos[idx.obj_body[b], 2]
            low, high = (a, b) if za < zb else (b, a)
            out.setdefault(low, set()).add(high)
        return out

    def touching_slots(self) -> dict[int, set[int]]:
        """Slot → the other slots in contact with it now (any contact normal)."""
        out: dict[int, set[int]] = {}
        for a, b, _ in self._object_contacts():
            out.setdefault(a, set()).add(b)
            out.setdefault(b, set()).add(a)
        return out

    def object_states(self) -> list[ObjectState]:
        """The state of every slot.

        ``on_table``: not removed, centre of mass above the table top and inside its extent, lowest
        point below ``ON_TABLE_MAX_HEIGHT`` and not held by the gripper.
        """
        out = []
        hx, hy, _ = TABLE_HALF
        for k, a in enumerate(self.objects):
            removed = k in self._removed
            T = self.object_pose(k)
            low = np.inf if removed else self.lowest_point(k)
            com = T[:3, :3] @ a.com + T[:3, 3]
            on = (not removed and k != self._held and com[2] > 0.0 and abs(com[0]) <= hx
                  and abs(com[1]) <= hy and low < ON_TABLE_MAX_HEIGHT)
            out.append(ObjectState(k, a.name, a.graspnet_id, T, bool(on), removed, float(low)))
        return out

    # ------------------------------------------------------------------ rendering
    def undrawn_meshes(self) -> np.ndarray:
        """Ids of the meshes only the objects' collision hulls use (a hidden geom group: never rendered)."""
        m, groups = self.model, self._obj_geom_state[2]  # the groups as built (removal hides objects)
        mesh = m.geom_type == mujoco.mjtGeom.mjGEOM_MESH
        return np.setdiff1d(m.geom_dataid[mesh & (groups == COLLISION_GROUP)],
                            m.geom_dataid[mesh & (groups != COLLISION_GROUP)])

    @property
    def renderer(self) -> FrameRenderer:
        if self._renderer is None:
            self._renderer = FrameRenderer(self.model, self.index.mask_lut, undrawn_meshes=self.undrawn_meshes())
        return self._renderer

    def _view(self, cam, rgb: bool, depth: bool, mask: bool, rng: np.random.Generator | None) -> CameraView:
        img, z, seg = self.renderer.render(self.data, self.index.cam_ids[cam.name], cam.width, cam.height, rgb, depth, mask)
        if z is not None and self.config.depth_noise is not None:
            if rng is None:
                raise ValueError("SimConfig.depth_noise is set: pass sensor_rng (the episode's sensor Generator)")
            z = apply_depth_noise(z, self.config.depth_noise, rng)
        return CameraView(img, z, seg, cam.intrinsics, np.array(cam.T_world_cam), cam.name)

    def observe(self, sensor_rng: np.random.Generator | None = None, rgb: bool = True, depth: bool = True,
                mask: bool = True) -> Observation:
        """Renders the main and extra cameras (robot parked out of view).

        Depth noise, when configured, draws from ``sensor_rng`` (required then). ``rgb``/``depth``/``mask``
        skip what is not needed (the image is None).
        """
        views = [self._view(c, rgb, depth, mask, sensor_rng) for c in self.config.cameras]
        main = views[0]
        return Observation(main.rgb, main.depth, main.mask, main.intrinsics, main.T_world_cam, main.name,
                           extra={v.name: v for v in views[1:]})

    def render_view(self, width: int = 640, height: int = 480) -> np.ndarray:
        """Third-person RGB (H, W, 3) uint8 of the whole scene, robot included."""
        img, _, _ = self.renderer.render(self.data, self._view_cam, int(width), int(height), True, False, False)
        return img

    # ------------------------------------------------------------------ grasping
    def precheck(self, grasp: npt.ArrayLike, T_world_cam: npt.ArrayLike) -> AttemptResult | None:
        """What :meth:`execute` would return without moving anything (``invalid`` or ``unreachable``: the row,
        the hand's place, the IK of every waypoint with both gripper flips), or None when it would run.

        Nothing in the scene changes. Raises ``ValueError`` like :meth:`execute`.
        """
        ready = Attempt(self.model, self.data, self.driver, self.index, self.config).prepare(grasp, T_world_cam)
        return ready if isinstance(ready, AttemptResult) else None

    def execute(self, grasp: npt.ArrayLike, T_world_cam: npt.ArrayLike, *, record: bool = False) -> AttemptResult:
        """Executes one grasp row (camera frame of ``T_world_cam``): pre-grasp, approach, close, lift, hold,
        optional shake; classifies the outcome; parks the robot. Stages in :mod:`sim.execute`.

        ``record``: return the third-person frames of the motion in ``AttemptResult.frames``. A physics
        blow-up, or a step MuJoCo aborts (``mujoco.FatalError``), restores the state from before the attempt
        (outcome ``invalid``, reason ``physics unstable: ...``).

        Raises ``ValueError`` (naming the field) for a NaN/inf entry or a wrong shape of either input.
        """
        attempt = Attempt(self.model, self.data, self.driver, self.index, self.config,
                          view=self.render_view if record else None)
        ready = attempt.prepare(grasp, T_world_cam)
        if isinstance(ready, AttemptResult):
            return ready
        snap = self.snapshot()
        judge = OutcomeJudge.at_rest(self.data, self.index, self.active_slots(), self.driver,
                                     self.config.success_height)
        self._held = None  # a previous success never removed: it is dropped behind the base
        verdict, aborted = None, ""
        try:
            verdict = attempt.move_in(ready)
            if verdict is None and attempt.physics_ok():
                self.set_noslip(True)
                try:
                    verdict = attempt.grip_and_lift(ready, judge)
                finally:
                    self.set_noslip(False)
        except mujoco.FatalError as err:  # a step that could not finish (e.g. MuJoCo's arena overflowed)
            mujoco.mj_resetData(self.model, self.data)  # frees the stack frames the aborted step left marked
            message = str(err).strip()
            aborted = f"MuJoCo error: {message.splitlines()[0] if message else type(err).__name__}"
        if aborted or verdict is None or not attempt.physics_ok():
            problem = aborted or attempt.monitor.problem()
            self.restore(snap)
            warnings = 0.0 if aborted else float(attempt.monitor.new_warnings())  # reset data counts from zero
            return attempt.result(Verdict(Outcome.INVALID, f"physics unstable: {problem}" if problem else "physics",
                                          details={"warnings": warnings}), ready)
        attempt.timed("park", self.park, verdict.held_slot)
        return attempt.result(verdict, ready)

    def park(self, held_slot: int | None = None) -> None:
        """Teleports the robot to its park pose out of view and settles the scene (up to 1 s).

        ``held_slot``: the object in the hand, which keeps its pose relative to the hand and stays held
        (:attr:`held_slot`); None opens the fingers fully.
        """
        drv, d = self.driver, self.data
        if held_slot is None:
            drv.set_fingers(DEFAULT_GRIPPER.max_opening / 2)
        T_hand_obj = None
        if held_slot is not None:
            T_hand_obj = np.linalg.inv(self._hand_pose()) @ self.object_pose(held_slot)
        drv.park()
        mujoco.mj_kinematics(self.model, d)
        if held_slot is not None:
            self._write_pose(held_slot, self._hand_pose() @ T_hand_obj)
        self._held = held_slot
        mujoco.mj_forward(self.model, d)
        self.settle(max_time=1.0)

    def _hand_pose(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[self.driver.hand_body].reshape(3, 3)
        T[:3, 3] = self.data.xpos[self.driver.hand_body]
        return T

    def close(self) -> None:
        """Frees the renderer's GL resources (the simulator stays usable for physics)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> "Simulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
