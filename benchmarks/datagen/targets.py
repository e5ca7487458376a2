"""Per-object training targets for :mod:`benchmarks.datagen.sim_views`: annotator labels in the camera frame,
scene-collision filtering (other objects: box test; table: exact plane test), occupancy samples.

See :mod:`benchmarks.datagen.sim_views` for how each array is defined; frames are the camera's (OpenCV, metres).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, TypeVar

import numpy as np
from scipy.spatial import cKDTree

from assets.physical_labels import PhysicalLabels
from assets.sdf import MeshInside, object_grasp_labels, object_sdf, surface_samples
from assets.types import ObjectAsset
from benchmarks.datagen.config import DatagenConfig
from benchmarks.datagen.executable import HAND_VOXEL, Candidates, Executable, analytic_candidates
from graspfom.errors import ConfigError
from graspfom.grasp import DEFAULT_GRIPPER, GripperGeometry, invert_transform, transform_points
from graspfom.grasp.analytic import voxel_downsample
from graspfom.grasp.annotate import AnnotatorConfig, fibonacci_views, scene_collision_labels, viewpoint_rotations
from graspfom.grasp.sdf import SdfGrid
from graspfom.model import ModelConfig, encode_pose_targets, normalization_from_points
from graspfom.model.targets import TargetConfig, targets_from_valid
from graspfom.observation import ObjectCloud
from graspfom.seeding import EpisodeStreams
from graspfom.train.dataset import ObjectSample

T = TypeVar("T")

SCENE_VOXEL = 0.005  # [m] voxel of the other objects' surface samples used for scene collisions
HAND_REACH = 0.075  # [m] ball around a grasp origin that holds the whole hand (depth <= 0.04, opening <= 0.10)
TABLE_TOLERANCE = 1e-4  # [m] a hand may touch the table top this much without counting as a collision


@dataclass(frozen=True)
class ObjectSource:
    """What a sample needs of its object (object frame, metres).

    Attributes:
        name, object_id: reporting (GraspNet id or -1). com: (3,) centre of mass.
        labels: GraspNet-layout dense grasp labels. sdf: the object's SDF.
        surface: (S, 3) surface samples (near-surface occupancy samples are drawn around them).
        inside: the exact inside test of the object's mesh, for exact occupancy labels (None: the SDF labels them).
    """

    name: str
    object_id: int
    com: np.ndarray
    labels: Mapping[str, np.ndarray]
    sdf: SdfGrid
    surface: np.ndarray
    inside: MeshInside | None = None


#: ``blocked(labels, used, lp_cam, R_cam, depths)`` for the label points ``used`` (indices into the dense
#: ``labels``; camera-frame ``lp_cam``) and the C candidate rotations / depths: either (U, C) bool scene
#: collisions (the sample's valid candidates are the rest of the analytically valid ones), or the judged
#: :class:`~benchmarks.datagen.executable.Executable` candidates.
Blocker = Callable[[Mapping[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                   "np.ndarray | Executable"]


class AssetData:
    """Per-process memo of each asset's labels, SDF, surface samples and 5 mm scene points (by name)."""

    def __init__(self, annotator: AnnotatorConfig | None = None) -> None:
        self._memo: dict[tuple[str, str], Any] = {}
        self.annotator = annotator or AnnotatorConfig()

    def _get(self, kind: str, asset: ObjectAsset, build: Callable[[], T]) -> T:
        key = (kind, asset.name)
        if key not in self._memo:
            self._memo[key] = build()
        return self._memo[key]

    def labels(self, asset: ObjectAsset) -> dict[str, np.ndarray]:
        return self._get("labels", asset, lambda: object_grasp_labels(asset, self.annotator, progress=False))

    def sdf(self, asset: ObjectAsset) -> SdfGrid:
        return self._get("sdf", asset, lambda: object_sdf(asset))

    def inside(self, asset: ObjectAsset) -> MeshInside:
        return self._get("inside", asset, lambda: MeshInside(asset.visual, self.sdf(asset)))

    def surface(self, asset: ObjectAsset) -> np.ndarray:
        return self._get("surface", asset, lambda: surface_samples(asset))

    def scene_points(self, asset: ObjectAsset) -> np.ndarray:
        return self._get("scene", asset, lambda: voxel_downsample(self.surface(asset), SCENE_VOXEL))

    def hand_points(self, asset: ObjectAsset) -> np.ndarray:
        """Surface samples :data:`~benchmarks.datagen.executable.HAND_VOXEL` apart (the physical hand test)."""
        return self._get("hand", asset, lambda: voxel_downsample(self.surface(asset), HAND_VOXEL))

    def failed_labels(self, asset: ObjectAsset) -> np.ndarray:
        """(F, 4) label indices (point, view, angle, depth) of the label grasps executed alone on the object that
        were never held (physics-validated labels, where built for the current physics; else none)."""
        return self._get("failed", asset, lambda: _failed_labels(asset, self.labels(asset)))

    def candidates(self, asset: ObjectAsset, drop_failed: bool) -> Candidates:
        """The object's analytically valid label candidates (:func:`~benchmarks.datagen.executable.analytic_candidates`),
        without the physically failed ones when ``drop_failed``."""
        return self._get(f"candidates-{drop_failed}", asset, lambda: analytic_candidates(
            self.labels(asset), self.failed_labels(asset) if drop_failed else None))

    def source(self, asset: ObjectAsset) -> ObjectSource:
        gid = -1 if asset.graspnet_id is None else int(asset.graspnet_id)
        return ObjectSource(asset.name, gid, np.asarray(asset.com, dtype=np.float64), self.labels(asset),
                            self.sdf(asset), self.surface(asset), self.inside(asset))


