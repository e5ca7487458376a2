"""The compiled point-in-hand loops against the definitions they implement."""

import warnings

import numpy as np

from graspfom.grasp.kernels import box_counts, closing_extents
from graspfom.grasp import look_rotation


def test_box_counts_are_strict_and_count_a_point_in_two_boxes_once():
    R, t = np.eye(3)[None], np.zeros((1, 3))
    lo = np.array([[[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]]])  # two overlapping boxes
    hi = np.array([[[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]])
    points = np.array([[0.2, 0.2, 0.2],  # first box
                       [0.7, 0.7, 0.7],  # both: counted once
                       [1.5, 1.5, 1.5],  # second box
                       [1.0, 0.2, 0.2],  # on the first box's face, outside the second: not inside
                       [3.0, 0.0, 0.0]])
    assert box_counts(points, R, t, lo, hi).tolist() == [3]
    # a neighbour list restricts what a grasp looks at
    index = np.array([0, 4, 1])
    assert box_counts(points, np.repeat(R, 2, 0), np.zeros((2, 3)), np.repeat(lo, 2, 0), np.repeat(hi, 2, 0),
                      index, np.array([0, 1]), np.array([1, 3])).tolist() == [1, 1]
    assert box_counts(np.zeros((0, 3)), R, t, lo, hi).tolist() == [0]


def test_box_counts_and_closing_extents_match_numpy_in_rotated_frames():
    rng = np.random.default_rng(5)
    points = rng.uniform(-0.1, 0.1, (400, 3))
    R = np.stack([look_rotation(rng.normal(size=3), rng.normal(size=3)) for _ in range(24)])
    t = np.repeat(rng.uniform(-0.03, 0.03, (3, 3)), 8, axis=0)  # 3 origins, 8 frames each
    local = np.einsum("pi,gij->gpj", points, R) - np.einsum("gi,gij->gj", t, R)[:, None]  # (G, P, 3)
    lo, hi = np.array([-0.02, -0.05, -0.01]), np.array([0.04, 0.05, 0.01])
    expected = np.all((local > lo) & (local < hi), axis=-1).sum(axis=1)
    got = box_counts(points, R, t, np.broadcast_to(lo, (24, 1, 3)), np.broadcast_to(hi, (24, 1, 3)))
    np.testing.assert_array_equal(got, expected)
    assert (expected > 0).mean() > 0.9 and expected.max() < len(points)  # a test that can tell counts apart

    depth = rng.uniform(0.01, 0.04, 24)
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    region = (x >= -0.02) & (x <= depth[:, None]) & (np.abs(z) <= 0.01) & (np.abs(y) <= 0.1)
    y_lo, y_hi = closing_extents(points, R, t, depth, 8, 0.02, 0.01, 0.1, radius=1.0)
    np.testing.assert_allclose(y_lo, np.where(region, y, np.inf).min(axis=1), atol=1e-15)
    np.testing.assert_allclose(y_hi, np.where(region, y, -np.inf).max(axis=1), atol=1e-15)
    far_lo, _ = closing_extents(points + 5.0, R, t, depth, 8, 0.02, 0.01, 0.1, radius=1.0)
    assert np.isinf(far_lo).all()  # nothing within the ball: no extent


def _graspnet_masks_numpy(points, R, t, w, d, h=0.02, f=0.01, b=0.02):
    """graspnetAPI's box test written out with (N, P, 3) arrays: the definition the compiled loop implements."""
    local = np.matmul(points[None] - t[:, None], R)
    x, z, ay = local[..., 0], local[..., 2], np.abs(local[..., 1])
    half = w[:, None] / 2.0
    in_h, in_x = (z > -h / 2) & (z < h / 2), (x > -b) & (x < d[:, None])
    fingers, palm = in_x & (ay > half), (x > -(b + f)) & (x < -b)
    return (np.any(in_h & (ay < half + f) & (fingers | palm), axis=1),
            np.count_nonzero(in_h & in_x & (ay <= half), axis=1))


def test_graspnet_hand_masks_match_the_numpy_box_test():
    from graspfom.grasp.analytic import gripper_point_masks

    rng = np.random.default_rng(11)
    points = rng.normal(size=(400, 3))
    points *= rng.uniform(0, 0.025, (400, 1)) / np.linalg.norm(points, axis=1, keepdims=True)  # a ball of 2.5 cm
    R = np.stack([look_rotation(rng.normal(size=3), rng.normal(size=3)) for _ in range(300)])
    t = rng.uniform(-0.01, 0.01, (300, 3))
    w, d = rng.uniform(0.01, 0.1, 300), rng.uniform(0.005, 0.04, 300)
    coll, inner = gripper_point_masks(points, R, t, w, d)
    ref_coll, ref_inner = _graspnet_masks_numpy(points, R, t, w, d)
    np.testing.assert_array_equal(coll, ref_coll)
    np.testing.assert_array_equal(inner, ref_inner)
    assert 0.2 < coll.mean() < 0.95 and len(np.unique(inner)) > 20  # both outcomes, counts that differ
    # the boxes' faces: on the inner face is between the fingers, at x = -b neither palm nor finger
    I, o = np.eye(3)[None], np.zeros((1, 3))
    on_face = np.array([[0.0, 0.02, 0.0], [-0.02, 0.03, 0.0], [-0.02, 0.0, 0.0]])
    c, n = gripper_point_masks(on_face, I, o, [0.04], [0.02])
    assert not c[0] and n[0] == 1
    c, n = gripper_point_masks(np.zeros((0, 3)), I, o, [0.04], [0.02])
    assert not c[0] and n[0] == 0


def test_slab_sides_match_their_numpy_definition():
    from graspfom.grasp.kernels import slab_sides

    rng = np.random.default_rng(12)
    points = rng.uniform(-0.04, 0.04, (300, 3))
    normals = rng.normal(size=(300, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    R = np.stack([look_rotation(rng.normal(size=3), rng.normal(size=3)) for _ in range(60)])
    t = rng.uniform(-0.03, 0.03, (60, 3))
    t[::3] += 0.2  # a third of the hands far from the points
    lo, hi, count, c_lo, c_hi = slab_sides(points, normals, R, t, 0.01, 0.02, 0.03, 0.005)
    local = np.einsum("npk,nkj->npj", points[None] - t[:, None], R)
    slab = (np.abs(local[..., 2]) < 0.01) & (local[..., 0] > -0.02) & (local[..., 0] < 0.03)
    y = np.where(slab, local[..., 1], np.nan)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: the hands far from the points
        ref_lo, ref_hi = np.nanmin(y, axis=1), np.nanmax(y, axis=1)
        cos = np.abs(np.einsum("pk,nk->np", normals, R[:, :, 1]))
        ref_c_lo = np.nanmedian(np.where(slab & (local[..., 1] < ref_lo[:, None] + 0.005), cos, np.nan), axis=1)
        ref_c_hi = np.nanmedian(np.where(slab & (local[..., 1] > ref_hi[:, None] - 0.005), cos, np.nan), axis=1)
    has = slab.any(axis=1)
    assert 0.3 < has.mean() < 1.0  # hands that hold points and hands that hold none
    np.testing.assert_array_equal(count, slab.sum(axis=1))
    np.testing.assert_array_equal(lo[has], ref_lo[has])
    np.testing.assert_array_equal(hi[has], ref_hi[has])
    assert np.all(np.isposinf(lo[~has])) and np.all(np.isneginf(hi[~has]))
    np.testing.assert_array_equal(c_lo, ref_c_lo)  # NaN where no point is near a side, as nanmedian
    np.testing.assert_array_equal(c_hi, ref_c_hi)
