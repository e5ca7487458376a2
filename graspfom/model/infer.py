"""Per-object inference: camera-frame points + normals + colours of masked objects → ranked grasps.

For each object: prepare (:mod:`graspfom.model.batching`), encode (all objects in one batch), pick the
``num_seeds`` points (or the object's share of ``seed_budget``) with the highest point score
φ_i = σ(ŝ_i) · max(q̂_i, 0) · (1 + λ_aff σ(â_i)), run truncated DDIM from every anchor (noise from the
caller's generator; one batch for all objects), decode [R, depth], place the gripper origin at the seed point
and set the width from the observed points between the fingers along the predicted closing axis
(``width_mode``: by default the fingers are centred on the extent of the observed points and of the decoded
surface, which with ``fit_margin`` on each side must fit the opening; the width adds ``width_margin``), score

    Score_{i,k} = φ_i · (1 + λ_view ρ_{i,k}) · softmax(π_i)_k,   ρ = approach · world −z  (``view_term``),

drop hypotheses whose hand contains ``collision_points`` or more observed points of the object or of
``scene_points`` (``collision_hand``: by default the physical hand swept along its approach, tested lazily
inside pose NMS; ``collision_filter`` switches this off) or — completion-aware, ``mesh_collision`` — surface
points of any object's decoded mesh (the hidden backs the cloud lacks), apply pose NMS and return a
:class:`~graspfom.grasp.GraspGroup` in the camera frame, best first. Meshes of all objects are decoded in
one batch, coarse-to-fine (:func:`graspfom.model.mesh.extract_meshes`), cut to the space above the table and
behind what the depth image shows (``mesh_table_cut``, ``mesh_free_space``). Bad input never raises: the object
gets an empty group and a ``reason``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import torch
from scipy.spatial import cKDTree

from graspfom.grasp import kernels
from graspfom.grasp.approach_check import Obstacles, approach_below_plane, approach_collides, off_table
from graspfom.grasp.group import GraspGroup
from graspfom.grasp.gripper import DEFAULT_GRIPPER, GripperGeometry
from graspfom.model.anchors import decode_pose_targets
from graspfom.model.batching import PreparedObject, collate_objects, prepare_object
from graspfom.model.checkpoint import load_checkpoint
from graspfom.model.config import INFERENCE_FIELDS, ModelConfig
from graspfom.model.diffusion import AnchoredDiffusion
from graspfom.meshes import surface_points
from graspfom.model.mesh import AllowedSpace, PredictedMesh, above_plane, behind_depth, extract_mesh_levels
from graspfom.model.net import Encoded, GraspFoM
from graspfom.model.prior import PriorOutput
from graspfom.observation import voxel_first


@dataclass(frozen=True)
class ObjectObservation:
    """One masked object.

    Attributes:
        points: (N, 3) camera-frame points [m] (OpenCV); NaN rows and z <= 0 are dropped.
        normals: (N, 3) normals (any length, any sign: normalised and turned towards the camera here).
        rgb: (N, 3) colours (uint8 or [0, 1]); shape-checked, not used by the built-in prior.
        object_id: written into the grasp rows' object_id column.
        prior_output: an external latent (e.g. from a LatentCache) for ``prior="external"`` models.
    """

    points: np.ndarray
    normals: np.ndarray
    rgb: np.ndarray
    object_id: int = -1
    prior_output: PriorOutput | None = None


@dataclass(frozen=True)
class ObjectPrediction:
    """grasps best first (camera frame); mesh when asked for; reason = "" on success, else why empty.
    ``collision_mesh``: the surface the completion-aware hand tests used (``mesh_collision_level``), when it is
    not the mesh itself."""

    grasps: GraspGroup
    mesh: PredictedMesh | None = None
    collision_mesh: PredictedMesh | None = None
    reason: str = ""
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.reason


def point_scores(enc: Encoded, lambda_aff: float) -> torch.Tensor:
    """φ (B, N) = σ(ŝ) · max(q̂, 0) · (1 + λ_aff σ(â))."""
    return torch.sigmoid(enc.grasp_logits) * enc.quality.clamp_min(0.0) * (
        1.0 + lambda_aff * torch.sigmoid(enc.affordance_logits))


def hand_frame_points(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(P, 3) camera points in each of H grasp frames: (H, P, 3)."""
    return np.matmul(points[None] - t[:, None, :], R)


