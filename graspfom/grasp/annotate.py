"""GraspNet-style dense grasp labels for any object (mesh points + SDF), in graspnetAPI's layout.

Output (``grasp_label/%03d_labels.npz`` layout, object frame, metres; see ``graspnet-eval-spec.md`` §1.3):

========== ======================= ==========================================================
points     (Np, 3) float32         grasp points on the surface (voxel-downsampled samples)
offsets    (Np, V, A, D, 3) float32 (in-plane angle [rad], depth [m], width [m]) per grasp
collision  (Np, V, A, D) bool      the gripper boxes hit the object itself
scores     (Np, V, A, D) float32   minimal friction coefficient μ with force closure, −1 = invalid
========== ======================= ==========================================================

Grasp (p, view v, angle θ, depth d): approach a = −v, rotation ``R = [a, y₀, a × y₀] · Rx(θ)``
(graspnetAPI ``batch_viewpoint_params_to_matrix``), origin t = p, fingertips at p + d·a. The jaws close
from the full opening (``GripperGeometry.max_opening``) on the contact line through p + d·a along R[:, 1]
(:func:`annotator_contacts`: sphere tracing to the first surface crossing of each jaw, SDF-gradient
normals — the fast counterpart of dex-net's search); μ is the smallest of
``config.mus`` whose friction cone holds both contacts; width = contact distance + ``width_margin``.
A grasp is invalid (−1) when a jaw starts inside the object (object wider than the opening), the
contacts are missing, the width exceeds the opening, or the gripper boxes collide with the object's own
points. Views facing into the surface at p (v · n ≤ 0: the palm would sit inside) are marked colliding
without the box test.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from graspfom.errors import ConfigError
from graspfom.grasp.analytic import Contacts, cone_angles, friction_scores, voxel_downsample
from graspfom.grasp.gripper import DEFAULT_GRIPPER, GripperGeometry
from graspfom.grasp.sdf import SdfGrid

if TYPE_CHECKING:
    from graspfom.grasp.group import GraspGroup

#: μ bins of GraspNet-1B's labels (0.1 is the best grasp).
LABEL_MUS: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


@dataclass(frozen=True)
class AnnotatorConfig:
    """Label sampling.

    Attributes:
        point_voxel: voxel size [m] for the grasp points (GraspNet: 0.005).
        max_points: cap on grasp points (evenly strided, deterministic); None keeps all.
        num_views: approach views on the Fibonacci sphere (300).
        num_angles: in-plane angles θ = i·π/num_angles (12).
        depths: fingertip depths [m] beyond the grasp point (0.01..0.04).
        mus: friction bins, ascending.
        width_margin: added to the contact distance to get the label width [m] (total, both sides).
        collision_voxel: voxel [m] of the object cloud used for the self-collision box test.
        chunk: grasps per vectorised batch (memory ≈ chunk × 1 kB).
        gripper: hand geometry (opening and boxes).
    """

    point_voxel: float = 0.005
    max_points: int | None = 400
    num_views: int = 300
    num_angles: int = 12
    depths: tuple[float, ...] = (0.01, 0.02, 0.03, 0.04)
    mus: tuple[float, ...] = LABEL_MUS
    width_margin: float = 0.01
    collision_voxel: float = 0.005
    chunk: int = 8192
    gripper: GripperGeometry = field(default=DEFAULT_GRIPPER)

    def __post_init__(self) -> None:
        for name in ("point_voxel", "collision_voxel"):
            if not 0.0 < getattr(self, name) < 0.1:
                raise ConfigError(f"AnnotatorConfig.{name} must be in (0, 0.1) m, got {getattr(self, name)!r}")
        for name in ("num_views", "num_angles", "chunk"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"AnnotatorConfig.{name} must be >= 1, got {getattr(self, name)!r}")
        if self.max_points is not None and self.max_points < 1:
            raise ConfigError(f"AnnotatorConfig.max_points must be >= 1 or None, got {self.max_points!r}")
        if not self.depths or min(self.depths) <= 0 or max(self.depths) > self.gripper.max_depth + 1e-9:
            raise ConfigError(f"AnnotatorConfig.depths must lie in (0, {self.gripper.max_depth}] m, got {self.depths}")
        if list(self.mus) != sorted(self.mus) or min(self.mus) <= 0:
            raise ConfigError(f"AnnotatorConfig.mus must be positive and ascending, got {self.mus}")
        if not 0.0 <= self.width_margin < self.gripper.max_opening:
            raise ConfigError(f"AnnotatorConfig.width_margin must be in [0, max_opening), got {self.width_margin!r}")


def fibonacci_views(n: int = 300) -> np.ndarray:
    """(n, 3) graspnetAPI ``generate_views``: unit vectors from the grasp point towards the gripper."""
    phi = (np.sqrt(5) - 1) / 2
    i = np.arange(n, dtype=np.float32)
    z = (2 * i + 1) / n - 1
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(2 * i * np.pi * phi), r * np.sin(2 * i * np.pi * phi), z], axis=-1).astype(np.float64)


def viewpoint_rotations(approach: npt.ArrayLike, angle: npt.ArrayLike) -> np.ndarray:
    """(n, 3, 3) graspnetAPI ``batch_viewpoint_params_to_matrix(approach, angle)``."""
    x = np.asarray(approach, dtype=np.float64).reshape(-1, 3)
    theta = np.broadcast_to(np.asarray(angle, dtype=np.float64), (x.shape[0],))
    y = np.stack([-x[:, 1], x[:, 0], np.zeros(len(x))], axis=-1)
    y[np.linalg.norm(y, axis=-1) == 0] = (0.0, 1.0, 0.0)
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    R2 = np.stack([x, y, np.cross(x, y)], axis=-1)
    c, s = np.cos(theta), np.sin(theta)
    R1 = np.zeros((len(x), 3, 3))
    R1[:, 0, 0] = 1.0
    R1[:, 1, 1], R1[:, 1, 2], R1[:, 2, 1], R1[:, 2, 2] = c, -s, s, c
    return R2 @ R1


def sdf_normals(sdf: SdfGrid, points: npt.ArrayLike) -> np.ndarray:
    """(n, 3) outward unit normals from central differences of the SDF (one cell apart)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    h = sdf.resolution
    grad = np.stack([sdf.query(p + h * e) - sdf.query(p - h * e) for e in np.eye(3)], axis=-1)
    return grad / np.maximum(np.linalg.norm(grad, axis=-1, keepdims=True), 1e-12)


