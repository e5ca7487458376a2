"""The ids and addresses of one compiled scene, resolved once by name (as MuJoCo Playground does).

Everything that steps, judges or renders a scene reads its ids from one :class:`SceneIndex` instead of
looking names up again. Arrays are read-only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import mujoco
import numpy as np

from sim.scene import object_body

#: Root bodies of the robot in either mode (the Panda's base, the floating hand's mount).
ROBOT_ROOTS = ("link0", "hand_mount")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class SceneIndex:
    """Ids of one compiled scene with N object slots.

    Attributes:
        obj_body: (N,) body id of slot k (body ``obj{k}``).
        obj_qadr, obj_dadr: (N,) qpos / dof address of slot k's free joint (7 / 6 entries).
        geom_slot: (ngeom,) slot of each geom, −1 for geoms of no object.
        mask_lut: (ngeom,) int32 instance-mask value of each geom (slot + 1, 0 for the rest).
        is_robot_geom: (ngeom,) bool, geoms of the arm or hand.
        pad_geoms: (left, right) finger pad geom ids.
        table_geom: the table top's geom id.
        wall_geoms: ids of the temporary wall geoms (empty without walls).
        cam_ids: camera name → camera id.
    """

    obj_body: np.ndarray
    obj_qadr: np.ndarray
    obj_dadr: np.ndarray
    geom_slot: np.ndarray
    mask_lut: np.ndarray
    is_robot_geom: np.ndarray
    pad_geoms: tuple[int, int]
    table_geom: int
    wall_geoms: np.ndarray
    cam_ids: Mapping[str, int]

    @classmethod
    def build(cls, model: mujoco.MjModel, num_objects: int, wall_names: Sequence[str],
              camera_names: Sequence[str]) -> "SceneIndex":
        """Resolves the names of :func:`sim.scene.build_scene_spec`'s scene in ``model``."""
        m = model
        bodies = [m.body(object_body(k)).id for k in range(num_objects)]
        joints = [m.joint(f"{object_body(k)}/free").id for k in range(num_objects)]
        geom_slot = np.full(m.ngeom, -1, dtype=int)
        for k, b in enumerate(bodies):
            geom_slot[m.geom_bodyid == b] = k
        roots = [m.body(name).id for name in ROBOT_ROOTS if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) >= 0]
        return cls(
            obj_body=_frozen(np.array(bodies, dtype=int)),
            obj_qadr=_frozen(np.array([m.jnt_qposadr[j] for j in joints], dtype=int)),
            obj_dadr=_frozen(np.array([m.jnt_dofadr[j] for j in joints], dtype=int)),
            geom_slot=_frozen(geom_slot),
            mask_lut=_frozen(np.where(geom_slot >= 0, geom_slot + 1, 0).astype(np.int32)),
            is_robot_geom=_frozen(np.isin(m.body_rootid[m.geom_bodyid], roots)),
            pad_geoms=(m.geom("finger_left_pad").id, m.geom("finger_right_pad").id),
            table_geom=m.geom("table").id,
            wall_geoms=_frozen(np.array([m.geom(w).id for w in wall_names], dtype=int)),
            cam_ids={name: m.camera(name).id for name in camera_names},
        )

    @property
    def num_objects(self) -> int:
        return len(self.obj_body)
