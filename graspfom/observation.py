"""From an RGB-D + mask observation to per-object point clouds in the camera frame (OpenCV).

The observation is the Gymnasium dict the envs emit: ``rgb`` (H,W,3) uint8, ``depth`` (H,W) float32
metric z-depth (0 = no return), ``mask`` (H,W) int32 (0 = background, k = scene slot k−1),
``intrinsics`` K (3,3) in pixels.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Mapping

import numpy as np
import numpy.typing as npt

from graspfom.grasp import orthonormalize


def depth_to_points(depth: npt.ArrayLike, K: npt.ArrayLike, stride: int = 1) -> np.ndarray:
    """Back-projects z-depth [m] to (H, W, 3) camera-frame points; pixels with depth 0 give (0, 0, 0).

    ``stride`` > 1: only every ``stride``-th row and column, (⌈H/s⌉, ⌈W/s⌉, 3) — the same points as the full
    image's ``[::stride, ::stride]``, without back-projecting the others."""
    depth = np.asarray(depth, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"`depth` must be (H, W), got shape {depth.shape}")
    if K.shape != (3, 3):
        raise ValueError(f"`intrinsics` must be (3, 3), got shape {K.shape}")
    h, w = depth.shape
    depth = depth[::stride, ::stride]
    out = np.empty(depth.shape + (3,))
    # pixel column u along rows, row v down columns: broadcast, the same arithmetic per pixel as full grids
    np.divide((np.arange(0, w, stride, dtype=np.float64)[None, :] - K[0, 2]) * depth, K[0, 0], out=out[..., 0])
    np.divide((np.arange(0, h, stride, dtype=np.float64)[:, None] - K[1, 2]) * depth, K[1, 1], out=out[..., 1])
    out[..., 2] = depth
    return out


def mask_labels(mask: npt.ArrayLike) -> np.ndarray:
    """The distinct values of an integer instance mask (any shape), increasing: ``np.unique``'s answer, by a
    count per value (a pass instead of a sort: ~10x faster on a 320 x 240 mask) when none is negative."""
    m = np.asarray(mask).ravel()
    if m.size == 0 or not np.issubdtype(m.dtype, np.integer) or m.min() < 0:
        return np.unique(m)
    return np.flatnonzero(np.bincount(m)).astype(m.dtype)


def voxel_first(points: npt.ArrayLike, voxel: float) -> np.ndarray:
    """Sorted indices of the first point (in input order) in each occupied ``voxel``-sized cell [m]."""
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    first = _first_in_voxels()(p, float(voxel), DENSE_VOXEL_CELLS)
    if first is not None:
        return first
    cells = np.floor(p / voxel).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    if np.prod(span.astype(np.float64)) < 2.0**62:  # one int64 key per cell: a 1-D unique is much faster
        keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
        _, first = np.unique(keys, return_index=True)
    else:
        _, first = np.unique(cells, axis=0, return_index=True)
    return np.sort(first)


#: Largest voxel box (cells) :func:`voxel_first` marks in a dense flag array (1 byte per cell, 64 MiB at most,
#: touched only where points fall); larger boxes, and clouds with a non-finite coordinate, go through
#: ``np.unique``. The same indices either way.
DENSE_VOXEL_CELLS = 2**26


@functools.cache
def _first_in_voxels():
    """Compiled (numba, cached on disk; imported on first use): ``first(points (N, 3), voxel, max_cells)`` → the
    sorted indices of the first point in each occupied cell — the cells numpy's ``floor(p / voxel)`` gives, one
    pass over the points and one over a flag per cell of their box — or None when the box has more than
    ``max_cells`` cells or a coordinate is not finite. 2.4 → 0.3 ms for 20k points."""
    import numba

    @numba.njit(cache=True, nogil=True)
    def first(points, voxel, max_cells):
        n = points.shape[0]
        cells = np.empty((n, 3), dtype=np.int64)
        lo = np.empty(3, dtype=np.int64)
        hi = np.empty(3, dtype=np.int64)
        for i in range(n):
            for a in range(3):
                x = np.floor(points[i, a] / voxel)
                if not np.isfinite(x) or abs(x) > 2.0**52:
                    return None
                c = np.int64(x)
                cells[i, a] = c
                if i == 0 or c < lo[a]:
                    lo[a] = c
                if i == 0 or c > hi[a]:
                    hi[a] = c
        s0, s1, s2 = hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1
        if float(s0) * float(s1) * float(s2) > max_cells:
            return None
        seen = np.zeros(s0 * s1 * s2, dtype=np.bool_)
        out = np.empty(n, dtype=np.int64)
        m = 0
        for i in range(n):
            key = ((cells[i, 0] - lo[0]) * s1 + (cells[i, 1] - lo[1])) * s2 + (cells[i, 2] - lo[2])
            if not seen[key]:
                seen[key] = True
                out[m] = i
                m += 1
        return out[:m].copy()

    return first


