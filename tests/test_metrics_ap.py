"""GraspNet AP evaluator: the golden value, hand-computed cases, NMS/top-k ties and bad input."""

import numpy as np
import pytest

from benchmarks.metrics.ap import (
    APInputWarning,
    APResult,
    EvalObject,
    evaluate_grasps,
    precision_at_k,
)
from benchmarks.metrics.ap_steps import table_points, table_points_near
from benchmarks.metrics.ap_graspnet import ap_of, evaluate_scene
from benchmarks.metrics.golden import (
    GOLDEN_AP,
    R_DOWN,
    SPHERES,
    T_TABLE_CAM,
    golden_predictions,
    sphere_mesh,
    sphere_sdf,
    write_golden_dump,
    write_golden_root,
)
from graspfom.grasp import GraspGroup

T_CAM_TABLE = np.linalg.inv(T_TABLE_CAM)
R_QUARTER = np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]])  # R_DOWN turned 90° about the approach axis


@pytest.fixture(scope="module")
def golden_objects():
    objs = [EvalObject.from_vertices(sphere_mesh(r).vertices, sphere_sdf(r), i) for i, r, _ in SPHERES]
    poses = np.tile(np.eye(4), (len(SPHERES), 1, 1))
    for j, (_, _, c) in enumerate(SPHERES):
        poses[j, :3, 3] = c
    return objs, poses


def _row(score, width, depth, t, R=R_DOWN):
    return GraspGroup.from_poses(R, t, width, depths=depth, scores=score).array


def _eval(rows, golden_objects, **kw):
    objs, poses = golden_objects
    return evaluate_grasps(np.atleast_2d(rows), objs, poses, T_CAM_TABLE, **kw)


def test_golden_value_from_dataset_layout(tmp_path):
    write_golden_root(tmp_path / "root")
    write_golden_dump(tmp_path / "dump")
    res = ap_of({100: evaluate_scene(tmp_path / "root", tmp_path / "dump", 100, "realsense")})
    assert res.n_images == 256
    assert res.ap == pytest.approx(0.159968, abs=5e-7)
    assert abs(res.ap - GOLDEN_AP) < 1e-9
    assert res.ap08 == pytest.approx(GOLDEN_AP, abs=1e-9) and res.ap04 == pytest.approx(GOLDEN_AP, abs=1e-9)
    assert res.as_percent()["AP"] == pytest.approx(15.9968213533, abs=1e-6)


def test_golden_image_details(golden_objects):
    ev = _eval(golden_predictions(), golden_objects)
    np.testing.assert_allclose(ev.grasps.scores, [0.9, 0.7, 0.5])  # NMS dropped 0.8 and 0.6
    np.testing.assert_allclose(ev.scores, [0.2, 0.2, -1.0])
    np.testing.assert_array_equal(ev.collision, [False, False, True])  # 0.5 is empty
    k = np.arange(1, 51)
    expected = np.minimum(k, 2) / k
    np.testing.assert_allclose(ev.precision, np.repeat(expected[:, None], 6, axis=1))


def test_centre_line_scores_mu_02(golden_objects):
    ev = _eval(_row(1.0, 0.05, 0.02, (0.0, 0.0, 0.46)), golden_objects)
    assert ev.scores.tolist() == [0.2]


def test_off_centre_chord_scores_mu_04(golden_objects):
    # Contact line 5 mm off the centre of the r = 20 mm sphere: alpha = asin(5/20) ≈ 14.5°, atan .2 < alpha < atan .4
    ev = _eval(_row(1.0, 0.05, 0.02, (0.0, 0.005, 0.46)), golden_objects)
    assert ev.scores.tolist() == [0.4]
    assert not ev.collision[0]


def test_colliding_grasp_scores_minus_one(golden_objects):
    # 2 cm opening on a 4 cm sphere: the fingers sit inside the sphere.
    ev = _eval(_row(1.0, 0.02, 0.02, (0.0, 0.0, 0.46)), golden_objects)
    assert ev.scores.tolist() == [-1.0] and ev.collision.tolist() == [True]
    assert np.all(ev.precision == 0)


def test_grasp_into_table_collides(golden_objects):
    # Side grasp of the 3 cm sphere, closing vertically: the lower finger (z in 0.51..0.52) enters the table.
    R_side = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    row = _row(1.0, 0.08, 0.02, (0.08, 0.0, 0.47), R_side)
    ev = _eval(row, golden_objects)
    assert ev.collision.tolist() == [True] and ev.scores.tolist() == [-1.0]
    ev_no_table = evaluate_grasps(row, *golden_objects, None)
    assert ev_no_table.scores.tolist() == [0.2]  # same grasp, no table: centre line of the 3 cm sphere


def test_empty_grasp_scores_minus_one(golden_objects):
    ev = _eval(_row(1.0, 0.05, 0.02, (0.0, 0.1, 0.46)), golden_objects)
    assert ev.scores.tolist() == [-1.0] and ev.collision.tolist() == [True]


