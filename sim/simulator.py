"""The simulator facade: one MuJoCo scene with objects, a robot (Panda arm or floating hand) and cameras.

    sim = Simulator(objects, T_world_obj, SimConfig())
    sim.settle()
    obs = sim.observe(sensor_rng)               # RGB, depth, mask, K, T_world_cam (OpenCV)
    result = sim.execute(grasp_row, obs.T_world_cam)
    if result.outcome is Outcome.SUCCESS:
        sim.remove_object(result.lifted_slot)

The scene is compiled once; removing objects and toggling walls change model fields in place (no
recompile), so the renderer and IK stay valid for the whole episode.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np
import numpy.typing as npt

from assets.types import ObjectAsset
from graspfom.grasp import check_transform
from sim.camera import FrameRenderer, apply_depth_noise
from sim.config import SimConfig
from sim.drivers import make_driver
from sim.exceptions import SceneError
from sim.scene import TABLE_HALF, build_scene_spec, object_body
from sim.types import AttemptOutcome, CameraView, ObjectState, Observation

HIDDEN_GROUP = 5
#: Removed objects wait here (world position of slot k: REMOVED_AT + (k, 0, 0)).
REMOVED_AT = np.array([5.0, 5.0, -5.0])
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
        self._index(wall_names)
        self.driver = make_driver(self.model, self.data, self.config.robot)
        self._removed: set[int] = set()
        self._walls_on = bool(wall_names)
        self.held_slot: int | None = None
        self._renderer: FrameRenderer | None = None
        self._frames: list[np.ndarray] = []
        self._view_cam = mujoco.MjvCamera()
        self._view_cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._view_cam.lookat[:] = [-0.15, 0.0, 0.15]
        self._view_cam.distance, self._view_cam.azimuth, self._view_cam.elevation = 1.9, 140.0, -28.0
        self.driver.park()
        self.driver.set_fingers(self.model.jnt_range[self.model.joint("finger_left").id, 1])
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------ indexing
    def _index(self, wall_names: list[str]) -> None:
        m = self.model
        n = len(self.objects)
        self.obj_body = np.array([m.body(object_body(k)).id for k in range(n)], dtype=int)
        self.obj_qadr = np.array([m.jnt_qposadr[m.joint(f"{object_body(k)}/free").id] for k in range(n)], dtype=int)
        self.obj_dadr = np.array([m.jnt_dofadr[m.joint(f"{object_body(k)}/free").id] for k in range(n)], dtype=int)
        self.geom_slot = np.full(m.ngeom, -1, dtype=int)
        for k, b in enumerate(self.obj_body):
            self.geom_slot[m.geom_bodyid == b] = k
        robot_roots = [m.body(name).id for name in ("link0", "hand_mount") if mujoco.mj_name2id(
            m, mujoco.mjtObj.mjOBJ_BODY, name) >= 0]
        root_of = m.body_rootid
        self.is_robot_geom = np.isin(root_of[m.geom_bodyid], robot_roots)
        self.pad_geoms = (m.geom("finger_left_pad").id, m.geom("finger_right_pad").id)
        self.table_geom = m.geom("table").id
        self.wall_geoms = np.array([m.geom(w).id for w in wall_names], dtype=int)
        self._wall_type = m.geom_contype[self.wall_geoms].copy() if len(self.wall_geoms) else None
        self.mask_lut = np.where(self.geom_slot >= 0, self.geom_slot + 1, 0).astype(np.int32)
        self._col_verts = []
        for k, a in enumerate(self.objects):
            self._col_verts.append(np.concatenate([p.vertices for p in a.collision], axis=0))
        self.cam_ids = {c.name: m.camera(c.name).id for c in self.config.cameras}
        self._obj_geom_state = (m.geom_contype.copy(), m.geom_conaffinity.copy(), m.geom_group.copy(),
                                m.body_gravcomp.copy())

    @property
    def num_objects(self) -> int:
        return len(self.objects)

    # ------------------------------------------------------------------ scene edits
    def set_walls(self, enabled: bool) -> None:
        """Enables/disables the temporary walls (collision only, never rendered) without recompiling."""
        if len(self.wall_geoms) == 0:
            if enabled:
                raise SceneError("this scene has no walls; set SimConfig.walls to build them")
            return
        bits = self._wall_type if enabled else np.zeros_like(self._wall_type)
        self.model.geom_contype[self.wall_geoms] = bits
        self.model.geom_conaffinity[self.wall_geoms] = bits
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
        if self.held_slot == slot:
            self.held_slot = None
        mujoco.mj_forward(self.model, self.data)

    def _apply_removed(self, slot: int) -> None:
        m, d = self.model, self.data
        geoms = self.geom_slot == slot
        m.geom_contype[geoms] = 0
        m.geom_conaffinity[geoms] = 0
        m.geom_group[geoms] = HIDDEN_GROUP
        m.body_gravcomp[self.obj_body[slot]] = 1.0
        a = self.obj_qadr[slot]
        d.qpos[a:a + 3] = REMOVED_AT + [slot, 0.0, 0.0]
        d.qpos[a + 3:a + 7] = [1.0, 0.0, 0.0, 0.0]
        d.qvel[self.obj_dadr[slot]:self.obj_dadr[slot] + 6] = 0.0

    # ------------------------------------------------------------------ physics
    def step(self, n: int = 1) -> None:
        """Advances the physics by ``n`` steps (controls unchanged)."""
        mujoco.mj_step(self.model, self.data, nstep=int(n))

    def object_speeds(self) -> np.ndarray:
        """(N,) linear speed [m/s] of each non-removed object (0 for removed ones)."""
        v = np.zeros(self.num_objects)
        for k in range(self.num_objects):
            if k not in self._removed and k != self.held_slot:
                dv = self.data.qvel[self.obj_dadr[k]:self.obj_dadr[k] + 6]
                v[k] = np.linalg.norm(dv[:3]) + 0.05 * np.linalg.norm(dv[3:])
        return v

    def settle(self, max_time: float = 2.0, tol: float | None = None) -> float:
        """Steps until every object moves slower than ``tol`` [m/s] (default ``SimConfig.settle_tol``).

        Speed is |v| + 0.05 m · |ω|. Checks every 10 steps after a 0.1 s minimum; returns the final max speed.
        """
        tol = self.config.settle_tol if tol is None else float(tol)
        if not (np.isfinite(max_time) and max_time >= 0):
            raise ValueError(f"max_time must be a finite time >= 0 s, got {max_time!r}")
        steps = int(round(max_time / self.model.opt.timestep))
        done, min_steps = 0, int(0.1 / self.model.opt.timestep)
        speed = float(self.object_speeds().max(initial=0.0))
        while done < steps:
            self.step(10)
            done += 10
            speed = float(self.object_speeds().max(initial=0.0))
            if done >= min_steps and speed < tol:
                break
        return speed

    def wake(self) -> None:
        """Wakes every sleeping object (see ``SimConfig.sleep``); they fall asleep again once at rest.

        Uses MuJoCo's own rule that a tree with an applied force cannot sleep: a force too small to change
        anything is applied for one kinematics pass (which wakes the islands and updates the sleep arrays).
        """
        d = self.data
        if not np.any(d.tree_asleep >= 0):
            return
        applied = d.qfrc_applied.copy()
        d.qfrc_applied[:] = np.where(applied == 0.0, 1e-300, applied)
        mujoco.mj_kinematics(self.model, d)
        d.qfrc_applied[:] = applied

    def snapshot(self) -> Snapshot:
        """Full physics state (``mjSTATE_INTEGRATION``) plus removed slots and wall state."""
        self.wake()
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return Snapshot(state, frozenset(self._removed), self._walls_on, self.held_slot)

    def restore(self, snapshot: Snapshot) -> None:
        """Restores a :meth:`snapshot` of this simulator."""
        if not isinstance(snapshot, Snapshot):
            raise TypeError(f"restore needs a Snapshot from this simulator, got {type(snapshot).__name__}")
        contype, conaff, group, gravcomp = self._obj_geom_state
        m = self.model
        objs = self.geom_slot >= 0
        m.geom_contype[objs], m.geom_conaffinity[objs], m.geom_group[objs] = contype[objs], conaff[objs], group[objs]
        m.body_gravcomp[:] = gravcomp
        self.wake()
        mujoco.mj_setState(m, self.data, snapshot.state, mujoco.mjtState.mjSTATE_INTEGRATION)
        self._removed = set(snapshot.removed)
        for k in self._removed:
            self._apply_removed(k)
        mujoco.mj_setState(m, self.data, snapshot.state, mujoco.mjtState.mjSTATE_INTEGRATION)
        if len(self.wall_geoms):
            self.set_walls(snapshot.walls)
        self.held_slot = snapshot.held
        mujoco.mj_forward(m, self.data)

    # ------------------------------------------------------------------ state queries
    def object_pose(self, slot: int) -> np.ndarray:
        """``T_world_obj`` (4, 4) of slot ``slot``."""
        b = self.obj_body[self._check_slot(slot)]
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[b].reshape(3, 3)
        T[:3, 3] = self.data.xpos[b]
        return T

    def lowest_point(self, slot: int) -> float:
        """Lowest collision-vertex height of slot ``slot`` above the table top [m]."""
        T = self.object_pose(slot)
        return float((self._col_verts[slot] @ T[:3, :3].T + T[:3, 3])[:, 2].min())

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
            on = (not removed and k != self.held_slot and com[2] > 0.0 and abs(com[0]) <= hx
                  and abs(com[1]) <= hy and low < ON_TABLE_MAX_HEIGHT)
            out.append(ObjectState(k, a.name, a.graspnet_id, T, bool(on), removed, float(low)))
        return out

    # ------------------------------------------------------------------ rendering
    @property
    def renderer(self) -> FrameRenderer:
        if self._renderer is None:
            self._renderer = FrameRenderer(self.model, self.mask_lut)
        return self._renderer

    def _view(self, cam, rgb: bool, depth: bool, mask: bool, rng: np.random.Generator | None) -> CameraView:
        img, z, seg = self.renderer.render(self.data, self.cam_ids[cam.name], cam.width, cam.height, rgb, depth, mask)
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

    @property
    def frames(self) -> list[np.ndarray]:
        """Third-person frames of the last ``execute(record=True)`` (about 25 per simulated second)."""
        return list(self._frames)

    # ------------------------------------------------------------------ grasping
    def execute(self, grasp: npt.ArrayLike, T_world_cam: npt.ArrayLike, record: bool = False) -> AttemptOutcome:
        """Executes one grasp row (camera frame of ``T_world_cam``): pre-grasp, approach, close, lift, hold,
        optional shake; classifies the outcome; parks the robot. See :mod:`sim.execute`.

        Raises ``ValueError`` (naming the field) for a NaN/inf entry or a wrong shape of either input.
        """
        from sim.execute import execute_grasp

        return execute_grasp(self, grasp, T_world_cam, record)

    def close(self) -> None:
        """Frees the renderer's GL resources (the simulator stays usable for physics)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> "Simulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
