"""GraspGroup: construction, validation, frames, sorting, NMS and the TCP convention."""

import numpy as np
import pytest

from graspfom.grasp import (
    COLUMNS,
    R_GRASP_TCP,
    GraspGroup,
    invert_transform,
    make_transform,
    rotation_about_axis,
)


def _random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def _group(n: int = 8, seed: int = 0) -> GraspGroup:
    rng = np.random.default_rng(seed)
    return GraspGroup.from_poses(
        _random_rotations(rng, n), rng.uniform(-0.2, 0.2, (n, 3)), rng.uniform(0.01, 0.09, n),
        depths=rng.uniform(0.01, 0.04, n), scores=rng.uniform(0, 1, n), object_ids=np.arange(n),
    )


def test_row_layout_matches_graspnetapi():
    g = _group(3)
    row = g.array[1]
    assert row[0] == g.scores[1] and row[1] == g.widths[1] and row[2] == g.heights[1] and row[3] == g.depths[1]
    np.testing.assert_array_equal(row[4:13].reshape(3, 3), g.rotations[1])  # row-major R
    np.testing.assert_array_equal(row[13:16], g.translations[1])
    assert int(row[16]) == g.object_ids[1] == 1
    assert sum(s.stop - s.start for s in COLUMNS.values()) == 17


def test_group_owns_a_read_only_copy():
    rows = _group(2).array.copy()
    g = GraspGroup(rows)
    rows[0, 0] = 123.0
    assert g.scores[0] != 123.0
    with pytest.raises(ValueError):
        g.array[0, 0] = 1.0


@pytest.mark.parametrize("col, field", [(0, "score"), (1, "width"), (5, "rotation"), (14, "translation")])
def test_non_finite_entry_names_the_field(col, field):
    rows = _group(2).array.copy()
    rows[1, col] = np.nan
    with pytest.raises(ValueError, match=f"row 1 has a non-finite `{field}`"):
        GraspGroup(rows)


@pytest.mark.parametrize("shape", [(3, 16), (17, 3), (2, 3, 17), (5,)])
def test_wrong_shape_is_rejected(shape):
    with pytest.raises(ValueError, match="shape"):
        GraspGroup(np.zeros(shape))


def test_single_row_and_empty():
    assert len(GraspGroup(np.zeros(17))) == 1
    empty = GraspGroup()
    assert len(empty) == 0 and len(empty.nms()) == 0 and len(empty.sorted()) == 0


def test_transform_round_trip_and_frames():
    g = _group(6)
    T_b_a = make_transform(rotation_about_axis([1, 2, 3], 0.7), [0.1, -0.2, 0.3])
    back = g.transformed(T_b_a).transformed(invert_transform(T_b_a))
    np.testing.assert_allclose(back.array, g.array, atol=1e-12)
    # A grasp's pose composes like any frame: T_b_grasp = T_b_a @ T_a_grasp.
    np.testing.assert_allclose(g.transformed(T_b_a).poses, T_b_a @ g.poses, atol=1e-12)


def test_sorted_is_descending_and_stable_for_ties():
    g = _group(5).with_scores([0.5, 0.9, 0.5, 0.1, 0.9])
    s = g.sorted()
    np.testing.assert_array_equal(s.scores, [0.9, 0.9, 0.5, 0.5, 0.1])
    np.testing.assert_array_equal(s.object_ids, [1, 4, 0, 2, 3])


def test_nms_needs_both_translation_and_rotation_close():
    R = np.eye(3)
    R_far = rotation_about_axis([0, 0, 1], np.deg2rad(31))
    R_near = rotation_about_axis([0, 0, 1], np.deg2rad(29))
    g = GraspGroup.from_poses(
        [R, R_near, R_far, R, R_near],
        [[0, 0, 0], [0.02, 0, 0], [0.01, 0, 0], [0.031, 0, 0], [0.0, 0.0, 0.029]],
        widths=[0.05, 0.08, 0.05, 0.05, 0.02], scores=[0.9, 0.8, 0.7, 0.6, 0.5], object_ids=[0, 1, 2, 3, 4],
    )
    kept = g.nms()
    # 1 and 4 are close in both; 2 is far in rotation; 3 is far in translation. Width plays no part.
    np.testing.assert_array_equal(kept.object_ids, [0, 2, 3])