def test_precision_at_k_denominator_is_k():
    p = precision_at_k([0.2, -1.0, 0.6, 1.2], top_k=6)
    mu = np.array([0.2, 0.4, 0.6, 0.8, 1.0, 1.2])
    hits = np.array([[1, 1, 1, 1, 1, 1], [1, 1, 1, 1, 1, 1], [1, 1, 2, 2, 2, 2], [1, 1, 2, 2, 2, 3]])
    hits = np.vstack([hits, hits[-1], hits[-1]])
    np.testing.assert_allclose(p, hits / np.arange(1, 7)[:, None])
    assert p.shape == (6, len(mu))
    assert np.all(precision_at_k([], top_k=50) == 0)


def test_nms_tie_keeps_first_in_input_order(golden_objects):
    a = _row(0.5, 0.05, 0.02, (0.0, 0.0, 0.46))
    b = _row(0.5, 0.04, 0.02, (0.0, 0.005, 0.46))  # same score, 5 mm away, same rotation
    ev = _eval(np.vstack([a, b]), golden_objects)
    assert len(ev.grasps) == 1 and ev.grasps.widths[0] == pytest.approx(0.05)
    ev = _eval(np.vstack([b, a]), golden_objects)
    assert len(ev.grasps) == 1 and ev.grasps.widths[0] == pytest.approx(0.04)


def test_nms_thresholds_are_strict(golden_objects):
    a = _row(0.9, 0.05, 0.02, (0.0, 0.0, 0.46))
    far = _row(0.8, 0.05, 0.02, (0.0, 0.03125, 0.46))  # exactly representable 0.03125 m >= 0.03
    assert len(_eval(np.vstack([a, far]), golden_objects).grasps) == 2


def _many_spheres(n):
    objs = [EvalObject.from_vertices(sphere_mesh(0.01).vertices, sphere_sdf(0.01, 0.002, 0.01), i) for i in range(n)]
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = 0.2 * np.arange(n)
    poses[:, 2, 3] = 0.45
    return objs, poses


def test_top_k_ties_keep_every_grasp_at_the_cut():
    objs, poses = _many_spheres(6)
    rows = []
    for j in range(6):  # 12 grasps per object, all scored 1.0, rotated so NMS keeps them all
        for a in range(12):
            ang = a * np.pi / 5.5
            R = R_DOWN @ np.array([[1, 0, 0], [0, np.cos(ang), -np.sin(ang)], [0, np.sin(ang), np.cos(ang)]])
            rows.append(_row(1.0, 0.05, 0.02, poses[j, :3, 3] + [0, 0, -0.01], R))
    ev = evaluate_grasps(np.vstack(rows), objs, poses, None)
    assert len(ev.grasps) == 60  # per-object cap 10, all tied at the 50th score -> 60 evaluated
    counts = np.bincount(ev.object_index, minlength=6)
    assert counts.tolist() == [10] * 6
    assert ev.precision.shape == (50, 6)


def test_scene_cut_drops_lower_scores():
    objs, poses = _many_spheres(6)
    rows = []
    for j in range(6):
        for a in range(10):
            ang = a * np.pi / 5
            R = R_DOWN @ np.array([[1, 0, 0], [0, np.cos(ang), -np.sin(ang)], [0, np.sin(ang), np.cos(ang)]])
            rows.append(_row(1.0 + j * 10 + a, 0.05, 0.02, poses[j, :3, 3] + [0, 0, -0.01], R))
    ev = evaluate_grasps(np.vstack(rows), objs, poses, None)
    assert len(ev.grasps) == 50 and ev.grasps.scores.min() == pytest.approx(11.0)
    assert np.all(np.diff(ev.grasps.scores) < 0)


def test_empty_prediction_scores_zero(golden_objects):
    ev = _eval(np.zeros((0, 17)), golden_objects)
    assert ev.precision.shape == (50, 6) and np.all(ev.precision == 0)


def test_wrong_width_row_is_rejected(golden_objects):
    with pytest.raises(ValueError, match=r"\(N, 17\)"):
        _eval(np.zeros((3, 16)), golden_objects)


def test_nan_rows_dropped_with_warning(golden_objects):
    rows = golden_predictions()
    rows[1, 13] = np.nan
    with pytest.warns(APInputWarning, match="NaN"):
        ev = _eval(rows, golden_objects, source="x.npy")
    assert ev.dropped == 1 and ev.scores.tolist() == [0.2, 0.2, -1.0]


def test_rotation_repair_and_reject(golden_objects):
    rows = golden_predictions()[[0, 2]]
    rows[0, 4:13] += 4e-4 * np.array([1, 0, 0, 0, -1, 0, 0, 0, 1])
    rows[1, 4:13] *= 1.2
    with pytest.warns(APInputWarning) as rec:
        ev = _eval(rows, golden_objects)
    text = " ".join(str(w.message) for w in rec)
    assert "re-orthonormalised 1" in text and "dropped 1" in text
    assert ev.dropped == 1 and ev.scores.tolist() == [0.2]


