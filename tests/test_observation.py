"""Observation helpers against their plain numpy definitions: back-projection, voxel subsampling, normals."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from graspfom import observation
from graspfom.observation import depth_to_points, estimate_normals, voxel_first


def test_back_projection_is_the_pinhole_model_bit_for_bit():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 1.2, (24, 32)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.2] = 0.0
    K = np.array([[300.3, 0.0, 15.7], [0.0, 301.1, 12.2], [0.0, 0.0, 1.0]])
    u, v = np.meshgrid(np.arange(32, dtype=np.float64), np.arange(24, dtype=np.float64))
    d = depth.astype(np.float64)
    expected = np.stack([(u - K[0, 2]) * d / K[0, 0], (v - K[1, 2]) * d / K[1, 1], d], axis=-1)
    np.testing.assert_array_equal(depth_to_points(depth, K), expected)
    for stride in (2, 3, 5):  # the strided pixels only: the same points
        np.testing.assert_array_equal(depth_to_points(depth, K, stride), expected[::stride, ::stride])


def _voxel_first_definition(points, voxel):
    cells = np.floor(points / voxel).astype(np.int64)
    cells -= cells.min(axis=0)
    _, first = np.unique(cells, axis=0, return_index=True)
    return np.sort(first)


def test_voxel_first_keeps_the_first_point_of_each_cell(monkeypatch):
    rng = np.random.default_rng(1)
    for _ in range(40):
        n = int(rng.integers(1, 5000))
        pts = rng.normal(size=(n, 3)) * rng.uniform(0.01, 0.3) + rng.uniform(-2, 2, 3)
        voxel = float(rng.choice([0.002, 0.005, 0.02]))
        got = voxel_first(pts, voxel)
        assert got.dtype == np.int64
        np.testing.assert_array_equal(got, _voxel_first_definition(pts, voxel))
    pts = rng.normal(size=(500, 3))
    expected = _voxel_first_definition(pts, 0.01)
    monkeypatch.setattr(observation, "DENSE_VOXEL_CELLS", 10)  # a box too large for the flags: np.unique
    np.testing.assert_array_equal(voxel_first(pts, 0.01), expected)
    assert voxel_first(np.zeros((0, 3)), 0.01).shape == (0,)


def test_normals_use_the_neighbours_scatter_matrix_bit_for_bit():
    rng = np.random.default_rng(2)
    for n in (3, 7, 16, 40, 1024):
        u = rng.uniform(-0.04, 0.04, (n, 2))
        pts = np.c_[u, 0.6 + 2 * (u**2).sum(1) + 1e-3 * rng.normal(size=n)]
        k = min(16, n)
        _, idx = cKDTree(pts).query(pts, k=k)
        nb = pts[idx] - pts[idx].mean(axis=1, keepdims=True)
        _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", nb, nb))
        expected = vecs[:, :, 0]
        expected[np.einsum("ni,ni->n", expected, -pts) < 0] *= -1.0
        np.testing.assert_array_equal(estimate_normals(pts), expected)
        assert np.all(estimate_normals(pts)[:, 2] < 0)  # towards the camera at the origin
    np.testing.assert_array_equal(estimate_normals(np.zeros((2, 3))), [[0.0, 0.0, -1.0]] * 2)
