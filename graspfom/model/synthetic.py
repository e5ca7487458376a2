"""Analytic training views on triangle meshes (numpy only): partial views, antipodal labels, occupancy.

Used by tests and small CPU experiments; the simulator-rendered data set comes later from ``envs`` and
the project's annotator through the same :class:`~graspfom.model.targets.PointTargets`.

- :func:`render_partial_view`: ray casts a pinhole camera (OpenCV frame) against a mesh already in the
  camera frame → visible points and normals (oriented towards the camera).
- :func:`antipodal_candidates`: for each visible point p (outward normal n) the gripper origin sits at
  p with approach −n; for each in-plane angle and depth the closing line through p + (d/2)·x is cast
  both ways inside the object; contacts are the exits q±, μ = tan of the larger angle between a contact
  normal and the closing axis, width = 2 max(|q+ − c|, |q− − c|) (the hand is centred on p's line);
  candidates wider than the gripper (minus clearance) count as colliding.
- :func:`occupancy_samples`: inside/outside labels by ray parity (closed meshes only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from graspfom.grasp.gripper import DEFAULT_GRIPPER, GripperGeometry
from graspfom.grasp.rotations import look_rotation
from graspfom.meshes import volume_centroid
from graspfom.model.anchors import encode_pose_targets
from graspfom.model.batching import PreparedObject, prepare_object
from graspfom.model.config import ModelConfig
from graspfom.model.targets import PointTargets, TargetConfig, targets_from_candidates

_EPS = 1e-9


def ray_hits(vertices: npt.ArrayLike, faces: npt.ArrayLike, origins: npt.ArrayLike, directions: npt.ArrayLike,
             chunk: int = 512) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Möller–Trumbore for R rays against F triangles.

    Returns (first hit distance t (R,) [inf if none], index of the first hit triangle (R,) [-1 if none],
    number of hits with t > 0 (R,)). Directions need not be unit; t is in units of |direction|.
    """
    v = np.asarray(vertices, dtype=np.float64)
    tri = v[np.asarray(faces, dtype=np.int64)]  # (F, 3, 3)
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    o_all = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    d_all = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    t_first = np.full(len(o_all), np.inf)
    i_first = np.full(len(o_all), -1, dtype=np.int64)
    counts = np.zeros(len(o_all), dtype=np.int64)
    for s in range(0, len(o_all), chunk):
        o, d = o_all[s : s + chunk, None, :], d_all[s : s + chunk, None, :]  # (r, 1, 3)
        pvec = np.cross(d, e2[None])  # (r, F, 3)
        det = np.sum(e1[None] * pvec, axis=-1)  # (r, F)
        ok = np.abs(det) > _EPS
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tvec = o - v0[None]
        u = np.sum(tvec * pvec, axis=-1) * inv
        qvec = np.cross(tvec, e1[None])
        w = np.sum(d * qvec, axis=-1) * inv
        t = np.sum(e2[None] * qvec, axis=-1) * inv
        hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 1e-7)
        t = np.where(hit, t, np.inf)
        i_first[s : s + chunk] = np.where(hit.any(1), np.argmin(t, axis=1), -1)
        t_first[s : s + chunk] = t.min(axis=1)
        counts[s : s + chunk] = hit.sum(axis=1)
    return t_first, i_first, counts


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) unit normals by the right-hand rule (outward for consistently wound closed meshes)."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), _EPS)