def test_missing_ann_file_and_missing_sdf(tmp_path):
    write_golden_root(tmp_path / "root", n_images=2)
    write_golden_dump(tmp_path / "dump", n_images=1)
    with pytest.raises(FileNotFoundError, match="0001.npy"):
        evaluate_scene(tmp_path / "root", tmp_path / "dump", 100, ann_ids=[0, 1])
    (tmp_path / "root" / "models" / "001" / "textured.sdf").unlink()
    with pytest.raises(FileNotFoundError, match="textured.sdf"):
        evaluate_scene(tmp_path / "root", tmp_path / "dump", 100, ann_ids=[0])


def test_table_subset_matches_full_table():
    T = np.linalg.inv(T_TABLE_CAM) @ np.array([[0.8, -0.6, 0, 0.02], [0.6, 0.8, 0, -0.01], [0, 0, 1, 0], [0, 0, 0, 1]])
    lo, hi = np.array([-0.1, -0.05, 0.4]), np.array([0.05, 0.1, 0.52])
    full = table_points() @ T[:3, :3].T + T[:3, 3]
    inside = lambda p: p[np.all((p > lo) & (p < hi), axis=1)]  # noqa: E731
    a, b = inside(full), inside(table_points_near(T, lo, hi))
    assert len(a) > 100
    np.testing.assert_allclose(np.sort(a, axis=0), np.sort(b, axis=0), atol=1e-12)


def test_apresult_slices():
    p = np.zeros((2, 50, 6))
    p[0, :, 1] = 1.0
    p[1, :, 3] = 0.5
    r = APResult.from_precisions(p)
    assert r.ap == pytest.approx(1.5 / 12) and r.ap04 == pytest.approx(0.5) and r.ap08 == pytest.approx(0.25)
    with pytest.raises(ValueError):
        APResult.from_precisions(np.zeros((0, 50, 6)))


def test_simulated_scene_from_asset(tmp_path, monkeypatch):
    """Input (b): an ObjectAsset (mesh -> cached SDF) posed in the world, seen by a camera 0.5 m above."""
    import trimesh

    from assets.types import MeshData, ObjectAsset

    monkeypatch.setenv("GRASPFOM_CACHE", str(tmp_path))
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    md = MeshData(m.vertices, m.faces)
    ball = ObjectAsset("ball", None, md, (md,), 0.1, np.zeros(3), np.eye(3) * 1e-5)
    obj = EvalObject.from_asset(ball)
    # the downsampled model points are cached, and read back equal to graspnetAPI's downsampling of the vertices
    assert len(list((tmp_path / "model_points").glob("*.npz"))) == 1
    np.testing.assert_array_equal(obj.points, EvalObject.from_vertices(md.vertices, obj.sdf).points)
    np.testing.assert_array_equal(EvalObject.from_asset(ball).points, obj.points)
    T_world_obj = np.eye(4)
    T_world_obj[:3, 3] = (0.2, -0.1, 0.03)  # resting on the table z = 0
    T_world_cam = np.array([[1.0, 0, 0, 0.2], [0, -1, 0, -0.1], [0, 0, -1, 0.53], [0, 0, 0, 1]])
    T_cam_world = np.linalg.inv(T_world_cam)
    rows = np.vstack([_row(0.9, 0.08, 0.03, (0.0, 0.0, 0.47)),   # top-down through the centre
                      _row(0.8, 0.08, 0.02, (0.0, 0.0, 0.47), R_QUARTER)])  # chord 1 cm off: asin(1/3) = 19.5°
    ev = evaluate_grasps(rows, [obj], (T_cam_world @ T_world_obj)[None], T_cam_world)
    assert ev.scores[0] == 0.2
    # true cone angle 19.5° (mu 0.4); dex-net's 27-sample SVD normal on a 2 mm faceted SDF reads a few
    # degrees more, so the bin is 0.4 or 0.6 -- worse than the centre line either way
    assert ev.scores[1] in (0.4, 0.6)
    expected = [0.5 if mu < ev.scores[1] else 1.0 for mu in (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)]
    assert ev.precision[1].tolist() == expected


def test_pairwise_nms_equals_the_loop(monkeypatch):
    import graspfom.grasp.group as group_module

    rng = np.random.default_rng(2)
    n = 400
    R = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(n)])
    R[np.linalg.det(R) < 0] *= -1
    R[:200] = R[0] @ np.array([[1, 0, 0], [0, 0.99, -0.141], [0, 0.141, 0.99]])  # many close rotations
    g = GraspGroup.from_poses(R, rng.uniform(-0.05, 0.05, (n, 3)), 0.05, scores=rng.integers(0, 20, n) / 20)
    pairwise = g.nms()
    monkeypatch.setattr(group_module, "PAIRWISE_NMS_MAX", 0)  # force the row-by-row branch
    np.testing.assert_array_equal(pairwise.array, g.nms().array)
    assert 50 < len(pairwise) < n