@functools.cache
def _neighbour_covariances():
    """Compiled (numba, cached on disk; imported on first use): ``cov(points (N, 3), idx (N, k))`` → (N, 3, 3)
    scatter matrices Σ_a c_a c_aᵀ of each point's neighbours ``points[idx[n]]`` about their mean — the sums
    numpy forms for ``nb − nb.mean(1)`` and ``einsum("nki,nkj->nij")`` in the same order, so the same bits (checked
    on 200 random clouds and the envs' views), without the (N, k, 3) arrays: 1.55 → 0.11 ms per 1024 points."""
    import numba

    @numba.njit(cache=True, nogil=True)
    def cov(points, idx):
        n, k = idx.shape
        out = np.empty((n, 3, 3))
        c = np.empty((k, 3))
        for i in range(n):
            m0, m1, m2 = 0.0, 0.0, 0.0
            for a in range(k):
                q = idx[i, a]
                m0 += points[q, 0]
                m1 += points[q, 1]
                m2 += points[q, 2]
            m0, m1, m2 = m0 / k, m1 / k, m2 / k
            for a in range(k):
                q = idx[i, a]
                c[a, 0], c[a, 1], c[a, 2] = points[q, 0] - m0, points[q, 1] - m1, points[q, 2] - m2
            for r in range(3):
                for s in range(3):
                    acc = 0.0
                    for a in range(k):
                        acc += c[a, r] * c[a, s]
                    out[i, r, s] = acc
        return out

    return cov


def estimate_normals(points: npt.ArrayLike, k: int = 16, viewpoint: npt.ArrayLike = (0.0, 0.0, 0.0)) -> np.ndarray:
    """(N, 3) unit normals by PCA over the k nearest neighbours, oriented towards ``viewpoint``."""
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    if n < 3:
        return np.tile([0.0, 0.0, -1.0], (n, 1))
    k = min(k, n)
    from scipy.spatial import cKDTree  # imported on use: a worker that never estimates normals skips scipy.spatial

    _, idx = cKDTree(p).query(p, k=k)
    cov = _neighbour_covariances()(p, np.asarray(idx, dtype=np.int64).reshape(n, k))  # (N, 3, 3)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    flip = np.einsum("ni,ni->n", normals, np.asarray(viewpoint, dtype=np.float64) - p) < 0
    normals[flip] *= -1.0
    return normals


@dataclass(frozen=True)
class ObjectCloud:
    """The observed points of one object.

    Attributes:
        label: mask value (scene slot + 1).
        points: (N, 3) camera frame [m].
        colors: (N, 3) uint8 RGB.
        pixels: (N, 2) int (row, col) of each point in the image.
        normals: (N, 3) unit, pointing towards the camera; estimated on first use (k-NN PCA costs ~10 ms
            per object, which a policy that never reads them, such as the top-down baseline, does not pay).
    """

    label: int
    points: np.ndarray
    colors: np.ndarray
    pixels: np.ndarray

    @functools.cached_property
    def normals(self) -> np.ndarray:
        return estimate_normals(self.points)


def object_clouds(
    obs: Mapping[str, np.ndarray], min_points: int = 30, max_points: int | None = 2048,
    rng: np.random.Generator | None = None,
) -> list[ObjectCloud]:
    """Splits an observation into per-object clouds (objects with fewer than ``min_points`` are left out).

    With ``max_points`` set, larger clouds are subsampled with ``rng`` (evenly strided when rng is None).
    """
    depth = np.asarray(obs["depth"])
    mask = np.asarray(obs["mask"])
    if mask.shape != depth.shape:
        raise ValueError(f"`mask` shape {mask.shape} differs from `depth` shape {depth.shape}")
    xyz = depth_to_points(depth, obs["intrinsics"])
    rgb = np.asarray(obs["rgb"])
    clouds = []
    valid_pixels = np.flatnonzero(np.isfinite(depth) & (depth > 0))  # raster order
    labels = mask.ravel()[valid_pixels]
    for label in mask_labels(labels):
        if label <= 0:
            continue
        pixels = valid_pixels[labels == label]
        if pixels.size < min_points:
            continue
        if max_points is not None and pixels.size > max_points:
            pick = (np.sort(rng.choice(pixels.size, max_points, replace=False)) if rng is not None
                    else np.linspace(0, pixels.size - 1, max_points).astype(int))
            pixels = pixels[pick]
        rows, cols = np.divmod(pixels, mask.shape[1])
        pts = xyz[rows, cols]
        clouds.append(ObjectCloud(int(label), pts, rgb[rows, cols].astype(np.uint8), np.stack([rows, cols], axis=1)))
    return clouds


def _strided_points(obs: Mapping[str, np.ndarray], stride: int) -> tuple[np.ndarray, np.ndarray]:
    """(H', W', 3) back-projected pixels on a pixel stride and (H', W') bool: which have a valid depth."""
    xyz = depth_to_points(obs["depth"], obs["intrinsics"], stride)
    d = np.asarray(obs["depth"])[::stride, ::stride]
    return xyz, np.isfinite(d) & (d > 0)


def scene_points(obs: Mapping[str, np.ndarray], stride: int = 2) -> np.ndarray:
    """(M, 3) camera-frame points of every valid pixel (table included), on a pixel stride."""
    xyz, valid = _strided_points(obs, stride)
    return xyz[valid]


def labelled_scene_points(obs: Mapping[str, np.ndarray], stride: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """:func:`scene_points` and (M,) the instance-mask value of each (0: table or background)."""
    xyz, valid = _strided_points(obs, stride)
    return xyz[valid], np.asarray(obs["mask"])[::stride, ::stride][valid]


def camera_pose(obs: Mapping[str, np.ndarray]) -> np.ndarray:
    """``T_world_cam`` of an observation as float64 with its rotation re-orthonormalised.

    The observation space carries the pose as float32; composing grasp rotations with it unrepaired
    would leave ~1e-7 orthonormality errors in the grasps.
    """
    T = np.asarray(obs["T_world_cam"], dtype=np.float64).copy()
    T[:3, :3] = orthonormalize(T[:3, :3])
    return T