def grasp_points(surface_points: npt.ArrayLike, config: AnnotatorConfig) -> np.ndarray:
    """Voxel-downsampled grasp points, capped to ``max_points`` by an even stride."""
    pts = voxel_downsample(surface_points, config.point_voxel)
    if config.max_points is not None and len(pts) > config.max_points:
        pts = pts[np.linspace(0, len(pts) - 1, config.max_points).round().astype(np.int64)]
    return pts


def self_collisions(cloud: np.ndarray, R: np.ndarray, t: np.ndarray, widths: np.ndarray, depths: np.ndarray,
                    gripper: GripperGeometry = DEFAULT_GRIPPER, chunk_elems: int = 3_000_000) -> np.ndarray:
    """(n,) bool: a finger or the palm box contains a cloud point — the box test of
    :func:`graspfom.grasp.analytic.gripper_point_masks` in float32 with one matrix product per batch
    (the annotator's fast path; AP uses the float64 original)."""
    c = np.asarray(cloud, dtype=np.float32)
    h, f, b = gripper.finger_height / 2, gripper.finger_thickness, gripper.depth_base
    out = np.zeros(len(R), dtype=bool)
    step = max(1, chunk_elems // max(len(c), 1))
    for s in range(0, len(R), step):
        Rs = np.asarray(R[s : s + step], dtype=np.float32)
        m = len(Rs)
        local = (c @ Rs.transpose(1, 0, 2).reshape(3, 3 * m)).reshape(len(c), m, 3)
        local -= np.einsum("mk,mkj->mj", t[s : s + step].astype(np.float32), Rs)[None]
        x, y, z = local[..., 0], np.abs(local[..., 1]), local[..., 2]
        half = (widths[s : s + step] / 2).astype(np.float32)[None]
        dep = depths[s : s + step].astype(np.float32)[None]
        slab = (z > -h) & (z < h) & (y < half + f)
        finger = (x > -b) & (x < dep) & (y > half)
        palm = (x > -(b + f)) & (x < -b)
        out[s : s + step] = np.any(slab & (finger | palm), axis=0)
    return out


class _FastSdf:
    """Trilinear SDF lookups through ``scipy.ndimage.map_coordinates`` (C speed) for the annotator."""

    def __init__(self, sdf: SdfGrid) -> None:
        from scipy.ndimage import map_coordinates

        self._map, self.sdf = map_coordinates, sdf
        self._hi = np.asarray(sdf.dims, dtype=np.float64) - 1.0

    def __call__(self, points: np.ndarray) -> np.ndarray:
        u = self.sdf.to_grid(points.reshape(-1, 3))
        c = np.clip(u, 0.0, self._hi)
        val = self._map(self.sdf.values, c.T, order=1, mode="nearest")
        gap = np.linalg.norm(u - c, axis=1) * self.sdf.resolution
        return np.where(gap > 0, gap + np.abs(val), val).reshape(points.shape[:-1])

    def normals(self, points: np.ndarray) -> np.ndarray:
        h = self.sdf.resolution
        g = np.stack([self(points + h * e) - self(points - h * e) for e in np.eye(3)], axis=-1)
        return g / np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-12)


