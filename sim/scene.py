"""Building the scene ``MjSpec``: physics options, table (top at z = 0), lights, cameras, walls, robot, objects.

World frame: z up, table top is the plane z = 0, the workspace centre is the origin. The Panda's base
stands on the table at ``PANDA_BASE``; the default camera looks at the origin from the opposite side.
"""

from __future__ import annotations

from typing import Sequence

import mujoco
import numpy as np

from assets.types import ObjectAsset
from graspfom.grasp import DEFAULT_GRIPPER
from graspfom.grasp.reach import PANDA_BASE as _REACH_BASE
from sim.camera import camera_spec_params
from sim.config import SimConfig
from sim.objects import ObjectContact, add_object
from sim.robot import add_floating_hand, add_panda

#: Panda base position in world [m]; reaches the workspace centre at 0.5 m (defined with the analytic reach model).
PANDA_BASE = _REACH_BASE
#: Floating-hand park position of the tcp [m]: above and behind the workspace, out of view.
FLOATING_PARK = (-0.30, 0.0, 0.50)
TABLE_HALF = (0.80, 0.60, 0.025)
#: Table contact (timeconst [s], dampratio): MuJoCo's default 0.02 s. Mixed with the objects' 0.01 s this gives
#: table contacts a 0.015 s time constant (7.5 steps of 2 ms). The stiffer 0.01 s let the contact set of flat
#: bottoms (soup can, potted meat can) flicker at ~1 mm/s at rest; see tests/test_assets_ycb_resting.py.
TABLE_SOLREF = (0.02, 1.0)
WALL_THICKNESS = 0.01
#: Largest offscreen framebuffer (render_view and 1280×720 cameras fit).
MAX_OFFSCREEN = (1280, 960)
#: MuJoCo's arena per MjData [bytes] (``<size memory>``). Its size-based default (~13–16 MiB for a 5-object pile)
#: overflowed in a lift with 329 contacts (noslip's dense constraint matrix, nefc² doubles: 1319 rows ≈ 14 MB)
#: and aborted the episode; 128 MiB holds ~4000 rows. Untouched pages cost no memory.
SCENE_MEMORY = 128 << 20


def object_body(slot: int) -> str:
    """Body name of scene slot ``slot``."""
    return f"obj{slot}"


def _options(spec: mujoco.MjSpec, config: SimConfig) -> None:
    spec.modelname = "graspfom_scene"
    spec.memory = SCENE_MEMORY
    spec.compiler.degree = False
    opt = spec.option
    opt.timestep = config.timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.impratio = 10.0
    opt.noslip_iterations = 0  # switched on by the attempt while the hand holds something
    if config.sleep:
        opt.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    spec.stat.extent = 1.0
    spec.stat.center = [0.0, 0.0, 0.1]
    vis = spec.visual
    width = max([MAX_OFFSCREEN[0]] + [c.width for c in config.cameras])
    height = max([MAX_OFFSCREEN[1]] + [c.height for c in config.cameras])
    vis.global_.offwidth, vis.global_.offheight = width, height
    vis.quality.offsamples = 0
    # No light casts shadows (lights below: castshadow=False; the headlight never does), so the shadow map is
    # never drawn; MuJoCo's default 4096² map still cost ~0.1 s per renderer context (one per episode).
    vis.quality.shadowsize = 0
    znear = min(c.znear for c in config.cameras)
    zfar = max(c.zfar for c in config.cameras)
    vis.map.znear, vis.map.zfar = znear, zfar  # multiplied by stat.extent = 1
    vis.headlight.ambient = [0.3, 0.3, 0.3]
    vis.headlight.diffuse = [0.4, 0.4, 0.4]


def _table_and_lights(spec: mujoco.MjSpec) -> None:
    wb = spec.worldbody
    wb.add_light(name="key", pos=[0.3, -0.3, 1.5], dir=[-0.2, 0.2, -1.0], castshadow=False,
                 diffuse=[0.6, 0.6, 0.6])
    wb.add_light(name="fill", pos=[-0.5, 0.6, 1.2], dir=[0.4, -0.5, -1.0], castshadow=False,
                 diffuse=[0.3, 0.3, 0.3])
    hx, hy, hz = TABLE_HALF
    wb.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz], pos=[0.0, 0.0, -hz],
                rgba=[0.62, 0.55, 0.45, 1.0], group=0, condim=3, friction=[0.6, 0.005, 1e-4],
                solref=list(TABLE_SOLREF), solimp=[0.95, 0.99, 0.001, 0.5, 2.0])


def _walls(spec: mujoco.MjSpec, walls: tuple) -> list[str]:
    hx, hy, h, (cx, cy) = walls
    t = WALL_THICKNESS
    names = []
    for i, (px, py, sx, sy) in enumerate((
        (cx + hx + t, cy, t, hy + 2 * t), (cx - hx - t, cy, t, hy + 2 * t),
        (cx, cy + hy + t, hx + 2 * t, t), (cx, cy - hy - t, hx + 2 * t, t),
    )):
        name = f"wall{i}"
        spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx, sy, h / 2],
                                pos=[px, py, h / 2], group=3, rgba=[0.5, 0.7, 1.0, 0.3], condim=3,
                                friction=[0.3, 0.005, 1e-4])
        names.append(name)
    return names


def _cameras(spec: mujoco.MjSpec, config: SimConfig) -> None:
    for cam in config.cameras:
        spec.worldbody.add_camera(name=cam.name, **camera_spec_params(cam))


def build_scene_spec(objects: Sequence[ObjectAsset], T_world_obj: Sequence[np.ndarray],
                     config: SimConfig) -> tuple[mujoco.MjSpec, list[str]]:
    """The scene spec and the names of its wall geoms (empty without walls).

    Objects become free bodies ``obj0..obj{N-1}`` (see :func:`sim.objects.add_object`).
    """
    spec = mujoco.MjSpec()
    _options(spec, config)
    _table_and_lights(spec)
    _cameras(spec, config)
    walls = _walls(spec, config.walls) if config.walls is not None else []
    if config.robot == "panda":
        add_panda(spec, PANDA_BASE, DEFAULT_GRIPPER, config.grip_force)
    else:
        add_floating_hand(spec, FLOATING_PARK, DEFAULT_GRIPPER, config.grip_force)
    contact = ObjectContact()
    for slot, (asset, T) in enumerate(zip(objects, T_world_obj)):
        add_object(spec, asset, object_body(slot), T, contact)
    return spec, walls
