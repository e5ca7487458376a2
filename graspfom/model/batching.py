"""Per-object preprocessing shared by training and inference (numpy), and collation into tensors.

Steps for one object's camera-frame cloud: drop non-finite points and zero normals, orient normals
towards the camera, voxel-downsample (``voxel_size``, the first point of each voxel in input order),
reject objects with fewer than ``min_points`` points or larger than ``max_object_extent``, subsample
to ``num_points`` with the caller's generator, pad with invalid rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import numpy.typing as npt
import torch

from graspfom.model.config import ModelConfig
from graspfom.model.net import ObjectBatch
from graspfom.model.prior import PriorOutput, normalization_from_points
from graspfom.observation import voxel_first


@dataclass(frozen=True)
class PreparedObject:
    """One object ready for the network.

    Attributes:
        points, normals: (num_points, 3) float64 camera frame, padded with zeros.
        valid: (num_points,) bool. source_index: (num_points,) index into the input cloud (-1 on padding).
        scale, shift, R_cam_lat: latent alignment (see :mod:`graspfom.model.prior`).
    """

    points: np.ndarray
    normals: np.ndarray
    valid: np.ndarray
    source_index: np.ndarray
    scale: float
    shift: np.ndarray
    R_cam_lat: np.ndarray

    @property
    def num_valid(self) -> int:
        return int(self.valid.sum())


def prepare_object(points: npt.ArrayLike, normals: npt.ArrayLike, config: ModelConfig, rng: np.random.Generator,
                   prior_output: PriorOutput | None = None) -> PreparedObject | str:
    """A :class:`PreparedObject`, or a reason string when the object cannot be used (never raises on data)."""
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or n.shape != p.shape:
        return f"points and normals must both be (N, 3), got {p.shape} and {n.shape}"
    norm = np.linalg.norm(n, axis=1)
    keep = np.isfinite(p).all(1) & np.isfinite(n).all(1) & (norm > 1e-6) & (p[:, 2] > 0)
    idx = np.nonzero(keep)[0]
    if len(idx) < config.min_points:
        return f"only {len(idx)} valid points (finite, z > 0, non-zero normal); need >= {config.min_points}"
    p, n = p[idx], n[idx] / norm[idx, None]
    n = np.where(np.sum(n * p, axis=1, keepdims=True) > 0, -n, n)
    first = voxel_first(p, config.voxel_size)
    p, n, idx = p[first], n[first], idx[first]
    if len(p) < config.min_points:
        return f"only {len(p)} points after {config.voxel_size} m voxel downsampling; need >= {config.min_points}"
    extent = float((p.max(0) - p.min(0)).max())
    if extent > config.max_object_extent:
        return f"object extent {extent:.3f} m exceeds the latent range max_object_extent={config.max_object_extent} m"
    if len(p) > config.num_points:
        pick = np.sort(rng.choice(len(p), size=config.num_points, replace=False))
        p, n, idx = p[pick], n[pick], idx[pick]
    if prior_output is None:
        scale, shift, R = *normalization_from_points(p, config), np.eye(3)
    else:
        scale, shift, R = prior_output.scale, np.asarray(prior_output.shift), np.asarray(prior_output.R_cam_lat)
    m, pad = len(p), config.num_points - len(p)
    return PreparedObject(
        points=np.concatenate([p, np.zeros((pad, 3))]), normals=np.concatenate([n, np.zeros((pad, 3))]),
        valid=np.arange(config.num_points) < m, source_index=np.concatenate([idx, -np.ones(pad, dtype=np.int64)]),
        scale=float(scale), shift=np.asarray(shift, dtype=np.float64), R_cam_lat=np.asarray(R, dtype=np.float64),
    )


def collate_objects(objects: Sequence[PreparedObject], latents: Sequence[np.ndarray] | None = None) -> ObjectBatch:
    """Stacks prepared objects (and optional external latents) into an :class:`ObjectBatch` (float32)."""
    def stack(name: str) -> torch.Tensor:
        return torch.as_tensor(np.stack([getattr(o, name) for o in objects]), dtype=torch.float32)

    latent = None if latents is None else torch.as_tensor(np.stack(latents), dtype=torch.float32)
    return ObjectBatch(points=stack("points"), normals=stack("normals"),
                       valid=torch.as_tensor(np.stack([o.valid for o in objects])),
                       scale=torch.as_tensor([o.scale for o in objects], dtype=torch.float32),
                       shift=stack("shift"), R_cam_lat=stack("R_cam_lat"), latent=latent)


def normals_from_point_map(point_map: npt.ArrayLike) -> np.ndarray:
    """Per-pixel unit normals of an organised (H, W, 3) camera-frame point map, turned towards the camera.

    Central differences along rows and columns (one-sided at borders); NaN where the pixel or a neighbour
    is missing (NaN or z <= 0) or the two tangents are parallel. Use it to build ``ObjectObservation.normals``
    from a rendered depth image: ``normals_from_point_map(pm)[mask]``.
    """
    p = np.asarray(point_map, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"point_map must have shape (H, W, 3), got {p.shape}")
    p = np.where((p[..., 2:3] > 0) & np.isfinite(p).all(-1, keepdims=True), p, np.nan)
    du = np.gradient(p, axis=1) if p.shape[1] > 1 else np.full_like(p, np.nan)
    dv = np.gradient(p, axis=0) if p.shape[0] > 1 else np.full_like(p, np.nan)
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where((norm > 1e-12) & np.isfinite(p).all(-1, keepdims=True), n / np.where(norm > 1e-12, norm, 1.0), np.nan)
    return np.where(np.sum(n * p, axis=-1, keepdims=True) > 0, -n, n)
