"""Oracle: the best collision-free, top-reachable grasp from the annotator's labels at the true poses.

The ceiling every model is compared with. It reads ground truth from the env (object poses and assets),
never the image: for each object still in the scene it takes the GraspNet-style labels of
``assets.sdf.object_grasp_labels`` (force-closure μ ≤ ``max_mu``, no self-collision), moves them to the
true pose, keeps grasps whose approach is within ``max_tilt`` of straight down (what the arm and the
overhead camera reach), tests the ``candidates`` best of them for collisions of the *physical* hand
along its whole approach (:func:`graspfom.grasp.approach_check.approach_collides`, with the opening margin
and approach distance of the env's own ``SimConfig``) against every object and the table, and ranks the
survivors by label score (1.1 − μ) plus ``tilt_weight`` · cos(tilt).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import gymnasium as gym
import numpy as np

from assets.types import ObjectAsset
from benchmarks.policies.approach_filter import MAX_APPROACH_TILT_DEG
from graspfom.grasp import GraspGroup, invert_transform, transform_points
from graspfom.grasp.annotate import labels_to_grasps
from graspfom.grasp.approach_check import approach_collides
from graspfom.observation import camera_pose
from graspfom.policy import PolicyOutput


@dataclass(frozen=True)
class OracleConfig:
    """Attributes:
    max_mu: largest friction coefficient a label may need.
    max_tilt: largest angle between the approach and world −z [rad].
    candidates: best label grasps per object that are collision-tested.
    tilt_weight: weight of cos(tilt) in the ranking.
    table_spacing: spacing of the synthetic table points [m].
    max_grasps: length of the returned list.
    """

    max_mu: float = 0.4
    max_tilt: float = float(np.deg2rad(MAX_APPROACH_TILT_DEG))
    candidates: int = 400
    tilt_weight: float = 0.3
    table_spacing: float = 0.005
    max_grasps: int = 50


def _table_points(centre: np.ndarray, spacing: float, half: float = 0.3) -> np.ndarray:
    g = np.arange(-half, half + 1e-9, spacing)
    xx, yy = np.meshgrid(g + centre[0], g + centre[1])
    pts = [np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, z)], axis=1) for z in (0.0, -0.01)]
    return np.concatenate(pts)


class OraclePolicy:
    name = "oracle"

    def __init__(self, env: gym.Env | None, config: OracleConfig | None = None) -> None:
        if env is None:
            raise ValueError("the oracle policy reads ground truth and needs the env: make_policy('oracle', env=env)")
        self.env = env.unwrapped
        self.config = config or OracleConfig()
        self.sim_config = self.env.sim_config  # the execution margins the hand will use
        self._labels: dict[str, GraspGroup] = {}
        self._surface: dict[str, np.ndarray] = {}

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng

    def _object_data(self, asset: ObjectAsset) -> tuple[GraspGroup, np.ndarray]:
        if asset.name not in self._labels:
            from assets.sdf import object_grasp_labels, surface_samples

            labels = object_grasp_labels(asset, progress=False)
            self._labels[asset.name] = labels_to_grasps(labels, max_mu=self.config.max_mu)
            self._surface[asset.name] = surface_samples(asset, 2000)
        return self._labels[asset.name], self._surface[asset.name]

    def __call__(self, obs: Mapping[str, np.ndarray]) -> PolicyOutput:
        cfg = self.config
        T_world_cam = camera_pose(obs)
        states = [s for s in self.env.sim.object_states() if s.on_table and not s.removed]
        assets = self.env.scene_assets
        data = {s.slot: self._object_data(assets[s.slot]) for s in states}
        clouds = {s.slot: transform_points(s.T_world_obj, data[s.slot][1]) for s in states}
        table = _table_points(np.zeros(2), cfg.table_spacing)  # the table top, world z = 0
        groups, reasons = [], {}
        for s in states:
            grasps = data[s.slot][0]
            if len(grasps) == 0:
                reasons[s.slot + 1] = "no label grasp with force closure"
                continue
            world = grasps.transformed(s.T_world_obj)
            cos_tilt = -world.approaches[:, 2]
            top = world[cos_tilt >= np.cos(cfg.max_tilt)]
            if len(top) == 0:
                reasons[s.slot + 1] = "no label grasp approaches from above"
                continue
            rank = top.scores + cfg.tilt_weight * -top.approaches[:, 2]
            top = top.with_scores(rank).sorted()[: cfg.candidates]
            near = np.concatenate(list(clouds.values()) + [table])
            centre = s.T_world_obj[:3, 3]
            near = near[np.linalg.norm(near[:, :2] - centre[:2], axis=1) < 0.25]
            collides = approach_collides(near, top, self.sim_config.width_margin, self.sim_config.pregrasp_distance)
            free = top[~collides]
            if len(free) == 0:
                reasons[s.slot + 1] = "every top grasp's approach collides with the scene"
                continue
            groups.append(free.with_object_ids(s.slot))
        if not groups:
            return PolicyOutput(GraspGroup(), reasons=reasons or {0: "no object on the table"})
        ranked = GraspGroup.concatenate(groups).sorted().nms()[: cfg.max_grasps]
        return PolicyOutput(ranked.transformed(invert_transform(T_world_cam)), reasons=reasons)