def local_widths(local: np.ndarray, depth: np.ndarray, gripper: GripperGeometry, margin: float) -> np.ndarray:
    """Width per hypothesis from (H, P, 3) hand-frame points: 2 max|y| of the points in the closing region
    (x ∈ [−depth_base, depth], |z| ≤ height / 2, |y| ≤ max_opening) plus 2 · margin, clipped to
    [0, max_opening] (an object wider than the hand gets the full opening)."""
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    between = ((x >= -gripper.depth_base) & (x <= depth[:, None]) & (np.abs(z) <= gripper.finger_height / 2)
               & (np.abs(y) <= gripper.max_opening))
    extent = np.where(between, np.abs(y), 0.0).max(axis=1)
    return np.clip(2.0 * extent + 2.0 * margin, 0.0, gripper.max_opening)


def seeds_per_object(config: ModelConfig, objects: int) -> int:
    """Seed points each of an observation's ``objects`` gets (``num_seeds``, or its share of ``seed_budget``)."""
    if config.seed_budget is None or objects < 1:
        return config.num_seeds
    return max(config.num_seeds, config.seed_budget // objects)


def centred_widths(local: np.ndarray, depth: np.ndarray, gripper: GripperGeometry, margin: float,
                   fit_margin: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(width, offset, fits) per hypothesis from (H, P, 3) hand-frame points in the closing region
    (x ∈ [−depth_base, depth], |z| ≤ height / 2, |y| ≤ max_opening): ``offset`` [m] along the closing axis
    moves the origin to the middle of their extent [y_lo, y_hi], ``width`` = y_hi − y_lo + 2 · margin
    (clipped to max_opening), ``fits`` = some point lies in the region and the extent grown by ``fit_margin``
    on each side (None: ``margin``) fits the hand (an object wider than the hand is no grasp)."""
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    between = ((x >= -gripper.depth_base) & (x <= depth[:, None]) & (np.abs(z) <= gripper.finger_height / 2)
               & (np.abs(y) <= gripper.max_opening))
    hi = np.where(between, y, -np.inf).max(axis=1)
    lo = np.where(between, y, np.inf).min(axis=1)
    return _widths(between.any(axis=1), lo, hi, gripper, margin, fit_margin)


def _widths(found: np.ndarray, lo: np.ndarray, hi: np.ndarray, gripper: GripperGeometry, margin: float,
            fit_margin: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(width, offset, fits) of :func:`centred_widths` from the extents [lo, hi] (any value where not found)."""
    hi, lo = np.where(found, hi, 0.0), np.where(found, lo, 0.0)
    extent = hi - lo
    width = np.where(found, extent + 2.0 * margin, 0.0)
    fit = margin if fit_margin is None else fit_margin
    fits = found & (extent + 2.0 * fit <= gripper.max_opening)
    return np.minimum(width, gripper.max_opening), (hi + lo) / 2, fits


def centred_widths_by_seed(points: np.ndarray, R: np.ndarray, t: np.ndarray, depth: np.ndarray, k: int,
                           gripper: GripperGeometry, margin: float, fit_margin: float | None = None
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`centred_widths` of the (P, 3) camera-frame ``points`` in H = S·k hands whose origins come in runs
    of ``k`` equal rows of ``t`` (the hypotheses of one seed point), without the (H, P, 3) array: each seed
    moves only the points within reach of its closing region (a ball) into its k frames, one point at a time
    (:func:`graspfom.grasp.kernels.closing_extents`). The widths, offsets and fits of :func:`centred_widths` of
    ``hand_frame_points(points, R, t)`` (up to the last bit of a coordinate)."""
    reach_x = max(gripper.depth_base, float(depth.max())) if len(depth) else gripper.depth_base
    radius = float(np.sqrt(reach_x**2 + gripper.max_opening**2 + (gripper.finger_height / 2) ** 2))
    # the ball is grown by a hair so that a point exactly at its radius is not lost
    lo, hi = kernels.closing_extents(points, R, t, depth, k, gripper.depth_base, gripper.finger_height / 2,
                                     gripper.max_opening, radius * (1 + 1e-9))
    return _widths(np.isfinite(lo), lo, hi, gripper, margin, fit_margin)


def hand_collisions(local: np.ndarray, width: np.ndarray, depth: np.ndarray, gripper: GripperGeometry) -> np.ndarray:
    """(H,) number of observed points inside the two finger boxes or the palm box."""
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    half, th = width[:, None] / 2, gripper.finger_thickness
    in_z = np.abs(z) <= gripper.finger_height / 2
    fingers = in_z & (x >= -gripper.depth_base) & (x <= depth[:, None]) & (np.abs(y) > half) & (np.abs(y) <= half + th)
    palm = in_z & (x < -gripper.depth_base) & (x >= -gripper.depth_base - th) & (np.abs(y) <= half + th)
    return (fingers | palm).sum(axis=1)


def hand_radius(gripper: GripperGeometry, depth_max: float) -> float:
    """Radius [m] of a ball around the grasp origin that contains the whole hand model."""
    reach_x = max(depth_max, gripper.depth_base + gripper.finger_thickness)
    reach_y = gripper.max_opening / 2 + gripper.finger_thickness
    return float(np.sqrt(reach_x**2 + reach_y**2 + (gripper.finger_height / 2) ** 2))


def _scene_cloud(scene_points: np.ndarray | None, voxel_size: float) -> cKDTree:
    """KD-tree of the finite scene points, one per ``voxel_size`` voxel (empty when None)."""
    p = np.zeros((0, 3)) if scene_points is None else np.asarray(scene_points, dtype=np.float64).reshape(-1, 3)
    p = p[np.isfinite(p).all(axis=1)]
    return cKDTree(p[voxel_first(p, voxel_size)])


def _check_observation(obs: ObjectObservation) -> str:
    for name in ("points", "normals", "rgb"):
        arr = np.asarray(getattr(obs, name))
        if arr.ndim != 2 or arr.shape[1] != 3:
            return f"`{name}` must have shape (N, 3), got {arr.shape}"
    if len(obs.points) != len(obs.normals) or len(obs.points) != len(obs.rgb):
        return f"points, normals and rgb lengths differ: {len(obs.points)}, {len(obs.normals)}, {len(obs.rgb)}"
    return ""


#: Voxel [m] of the observed cloud the physical hand is tested against inside the model (a coarse pre-test for
#: pose NMS; the approach filter of ``benchmarks.policies`` tests the kept grasps again on a finer cloud).
PHYSICAL_TEST_VOXEL = 0.008

def decoded_surface(mesh: PredictedMesh, voxel: float) -> np.ndarray:
    """(M, 3) surface points of a decoded mesh (camera frame [m]), the first of each ``voxel`` [m] cell."""
    points = surface_points(mesh)
    return points[voxel_first(points, voxel)] if len(points) else points


def completed_obstacles(surfaces: Sequence[np.ndarray | None]) -> Obstacles | None:
    """The completion-aware obstacles of pose NMS (``ModelConfig.mesh_collision``): every object's decoded surface
    (:func:`decoded_surface`) on the observed cloud's :data:`PHYSICAL_TEST_VOXEL` grid (on a 5 mm grid the test
    cost several times as much); None when no object has a surface."""
    known = [s for s in surfaces if s is not None and len(s)]
    if not known:
        return None
    every = np.concatenate(known)
    return Obstacles(every[voxel_first(every, PHYSICAL_TEST_VOXEL)])


class GraspFoMPredictor:
    """Batched per-object inference with a trained :class:`GraspFoM`.

    Args:
        model: the network (put in eval mode here).
        gripper: hand geometry for widths and the collision filter.
    """

    def __init__(self, model: GraspFoM, gripper: GripperGeometry = DEFAULT_GRIPPER,
                 overrides: Mapping[str, Any] | None = None) -> None:
        if not model.has_anchors:
            raise ValueError("the model's anchor bank is empty; load a checkpoint or call model.set_anchors(...)")
        overrides = dict(overrides or {})
        fixed = sorted(set(overrides) - set(INFERENCE_FIELDS))
        if fixed:
            raise ValueError(f"{fixed} are fixed by training: train one checkpoint per setting "
                             f"(python -m graspfom.train ... --model {fixed[0]}=VALUE) and compare them with "
                             "graspfom-bench ablate --grid checkpoint=A.pt,B.pt; "
                             f"inference-time fields: {list(INFERENCE_FIELDS)}")
        if overrides:
            config = dataclasses.replace(model.config, **overrides)
            if not config.updater and model.updater is not None:
                model.updater = None  # the ablation "updater off at inference": Z' = Z
            elif config.updater and model.updater is None:
                raise ValueError("updater=on needs a checkpoint trained with the updater")
            model.config = config
        # conv weights channels-last: oneDNN's 3D convolutions run ~1.5x faster in that layout on CPU (the 8-channel
        # outputs of the prior and the updater 2.4x); encode 89 -> 76 ms per 5-object view, one thread; the same
        # function to float32 rounding (a parameter's layout is not part of its values or of the checkpoint)
        self.model, self.gripper = model.eval().to(memory_format=torch.channels_last_3d), gripper
        self.config = model.config
        self.diffusion = AnchoredDiffusion(model.config)

    @classmethod
    def from_checkpoint(cls, path: str, overrides: Mapping[str, Any] | None = None) -> "GraspFoMPredictor":
        """Loads ``path``; ``overrides`` may change :data:`INFERENCE_FIELDS` (ablations at test time)."""
        return cls(load_checkpoint(path)[0], overrides=overrides)

    def predict(self, observations: Sequence[ObjectObservation], rng: np.random.Generator,
                with_mesh: bool = False, scene_points: np.ndarray | None = None,
                T_world_cam: np.ndarray | None = None, depth: np.ndarray | None = None,
                intrinsics: np.ndarray | None = None) -> list[ObjectPrediction]:
        """One :class:`ObjectPrediction` per observation, in order; never raises on bad data.

        Args:
            observations: the masked objects of one camera view.
            rng: the policy stream; draws the DDIM start noise and point subsets.
            with_mesh: also decode each object's updated latent into a camera-frame mesh.
            scene_points: optional (P, 3) camera-frame cloud of the whole view (table, other objects);
                when given, the collision filter also rejects hands that hit it (non-finite rows ignored).
            T_world_cam: the camera pose (world z up, table top at z = 0): gives world −z for
                ``view_term="gravity"`` and the table plane, tested exactly for the physical collision hand
                (scene points within :data:`~graspfom.grasp.approach_check.TABLE_BAND` of it are left to that
                test). None: the camera-ray view term, and the table only as scene points.
            depth, intrinsics: the view's (H, W) depth image [m] and (3, 3) K: meshes are cut to the space the
                image does not show empty (``mesh_free_space``); None: not cut.
        """
        T_wc = None if T_world_cam is None else np.asarray(T_world_cam, dtype=np.float64)
        if T_wc is not None and scene_points is not None:
            scene_points = np.asarray(scene_points, dtype=np.float64).reshape(-1, 3)
            scene_points = scene_points[off_table(scene_points, T_wc)]
        scene = _scene_cloud(scene_points, self.config.voxel_size)
        results: list[ObjectPrediction | None] = [None] * len(observations)
        prepared: list[tuple[int, PreparedObject]] = []
        for i, obs in enumerate(observations):
            reason = _check_observation(obs)
            if not reason and self.config.prior == "external" and obs.prior_output is None:
                reason = "this model uses an external prior; the observation has no prior_output"
            prep = reason or prepare_object(obs.points, obs.normals, self.config, rng, obs.prior_output)
            if isinstance(prep, str):
                results[i] = ObjectPrediction(grasps=GraspGroup(), reason=prep)
            else:
                prepared.append((i, prep))
        if prepared:
            allowed: list[AllowedSpace] = []
            if self.config.mesh_table_cut and T_wc is not None:
                # world height of a camera-frame point; a grown field's mesh shrinks back onto the table
                allowed.append(above_plane(T_wc[2, :3], float(T_wc[2, 3]) + self.config.occupancy_dilation))
            if self.config.mesh_free_space and depth is not None and intrinsics is not None:
                allowed.append(behind_depth(depth, intrinsics, self.config.mesh_free_margin))
            preds = self._predict_prepared(observations, prepared, rng, with_mesh, scene, T_wc, allowed)
            for (i, prep), pred in zip(prepared, preds):
                results[i] = pred
        return [r for r in results if r is not None]

    @torch.no_grad()
    def _predict_prepared(self, observations: Sequence[ObjectObservation], prepared: list[tuple[int, PreparedObject]],
                          rng: np.random.Generator, with_mesh: bool, scene: cKDTree, T_world_cam: np.ndarray | None,
                          allowed: Sequence[AllowedSpace] = ()) -> list[ObjectPrediction]:
        cfg, t0 = self.config, time.perf_counter()
        latents = None
        if cfg.prior == "external":
            latents = [observations[i].prior_output.latent for i, _ in prepared]  # type: ignore[union-attr]
        enc = self.model.encode(collate_objects([p for _, p in prepared], latents))
        phi = point_scores(enc, cfg.lambda_aff_rank).masked_fill(~torch.as_tensor(
            np.stack([p.valid for _, p in prepared])), -1.0)  # (B, N)
        per_object = seeds_per_object(cfg, len(prepared))
        seeds = [torch.topk(phi[b], min(per_object, p.num_valid)).indices for b, (_, p) in enumerate(prepared)]
        x0 = self._denoise_all(enc, seeds, rng)  # list of (S_b·K, 7), one DDIM run for all objects
        t_encode = time.perf_counter() - t0
        t1 = time.perf_counter()
        mesh_test = cfg.mesh_collision and cfg.collision_filter and cfg.collision_hand == "physical"
        meshes: list[PredictedMesh | None] = [None] * len(prepared)
        keepout: list[PredictedMesh | None] = [None] * len(prepared)  # the hand tests' surfaces, when not the meshes
        wider = cfg.mesh_collision_level != 0.0 and (mesh_test or with_mesh)
        if with_mesh or cfg.width_mode == "completed":  # one feature grid for all objects, queried per slice
            features = self.model.h_surf.inference_grid(enc.latent_updated)
            preps = [p for _, p in prepared]
            levels = (0.0, float(cfg.mesh_collision_level)) if wider else (0.0,)
            decoded = extract_mesh_levels(lambda q, rows: self.model.h_surf.query_inference(features[rows], q),
                                          [p.scale for p in preps], [p.shift for p in preps],
                                          [p.R_cam_lat for p in preps], levels, cfg.mesh_resolution,
                                          cfg.mesh_coarse, cfg.mesh_refine_margin, allowed=allowed,
                                          shrink=cfg.occupancy_dilation, smooth=cfg.mesh_smooth)
            meshes = list(decoded[0])
            if wider:
                keepout = list(decoded[1])
        t_mesh = time.perf_counter() - t1
        shared = None
        if scene.n > 0 and cfg.collision_hand == "physical":
            shared = Obstacles(scene.data[voxel_first(scene.data, PHYSICAL_TEST_VOXEL)])
        surfaces: list[np.ndarray | None] = [None] * len(prepared)
        if (mesh_test and not wider) or cfg.width_mode == "completed":
            surfaces = [None if m is None else decoded_surface(m, cfg.voxel_size) for m in meshes]
        completed = None
        if mesh_test:
            completed = completed_obstacles([None if k is None else decoded_surface(k, cfg.voxel_size)
                                             for k in keepout] if wider else surfaces)
        out = []
        for b, (i, prep) in enumerate(prepared):
            t2 = time.perf_counter()
            surface = surfaces[b] if cfg.width_mode == "completed" else None
            grasps = self._object_grasps(enc, b, phi[b], seeds[b], x0[b], prep, observations[i].object_id, scene,
                                         T_world_cam, shared, surface, completed)
            reason = "" if len(grasps) else "no grasp hypothesis survived the width and collision tests"
            out.append(ObjectPrediction(grasps=grasps, mesh=meshes[b] if with_mesh else None,
                                        collision_mesh=keepout[b] if with_mesh else None, reason=reason,
                                        timings={"encode_and_denoise_batch": t_encode, "mesh_batch": t_mesh,
                                                 "decode": time.perf_counter() - t2}))
        return out

    def _denoise_all(self, enc: Encoded, seeds: list[torch.Tensor], rng: np.random.Generator) -> list[torch.Tensor]:
        """Truncated DDIM from every anchor at every seed of every object, in one batch."""
        k = self.config.num_anchors
        h = torch.cat([enc.pose_features[b, s] for b, s in enumerate(seeds)])  # (S, d): one per seed, K rows each
        anchors = self.model.anchors.repeat(h.shape[0], 1)  # (M, 7) = (S·K, 7)
        noise = torch.as_tensor(rng.standard_normal(anchors.shape), dtype=torch.float32)
        x0 = self.diffusion.sample(lambda x_t, t: self.model.denoise(h, x_t, t), anchors, noise)  # (M, 7)
        return list(x0.split([len(s) * k for s in seeds]))

    def _scene_hits(self, scene: cKDTree, R: np.ndarray, t: np.ndarray, width: np.ndarray, depth: np.ndarray,
                    k: int) -> np.ndarray:
        """(S·K,) scene points inside each hand; the K hypotheses of a seed share its origin t."""
        radius = hand_radius(self.gripper, self.config.depth_max)
        hits = np.zeros(len(t), dtype=np.int64)
        for s, neighbours in enumerate(scene.query_ball_point(t[::k], r=radius)):
            if neighbours:
                rows = slice(s * k, (s + 1) * k)
                local = hand_frame_points(scene.data[neighbours], R[rows], t[rows])
                hits[rows] = hand_collisions(local, width[rows], depth[rows], self.gripper)
        return hits

    def _object_grasps(self, enc: Encoded, b: int, phi: torch.Tensor, seeds: torch.Tensor, x0: torch.Tensor,
                       prep: PreparedObject, object_id: int, scene: cKDTree, T_world_cam: np.ndarray | None,
                       scene_obstacles: Obstacles | None = None, surface: np.ndarray | None = None,
                       completed: Obstacles | None = None) -> GraspGroup:
        cfg = self.config
        k = cfg.num_anchors
        R, depth = decode_pose_targets(x0.double().numpy(), cfg)
        seed_idx = seeds.numpy().repeat(k)
        t = prep.points[seed_idx]  # (S·K, 3) gripper origin at the seed point
        cloud = prep.points[prep.valid]
        if cfg.width_mode in ("centred", "completed"):
            extent = cloud if surface is None or len(surface) == 0 else np.concatenate([cloud, surface])
            width, offset, fits = centred_widths_by_seed(extent, R, t, depth, k, self.gripper, cfg.width_margin,
                                                         cfg.fit_margin)
            t = t + offset[:, None] * R[:, :, 1]
        else:
            local = hand_frame_points(cloud, R, t)  # (S·K, P, 3)
            width, fits = local_widths(local, depth, self.gripper, cfg.width_margin), np.ones(len(t), dtype=bool)
        if cfg.view_term == "gravity" and T_world_cam is not None:
            rho = R[:, :, 0] @ -T_world_cam[2, :3]  # approach · world −z
        else:
            rho = np.sum(R[:, :, 0] * t / np.linalg.norm(t, axis=1, keepdims=True), axis=1)
        mode_prob = torch.softmax(enc.mode_logits[b, seeds], dim=-1).reshape(-1).double().numpy()  # (S·K,)
        score = phi[seeds].double().numpy().repeat(k) * (1.0 + cfg.lambda_view * rho) * mode_prob
        keep = np.isfinite(score) & fits
        if cfg.collision_filter and cfg.collision_hand == "graspnet":
            if cfg.width_mode != "seed":
                local = hand_frame_points(cloud, R, t)
            hits = hand_collisions(local, width, depth, self.gripper)
            if scene.n > 0:
                hits = hits + self._scene_hits(scene, R, t, width, depth, k)
            keep &= hits < cfg.collision_points
        group = GraspGroup.from_poses(R[keep], t[keep], width[keep], depths=depth[keep], scores=score[keep],
                                      heights=cfg.grasp_height, object_ids=object_id)
        if cfg.collision_filter and cfg.collision_hand == "physical":
            # the scene cloud holds the object's own pixels too
            obstacles = (scene_obstacles if scene_obstacles is not None
                         else Obstacles(cloud[voxel_first(cloud, PHYSICAL_TEST_VOXEL)]))

            def free(idx: np.ndarray) -> np.ndarray:
                g = group[idx]
                ok = np.ones(len(g), dtype=bool)
                if T_world_cam is not None:  # the exact plane test first: it is the cheapest and drops the most
                    ok = ~approach_below_plane(g.transformed(T_world_cam), cfg.hand_open_margin, cfg.hand_pregrasp,
                                               gripper=self.gripper)
                if ok.any():
                    rest = np.nonzero(ok)[0]
                    ok[rest] = ~approach_collides(obstacles, g[rest], cfg.hand_open_margin, cfg.hand_pregrasp,
                                                  self.gripper, min_points=cfg.collision_points,
                                                  clearance=cfg.hand_clearance)
                if completed is not None and ok.any():  # only the hands the table and the cloud let through
                    rest = np.nonzero(ok)[0]
                    ok[rest] = ~approach_collides(completed, g[rest], cfg.hand_open_margin, cfg.hand_pregrasp,
                                                  self.gripper, min_points=cfg.mesh_collision_points,
                                                  clearance=-cfg.mesh_collision_tolerance)
                return ok

            # 64 per collision call: the same kept grasps as 8 or 32 (NMS of the accepted ones either way), fewer
            # calls; the NMS 27 -> 23 ms per 5-object Clutter-v0 view against 32 (35 ms at 16; one thread, idle)
            return group[group.nms_indices(cfg.nms_translation, cfg.nms_rotation, accept=free, batch=64)]
        return group.nms(cfg.nms_translation, cfg.nms_rotation)
