"""Analytic grasp checks: gripper boxes, voxel downsampling, dex-net contacts and the friction-cone score."""

import numpy as np
import pytest

from benchmarks.metrics.golden import sphere_sdf
from graspfom.grasp import DEFAULT_GRIPPER
from graspfom.grasp.analytic import (
    FRICTION_COEFFICIENTS,
    cone_angles,
    find_contacts,
    friction_scores,
    grasp_quality,
    gripper_point_masks,
    voxel_downsample,
)

I3 = np.eye(3)[None]


def _masks(points, width=0.04, depth=0.02):
    return gripper_point_masks(np.atleast_2d(points), I3, np.zeros((1, 3)), [width], [depth])


def test_gripper_boxes_use_the_default_geometry():
    f, b, h = DEFAULT_GRIPPER.finger_thickness, DEFAULT_GRIPPER.depth_base, DEFAULT_GRIPPER.finger_height
    assert (f, b, h) == (0.01, 0.02, 0.02)
    assert _masks([0.0, -0.025, 0.0])[0][0]  # left finger (y in (-w/2-f, -w/2))
    assert _masks([0.01, 0.029, 0.005])[0][0]  # right finger
    assert _masks([-0.025, 0.0, 0.0])[0][0]  # palm (x in (-b-f, -b))
    assert not _masks([-0.035, 0.0, 0.0])[0][0]  # behind the palm: no approach corridor check
    assert not _masks([0.0, -0.025, 0.011])[0][0]  # above the finger height
    assert not _masks([0.021, 0.025, 0.0])[0][0]  # beyond the fingertips
    assert not _masks([0.0, 0.02, 0.0])[0][0]  # exactly on the inner face: inner, not finger
    inner = np.column_stack([np.linspace(-0.019, 0.019, 12), np.zeros(12), np.zeros(12)])
    coll, count = _masks(inner)
    assert not coll[0] and count[0] == 12
    assert _masks(inner[:9])[1][0] == 9


def test_gripper_masks_rotated_and_batched():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.06, 0.06, (3000, 3))
    Rz = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # gripper y along world -x
    t = np.array([[0.01, 0.0, 0.0]])
    a = gripper_point_masks(pts, Rz[None], t, [0.05], [0.03])
    local = (pts - t) @ Rz
    b = gripper_point_masks(local, I3, np.zeros((1, 3)), [0.05], [0.03])
    assert a[0][0] == b[0][0] and a[1][0] == b[1][0]
    many = gripper_point_masks(pts, np.repeat(Rz[None], 7, 0), np.repeat(t, 7, 0), [0.05] * 7, [0.03] * 7)
    assert many[1].tolist() == [a[1][0]] * 7


def test_voxel_downsample_is_voxel_centroids():
    pts = np.array([[0.0, 0, 0], [0.002, 0, 0], [0.0101, 0, 0], [0.0, 0.02, 0]])
    out = voxel_downsample(pts, 0.008)  # voxels anchored at min - 4 mm
    expected = np.array([[0.001, 0, 0], [0.0101, 0, 0], [0.0, 0.02, 0]])
    np.testing.assert_allclose(out[np.lexsort(out.T[::-1])], expected[np.lexsort(expected.T[::-1])])
    with pytest.raises(ValueError):
        voxel_downsample(pts, 0.0)


@pytest.fixture(scope="module")
def sphere():
    return sphere_sdf(0.02)  # r = 20 mm, 1.5 mm cells, 20 mm padding


def test_contacts_on_a_sphere(sphere):
    offsets = np.array([0.0, 0.005, 0.012])
    c = np.column_stack([np.zeros(3), np.zeros(3), offsets])
    con = find_contacts(sphere, c, np.tile([1.0, 0, 0], (3, 1)), 0.05)
    assert con.found.all()
    half = np.sqrt(0.02**2 - offsets**2)
    np.testing.assert_allclose(con.points[:, 0, 0], -half, atol=3e-4)
    np.testing.assert_allclose(con.points[:, 1, 0], half, atol=3e-4)
    np.testing.assert_allclose(np.linalg.norm(con.normals, axis=-1), 1.0)


def test_centre_line_mu_02_and_chord_mu_04(sphere):
    c = np.array([[0.0, 0, 0], [0.0, 0, 0.005], [0.0, 0.005, 0.0]])
    q = grasp_quality(sphere, c, np.tile([1.0, 0, 0], (3, 1)), 0.05)
    assert q.tolist() == [0.2, 0.4, 0.4]


def test_misses_and_degenerate_widths(sphere):
    c = np.array([[0.0, 0, 0.03], [0.0, 0, 0.0]])  # line above the sphere; zero width
    con = find_contacts(sphere, c, np.tile([1.0, 0, 0], (2, 1)), [0.05, 0.0])
    assert not con.found.any()
    assert friction_scores(cone_angles(con)).tolist() == [-1.0, -1.0]


def test_friction_score_bins():
    atan = np.arctan(np.array(FRICTION_COEFFICIENTS))
    angles = np.array([[0.0, 0.0], [atan[0], 0.0], [atan[0] + 1e-9, 0.1], [0.2, atan[5]], [0.2, atan[5] + 1e-6],
                       [np.nan, 0.0]])
    assert friction_scores(angles).tolist() == [0.2, 0.2, 0.4, 1.2, -1.0, -1.0]
    assert friction_scores(np.array([[0.3, 0.3]]), mus=(0.1, 0.5)).tolist() == [0.5]
