"""Not the same failed grasp twice: a closed-loop rule any robot can apply from its own observations.

The benchmark executes the top grasp of each list. After an attempt that lifted nothing and moved nothing
where the hand went, the next observation looks the same around that grasp, and a policy without memory
proposes the same grasp again and fails the same way (the 2-failure declutter rule then ends the episode).
:class:`RepeatMemory` remembers the grasps a policy sent (world frame) while the depth image around them
stays unchanged, and moves the grasps near one of them (within ``distance`` and ``angle``, a jaw flipped
by 180° counting as the same grasp) behind the others, in their order, their scores scaled below the
others' (so the rows stay ranked by score); nothing is dropped, so a scene that offers nothing else is
still tried. It reads only the policy's own observations — never the
simulator — so a real robot could do the same.

"Unchanged around the grasp": of the pixels within ``window`` metres of the remembered grasp centre
(projected with the camera intrinsics) valid in both images, fewer than ``changed_fraction`` differ by
more than ``changed_depth``. A success removes the object (the window changes) and clears the memory; a
push that moved an object clears it too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from graspfom.grasp import GraspGroup, rotation_angle_between
from graspfom.observation import camera_pose
from graspfom.validation import check_number

#: Rotation by π about the approach axis (the grasp frame's x): the same parallel-jaw grasp.
_FLIP = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class RepeatConfig:
    """Attributes:
    distance: grasp centres closer than this [m] to a remembered failed grasp count as the same grasp (0: off).
    angle_deg: ... and rotations closer than this [deg] (either jaw flip).
    window: radius around a remembered grasp centre whose depth is compared [m].
    changed_depth: a pixel changed when its depth moved by more than this [m].
    changed_fraction: the scene changed around a grasp when more than this share of the window's pixels did.
    """

    distance: float = 0.02
    angle_deg: float = 30.0
    window: float = 0.04
    changed_depth: float = 0.005
    changed_fraction: float = 0.2

    def __post_init__(self) -> None:
        check_number("RepeatConfig", "distance", self.distance, 0.0, 0.2, low_inclusive=True, high_inclusive=True)
        check_number("RepeatConfig", "angle_deg", self.angle_deg, 0.0, 180.0, high_inclusive=True)
        check_number("RepeatConfig", "window", self.window, 0.0, 0.5)
        check_number("RepeatConfig", "changed_depth", self.changed_depth, 0.0, 0.1)
        check_number("RepeatConfig", "changed_fraction", self.changed_fraction, 0.0, 1.0)


def demoted(grasps: GraspGroup, last: np.ndarray) -> GraspGroup:
    """``grasps`` (best first) with the rows where ``last`` is set moved behind the others, each group in its
    order, their scores scaled below the others' lowest (so the rows stay ranked by score); unchanged when
    ``last`` is all or nothing."""
    if not last.any() or last.all():
        return grasps
    scores = grasps.scores.copy()
    floor = scores[~last].min()
    top = max(float(scores[last].max()), 1e-12)
    scores[last] = 0.5 * floor * np.clip(scores[last], 0.0, None) / top
    order = np.concatenate([np.nonzero(~last)[0], np.nonzero(last)[0]])
    return grasps.with_scores(scores)[order]


def near_grasps(grasps: GraspGroup, T_ref: np.ndarray, radius: float, angle: float) -> np.ndarray:
    """(N,) bool: grasp pose within ``radius`` [m] and ``angle`` [rad] of ``T_ref`` (4, 4), either finger order
    (the jaw flipped by π about the approach is the same parallel-jaw grasp). Shared with the oracle's ban of
    failed grasps."""
    close = np.linalg.norm(grasps.translations - T_ref[:3, 3], axis=1) < radius
    R_ref = T_ref[:3, :3]
    ang = np.minimum(rotation_angle_between(grasps.rotations, R_ref),
                     rotation_angle_between(grasps.rotations, R_ref @ _FLIP))
    return close & (ang < angle)


class RepeatMemory:
    """The grasps a policy sent on an unchanged scene (module docstring); one per policy, reset per episode."""

    def __init__(self, config: RepeatConfig | None = None) -> None:
        self.config = config or RepeatConfig()
        self.reset()

    def reset(self) -> None:
        self._sent: list[np.ndarray] = []  # T_world_grasp (4, 4) of each grasp sent on the unchanged scene
        self._depth: np.ndarray | None = None
        self._T_world_cam: np.ndarray | None = None

    def _unchanged(self, obs: Mapping[str, np.ndarray], T_world_cam: np.ndarray, t_world: np.ndarray) -> bool:
        cfg = self.config
        depth = np.asarray(obs["depth"])
        if self._depth is None or depth.shape != self._depth.shape or not np.allclose(T_world_cam, self._T_world_cam,
                                                                                      atol=1e-6):
            return False
        K = np.asarray(obs["intrinsics"], dtype=np.float64)
        p = np.linalg.inv(T_world_cam) @ np.append(t_world, 1.0)
        if p[2] <= 0:
            return False
        u, v = K[0, 0] * p[0] / p[2] + K[0, 2], K[1, 1] * p[1] / p[2] + K[1, 2]
        r = max(1.0, K[0, 0] * cfg.window / p[2])
        h, w = depth.shape
        rows, cols = np.ogrid[:h, :w]
        window = (rows - v) ** 2 + (cols - u) ** 2 <= r * r
        old = self._depth
        valid = window & (depth > 0) & (old > 0) & np.isfinite(depth) & np.isfinite(old)
        if not valid.any():
            return False
        changed = np.abs(depth[valid] - old[valid]) > cfg.changed_depth
        return float(changed.mean()) <= cfg.changed_fraction

    def rerank(self, obs: Mapping[str, np.ndarray], grasps: GraspGroup) -> tuple[GraspGroup, int]:
        """``grasps`` (camera frame, best first) with those repeating a remembered failed grasp moved last, and how
        many were moved; then remembers the new top grasp (the one the benchmark executes) and this depth."""
        grasps, moved = self.reorder(obs, grasps)
        self.remember(obs, grasps)
        return grasps, moved

    def reorder(self, obs: Mapping[str, np.ndarray], grasps: GraspGroup) -> tuple[GraspGroup, int]:
        """:meth:`rerank` without remembering: forgets the grasps whose surroundings changed, moves the repeats last."""
        cfg = self.config
        T_world_cam = camera_pose(obs)
        self._sent = [T for T in self._sent if self._unchanged(obs, T_world_cam, T[:3, 3])]
        moved = 0
        if self._sent and len(grasps) and cfg.distance > 0:
            world = grasps.transformed(T_world_cam)
            repeat = np.zeros(len(grasps), dtype=bool)
            for T in self._sent:
                repeat |= near_grasps(world, T, cfg.distance, np.deg2rad(cfg.angle_deg))
            moved = int(repeat.sum())
            grasps = demoted(grasps, repeat)
        return grasps, moved

    def remember(self, obs: Mapping[str, np.ndarray], grasps: GraspGroup) -> None:
        """Remembers the top of ``grasps`` (the grasp the benchmark executes, camera frame) and this depth image."""
        T_world_cam = camera_pose(obs)
        if len(grasps) and self.config.distance > 0:
            self._sent.append(grasps[:1].transformed(T_world_cam).poses[0].copy())
        self._depth = np.array(obs["depth"], dtype=np.float32, copy=True)
        self._T_world_cam = T_world_cam
