"""Shape reconstruction metrics (``model-notes.md`` §3, OctMAE/Occupancy-Networks protocol).

Per object, in the camera frame, on a fixed number of area-uniform surface samples of the predicted and
the ground-truth mesh (``ReconConfig.n_samples``, seeded, so the same inputs give the same numbers):

* Chamfer-L1 [mm] = ½ (mean accuracy + mean completeness), accuracy = pred → GT nearest distance,
  completeness = GT → pred (scipy ``cKDTree``);
* F1@τ (×100, τ = 10 mm): precision = share of pred samples with accuracy ≤ τ, recall = share of GT
  samples with completeness ≤ τ, F = 2PR / (P + R);
* normal consistency (×100) = ½ (mean |n_gt · n_pred(nearest)| over GT + mean over pred), unit face normals.

``frustum=True`` keeps only GT samples that project inside the image (z > 0 and pixel within
``image_size``), as OctMAE restricts GT to the camera frustum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from graspfom.grasp import transform_points


@dataclass(frozen=True)
class ReconConfig:
    """Attributes:
        n_samples: surface samples per mesh (10 000).
        seed: sampling seed; prediction and GT are sampled with the same seed, so identical meshes in
            the same frame give identical samples (CD 0, F1 100, NC 100).
        threshold: F1 distance threshold [m] (0.010).
        frustum: restrict GT samples to the camera frustum (needs K and image size).
    """

    n_samples: int = 10_000
    seed: int = 0
    threshold: float = 0.010
    frustum: bool = False

    def __post_init__(self) -> None:
        if self.n_samples < 1:
            raise ValueError(f"ReconConfig.n_samples must be >= 1, got {self.n_samples}")
        if not self.threshold > 0:
            raise ValueError(f"ReconConfig.threshold must be > 0 m, got {self.threshold}")


@dataclass(frozen=True)
class ReconResult:
    """Attributes: cd_mm (Chamfer-L1, mm), f1 and nc (×100), precision and recall (×100), sample counts."""

    cd_mm: float
    f1: float
    nc: float
    precision: float
    recall: float
    n_pred: int
    n_gt: int

    def as_dict(self) -> dict[str, float]:
        return {"cd_mm": self.cd_mm, "f1": self.f1, "nc": self.nc}


def sample_surface(vertices: npt.ArrayLike, faces: npt.ArrayLike, n: int,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) area-uniform points and (n, 3) unit face normals of a triangle mesh."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(f) == 0:
        raise ValueError("cannot sample a mesh without faces")
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cross = np.cross(b - a, c - a)
    area = np.linalg.norm(cross, axis=1)
    if area.sum() <= 0:
        raise ValueError("mesh has zero surface area")
    tri = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    pts = (1 - s)[:, None] * a[tri] + (s * (1 - r2))[:, None] * b[tri] + (s * r2)[:, None] * c[tri]
    normals = cross[tri] / np.maximum(area[tri], 1e-300)[:, None]
    return pts, normals


def frustum_mask(points_cam: np.ndarray, K: npt.ArrayLike, image_size: tuple[int, int]) -> np.ndarray:
    """(N,) bool: z > 0 and the projection (OpenCV K) lies in [0, W) × [0, H)."""
    K = np.asarray(K, dtype=np.float64)
    w, h = image_size
    z = points_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * points_cam[:, 0] / z + K[0, 2]
        v = K[1, 1] * points_cam[:, 1] / z + K[1, 2]
    return (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)


def point_metrics(pred: np.ndarray, pred_n: np.ndarray, gt: np.ndarray, gt_n: np.ndarray,
                  threshold: float = 0.010) -> ReconResult:
    """Metrics of two oriented point sets [m] (same frame)."""
    if len(pred) == 0 or len(gt) == 0:
        raise ValueError(f"recon metrics need points on both sides, got {len(pred)} predicted and {len(gt)} GT")
    from scipy.spatial import cKDTree  # on use: a worker whose policy has no meshes never loads scipy.spatial

    acc, i_gt = cKDTree(gt).query(pred, workers=1)
    comp, i_pred = cKDTree(pred).query(gt, workers=1)
    precision = float(np.mean(acc <= threshold))
    recall = float(np.mean(comp <= threshold))
    f1 = 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)
    nc_pred = np.abs(np.einsum("ij,ij->i", pred_n, gt_n[i_gt])).mean()
    nc_gt = np.abs(np.einsum("ij,ij->i", gt_n, pred_n[i_pred])).mean()
    return ReconResult(cd_mm=float(500.0 * (acc.mean() + comp.mean())), f1=100.0 * f1,
                       nc=float(50.0 * (nc_pred + nc_gt)), precision=100.0 * precision, recall=100.0 * recall,
                       n_pred=len(pred), n_gt=len(gt))


#: GT samples (object frame) of the meshes scored last: (id(vertices), id(faces), n, seed) → (vertices, faces,
#: points, normals). A sweep scores the same few GT meshes at every observation; their samples depend only on
#: the mesh, n and the seed, so they are drawn once — for read-only arrays only (an asset's ``MeshData``),
#: which cannot change under the memo; the arrays are held, so their ids stay theirs.
_GT_SAMPLES: dict[tuple[int, int, int, int], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
_GT_SAMPLES_MAX = 128


def _gt_samples(vertices: npt.ArrayLike, faces: npt.ArrayLike, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sample_surface` of a GT mesh with ``default_rng(seed)``, memoised for read-only arrays."""
    if not all(isinstance(a, np.ndarray) and not a.flags.writeable for a in (vertices, faces)):
        return sample_surface(vertices, faces, n, np.random.default_rng(seed))
    key = (id(vertices), id(faces), int(n), int(seed))
    hit = _GT_SAMPLES.get(key)
    if hit is not None and hit[0] is vertices and hit[1] is faces:
        return hit[2], hit[3]
    points, normals = sample_surface(vertices, faces, n, np.random.default_rng(seed))
    points.flags.writeable = normals.flags.writeable = False
    if len(_GT_SAMPLES) >= _GT_SAMPLES_MAX:
        _GT_SAMPLES.pop(next(iter(_GT_SAMPLES)))
    _GT_SAMPLES[key] = (vertices, faces, points, normals)
    return points, normals


