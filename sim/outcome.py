"""Monitors and the strict outcome of an attempt.

:class:`PhysicsMonitor` flags instability: a non-finite ``qpos``/``qvel``/``qacc``, a speed above ``MAX_SPEED``, or a new MuJoCo
warning (bad qacc — after which MuJoCo silently resets the data —, contact/constraint buffer full,
...). :class:`OutcomeJudge` records each object's start height and which objects sit between the
fingers after each stage, then returns exactly one :class:`sim.types.Outcome` (definitions there).

"Between the fingers" = the object touches both finger pads. "Lifted" = its body origin rose at least
``SimConfig.success_height`` above where it was before the attempt. The judge reads only the physics
data, the scene's :class:`sim.index.SceneIndex` and the hand driver's tcp pose and opening.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import mujoco
import numpy as np

from graspfom.grasp import rotation_angle_between
from sim.drivers import HandDriver
from sim.index import SceneIndex
from sim.types import Outcome

#: The reason of a ``slipped`` attempt that kept the object through the hold and lost it in the tug test.
LOST_IN_TUG = "lost during tug"

_WATCHED = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADCTRL,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)


#: Any generalised velocity above this [m/s or rad/s] means the integration blew up (the robot moves
#: at < 3 rad/s, a dropped object at < 5 m/s).
MAX_SPEED = 100.0


class PhysicsMonitor:
    """Detects numerical blow-ups relative to the warning counts at construction."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model, self.data = model, data
        self._base = self._counts()
        self._force = np.zeros(6)

    def _counts(self) -> np.ndarray:
        return np.array([self.data.warning[int(w)].number for w in _WATCHED])

    def new_warnings(self) -> int:
        return int((self._counts() - self._base).sum())

    def ok(self) -> bool:
        """False after a NaN/inf state, a new watched warning, or a speed above ``MAX_SPEED`` (:meth:`problem`)."""
        return not self.problem()

    def problem(self) -> str:
        """What made :meth:`ok` false, e.g. ``MuJoCo warning mjWARN_BADQACC (1)`` or ``speed 143 (dof 17 of body
        obj2)``; empty while the physics is fine."""
        d, m = self.data, self.model
        for name, arr in (("qpos", d.qpos), ("qvel", d.qvel), ("qacc", d.qacc)):
            if not np.isfinite(arr).all():
                return f"non-finite {name}"
        new = self._counts() - self._base
        if new.any():
            return ", ".join(f"MuJoCo warning {w.name} ({int(n)})" for w, n in zip(_WATCHED, new) if n)
        if d.qvel.size and float(np.abs(d.qvel).max()) >= MAX_SPEED:
            dof = int(np.argmax(np.abs(d.qvel)))
            body = m.body(int(m.dof_bodyid[dof])).name
            return f"speed {float(np.abs(d.qvel[dof])):.0f} (dof {dof} of body {body}) above {MAX_SPEED:.0f}"
        return ""

    def robot_scene_force(self, is_robot_geom: np.ndarray) -> float:
        """Summed normal force [N] of the contacts between robot geoms and everything else."""
        return sum(f for _, _, f in self.robot_scene_contacts(is_robot_geom))

    def robot_scene_contacts(self, is_robot_geom: np.ndarray) -> list[tuple[int, int, float]]:
        """``(robot geom, scene geom, normal force [N])`` of each robot-scene contact now."""
        d = self.data
        n = d.ncon
        if n == 0:
            return []
        g1, g2 = d.contact.geom1[:n], d.contact.geom2[:n]
        r1 = is_robot_geom[g1]
        out = []
        for i in np.nonzero(r1 ^ is_robot_geom[g2])[0]:
            mujoco.mj_contactForce(self.model, d, int(i), self._force)
            robot, scene = (g1[i], g2[i]) if r1[i] else (g2[i], g1[i])
            out.append((int(robot), int(scene), abs(float(self._force[0]))))
        return out


