"""Result types of the simulator: observations, object states and attempt outcomes."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class Outcome(str, enum.Enum):
    """Strict outcome of one grasp attempt (exactly one applies).

    - ``success``: exactly one object rose >= ``success_height`` above its start and is still between
      the fingers after the hold (and shake).
    - ``multiple``: more than one object rose >= ``success_height``.
    - ``empty``: the fingers closed on nothing.
    - ``slipped``: an object was between the fingers after closing but was lost during lift/hold/shake.
    - ``collision``: before the fingers closed, a robot geom pressed the table or an object with a
      normal force above ``SimConfig.collision_force`` (the attempt is void).
    - ``unreachable``: IK could not reach a waypoint (above, pre-grasp, approach, grasp, lift) within
      ``ik_pos_tol``/``ik_rot_tol`` (both gripper flips tried); or the palm would lie below the table top
      ("behind the table"); or the tcp lies outside the table's extent / above 1 m.
    - ``invalid``: the action was unusable (rotation not orthonormal within 1e-3) or the physics went
      unstable (reason ``physics``; the scene state is restored).
    """

    SUCCESS = "success"
    MULTIPLE = "multiple"
    EMPTY = "empty"
    SLIPPED = "slipped"
    COLLISION = "collision"
    UNREACHABLE = "unreachable"
    INVALID = "invalid"


@dataclass(frozen=True)
class CameraView:
    """One rendered view (OpenCV camera convention).

    Attributes:
        rgb: (H, W, 3) uint8 or None when not rendered.
        depth: (H, W) float32 metric z-depth [m], 0 = no return; or None.
        mask: (H, W) int32 instance mask, 0 = background/table/robot, k = scene slot k−1; or None.
        intrinsics: (3, 3) float64 K.
        T_world_cam: (4, 4) float64 camera pose (x right, y down, z forward).
        name: camera name.
    """

    rgb: np.ndarray | None
    depth: np.ndarray | None
    mask: np.ndarray | None
    intrinsics: np.ndarray
    T_world_cam: np.ndarray
    name: str = "main"


@dataclass(frozen=True)
class Observation(CameraView):
    """The main camera's view plus ``extra``: name → :class:`CameraView` of each extra camera."""

    extra: dict[str, CameraView] = field(default_factory=dict)


@dataclass(frozen=True)
class ObjectState:
    """Where one scene slot's object is.

    Attributes:
        slot: scene slot (body ``obj{slot}``; mask value slot + 1).
        name, graspnet_id: from the asset.
        T_world_obj: (4, 4) pose of the object's file frame in world.
        on_table: still in play: not removed, not held by the gripper, centre of mass above the table
            top and inside its extent, lowest point below 0.30 m (resting on the table or on the pile).
        removed: taken out with ``remove_object``.
        height_above_table: lowest collision vertex z [m] (inf when removed).
    """

    slot: int
    name: str
    graspnet_id: int | None
    T_world_obj: np.ndarray
    on_table: bool
    removed: bool
    height_above_table: float


@dataclass(frozen=True)
class AttemptResult:
    """What happened when one grasp was executed.

    Attributes:
        outcome: the :class:`Outcome`.
        reason: human-readable detail (e.g. ``"lost during hold"``, ``"physics"``).
        lifted_slot: slot of the object held at the end (success), else None.
        timings: wall-clock seconds per stage (``check``, ``ik``, ``pregrasp``, ``approach``, ``close``,
            ``lift``, ``hold``, ``shake``, ``park``, ``total``).
        ik_residual: stage name → (position error [m], rotation error [rad]) of the solved waypoint.
        width_clipped: the requested width exceeded the gripper's opening and was clipped.
        grasp_world: (4, 4) ``T_world_grasp`` executed (GraspNet gripper axes), None if not computable.
        flipped: the grasp was executed rotated 180° about its approach axis (gripper symmetry).
        lifted_slots: slots that rose >= success_height.
        aimed_slot: the object slot the grasp aimed at — the one nearest its centre before the hand moved
            (:func:`sim.outcome.nearest_slot`) — or None (no usable grasp, no object).
        details: extra measurements (finger opening after closing, contact forces, ...).
        frames: third-person RGB frames (H, W, 3) uint8 of the attempt's motion, about 25 per simulated
            second, when it was executed with ``record=True``; else empty.
    """

    outcome: Outcome
    reason: str
    lifted_slot: int | None = None
    timings: dict[str, float] = field(default_factory=dict)
    ik_residual: dict[str, tuple[float, float]] = field(default_factory=dict)
    width_clipped: bool = False
    grasp_world: np.ndarray | None = None
    flipped: bool = False
    lifted_slots: tuple[int, ...] = ()
    aimed_slot: int | None = None
    details: dict[str, float] = field(default_factory=dict)
    frames: tuple[np.ndarray, ...] = ()

    @property
    def success(self) -> bool:
        return self.outcome is Outcome.SUCCESS