def render_partial_view(vertices_cam: npt.ArrayLike, faces: npt.ArrayLike, K: npt.ArrayLike,
                        image_size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Visible surface of a camera-frame mesh: (P, 3) points [m], (P, 3) normals, (P, 2) pixel (row, col)."""
    h, w = image_size
    K = np.asarray(K, dtype=np.float64)
    rows, cols = np.mgrid[0:h, 0:w]
    dirs = np.stack([(cols + 0.5 - K[0, 2]) / K[0, 0], (rows + 0.5 - K[1, 2]) / K[1, 1], np.ones((h, w))], -1)
    dirs = dirs.reshape(-1, 3)
    t, tri, _ = ray_hits(vertices_cam, faces, np.zeros_like(dirs), dirs)
    seen = np.isfinite(t)
    points = dirs[seen] * t[seen, None]
    normals = face_normals(np.asarray(vertices_cam), np.asarray(faces))[tri[seen]]
    normals = np.where(np.sum(normals * points, axis=1, keepdims=True) > 0, -normals, normals)
    pixels = np.stack([rows.reshape(-1)[seen], cols.reshape(-1)[seen]], axis=1)
    return points, normals, pixels


def antipodal_candidates(
    vertices_cam: npt.ArrayLike, faces: npt.ArrayLike, points: npt.ArrayLike, normals: npt.ArrayLike,
    num_angles: int = 12, depths: tuple[float, ...] = (0.01, 0.02, 0.03, 0.04),
    gripper: GripperGeometry = DEFAULT_GRIPPER, clearance: float = 0.005,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Candidates with origin at each point, approach −n: (N, C, 3, 3) R, (N, C) depth, μ, collision-free, width.

    C = num_angles · len(depths); in-plane angles k·π/num_angles (the 180° twin is the same grasp).
    """
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    fn = face_normals(np.asarray(vertices_cam), np.asarray(faces))
    n_pts, n_d = len(p), len(depths)
    Rs = np.empty((n_pts, num_angles, 3, 3))
    for i in range(n_pts):
        hint = np.array([1.0, 0.0, 0.0]) if abs(n[i, 0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        R0 = look_rotation(-n[i], hint)
        for k in range(num_angles):
            ang = np.pi * k / num_angles
            y = np.cos(ang) * R0[:, 1] + np.sin(ang) * R0[:, 2]
            Rs[i, k] = np.stack([R0[:, 0], y, np.cross(R0[:, 0], y)], axis=-1)
    R = np.repeat(Rs[:, :, None], n_d, axis=2).reshape(n_pts, num_angles * n_d, 3, 3)
    d = np.broadcast_to(np.asarray(depths, dtype=np.float64), (n_pts, num_angles, n_d)).reshape(n_pts, -1)
    centre = p[:, None, :] + 0.5 * d[..., None] * R[..., 0]  # (N, C, 3)
    y = R[..., 1]
    origins = np.concatenate([centre.reshape(-1, 3)] * 2)
    dirs = np.concatenate([y.reshape(-1, 3), -y.reshape(-1, 3)])
    t, tri, _ = ray_hits(vertices_cam, faces, origins, dirs)
    m = n_pts * R.shape[1]
    t_pos, t_neg = t[:m].reshape(n_pts, -1), t[m:].reshape(n_pts, -1)
    hit = np.isfinite(t_pos) & np.isfinite(t_neg)
    n_pos = fn[np.maximum(tri[:m], 0)].reshape(n_pts, -1, 3)
    n_neg = fn[np.maximum(tri[m:], 0)].reshape(n_pts, -1, 3)
    cos_pos = np.sum(n_pos * y, axis=-1)  # exit normal should point along +y
    cos_neg = -np.sum(n_neg * y, axis=-1)
    inside = hit & (cos_pos > 0) & (cos_neg > 0)
    cos_min = np.clip(np.minimum(cos_pos, cos_neg), _EPS, 1.0)
    mu = np.where(inside, np.sqrt(1.0 - cos_min**2) / cos_min, np.inf)
    width = np.where(inside, 2.0 * np.maximum(t_pos, t_neg), np.inf)  # opening of a hand centred at p
    collision_free = inside & (width + 2 * clearance <= gripper.max_opening)
    return R, d, mu, collision_free, width


def occupancy_samples(vertices_cam: npt.ArrayLike, faces: npt.ArrayLike, scale: float, shift: npt.ArrayLike,
                      num: int, rng: np.random.Generator, surface_sigma: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """(num, 3) samples [m] (half uniform in the cube of side ``scale`` at ``shift``, half near the surface)
    and (num,) labels (1 inside by ray parity, else 0)."""
    v, f = np.asarray(vertices_cam, dtype=np.float64), np.asarray(faces)
    n_uniform = num // 2
    uniform = np.asarray(shift) + (rng.random((n_uniform, 3)) - 0.5) * scale
    tri = v[f]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    pick = rng.choice(len(f), size=num - n_uniform, p=areas / areas.sum())
    a, b = rng.random((2, num - n_uniform, 1))
    flip = a + b > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    surf = tri[pick, 0] + a * (tri[pick, 1] - tri[pick, 0]) + b * (tri[pick, 2] - tri[pick, 0])
    near = surf + rng.normal(scale=surface_sigma, size=surf.shape)
    samples = np.concatenate([uniform, near])
    direction = np.broadcast_to(np.array([0.5773, 0.5774, 0.5775]), samples.shape)
    _, _, counts = ray_hits(v, f, samples, direction)
    return samples, (counts % 2 == 1).astype(np.float64)


def splat_partial_view(vertices_cam: npt.ArrayLike, faces: npt.ArrayLike, K: npt.ArrayLike,
                       image_size: tuple[int, int], rng: np.random.Generator, samples: int = 60000
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fast approximate visible surface for large meshes: area-weighted surface samples, z-buffered per pixel.

    Same outputs as :func:`render_partial_view`; exact only up to the sampling density (use enough
    ``samples`` that each visible pixel receives several).
    """
    v, f = np.asarray(vertices_cam, dtype=np.float64), np.asarray(faces)
    h, w = image_size
    K = np.asarray(K, dtype=np.float64)
    tri = v[f]
    fn = face_normals(v, f)
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    pick = rng.choice(len(f), size=samples, p=areas / areas.sum())
    a, b = rng.random((2, samples, 1))
    flip = a + b > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    pts = tri[pick, 0] + a * (tri[pick, 1] - tri[pick, 0]) + b * (tri[pick, 2] - tri[pick, 0])
    nrm = fn[pick]
    front = pts[:, 2] > 1e-6
    pts, nrm = pts[front], nrm[front]
    col = np.floor(K[0, 0] * pts[:, 0] / pts[:, 2] + K[0, 2]).astype(np.int64)
    row = np.floor(K[1, 1] * pts[:, 1] / pts[:, 2] + K[1, 2]).astype(np.int64)
    ok = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    pts, nrm, row, col = pts[ok], nrm[ok], row[ok], col[ok]
    order = np.lexsort((pts[:, 2], row * w + col))
    pix = (row * w + col)[order]
    first = order[np.concatenate([[True], pix[1:] != pix[:-1]])]
    points, normals = pts[first], nrm[first]
    normals = np.where(np.sum(normals * points, axis=1, keepdims=True) > 0, -normals, normals)
    return points, normals, np.stack([row[first], col[first]], axis=1)


@dataclass(frozen=True)
class AnalyticView:
    """One rendered object view with analytic targets.

    Attributes:
        points, normals: (P, 3) the full visible cloud, camera frame. prepared: the network's input.
        targets: :class:`PointTargets` on the prepared valid points. candidate_targets: (M, 7) normalised
            poses of every valid candidate (the anchor bank's K-means input).
    """

    points: np.ndarray
    normals: np.ndarray
    prepared: PreparedObject
    targets: PointTargets
    candidate_targets: np.ndarray


def analytic_view(vertices_obj: npt.ArrayLike, faces: npt.ArrayLike, T_cam_obj: npt.ArrayLike, K: npt.ArrayLike,
                  image_size: tuple[int, int], config: ModelConfig, rng: np.random.Generator,
                  num_occupancy: int = 1024, num_angles: int = 12, target_config: TargetConfig | None = None
                  ) -> AnalyticView | str:
    """Renders (exact ray casting), prepares and labels one view of a closed mesh; a reason string if unusable."""
    T = np.asarray(T_cam_obj, dtype=np.float64)
    v = np.asarray(vertices_obj, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    points, normals, _ = render_partial_view(v, faces, K, image_size)
    prep = prepare_object(points, normals, config, rng)
    if isinstance(prep, str):
        return prep
    p, n = prep.points[prep.valid], prep.normals[prep.valid]
    R, d, mu, free, _ = antipodal_candidates(v, faces, p, n, num_angles=num_angles)
    occ_p, occ_l = occupancy_samples(v, faces, prep.scale, prep.shift, num_occupancy, rng)
    tcfg = target_config if target_config is not None else TargetConfig()
    targets = targets_from_candidates(p, R, d, mu, free, volume_centroid(v, faces), occ_p, occ_l, config, tcfg)
    ok = free & (mu <= tcfg.mu_valid)
    return AnalyticView(points=points, normals=normals, prepared=prep, targets=targets,
                        candidate_targets=encode_pose_targets(R[ok], d[ok], config))
