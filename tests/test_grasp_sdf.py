"""SdfGrid: dex-net lookup rules (trilinear, clamping, outside), file round trip, validation."""

import numpy as np
import pytest

from graspfom.grasp.sdf import SdfGrid


def _affine_grid(shape=(6, 7, 8), res=0.01, origin=(-0.02, -0.03, 0.01)):
    a = np.array([0.3, -0.7, 0.5])
    i, j, k = np.meshgrid(*[np.arange(n) for n in shape], indexing="ij")
    pts = np.stack([i, j, k], axis=-1) * res + np.asarray(origin)
    values = pts @ a - 0.004  # affine, crosses zero inside the grid
    return SdfGrid(values, origin, res), a


def test_grid_points_and_trilinear_reproduce_affine_fields():
    sdf, a = _affine_grid()
    assert sdf.dims == (6, 7, 8)
    q = np.random.default_rng(0).uniform(0, 1, (500, 3)) * (np.array(sdf.dims) - 1)
    expected = sdf.to_object(q) @ a - 0.004
    np.testing.assert_allclose(sdf.query_grid(q), expected, atol=1e-12)
    np.testing.assert_allclose(sdf.query(sdf.to_object(q)), expected, atol=1e-12)
    np.testing.assert_allclose(sdf.query_grid(np.array([[2.0, 3.0, 4.0]])), sdf.values[2, 3, 4])


def test_upper_edge_is_clamped_and_outside_is_an_upper_bound():
    sdf, _ = _affine_grid()
    nx, ny, nz = sdf.dims
    inside_edge = np.array([[nx - 0.5, 1.0, 1.0]])  # in [dims-1, dims): clamped to dims-1
    assert sdf.query_grid(inside_edge)[0] == pytest.approx(sdf.values[nx - 1, 1, 1])
    out = np.array([[-3.0, 2.0, 2.0]])  # 3 cells outside along x
    expected = 3 * sdf.resolution + abs(sdf.values[0, 2, 2])
    assert sdf.query_grid(out)[0] == pytest.approx(expected)
    assert sdf.surface_threshold == pytest.approx(sdf.resolution * np.sqrt(2) / 2)


def test_query_within_is_the_field_inside_the_grid_and_inf_outside():
    sdf, a = _affine_grid()
    u = np.array([[0.01, 0.01, 0.01], [4.99, 5.99, 6.99], [2.5, 3.1, 4.2], [5.2, 1.0, 1.0], [-0.1, 2.0, 2.0]])
    got = sdf.query_within(sdf.to_object(u))
    np.testing.assert_allclose(got[:3], sdf.to_object(u[:3]) @ a - 0.004, atol=1e-12)
    assert np.all(np.isinf(got[3:]))  # beyond the last cell centre or before the first: no value


def test_dexnet_corner_rule_matches_a_direct_sum():
    rng = np.random.default_rng(3)
    sdf = SdfGrid(rng.normal(size=(4, 5, 6)) * 0.01, np.zeros(3), 0.002)
    u = np.array([1.3, 2.7, 4.2])
    lo = np.floor(u).astype(int)
    total = 0.0
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                w = (1 - abs(lo[0] + dx - u[0])) * (1 - abs(lo[1] + dy - u[1])) * (1 - abs(lo[2] + dz - u[2]))
                total += w * sdf.values[lo[0] + dx, lo[1] + dy, lo[2] + dz]
    assert sdf.query_grid(u[None])[0] == pytest.approx(total, abs=1e-15)


def test_dexnet_text_round_trip(tmp_path):
    sdf, _ = _affine_grid()
    sdf.write_dexnet(tmp_path / "textured.sdf")
    lines = (tmp_path / "textured.sdf").read_text().splitlines()
    assert lines[0] == "6 7 8" and len(lines) == 3 + 6 * 7 * 8
    assert float(lines[4]) == sdf.values[1, 0, 0]  # x fastest
    back = SdfGrid.read_dexnet(tmp_path / "textured.sdf")
    np.testing.assert_array_equal(back.values, sdf.values)
    np.testing.assert_array_equal(back.origin, sdf.origin)
    assert back.resolution == sdf.resolution


def test_bad_input_and_immutability(tmp_path):
    sdf, _ = _affine_grid()
    with pytest.raises(ValueError):
        sdf.values[0, 0, 0] = 1.0
    with pytest.raises(ValueError, match="shape"):
        SdfGrid(np.zeros((3, 3)), np.zeros(3), 0.01)
    with pytest.raises(ValueError, match="resolution"):
        SdfGrid(sdf.values, sdf.origin, 0.0)
    with pytest.raises(ValueError, match="surface"):
        SdfGrid(np.ones((3, 3, 3)), np.zeros(3), 0.01)
    with pytest.raises(FileNotFoundError, match="nothing.sdf"):
        SdfGrid.read_dexnet(tmp_path / "nothing.sdf")
    (tmp_path / "bad.sdf").write_text("2 2 2\n0 0 0\n0.01\n1\n2\n")
    with pytest.raises(ValueError, match="8 values"):
        SdfGrid.read_dexnet(tmp_path / "bad.sdf")