def _failed_labels(asset: ObjectAsset, labels: Mapping[str, np.ndarray]) -> np.ndarray:
    from benchmarks.calibration.labels import physical_labels

    return failed_label_indices(physical_labels(asset, build=False), labels)


def failed_label_indices(phys: PhysicalLabels | None, labels: Mapping[str, np.ndarray]) -> np.ndarray:
    """(F, 4) indices (point, view, angle, depth) into the dense ``labels`` of the physical labels tried and never
    held (matched by point, nearest rotation and depth; labels of another layout match nothing)."""
    if phys is None:
        return np.zeros((0, 4), dtype=np.int64)
    g = phys.grasps[(phys.trials > 0) & (phys.held == 0)]
    if len(g) == 0:
        return np.zeros((0, 4), dtype=np.int64)
    _, n_views, n_angles, n_depths = labels["scores"].shape
    dist, point = cKDTree(labels["points"].astype(np.float64)).query(g.translations)
    R, depths = _candidate_rotations(labels, np.eye(3))
    R_va = R[::n_depths].reshape(-1, 9)  # (V·A, 9)
    err = ((g.rotations.reshape(-1, 1, 9) - R_va[None]) ** 2).sum(-1)  # (F, V·A)
    va = np.argmin(err, axis=1)
    gap = np.abs(g.depths[:, None] - depths[:n_depths][None])
    d = np.argmin(gap, axis=1)
    idx = np.stack([point, va // n_angles, va % n_angles, d], axis=1)
    exact = (dist < 1e-6) & (err[np.arange(len(g)), va] < 1e-8) & (gap[np.arange(len(g)), d] < 1e-6)
    return idx[exact]


def _candidate_rotations(labels: Mapping[str, np.ndarray], R_cam_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(C, 3, 3) camera-frame rotations and (C,) depths of the label layout, C = V·A·D in C order."""
    _, n_views, n_angles, n_depths = labels["scores"].shape
    angles = labels["offsets"][0, 0, :, 0, 0].astype(np.float64)
    depths = labels["offsets"][0, 0, 0, :, 1].astype(np.float64)
    views = fibonacci_views(n_views)
    R = viewpoint_rotations(-np.repeat(views, n_angles, axis=0), np.tile(angles, n_views))  # (V·A, 3, 3)
    return np.repeat(R_cam_obj @ R, n_depths, axis=0), np.tile(depths, n_views * n_angles)


def _near_surface(surface: np.ndarray, T_cam_obj: np.ndarray, n: int, sigma: float, rng: np.random.Generator
                  ) -> np.ndarray:
    """(n, 3) camera-frame points: ``surface`` samples (object frame) drawn with replacement, moved by N(0, sigma²)
    per axis [m]."""
    picked = surface[rng.integers(len(surface), size=n)]
    return transform_points(T_cam_obj, picked) + rng.normal(scale=sigma, size=picked.shape)


def _occupancy(src: ObjectSource, T_cam_obj: np.ndarray, cloud: ObjectCloud, cfg: DatagenConfig,
               model_cfg: ModelConfig, rng: np.random.Generator, view: int, index: int
               ) -> tuple[np.ndarray, np.ndarray]:
    scale, shift = normalization_from_points(cloud.points, model_cfg)
    n_uniform = cfg.num_occupancy // 2
    uniform = shift + (rng.random((n_uniform, 3)) - 0.5) * scale * cfg.cube_margin
    near = _near_surface(src.surface, T_cam_obj, cfg.num_occupancy - n_uniform, cfg.surface_sigma, rng)
    samples = np.concatenate([uniform, near])
    if cfg.thin_samples:
        thin_rng = EpisodeStreams(cfg.seed, view).sub_generator("occupancy", index)
        samples = np.concatenate([samples, _near_surface(src.surface, T_cam_obj, cfg.thin_samples, cfg.thin_sigma,
                                                         thin_rng)])
    if cfg.occupancy == "exact":
        if src.inside is None:
            raise ConfigError(f"occupancy='exact' needs the mesh of object {src.name!r}; this source has none "
                              "(use occupancy='sdf')")
        samples = samples.astype(np.float32).astype(np.float64)  # labelled as the shard stores them
        inside = src.inside.grown(transform_points(invert_transform(T_cam_obj), samples), cfg.occupancy_dilation)
        return samples, inside.astype(np.uint8)
    inside = src.sdf.query_within(transform_points(invert_transform(T_cam_obj), samples)) < cfg.occupancy_dilation
    return samples, inside.astype(np.uint8)


def table_blocked(lp_world: np.ndarray, R_world: np.ndarray, depths: np.ndarray, widths: np.ndarray,
                  gripper: GripperGeometry = DEFAULT_GRIPPER) -> np.ndarray:
    """(U, C) bool: the hand (finger and palm boxes) of candidate c at label point u dips below the table top.

    Exact for the plane z = 0: the boxes' union has the corners of its bounding box
    x ∈ {−(depth_base + thickness), depth}, |y| = width / 2 + thickness, |z| = height / 2, so its lowest
    world height is that of the lowest of those corners. lp_world: (U, 3); R_world: (C, 3, 3);
    depths: (C,); widths: (U, C) [m].
    """
    r = R_world[:, 2, :]  # (C, 3) world-z row: height of each hand axis
    back = -(gripper.depth_base + gripper.finger_thickness)
    x_low = np.minimum(r[:, 0] * back, r[:, 0] * depths)  # (C,)
    low = (lp_world[:, 2:3] + x_low[None] - np.abs(r[None, :, 1]) * (widths / 2 + gripper.finger_thickness)
           - np.abs(r[None, :, 2]) * gripper.finger_height / 2)
    return low < -TABLE_TOLERANCE


def sim_blocked(sub: Mapping[str, np.ndarray], lp_cam: np.ndarray, T_cam_obj: np.ndarray, T_world_cam: np.ndarray,
                others_cam: np.ndarray, R_cam: np.ndarray, depths: np.ndarray) -> np.ndarray:
    """(U, C) scene collisions of the label points' valid grasps: the table (analytic) and the other objects
    (box test, only for label points with another object's point within the hand's reach)."""
    scores = sub["scores"]
    u = len(scores)
    R_world = T_world_cam[:3, :3] @ R_cam
    lp_world = transform_points(T_world_cam, lp_cam)
    blocked = table_blocked(lp_world, R_world, depths, sub["offsets"][..., 2].reshape(u, -1).astype(np.float64))
    if len(others_cam):
        tree = cKDTree(others_cam)
        close = np.array([len(n) > 0 for n in tree.query_ball_point(lp_cam, HAND_REACH)], dtype=bool)
        if close.any():
            part = {k: v[close] for k, v in sub.items()}
            part["scores"] = np.where(part["scores"] <= TargetConfig().mu_valid, part["scores"], -1.0)
            lo, hi = lp_cam[close].min(0) - HAND_REACH, lp_cam[close].max(0) + HAND_REACH
            near = others_cam[np.all((others_cam >= lo) & (others_cam <= hi), axis=1)]
            hit = scene_collision_labels(part, T_cam_obj, near).reshape(int(close.sum()), -1)
            blocked[close] |= hit & (part["scores"].reshape(int(close.sum()), -1) > 0)
    return blocked


def object_sample(cloud: ObjectCloud, src: ObjectSource, T_cam_obj: np.ndarray, blocked_fn: Blocker, view: int,
                  cfg: DatagenConfig, model_cfg: ModelConfig, rng: np.random.Generator, index: int = 0
                  ) -> ObjectSample:
    """The training sample of one observed object (see :mod:`benchmarks.datagen.sim_views`).

    Args:
        cloud: the observed object (camera frame). src: its labels, SDF, surface and centre of mass.
        T_cam_obj: its pose (object frame) in the camera. blocked_fn: the scene test (:data:`Blocker`).
        index: the sample's position among its view's samples (keys its ``thin_samples`` stream).
    """
    labels = src.labels
    scale = cfg.graspness_scale if cfg.graspness == "global" else None
    lp_cam = transform_points(T_cam_obj, labels["points"].astype(np.float64))
    dist, nn = cKDTree(lp_cam).query(cloud.points)
    near = dist <= cfg.label_radius
    used = np.unique(nn[near])
    n = len(cloud.points)
    graspness, quality, affordance = np.zeros(n), np.zeros(n), np.zeros(n)
    positive, pose = np.zeros(n, dtype=bool), np.zeros((n, 7))
    anchors = np.zeros((0, 7))
    if used.size:
        R, depths = _candidate_rotations(labels, T_cam_obj[:3, :3])
        judged = blocked_fn(labels, used, lp_cam[used], R, depths)
        if isinstance(judged, Executable):
            owner, cand, mu, fraction = judged.point, judged.cand, judged.mu, judged.fraction
        else:  # v1: every analytically valid candidate free of the scene
            scores = labels["scores"][used].reshape(len(used), -1)
            valid = (~judged & ~labels["collision"][used].reshape(len(used), -1) & (scores > 0)
                     & (scores <= TargetConfig().mu_valid))
            (owner, cand), fraction = np.nonzero(valid), valid.mean(axis=1)
            mu = scores[owner, cand]
        com = transform_points(T_cam_obj, src.com[None])[0]
        tgt = targets_from_valid(lp_cam[used], owner, R[cand], depths[cand], mu.astype(np.float64), com,
                                 np.zeros((0, 3)), np.zeros(0), model_cfg, fraction, graspness_scale=scale)
        row = np.searchsorted(used, nn[near])
        graspness[near], quality[near], affordance[near] = tgt.graspness[row], tgt.quality[row], tgt.affordance[row]
        positive[near], pose[near] = tgt.positive[row], tgt.pose[row]
        if cand.size:
            pick = rng.choice(cand.size, min(cfg.anchor_poses, cand.size), replace=False)
            anchors = encode_pose_targets(R[cand[pick]], depths[cand[pick]], model_cfg)
    occ_points, occ_labels = _occupancy(src, T_cam_obj, cloud, cfg, model_cfg, rng, view, index)
    return ObjectSample(points=cloud.points, normals=cloud.normals, rgb=cloud.colors, graspness=graspness,
                        quality=quality, affordance=affordance, positive=positive, pose=pose, occ_points=occ_points,
                        occ_labels=occ_labels, anchor_poses=anchors, view=view,
                        object_id=src.object_id, name=src.name, T_cam_obj=T_cam_obj)


def other_objects_cam(assets: tuple[ObjectAsset, ...], objects: Mapping[int, Mapping[str, Any]],
                      T_cam_world: np.ndarray, skip: int, data: AssetData) -> np.ndarray:
    """(P, 3) camera-frame surface samples (5 mm voxels) of the on-table objects other than slot ``skip``."""
    parts = [np.zeros((0, 3))]
    for slot, meta in objects.items():
        if slot == skip or not meta.get("on_table", False):
            continue
        parts.append(transform_points(T_cam_world @ np.asarray(meta["T_world_obj"]), data.scene_points(assets[slot])))
    return np.concatenate(parts)
