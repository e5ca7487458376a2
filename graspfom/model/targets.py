"""Per-point training targets and how each is defined (the paper leaves affordance open).

An annotator (analytic here, :mod:`graspfom.model.synthetic`; the project's grasp annotator later)
describes, for every query point i, C candidate grasps with the gripper origin at p_i:
rotation R_ic (camera frame, columns = approach, closing, z), depth d_ic [m], μ_ic = the smallest
friction coefficient that gives force closure (inf: none) and a collision-free flag. From those:

- **valid** candidate: collision-free and μ_ic ≤ ``mu_valid`` (GraspNet's 0.8).
- **quality** q_ic = clip(log(μ_max / μ_ic) / log(μ_max / μ_min), 0, 1) for valid ones, else 0
  (GSNet's score transform); the point target q_i = max_c q_ic.
- **graspness** s_i = (fraction of valid candidates at i) / (largest such fraction on the object),
  GSNet's min-max normalised point graspness, in [0, 1]; or, with a global ``graspness_scale``,
  min(fraction / scale, 1), so that points of hard, cluttered objects score lower than easy ones.
- **positive** (Ω⁺): points with at least one valid candidate.
- **best pose** x0_i: the canonical normalised [6-D rotation, depth] of the best candidate (highest q,
  ties to the deeper grasp), :func:`graspfom.model.anchors.encode_pose_targets`.
- **affordance** a_i = exp(−r_i² / (2 σ²)), r_i = distance from the object's centre of mass to the
  closing line of the best grasp (through p_i + (d/2) x along y); 0 off Ω⁺. Rationale: the benchmark
  lifts and holds; gravity's torque about the finger contact axis grows with r_i, so low-r grasps
  keep the object from rotating out of the hand.
- **occupancy**: full-shape samples (half uniform in the latent cube, half within ~1 cm of the
  surface) labelled inside (1) / outside (0) of the true mesh; they train the completion prior.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from graspfom.model.anchors import encode_pose_targets
from graspfom.model.config import ModelConfig


@dataclass(frozen=True)
class TargetConfig:
    """Attributes: mu_valid, mu_min, mu_max (friction coefficients), affordance_sigma σ [m]."""

    mu_valid: float = 0.8
    mu_min: float = 0.1
    mu_max: float = 1.2
    affordance_sigma: float = 0.03


@dataclass(frozen=True)
class PointTargets:
    """Targets for one object view with N query points and Q occupancy samples.

    Attributes:
        graspness: (N,) s_i ∈ [0, 1]. quality: (N,) q_i ∈ [0, 1]. affordance: (N,) a_i ∈ [0, 1].
        positive: (N,) bool Ω⁺. pose: (N, 7) x0_i (zeros off Ω⁺).
        occ_points: (Q, 3) camera-frame samples [m]. occ_labels: (Q,) 1 inside, 0 outside.
    """

    graspness: np.ndarray
    quality: np.ndarray
    affordance: np.ndarray
    positive: np.ndarray
    pose: np.ndarray
    occ_points: np.ndarray
    occ_labels: np.ndarray


def candidate_quality(friction: np.ndarray, valid: np.ndarray, cfg: TargetConfig) -> np.ndarray:
    """q_ic from μ_ic (any shape); 0 where not valid."""
    mu = np.clip(np.where(np.isfinite(friction), friction, cfg.mu_max), cfg.mu_min, cfg.mu_max)
    q = np.log(cfg.mu_max / mu) / np.log(cfg.mu_max / cfg.mu_min)
    return np.where(valid, np.clip(q, 0.0, 1.0), 0.0)


def targets_from_candidates(
    points: npt.ArrayLike,
    rotations: npt.ArrayLike,
    depths: npt.ArrayLike,
    friction: npt.ArrayLike,
    collision_free: npt.ArrayLike,
    center_of_mass: npt.ArrayLike,
    occ_points: npt.ArrayLike,
    occ_labels: npt.ArrayLike,
    config: ModelConfig,
    target_config: TargetConfig | None = None,
    valid_fraction: npt.ArrayLike | None = None,
    graspness_scale: float | None = None,
) -> PointTargets:
    """Builds :class:`PointTargets` from per-point candidates (definitions in the module docstring).

    ``valid_fraction`` (N,): the share of each point's candidates that are valid when only some were
    tested (default: the share of ``collision_free`` & μ ≤ mu_valid). ``graspness_scale``: graspness is
    min(fraction / scale, 1), comparable across objects; None normalises by the object's largest fraction.

    Args:
        points: (N, 3) query points, camera frame [m].
        rotations: (N, C, 3, 3) candidate rotations; depths: (N, C) [m]; friction: (N, C) μ (inf = none);
        collision_free: (N, C) bool.
        center_of_mass: (3,) object centre of mass, camera frame [m].
        occ_points, occ_labels: (Q, 3) [m] and (Q,) occupancy samples.
    """
    cfg = target_config if target_config is not None else TargetConfig()
    p = np.asarray(points, dtype=np.float64)
    R = np.asarray(rotations, dtype=np.float64)
    d = np.asarray(depths, dtype=np.float64)
    mu = np.asarray(friction, dtype=np.float64)
    n, c = d.shape
    if p.shape != (n, 3) or R.shape != (n, c, 3, 3) or mu.shape != (n, c):
        raise ValueError(f"candidate arrays disagree: points {p.shape}, rotations {R.shape}, depths {d.shape}, "
                         f"friction {mu.shape}; expected (N, 3), (N, C, 3, 3), (N, C), (N, C)")
    valid = np.asarray(collision_free, dtype=bool) & (mu <= cfg.mu_valid)
    vu, vc = np.nonzero(valid)
    return targets_from_valid(p, vu, R[vu, vc], d[vu, vc], mu[vu, vc], center_of_mass, occ_points, occ_labels,
                              config, valid.mean(axis=1) if valid_fraction is None else valid_fraction, cfg,
                              graspness_scale)


def targets_from_valid(
    points: npt.ArrayLike,
    owner: npt.ArrayLike,
    rotations: npt.ArrayLike,
    depths: npt.ArrayLike,
    friction: npt.ArrayLike,
    center_of_mass: npt.ArrayLike,
    occ_points: npt.ArrayLike,
    occ_labels: npt.ArrayLike,
    config: ModelConfig,
    valid_fraction: npt.ArrayLike,
    target_config: TargetConfig | None = None,
    graspness_scale: float | None = None,
) -> PointTargets:
    """:func:`targets_from_candidates` from the valid candidates alone (a sparse list; equal scores keep their
    order): ``owner`` (M,) the query point of each, ``rotations`` (M, 3, 3), ``depths`` (M,) [m], ``friction``
    (M,) μ; ``valid_fraction`` (N,) each point's share of valid candidates."""
    cfg = target_config if target_config is not None else TargetConfig()
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    vu = np.asarray(owner, dtype=np.int64)
    R = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    d = np.asarray(depths, dtype=np.float64).reshape(-1)
    q_v = candidate_quality(np.asarray(friction, dtype=np.float64), np.ones(vu.size, dtype=bool), cfg)
    order = np.lexsort((-(q_v + 1e-6 * d), vu))  # per point best first, ties → deeper, then input order
    first = order[np.r_[True, vu[order][1:] != vu[order][:-1]]] if vu.size else order
    positive = np.zeros(n, dtype=bool)
    positive[vu[first]] = True
    quality = np.zeros(n)
    quality[vu[first]] = q_v[first]
    R_best, d_best = np.tile(np.eye(3), (n, 1, 1)), np.full(n, 0.5 * (config.depth_min + config.depth_max))
    R_best[vu[first]], d_best[vu[first]] = R[first], d[first]
    frac = np.asarray(valid_fraction, dtype=np.float64)
    if graspness_scale is not None:
        graspness = np.minimum(frac / graspness_scale, 1.0)
    else:
        graspness = frac / frac.max() if frac.max() > 0 else frac
    pose = np.where(positive[:, None], encode_pose_targets(R_best, d_best, config), 0.0)
    line_point = p + 0.5 * d_best[:, None] * R_best[:, :, 0]
    to_com = np.asarray(center_of_mass, dtype=np.float64) - line_point
    y = R_best[:, :, 1]
    r = np.linalg.norm(to_com - np.sum(to_com * y, axis=1, keepdims=True) * y, axis=1)
    affordance = np.where(positive, np.exp(-(r**2) / (2.0 * cfg.affordance_sigma**2)), 0.0)
    return PointTargets(graspness=graspness, quality=quality, affordance=affordance, positive=positive,
                        pose=pose, occ_points=np.asarray(occ_points, dtype=np.float64),
                        occ_labels=np.asarray(occ_labels, dtype=np.float64))