def _trace(f: _FastSdf, starts: np.ndarray, dirs: np.ndarray, length: float, iters: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Sphere tracing from ``starts`` along unit ``dirs`` up to ``length`` [m]: (hit (n,), points (n, 3))."""
    tol = 0.05 * f.sdf.resolution
    t = np.zeros(len(starts))
    active = np.ones(len(starts), dtype=bool)
    hit = np.zeros(len(starts), dtype=bool)
    for _ in range(iters):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        d = f(starts[idx] + t[idx, None] * dirs[idx])
        done = d < tol
        hit[idx[done]] = True
        t[idx] += np.where(done, np.maximum(d, 0.0), np.maximum(d, tol))
        active[idx[done]] = False
        active &= t <= length
    return hit & (t <= length), starts + t[:, None] * dirs


def annotator_contacts(sdf: SdfGrid, centers: np.ndarray, axes: np.ndarray, opening: float) -> Contacts:
    """Jaw contacts by sphere tracing inwards from ``center ∓ opening/2 · axis`` (gradient normals).

    The annotator's fast counterpart of :func:`graspfom.grasp.analytic.find_contacts`: same contact
    line, the first surface crossing of each jaw; normals from SDF central differences.
    """
    f = _FastSdf(sdf)
    n = len(centers)
    hit1, p1 = _trace(f, centers - opening / 2 * axes, axes, opening / 2)
    hit2, p2 = _trace(f, centers + opening / 2 * axes, -axes, opening / 2)
    found = hit1 & hit2
    points = np.stack([p1, p2], axis=1)
    normals = np.full((n, 2, 3), np.nan)
    if found.any():
        normals[found] = f.normals(points[found].reshape(-1, 3)).reshape(-1, 2, 3)
    points[~found] = np.nan
    return Contacts(found, points, normals)


def score_grasps(sdf: SdfGrid, cloud: np.ndarray, p: np.ndarray, R: np.ndarray, d: np.ndarray,
                 config: AnnotatorConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Labels of n grasps (object frame): ``(score μ or −1, width [m] (0 if invalid), self-collision)``.

    Args:
        sdf: object SDF. cloud: (P, 3) object points for the box test.
        p: (n, 3) grasp origins [m]. R: (n, 3, 3) rotations (x approach, y closing). d: (n,) depths [m].
    """
    opening = config.gripper.max_opening
    centers, axes = p + d[:, None] * R[:, :, 0], R[:, :, 1]
    f = _FastSdf(sdf)
    live = np.nonzero((f(centers - opening / 2 * axes) > 0) & (f(centers + opening / 2 * axes) > 0))[0]
    score = np.full(len(p), -1.0)
    width = np.zeros(len(p))
    if live.size:  # a jaw that starts inside the object (object wider than the opening) cannot grasp
        contacts = annotator_contacts(sdf, centers[live], axes[live], opening)
        dist = np.linalg.norm(contacts.points[:, 1] - contacts.points[:, 0], axis=-1)
        width[live] = np.where(contacts.found, dist + config.width_margin, 0.0)
        s_live = friction_scores(cone_angles(contacts), config.mus)
        s_live[~contacts.found] = -1.0
        score[live] = s_live
    score[width > opening] = -1.0
    collision = np.zeros(len(p), dtype=bool)
    test = score > 0
    if test.any():
        collision[test] = self_collisions(cloud, R[test], p[test], width[test], d[test], config.gripper)
    score[collision] = -1.0
    return score, np.where(score > 0, width, 0.0), collision


def annotate_object(surface_points: npt.ArrayLike, sdf: SdfGrid, config: AnnotatorConfig | None = None,
                    progress: bool = True, desc: str = "annotate") -> dict[str, np.ndarray]:
    """Dense GraspNet-style labels of one object.

    Args:
        surface_points: (P, 3) dense samples of the object surface [m], object frame (e.g. 20k-50k
            area-uniform mesh samples); grasp points and the self-collision cloud are voxelised from them.
        sdf: the object's SDF (same frame).
        config: sampling; defaults to :class:`AnnotatorConfig`.
        progress: show a tqdm bar over batches.

    Returns:
        ``{"points", "offsets", "collision", "scores"}`` in the layout of the module docstring.
    """
    cfg = config or AnnotatorConfig()
    surface = np.asarray(surface_points, dtype=np.float64).reshape(-1, 3)
    if len(surface) == 0:
        raise ValueError("annotate_object: `surface_points` is empty; pass dense samples of the object surface")
    pts = grasp_points(surface, cfg)
    cloud = voxel_downsample(surface, cfg.collision_voxel)
    views = fibonacci_views(cfg.num_views)
    angles = np.arange(cfg.num_angles) * np.pi / cfg.num_angles
    depths = np.asarray(cfg.depths, dtype=np.float64)
    shape = (len(pts), cfg.num_views, cfg.num_angles, len(depths))
    scores = np.full(shape, -1.0, dtype=np.float32)
    widths = np.zeros(shape, dtype=np.float32)
    collision = np.ones(shape, dtype=bool)
    facing = (sdf_normals(sdf, pts) @ views.T) > 0  # (Np, V)
    pi, vi = np.nonzero(facing)
    per_pair = cfg.num_angles * len(depths)
    pairs_per_batch = max(1, cfg.chunk // per_pair)
    batches = range(0, len(pi), pairs_per_batch)
    if progress:
        from tqdm import tqdm

        batches = tqdm(batches, desc=desc, unit="batch", leave=False)
    ai, di = np.meshgrid(np.arange(cfg.num_angles), np.arange(len(depths)), indexing="ij")
    ai, di = ai.reshape(-1), di.reshape(-1)
    for s in batches:
        bp, bv = pi[s : s + pairs_per_batch], vi[s : s + pairs_per_batch]
        P, V, A, D = (np.repeat(bp, per_pair), np.repeat(bv, per_pair), np.tile(ai, len(bp)), np.tile(di, len(bp)))
        R = viewpoint_rotations(-views[V], angles[A]).astype(np.float32).astype(np.float64)
        sc, wd, co = score_grasps(sdf, cloud, pts[P], R, depths[D], cfg)
        scores[P, V, A, D], widths[P, V, A, D], collision[P, V, A, D] = sc, wd, co
    offsets = np.empty(shape + (3,), dtype=np.float32)
    offsets[..., 0] = angles[None, None, :, None]
    offsets[..., 1] = depths[None, None, None, :]
    offsets[..., 2] = widths
    return {"points": pts.astype(np.float32), "offsets": offsets, "collision": collision, "scores": scores}


def labels_to_grasps(labels: dict[str, np.ndarray], max_mu: float = 0.4, object_id: int = -1) -> "GraspGroup":
    """Valid label entries (0 < μ ≤ max_mu, no collision) as a :class:`GraspGroup` in the object frame.

    graspnetAPI ``loadGrasp`` rules: score = 1.1 − μ, height 0.02 m, rotation from (−view, angle).
    """
    from graspfom.grasp.group import DEFAULT_HEIGHT, GraspGroup

    s, coll = labels["scores"], labels["collision"]
    keep = (s > 0) & (s <= max_mu) & ~coll
    p, v, a, d = np.nonzero(keep)
    if p.size == 0:
        return GraspGroup()
    views = fibonacci_views(s.shape[1])
    off = labels["offsets"][p, v, a, d].astype(np.float64)
    R = viewpoint_rotations(-views[v], off[:, 0])
    return GraspGroup.from_poses(R, labels["points"][p].astype(np.float64), off[:, 2], depths=off[:, 1],
                                 scores=1.1 - s[keep].astype(np.float64), heights=DEFAULT_HEIGHT, object_ids=object_id)


def scene_collision_labels(labels: dict[str, np.ndarray], T_scene_obj: npt.ArrayLike, scene_points: npt.ArrayLike,
                           gripper: GripperGeometry = DEFAULT_GRIPPER) -> np.ndarray:
    """GraspNet ``collision_labels`` for one object placed in a scene: (Np, V, A, D) bool.

    Every label grasp with a positive score is moved into the scene frame (``T_scene_obj``) and box-tested
    against ``scene_points`` (P, 3) — the other objects' points and the table, scene frame [m]. Entries
    without a valid score are marked True (unusable).
    """
    s = labels["scores"]
    out = np.ones(s.shape, dtype=bool)
    p, v, a, d = np.nonzero(s > 0)
    if p.size == 0:
        return out
    T = np.asarray(T_scene_obj, dtype=np.float64)
    off = labels["offsets"][p, v, a, d].astype(np.float64)
    R = T[:3, :3] @ viewpoint_rotations(-fibonacci_views(s.shape[1])[v], off[:, 0])
    t = labels["points"][p].astype(np.float64) @ T[:3, :3].T + T[:3, 3]
    out[p, v, a, d] = self_collisions(np.asarray(scene_points, dtype=np.float64).reshape(-1, 3), R, t,
                                      off[:, 2], off[:, 1], gripper)
    return out