def nearest_slot(model: mujoco.MjModel, data: mujoco.MjData, index: SceneIndex, point: np.ndarray) -> int:
    """The object slot whose collision geometry lies nearest ``point`` (world frame [m]) — the object a grasp
    centred there aims at; −1 without objects. Mesh geoms by their nearest vertex, others by their centre (the
    point taken into each geom's frame, all geoms at once)."""
    solid = (index.geom_slot >= 0) & ~((model.geom_contype == 0) & (model.geom_conaffinity == 0))  # not visual-only
    geoms = np.nonzero(solid)[0]
    if len(geoms) == 0:
        return -1
    p = np.asarray(point, dtype=np.float64)
    offset = p - data.geom_xpos[geoms]  # (G, 3)
    dist = np.linalg.norm(offset, axis=1)
    data_id = model.geom_dataid[geoms]
    mesh = np.nonzero((model.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_MESH) & (data_id >= 0))[0]
    if len(mesh):
        R = data.geom_xmat[geoms[mesh]].reshape(-1, 3, 3)
        local = np.einsum("gji,gj->gi", R, offset[mesh])  # Rᵀ (p − pos): the point in each mesh geom's frame
        adr, n = model.mesh_vertadr[data_id[mesh]], model.mesh_vertnum[data_id[mesh]]
        first = np.concatenate([[0], np.cumsum(n)[:-1]])  # each geom's first row in the stacked vertices
        rows = np.repeat(adr - first, n) + np.arange(int(n.sum()))
        d = np.linalg.norm(model.mesh_vert[rows] - np.repeat(local, n, axis=0), axis=1)
        dist[mesh] = np.minimum.reduceat(d, first)
    return int(index.geom_slot[geoms[int(np.argmin(dist))]])


def describe_contacts(model: mujoco.MjModel, index: SceneIndex,
                      contacts: Sequence[tuple[int, int, float]], aimed_slot: int = -1) -> str:
    """Which robot body pressed on what, largest force first, e.g. ``finger_left on slot 2 (the aimed object)
    25 N, hand on the table 7 N`` (forces summed per body pair; at most three pairs). ``aimed_slot``: the slot
    the grasp aimed at (:func:`nearest_slot`), named as such."""
    pairs: dict[tuple[str, str], float] = {}
    for robot, scene, f in contacts:
        k = int(index.geom_slot[scene])
        what = (f"slot {k}" + (" (the aimed object)" if k == aimed_slot else "") if k >= 0 else
                ("the table" if scene == index.table_geom else (model.geom(scene).name or f"geom {scene}")))
        key = (model.body(int(model.geom_bodyid[robot])).name, what)
        pairs[key] = pairs.get(key, 0.0) + f
    ranked = sorted(pairs.items(), key=lambda kv: -kv[1])
    return ", ".join(f"{body} on {what} {f:.0f} N" for (body, what), f in ranked[:3])


def slots_between_fingers(data: mujoco.MjData, index: SceneIndex) -> set[int]:
    """Slots whose object touches both finger pads now."""
    n = data.ncon
    if n == 0:
        return set()
    g1, g2 = data.contact.geom1[:n], data.contact.geom2[:n]
    left, right = index.pad_geoms
    touching: list[set[int]] = [set(), set()]
    for a, b in zip(g1, g2):
        for pad, other in ((a, b), (b, a)):
            k = index.geom_slot[other]
            if k >= 0 and pad in (left, right):
                touching[0 if pad == left else 1].add(int(k))
    return touching[0] & touching[1]


@dataclass(frozen=True)
class Verdict:
    """The judge's classification of one attempt.

    Attributes:
        outcome: the :class:`Outcome`. reason: human-readable detail.
        lifted_slots: slots that rose >= ``success_height`` (sorted).
        held_slot: the slot held at the end (success only), else None.
        details: measurements (opening after closing [m], largest rise [m], hold slip [m], force [N], ...).
    """

    outcome: Outcome
    reason: str
    lifted_slots: tuple[int, ...] = ()
    held_slot: int | None = None
    details: dict[str, float] = field(default_factory=dict)


