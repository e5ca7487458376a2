"""Robot spec generation: a Franka-Panda-kinematics arm and a parallel-jaw hand from ``GripperGeometry``.

Arm: the Panda's public modified-DH parameters (Craig convention, Franka docs), its joint position and
velocity limits, capsule links, position servos (kp/kv), gravity compensation on every robot body.

Hand frame (body ``hand``, identical to the ``tcp`` site up to a shift along z):
x = closing axis (left finger on +x), y = GraspNet z, z = approach (palm → fingertips). This is the
robot TCP convention of ``graspfom.grasp.R_GRASP_TCP``, so ``GraspGroup.tcp_poses()`` mapped into world
is the target of the ``tcp`` site directly. The ``tcp`` site sits at the fingertip centre.

Collision filtering: robot geoms have ``contype = ROBOT_BIT, conaffinity = 0`` so they never collide with
each other, only with geoms whose conaffinity has ``ROBOT_BIT`` (the table, objects: conaffinity 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from graspfom.grasp import DEFAULT_GRIPPER, WRIST_LENGTH, WRIST_RADIUS, GripperGeometry
from graspfom.grasp.gripper import PAD_FRICTION

ROBOT_BIT = 1

#: Modified DH rows (a_{i-1} [m], d_i [m], alpha_{i-1} [rad]) of joints 1..7, then the flange (Franka docs).
PANDA_DH: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
)
PANDA_FLANGE_D = 0.107
#: Joint position limits [rad] (Franka datasheet).
PANDA_Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
PANDA_Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: Joint velocity limits [rad/s] (Franka datasheet).
PANDA_DQ_MAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
#: Joint torque limits [N m] (Franka datasheet), used as servo force ranges.
PANDA_TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
PANDA_LINK_MASS = (4.97, 0.65, 3.23, 3.59, 1.23, 1.67, 0.74)
#: "Ready" pose: hand pointing straight down, closing axis along world y.
READY_Q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
#: Parked pose: the ready pose leaned back (tcp at (−0.24, 0, 0.38) m), above the default camera's
#: frustum; close to the work poses so the transit to a pre-grasp is short.
PARK_Q = np.array([0.0, -1.0, 0.0, -2.7, 0.0, 1.7, 0.785])
#: Servo gains (kp [N m/rad], kv [N m s/rad]) per joint.
ARM_KP = np.array([4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0])
ARM_KV = np.array([450.0, 450.0, 350.0, 350.0, 200.0, 200.0, 200.0])
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("finger_left", "finger_right")
#: How far past closed [m] the gripper servo's closing command (ctrl −SQUEEZE_PAST) reaches, and so the
#: position error at which its force reaches the grip force when the fingers have closed completely. The
#: servo gain is chosen from it (kp = 2 · grip_force / SQUEEZE_PAST on the tendon): a closed command
#: squeezes anything between the pads, however thin, with the full grip force.
SQUEEZE_PAST = 0.01


@dataclass(frozen=True)
class HandLayout:
    """Where the hand's parts sit along its z (approach) axis, from the hand body origin [m].

    Attributes:
        wrist_length: flange-side block between the mount and the palm.
        palm_back, palm_inner: palm faces; fingers run from ``palm_inner`` to ``tcp_z``.
        tcp_z: fingertip centre (the ``tcp`` site).
    """

    wrist_length: float
    palm_back: float
    palm_inner: float
    tcp_z: float

    @classmethod
    def from_gripper(cls, g: GripperGeometry, wrist_length: float = WRIST_LENGTH) -> "HandLayout":
        palm_back = wrist_length
        palm_inner = palm_back + g.finger_thickness
        return cls(wrist_length, palm_back, palm_inner, palm_inner + g.finger_length)


def _quat_x(angle: float) -> list[float]:
    return [math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0]


def _quat_z(angle: float) -> list[float]:
    return [math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)]


def _robot_geom(body: mujoco.MjsBody, name: str, rgba: tuple[float, ...], **kw) -> mujoco.MjsGeom:
    return body.add_geom(name=name, contype=ROBOT_BIT, conaffinity=0, group=1, rgba=list(rgba), **kw)


def add_hand(spec: mujoco.MjSpec, parent: mujoco.MjsBody, pos: list[float], quat: list[float],
             gripper: GripperGeometry, grip_force: float, prefix: str = "") -> mujoco.MjsBody:
    """Adds the hand (wrist block, palm, two coupled box fingers, ``tcp`` site, one actuator).

    The fingers are slide joints along ±x with range [0, max_opening/2] (q = half opening), tied by a
    joint equality and driven through the fixed tendon ``split`` (mean of both) by the position servo
    ``gripper`` whose force range bounds the squeeze to ``grip_force`` [N] per finger. The servo's
    control is the half opening [m]; ``ctrlrange`` reaches :data:`SQUEEZE_PAST` past closed and the gain
    saturates the force there, so a closed command squeezes even thin objects with ``grip_force``.
    """
    g = gripper
    lay = HandLayout.from_gripper(g)
    hand = parent.add_body(name=f"{prefix}hand", pos=pos, quat=quat, gravcomp=1.0)
    dark, pad = (0.25, 0.25, 0.28, 1.0), (0.85, 0.85, 0.88, 1.0)
    _robot_geom(hand, f"{prefix}wrist", dark, type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[WRIST_RADIUS, lay.wrist_length / 2, 0], pos=[0, 0, lay.wrist_length / 2], mass=0.45)
    _robot_geom(hand, f"{prefix}palm", dark, type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[g.outer_width / 2, g.finger_height / 2, g.finger_thickness / 2],
                pos=[0, 0, (lay.palm_back + lay.palm_inner) / 2], mass=0.2)
    hand.add_site(name=f"{prefix}tcp", pos=[0, 0, lay.tcp_z], size=[0.004, 0, 0], group=5)
    z_mid = (lay.palm_inner + lay.tcp_z) / 2
    for name, sign in zip(FINGER_JOINTS, (1.0, -1.0)):
        f = hand.add_body(name=f"{prefix}{name}", gravcomp=1.0)
        f.add_joint(name=f"{prefix}{name}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[sign, 0, 0],
                    range=[0.0, g.max_opening / 2], damping=40.0, armature=0.01,
                    solref_limit=[0.004, 1.0])
        _robot_geom(f, f"{prefix}{name}_pad", pad, type=mujoco.mjtGeom.mjGEOM_BOX,
                    size=[g.finger_thickness / 2, g.finger_height / 2, g.finger_length / 2],
                    pos=[sign * g.finger_thickness / 2, 0, z_mid], mass=0.05, condim=4, priority=1,
                    friction=[PAD_FRICTION, 0.01, 1e-4], solref=[0.005, 1.0], solimp=[0.95, 0.99, 0.001, 0.5, 2.0])
    eq = spec.add_equality(name=f"{prefix}finger_coupling", type=mujoco.mjtEq.mjEQ_JOINT,
                           name1=f"{prefix}{FINGER_JOINTS[0]}", name2=f"{prefix}{FINGER_JOINTS[1]}")
    eq.data[:5] = [0.0, 1.0, 0.0, 0.0, 0.0]
    eq.solref = [0.005, 1.0]
    eq.solimp = [0.95, 0.99, 0.001, 0.5, 2.0]
    tendon = spec.add_tendon(name=f"{prefix}split")
    for name in FINGER_JOINTS:
        tendon.wrap_joint(f"{prefix}{name}", 0.5)
    act = spec.add_actuator(name=f"{prefix}gripper", target=f"{prefix}split",
                            trntype=mujoco.mjtTrn.mjTRN_TENDON)
    act.set_to_position(kp=2.0 * grip_force / SQUEEZE_PAST, kv=20.0)
    act.ctrlrange = [-SQUEEZE_PAST, g.max_opening / 2]
    act.ctrllimited = True
    act.forcelimited = True
    # Tendon force F pushes each finger with 0.5 F (coefficients 0.5): F = 2 · grip_force.
    act.forcerange = [-2.0 * grip_force, 2.0 * grip_force]
    return hand


def add_panda(spec: mujoco.MjSpec, base_pos: tuple[float, float, float], gripper: GripperGeometry,
              grip_force: float) -> mujoco.MjsBody:
    """Adds the 7-DoF arm on a base at ``base_pos`` (world), the hand on its flange; returns the hand.

    Bodies ``link0``..``link7``, hinge joints ``joint1``..``joint7`` with position servos of the same
    names. The hand is mounted at the flange rotated −45° about z, as Franka mounts its hand.
    """
    link = spec.worldbody.add_body(name="link0", pos=list(base_pos), gravcomp=1.0)
    grey, white = (0.35, 0.35, 0.38, 1.0), (0.92, 0.92, 0.92, 1.0)
    _robot_geom(link, "link0_geom", grey, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.07, 0.1, 0],
                pos=[0, 0, 0.1], mass=4.0)
    radii = (0.065, 0.06, 0.06, 0.055, 0.055, 0.045, 0.04)
    child_pos = []
    for a, d, alpha in PANDA_DH:
        child_pos.append([a, -d * math.sin(alpha), d * math.cos(alpha)])
    child_pos.append([0.0, 0.0, PANDA_FLANGE_D])
    # Link 0's column up to the shoulder.
    _robot_geom(link, "link0_col", grey, type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[radii[0], 0, 0],
                fromto=[0, 0, 0.2, *child_pos[0]], mass=0.5)
    parent = link
    for i in range(7):
        body = parent.add_body(name=f"link{i + 1}", pos=child_pos[i], quat=_quat_x(PANDA_DH[i][2]), gravcomp=1.0)
        body.add_joint(name=ARM_JOINTS[i], type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                       range=[PANDA_Q_MIN[i], PANDA_Q_MAX[i]], armature=0.1, damping=1.0)
        nxt = np.asarray(child_pos[i + 1])
        colour = white if i % 2 == 0 else grey
        if np.linalg.norm(nxt) > 1e-6:
            _robot_geom(body, f"link{i + 1}_geom", colour, type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                        size=[radii[i], 0, 0], fromto=[0, 0, 0, *nxt], mass=PANDA_LINK_MASS[i])
        else:
            _robot_geom(body, f"link{i + 1}_geom", colour, type=mujoco.mjtGeom.mjGEOM_SPHERE,
                        size=[radii[i], 0, 0], mass=PANDA_LINK_MASS[i])
        act = spec.add_actuator(name=ARM_JOINTS[i], target=ARM_JOINTS[i], trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=float(ARM_KP[i]), kv=float(ARM_KV[i]))
        act.ctrlrange = [PANDA_Q_MIN[i], PANDA_Q_MAX[i]]
        act.ctrllimited = True
        act.forcelimited = True
        act.forcerange = [-PANDA_TAU_MAX[i], PANDA_TAU_MAX[i]]
        parent = body
    return add_hand(spec, parent, child_pos[7], _quat_z(-math.pi / 4), gripper, grip_force)


def add_floating_hand(spec: mujoco.MjSpec, park_pos: tuple[float, float, float], gripper: GripperGeometry,
                      grip_force: float) -> mujoco.MjsBody:
    """Adds the hand on a free joint, welded to the mocap body ``hand_target``; returns the hand.

    The hand (gravity-compensated) follows the mocap through a stiff weld; moving the mocap moves the
    hand, and contacts push back through the weld's soft constraint.
    """
    down = [0.0, 1.0, 0.0, 0.0]  # rotation by π about x: hand z (approach) points down
    target = spec.worldbody.add_body(name="hand_target", mocap=True, pos=list(park_pos), quat=down)
    target.add_site(name="hand_target_site", size=[0.005, 0, 0], group=5)
    mount = spec.worldbody.add_body(name="hand_mount", pos=list(park_pos), quat=down, gravcomp=1.0)
    mount.add_freejoint(name="hand_free")
    mount.add_geom(name="hand_mount_inertia", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0],
                   contype=0, conaffinity=0, group=5, mass=0.3)
    hand = add_hand(spec, mount, [0, 0, 0], [1, 0, 0, 0], gripper, grip_force)
    weld = spec.add_equality(name="hand_weld", type=mujoco.mjtEq.mjEQ_WELD, name1="hand_mount",
                             name2="hand_target", objtype=mujoco.mjtObj.mjOBJ_BODY)
    weld.solref = [0.004, 1.0]
    weld.solimp = [0.99, 0.999, 0.001, 0.5, 2.0]
    return hand


def hand_layout(gripper: GripperGeometry = DEFAULT_GRIPPER) -> HandLayout:
    """The :class:`HandLayout` the spec generators use for ``gripper``."""
    return HandLayout.from_gripper(gripper)