def recon_metrics(
    pred_vertices: npt.ArrayLike, pred_faces: npt.ArrayLike,
    gt_vertices: npt.ArrayLike, gt_faces: npt.ArrayLike,
    T_cam_gt: npt.ArrayLike | None = None,
    config: ReconConfig | None = None,
    K: npt.ArrayLike | None = None,
    image_size: tuple[int, int] | None = None,
) -> ReconResult:
    """Compares a predicted mesh (camera frame) with a GT mesh (its object frame, posed by ``T_cam_gt``).

    Args:
        pred_vertices, pred_faces: predicted mesh, camera frame [m].
        gt_vertices, gt_faces: ground-truth mesh in its object frame [m].
        T_cam_gt: (4, 4) GT object pose in the camera frame (identity if None).
        config: sample count, seed, threshold, frustum flag.
        K, image_size: intrinsics and (W, H), required when ``config.frustum``.
    """
    cfg = config or ReconConfig()
    pred, pred_n = sample_surface(pred_vertices, pred_faces, cfg.n_samples, np.random.default_rng(cfg.seed))
    gt, gt_n = _gt_samples(gt_vertices, gt_faces, cfg.n_samples, cfg.seed)
    if T_cam_gt is not None:
        T = np.asarray(T_cam_gt, dtype=np.float64)
        gt, gt_n = transform_points(T, gt), gt_n @ T[:3, :3].T
    if cfg.frustum:
        if K is None or image_size is None:
            raise ValueError("ReconConfig.frustum=True needs `K` (3x3) and `image_size` (W, H)")
        keep = frustum_mask(gt, K, image_size)
        gt, gt_n = gt[keep], gt_n[keep]
    return point_metrics(pred, pred_n, gt, gt_n, cfg.threshold)