def test_width_clip_reports_clipped_rows():
    g = _group(3).array.copy()
    g[:, 1] = [0.12, 0.05, -0.01]
    clipped, mask = GraspGroup(g).clipped_widths()
    np.testing.assert_allclose(clipped.widths, [0.10, 0.05, 0.0])
    np.testing.assert_array_equal(mask, [True, False, True])


def test_rotation_check_reorthonormalises_small_errors_and_flags_large_ones():
    g = _group(3).array.copy()
    g[0, 4] += 5e-4  # within 1e-3: silently repaired
    g[1, 4] += 0.05  # beyond: flagged, left as is
    fixed, check = GraspGroup(g).checked_rotations()
    np.testing.assert_array_equal(check.valid, [True, False, True])
    R0 = fixed.rotations[0]
    np.testing.assert_allclose(R0.T @ R0, np.eye(3), atol=1e-12)
    assert np.linalg.det(R0) == pytest.approx(1.0)
    np.testing.assert_array_equal(fixed.rotations[1], GraspGroup(g).rotations[1])


def test_tcp_pose_convention_and_round_trip():
    g = _group(4)
    T = g.tcp_poses()
    # TCP z = approach, TCP x = closing axis, origin at the fingertip centre.
    np.testing.assert_allclose(T[:, :3, 2], g.rotations[:, :, 0], atol=1e-12)
    np.testing.assert_allclose(T[:, :3, 0], g.rotations[:, :, 1], atol=1e-12)
    np.testing.assert_allclose(T[:, :3, 3], g.translations + g.depths[:, None] * g.approaches, atol=1e-12)
    assert np.allclose(np.linalg.det(T[:, :3, :3]), 1.0)
    back = GraspGroup.from_tcp_poses(T, g.widths, depths=g.depths, scores=g.scores, object_ids=g.object_ids)
    np.testing.assert_allclose(back.array, g.array, atol=1e-12)
    assert np.allclose(R_GRASP_TCP @ R_GRASP_TCP.T, np.eye(3))


def test_save_load_npy(tmp_path):
    g = _group(4)
    g.save_npy(tmp_path / "g.npy")
    np.testing.assert_array_equal(GraspGroup.load_npy(tmp_path / "g.npy").array, g.array)


def test_indexing_returns_groups():
    g = _group(6)
    assert len(g[2]) == 1 and len(g[1:4]) == 3 and len(g[g.scores > 0.5]) == int((g.scores > 0.5).sum())
    assert len(GraspGroup.concatenate([g[:2], g[4:]])) == 4


def test_nms_over_lazily_accepted_grasps_equals_nms_of_the_accepted_ones():
    from graspfom.grasp import look_rotation

    rng = np.random.default_rng(0)
    n = 300
    R = np.stack([look_rotation(rng.normal(size=3), rng.normal(size=3)) for _ in range(n)])
    g = GraspGroup.from_poses(R, rng.uniform(-0.05, 0.05, (n, 3)), rng.uniform(0, 0.1, n), depths=0.02,
                              scores=rng.random(n))
    ok = rng.random(n) < 0.6
    asked = []

    def accept(idx):
        asked.extend(idx.tolist())
        return ok[idx]

    lazy = g.nms_indices(0.03, 0.5, accept=accept, batch=8)
    np.testing.assert_array_equal(lazy, np.nonzero(ok)[0][g[ok].nms_indices(0.03, 0.5)])
    assert len(asked) == len(set(asked)) < n  # each asked once, and not every grasp
