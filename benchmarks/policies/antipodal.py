"""Antipodal baseline (GPD-style): sample hand frames on the observed surface, keep collision-free ones
that enclose the object, score by how antipodal the enclosed surface is.

For each sampled object point p with outward normal n, candidates approach along −n (and along world
−z), with the closing axis at ``yaws`` angles about the approach. Each candidate's width is the extent
of the object points inside the finger slab plus a margin, its origin re-centred between them. A
candidate survives when no observed scene point (table included) lies in a finger or the palm
(``graspfom.grasp.analytic.gripper_point_masks``) and at least ``min_inner`` object points lie between
the fingers. Score = cos of the worse of the two contact sides' median normal angle to the closing axis
(1 = perfectly antipodal), read off the points within 5 mm of each side.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from graspfom.grasp import DEFAULT_GRIPPER, GraspGroup
from graspfom.grasp.analytic import gripper_point_masks
from graspfom.grasp.kernels import slab_sides
from graspfom.observation import camera_pose, object_clouds, scene_points
from graspfom.policy import PolicyOutput


#: The contact sides' width [m]: the slab points within this of the smallest and of the largest closing coordinate.
CONTACT_SIDE = 0.005


@dataclass(frozen=True)
class AntipodalConfig:
    """Attributes:
    samples_per_object: surface points sampled per object.
    yaws: closing-axis angles tried about each approach.
    depth: fingertip depth beyond the surface point [m].
    width_margin: added to the enclosed extent [m].
    min_inner: fewest object points between the fingers.
    max_grasps: grasps returned after NMS.
    """

    samples_per_object: int = 24
    yaws: int = 6
    depth: float = 0.03
    width_margin: float = 0.02
    min_inner: int = 20
    max_grasps: int = 50


def _frames(approaches: np.ndarray, yaws: int) -> np.ndarray:
    """(A, 3) approach axes → (A·yaws, 3, 3) rotations with columns x approach, y closing, z: the closing axis
    y0 = x × helper (world-z-like helper, x-like when the approach is near it) turned by π k / yaws about x, k = 0 …
    yaws − 1 (the hand is symmetric: [0, π) suffices). Batched; bit-identical to
    ``rotation_about_axis(x, π k / yaws) @ y0`` one approach and angle at a time."""
    x = np.asarray(approaches, dtype=np.float64).reshape(-1, 3)
    helper = np.where((np.abs(x[:, 2]) < 0.9)[:, None], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    y0 = np.cross(x, helper)
    y0 /= np.linalg.norm(y0, axis=1)[:, None]
    k = x / np.linalg.norm(x, axis=1)[:, None]
    K = np.zeros((len(x), 3, 3))  # the cross-product matrix of each unit axis
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    angle = np.pi * np.arange(yaws) / yaws
    M = (np.eye(3) + np.sin(angle)[None, :, None, None] * K[:, None]
         + (1.0 - np.cos(angle))[None, :, None, None] * (K @ K)[:, None])  # (A, yaws, 3, 3) Rodrigues
    y = (M @ y0[:, None, :, None])[..., 0]
    x = np.broadcast_to(x[:, None], y.shape)
    return np.stack([x, y, np.cross(x, y)], axis=-1).reshape(-1, 3, 3)


class AntipodalPolicy:
    name = "antipodal"

    def __init__(self, config: AntipodalConfig | None = None) -> None:
        self.config = config or AntipodalConfig()
        self._rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng

    def _object_candidates(self, cloud, down_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        cfg, g = self.config, DEFAULT_GRIPPER
        pick = self._rng.choice(len(cloud.points), min(cfg.samples_per_object, len(cloud.points)), replace=False)
        approaches = np.stack([-cloud.normals[pick], np.broadcast_to(down_cam, (len(pick), 3))], axis=1)  # (n, 2, 3)
        R = _frames(approaches.reshape(-1, 3), cfg.yaws)  # per point: its normal's frames, then world −z's
        t = np.repeat(cloud.points[pick], 2 * cfg.yaws, axis=0)
        lo, hi, count, c_lo, c_hi = slab_sides(cloud.points, cloud.normals, R, t, g.finger_height / 2, g.depth_base,
                                               cfg.depth, CONTACT_SIDE)
        ok = np.isfinite(lo) & (count >= cfg.min_inner)
        width = hi - lo + cfg.width_margin
        ok &= width <= g.max_opening
        with np.errstate(invalid="ignore"):  # inf + (−inf) where the slab holds no point (not ok)
            centre = np.where(ok, (lo + hi) / 2, 0.0)
        t = t + centre[:, None] * R[:, :, 1]
        score = np.nan_to_num(np.minimum(c_lo, c_hi), nan=0.0)
        return R[ok], t[ok], np.clip(width[ok], 0.0, g.max_opening), score[ok]

    def __call__(self, obs: Mapping[str, np.ndarray]) -> PolicyOutput:
        cfg = self.config
        T_world_cam = camera_pose(obs)
        down_cam = T_world_cam[:3, :3].T @ np.array([0.0, 0.0, -1.0])
        clouds = object_clouds(obs, max_points=512, rng=self._rng)
        scene = scene_points(obs, stride=3)
        groups, reasons = [], {}
        for cloud in clouds:
            R, t, w, s = self._object_candidates(cloud, down_cam)
            if len(R) == 0:
                reasons[cloud.label] = "no candidate encloses the object within the opening"
                continue
            centre = cloud.points.mean(axis=0)
            reach = np.ptp(cloud.points, axis=0).max() / 2 + DEFAULT_GRIPPER.outer_width
            near = scene[np.linalg.norm(scene - centre, axis=1) < reach]  # only these can touch the hand
            collides, inner = gripper_point_masks(near, R, t, w, cfg.depth)
            keep = ~collides & (inner >= cfg.min_inner)
            if not keep.any():
                reasons[cloud.label] = "every candidate collides with the observed scene"
                continue
            groups.append(GraspGroup.from_poses(R[keep], t[keep], w[keep], depths=cfg.depth, scores=s[keep],
                                                object_ids=cloud.label - 1))
        if not groups:
            return PolicyOutput(GraspGroup(), reasons=reasons or {0: "no object points in view"})
        return PolicyOutput(GraspGroup.concatenate(groups).nms()[: cfg.max_grasps], reasons=reasons)