class OutcomeJudge:
    """Collects the evidence of one attempt and classifies it.

    Args:
        data: the scene's physics data. index: its ids.
        start_heights: active slot → body-origin height [m] before the attempt (removed slots left out).
        hand: the hand driver (tcp pose, finger opening).
        success_height: rise [m] that counts an object as lifted (``SimConfig.success_height``).
    """

    def __init__(self, data: mujoco.MjData, index: SceneIndex, start_heights: Mapping[int, float],
                 hand: HandDriver, success_height: float) -> None:
        self.data, self.index, self.hand = data, index, hand
        self.success_height = success_height
        self.z0 = {int(k): float(z) for k, z in start_heights.items()}
        self.grasped: set[int] = set()
        self.opening_after_close = float("nan")
        self.lost_stage: str | None = None
        self.details: dict[str, float] = {}
        self._hold_start: dict[int, np.ndarray] = {}
        self._hold_start_rot: dict[int, np.ndarray] = {}

    @classmethod
    def at_rest(cls, data: mujoco.MjData, index: SceneIndex, active: Sequence[int], hand: HandDriver,
                success_height: float) -> "OutcomeJudge":
        """A judge whose start heights are the current heights of the ``active`` slots."""
        return cls(data, index, {k: float(data.xpos[index.obj_body[k], 2]) for k in active}, hand, success_height)

    def _between(self) -> set[int]:
        return slots_between_fingers(self.data, self.index)

    def held_now(self) -> set[int]:
        """The grasped slots still between the fingers."""
        return self.grasped & self._between()

    def after_close(self) -> None:
        self.grasped = self._between()
        self.opening_after_close = self.hand.opening()

    def after_stage(self, stage: str) -> None:
        if self.grasped and self.lost_stage is None and not (self._between() & self.grasped):
            self.lost_stage = stage

    def _in_hand(self, k: int) -> np.ndarray:
        T_tcp = self.hand.tcp_pose()
        p = self.data.xpos[self.index.obj_body[k]]
        return T_tcp[:3, :3].T @ (p - T_tcp[:3, 3])

    def _rot_in_hand(self, k: int) -> np.ndarray:
        return self.hand.tcp_pose()[:3, :3].T @ self.data.xmat[self.index.obj_body[k]].reshape(3, 3)

    def mark_hold_start(self) -> None:
        """Remembers where the grasped objects sit in the hand (tcp frame) as the hold begins."""
        held = self.held_now()
        self._hold_start = {k: self._in_hand(k) for k in held}
        self._hold_start_rot = {k: self._rot_in_hand(k) for k in held}

    def hold_slip(self) -> float:
        """Largest displacement [m] of a grasped object relative to the tcp since :meth:`mark_hold_start`."""
        return max((float(np.linalg.norm(self._in_hand(k) - p)) for k, p in self._hold_start.items()),
                   default=float("nan"))

    def hold_rotation(self) -> float:
        """Largest rotation [rad] of a grasped object relative to the tcp since :meth:`mark_hold_start`."""
        return max((float(rotation_angle_between(self._rot_in_hand(k), R)) for k, R in self._hold_start_rot.items()),
                   default=float("nan"))

    def rises(self) -> dict[int, float]:
        return {k: float(self.data.xpos[self.index.obj_body[k], 2]) - z for k, z in self.z0.items()}

    def verdict(self) -> Verdict:
        """The strict outcome now (definitions in :class:`sim.types.Outcome`)."""
        h = self.success_height
        rises = self.rises()
        lifted = tuple(sorted(k for k, r in rises.items() if r >= h))
        between = self._between()
        details = dict(self.details, opening_after_close=self.opening_after_close,
                       max_rise=max(rises.values(), default=0.0))
        if len(lifted) >= 2:
            return Verdict(Outcome.MULTIPLE, f"{len(lifted)} objects lifted (slots {list(lifted)})", lifted, None,
                           details)
        if len(lifted) == 1 and lifted[0] in between:
            return Verdict(Outcome.SUCCESS, f"slot {lifted[0]} lifted {rises[lifted[0]]:.3f} m and held", lifted,
                           lifted[0], details)
        if self.grasped:
            if self.lost_stage is not None:
                reason = f"lost during {self.lost_stage}"
            else:
                k = min(self.grasped)
                reason = f"held but rose only {rises.get(k, 0.0):.3f} m (< {h} m)"
            return Verdict(Outcome.SLIPPED, reason, lifted, None, details)
        return Verdict(Outcome.EMPTY, f"fingers closed on nothing (opening {self.opening_after_close * 1e3:.1f} mm)",
                       lifted, None, details)
