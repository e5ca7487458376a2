"""benchmarks.datagen on the real envs (MuJoCo render, annotator labels, SDFs): frames and targets of the
written samples, the cache contract, and the exact table test against brute force."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from benchmarks.datagen.config import DatagenConfig
from benchmarks.datagen.sim_views import generate
from benchmarks.datagen.targets import table_blocked
from graspfom.errors import ConfigError
from graspfom.grasp import DEFAULT_GRIPPER, invert_transform, transform_points
from graspfom.model import MODEL_PRESETS, decode_pose_targets
from graspfom.train import ObjectViewDataset

CFG = DatagenConfig(objects=("005_tomato_soup_can", "013_apple", "011_banana"), views=2, views_per_shard=1,
                    cameras=2, width=192, height=144, min_points=40, max_points=512, num_occupancy=256,
                    label_views=60, label_points=120).legacy()  # v1: pile, fixed cameras, GraspNet hand
#: The current defaults (packed and pile scenes, depth noise, a jittered camera, physical hand and reach,
#: global graspness), without procedural views (their labels take minutes per new shape).
PHYSICAL = DatagenConfig(objects=("005_tomato_soup_can", "013_apple", "011_banana", "025_mug"), views=4,
                         views_per_shard=2, width=192, height=144, min_points=40, max_points=512, num_occupancy=256,
                         label_views=60, label_points=120, procedural_fraction=0.0, thin_samples=256,
                         occupancy_dilation=0.0)  # the labels of the object itself (grown: its own test)


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    root = generate(CFG, tmp_path_factory.mktemp("sim") / "ds", progress=False)
    return root, ObjectViewDataset(root)


@pytest.fixture(scope="module")
def physical(tmp_path_factory):
    root = generate(PHYSICAL, tmp_path_factory.mktemp("sim") / "phys", progress=False)
    return root, ObjectViewDataset(root)


def test_samples_lie_on_their_objects_in_the_camera_frame(generated):
    from assets import load_object_set
    from assets.sdf import object_sdf

    _, ds = generated
    assert len(ds) >= 3 and sorted(set(ds.view_ids)) == [0, 1]
    assets = {a.name: a for a in load_object_set("ycb:seen").objects}
    for i in range(len(ds)):
        s = ds[i]
        sdf = object_sdf(assets[s.name])
        p_obj = transform_points(invert_transform(s.T_cam_obj), s.points.astype(np.float64))
        assert np.median(np.abs(sdf.query(p_obj))) < 0.003, s.name  # depth pixels on the true surface
        assert np.all(s.points[:, 2] > 0) and np.all(np.sum(s.normals * s.points, axis=1) < 1e-6)  # towards camera
        inside = s.occ_labels.astype(bool)
        assert 0 < inside.sum() < len(inside)
        occ_obj = transform_points(invert_transform(s.T_cam_obj), s.occ_points.astype(np.float64))
        assert np.all(sdf.query(occ_obj[inside]) < 0) and np.all(sdf.query(occ_obj[~inside]) >= -1e-9)


def test_targets_describe_grasps_that_reach_into_the_object(generated):
    from assets import load_object_set
    from assets.sdf import object_sdf

    _, ds = generated
    assets = {a.name: a for a in load_object_set("ycb:seen").objects}
    cfg = MODEL_PRESETS[CFG.preset]
    total_pos = 0
    for i in range(len(ds)):
        s = ds[i]
        pos = s.positive
        assert np.all((s.graspness >= 0) & (s.graspness <= 1)) and np.all((s.quality >= 0) & (s.quality <= 1))
        assert np.all(s.quality[~pos] == 0) and np.all(s.pose[~pos] == 0) and np.all(s.affordance[~pos] == 0)
        if not pos.any():
            continue
        total_pos += int(pos.sum())
        assert s.quality[pos].min() > 0 and s.graspness.max() > 0
        R, depth = decode_pose_targets(s.pose[pos], cfg)
        # the approach line (x) from each positive surface point enters the object within 4 cm (object frame;
        # a direction test towards the centre of mass would fail on curved objects such as the banana)
        T_obj_cam = invert_transform(s.T_cam_obj)
        p_obj = transform_points(T_obj_cam, s.points[pos].astype(np.float64))
        x_obj = R[:, :, 0] @ T_obj_cam[:3, :3].T
        sdf = object_sdf(assets[s.name])
        along = np.stack([sdf.query(p_obj + step * x_obj) for step in np.linspace(0.002, 0.04, 20)], axis=1)
        assert np.mean(along.min(axis=1) < 0) > 0.95, s.name
        assert np.all((depth >= 0.01 - 1e-6) & (depth <= 0.04 + 1e-6))
        assert len(s.anchor_poses) > 0
    assert total_pos > 50


def test_cache_reuses_and_refuses_other_parameters(generated):
    root, ds = generated
    before = {p.name: p.stat().st_mtime_ns for p in root.iterdir() if p.suffix == ".npz"}
    assert generate(CFG, root, progress=False) == root
    after = {p.name: p.stat().st_mtime_ns for p in root.iterdir() if p.suffix == ".npz"}
    assert before == after and ObjectViewDataset(root).data_hash == ds.data_hash
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["complete"] and manifest["params_hash"] == CFG.params_hash()
    again = generate(CFG, root.parent / "again", progress=False)  # same seed → the same bytes
    assert json.loads((again / "manifest.json").read_text())["shards"] == manifest["shards"]
    with pytest.raises(ConfigError, match="other parameters"):
        generate(DatagenConfig(**{**CFG.__dict__, "seed": 1}), root, progress=False)


def test_table_test_matches_brute_force():
    rng = np.random.default_rng(0)
    U, C = 20, 30
    lp = rng.uniform([-0.1, -0.1, 0.0], [0.1, 0.1, 0.08], (U, 3))
    R = Rotation.random(C, random_state=1).as_matrix()
    d, w = rng.uniform(0.01, 0.04, C), rng.uniform(0.0, 0.1, (U, C))
    fast = table_blocked(lp, R, d, w)
    g = DEFAULT_GRIPPER
    th, b, h = g.finger_thickness, g.depth_base, g.finger_height
    slow = np.zeros((U, C), dtype=bool)
    for u in range(U):
        for c in range(C):
            boxes = [((-b, w[u, c] / 2, -h / 2), (d[c], w[u, c] / 2 + th, h / 2)),
                     ((-b, -w[u, c] / 2 - th, -h / 2), (d[c], -w[u, c] / 2, h / 2)),
                     ((-b - th, -w[u, c] / 2 - th, -h / 2), (-b, w[u, c] / 2 + th, h / 2))]
            pts = np.concatenate([np.stack(np.meshgrid(*[np.linspace(lo[i], hi[i], 5) for i in range(3)],
                                                       indexing="ij"), -1).reshape(-1, 3) for lo, hi in boxes])
            slow[u, c] = (pts @ R[c].T + lp[u])[:, 2].min() < -1e-4
    assert 0.1 < fast.mean() < 0.9
    np.testing.assert_array_equal(fast, slow)


def test_v1_configs_keep_their_hash_and_views():
    from benchmarks.datagen.scenes import camera_poses, view_plan

    v1 = DatagenConfig().legacy()
    assert v1.params_hash() == "d462ca9c79e31022a6bac8d7901c7554e7d5968412ddb3278f1a0e8e1a6093da"  # datagen-v1
    assert DatagenConfig().params_hash() != v1.params_hash()
    plans = [view_plan(v1, k) for k in range(8)]
    assert {p.scene for p in plans} == {"pile"} and {p.object_set for p in plans} == {"ycb:seen"}
    assert not any(p.noise for p in plans)
    for k, p in enumerate(plans):
        want = camera_poses(v1.cameras)[k % v1.cameras]
        assert (p.T_world_cam is None) == (want is None) and (want is None or np.allclose(p.T_world_cam, want))


def test_view_plans_mix_scenes_sets_noise_and_jittered_cameras():
    from benchmarks.datagen.scenes import view_plan
    from sim import CameraConfig

    cfg = DatagenConfig(views=400)
    plans = [view_plan(cfg, k) for k in range(400)]
    assert {p.scene for p in plans} == {"pile", "packed"}
    procedural = [p.object_set for p in plans if p.object_set.startswith("procedural:")]
    assert 0.4 < len(procedural) / 400 < 0.6 and len(set(procedural)) == cfg.procedural_seeds
    assert 0.4 < np.mean([p.noise for p in plans]) < 0.6
    eyes = np.array([p.T_world_cam[:3, 3] for p in plans])
    default = CameraConfig().T_world_cam
    assert np.all(np.linalg.norm(eyes - default[:3, 3], axis=1) < 0.25) and eyes.std(axis=0).min() > 0.02
    forward = np.array([p.T_world_cam[:3, 2] for p in plans])
    assert np.all(forward @ default[:3, 2] > np.cos(np.deg2rad(20)))  # still looking at the table
    assert np.array_equal(view_plan(cfg, 7).T_world_cam, plans[7].T_world_cam)  # a view's plan is fixed
    with pytest.raises(ConfigError, match="held out"):
        DatagenConfig(object_set="ycb:novel")


def _dense_labels(scores):
    """Dense annotator-layout labels of U points × (1 view, C angles, 1 depth) with these μ, widths 4 cm."""
    u, c = scores.shape
    offsets = np.zeros((u, 1, c, 1, 3), dtype=np.float32)
    offsets[..., 2] = 0.04
    return {"scores": scores.reshape(u, 1, c, 1).astype(np.float32), "collision": np.zeros((u, 1, c, 1), dtype=bool),
            "offsets": offsets}


def test_executable_candidates_need_the_table_the_reach_and_a_free_hand():
    from benchmarks.datagen.executable import analytic_candidates, executable_candidates
    from graspfom.grasp import look_rotation
    from graspfom.grasp.approach_check import Obstacles

    down = look_rotation([0.0, 0.0, -1.0], [1.0, 0.0, 0.0])
    up = look_rotation([0.0, 0.0, 1.0], [1.0, 0.0, 0.0])  # from below the table
    far = look_rotation([-np.sin(1.2), 0.0, -np.cos(1.2)], [0.0, 1.0, 0.0])  # steep, back towards the base
    R = np.stack([down, up, far, down])
    depths = np.full(4, 0.02)
    points = np.array([[0.0, 0.0, 0.05], [0.15, 0.05, 0.05]])  # label points, world = camera frame here
    scores = np.full((2, 4), 0.3)
    scores[1, 3] = 0.0  # no force closure
    labels = _dense_labels(scores)
    blocker = np.array([[0.15, 0.05 + 0.035, 0.12]])  # on the finger path of the down grasp at point 1

    def run(valid, obstacles):
        ex = executable_candidates(valid, 2, 4, points, R, depths, np.eye(4), Obstacles(obstacles),
                                   np.random.default_rng(0))
        free = np.zeros((2, 4), dtype=bool)
        free[ex.point, ex.cand] = True
        return ex, free

    ex, free = run(analytic_candidates(labels), np.repeat(blocker, 3, axis=0))
    assert free[0].tolist() == [True, False, False, True]  # the table and the reach rule out 1 and 2
    assert not free[1].any()  # the only candidate left hits the blocker
    assert np.isclose(ex.fraction[0], 0.5) and ex.fraction[1] == 0.0 and np.allclose(ex.mu, 0.3)
    failed = np.array([[0, 0, 0, 0]])  # point 0, candidate 0: tried alone and never held
    ex, free = run(analytic_candidates(labels, failed), np.zeros((0, 3)))
    assert free[0].tolist() == [False, False, False, True]
    assert analytic_candidates(labels).at(np.array([1])).point.tolist() == [0, 0, 0]  # renumbered


def test_pose_tests_take_the_deepest_of_equally_good_candidates():
    """μ takes few values, so equal-quality candidates are the rule; the pose target is the deepest free one."""
    from benchmarks.datagen.executable import Candidates, executable_candidates
    from graspfom.grasp import look_rotation
    from graspfom.grasp.approach_check import Obstacles

    down = look_rotation([0.0, 0.0, -1.0], [1.0, 0.0, 0.0])
    depths = np.array([0.01, 0.02, 0.03, 0.04])
    R = np.repeat(down[None], 4, axis=0)
    points = np.array([[0.0, 0.0, 0.05]])
    valid = Candidates(point=np.zeros(4, dtype=np.int64), cand=np.arange(4), mu=np.full(4, 0.3), width=np.full(4, 0.04))

    def pose_depths(deeper_first, seeds=range(8)):
        out = set()
        for seed in seeds:
            ex = executable_candidates(valid, 1, 4, points, R, depths, np.eye(4), Obstacles(np.zeros((0, 3))),
                                       np.random.default_rng(seed), pose_tests=1, fraction_tests=0,
                                       deeper_first=deeper_first)
            assert ex.cand.size == 1  # one candidate tested, free
            out.add(float(depths[ex.cand[0]]))
        return out

    assert pose_depths(True) == {0.04}
    assert len(pose_depths(False)) > 1  # the order before DatagenConfig.pose_ties: any of the four
    better = Candidates(valid.point, valid.cand, np.array([0.2, 0.3, 0.3, 0.3]), valid.width)  # lower μ is better
    ex = executable_candidates(better, 1, 4, points, R, depths, np.eye(4), Obstacles(np.zeros((0, 3))),
                               np.random.default_rng(0), pose_tests=1, fraction_tests=0)
    assert ex.cand.tolist() == [0]  # quality still comes first


def test_pose_ties_enters_the_hash_only_when_it_differs_from_the_old_behaviour():
    # made before the field existed (and before ``occupancy``)
    wave2 = DatagenConfig(views=4000, procedural_seeds=1, pose_ties="random", occupancy="sdf", thin_samples=0,
                          occupancy_dilation=0.0)
    assert wave2.params_hash() == "b4b4627ef749fee97e662315c81f161775fa979eeab57dc6ee3c3f60b2922024"
    assert DatagenConfig(views=4000, procedural_seeds=1, occupancy="sdf", thin_samples=0,
                         occupancy_dilation=0.0).params_hash() != wave2.params_hash()
    with pytest.raises(ConfigError, match="pose_ties"):
        DatagenConfig(pose_ties="shallow")


def test_occupancy_labels_are_exact_by_default_and_the_old_labels_keep_their_hash():
    from benchmarks.datagen.sim_views import config_from_args, config_parser

    assert DatagenConfig().occupancy == "exact" and DatagenConfig().legacy().occupancy == "sdf"
    wave2 = DatagenConfig(views=4000, procedural_seeds=1, pose_ties="random", occupancy="sdf", thin_samples=0,
                          occupancy_dilation=0.0)
    assert wave2.params_hash() == "b4b4627ef749fee97e662315c81f161775fa979eeab57dc6ee3c3f60b2922024"
    with pytest.raises(ConfigError, match="occupancy"):
        DatagenConfig(occupancy="winding")
    parser = config_parser("datagen", "")
    cfg = config_from_args(vars(parser.parse_args(["--legacy", "--views", "12", "--occupancy", "exact"])))
    assert cfg.occupancy == "exact" and cfg.hand == "graspnet" and cfg.views == 12  # a given flag beats --legacy
    assert config_from_args(vars(parser.parse_args(["--legacy"]))) == DatagenConfig().legacy()


def test_exact_occupancy_labels_see_the_mugs_wall(physical):
    # The default set labels its occupancy samples by the mesh (assets.sdf.MeshInside); the 2 mm SDF's sign
    # calls part of the mug's wall outside, so the two differ there and only there.
    from assets import load_object_set
    from assets.sdf import MeshInside, object_sdf

    _, ds = physical
    assets = {a.name: a for a in load_object_set("ycb:seen").objects}
    differ = {}
    for i in range(len(ds)):
        s = ds[i]
        a = assets[s.name]
        sdf = object_sdf(a)
        occ_obj = transform_points(invert_transform(s.T_cam_obj), s.occ_points.astype(np.float64))
        np.testing.assert_array_equal(s.occ_labels.astype(bool), MeshInside(a.visual, sdf)(occ_obj))
        by_sign = sdf.query_within(occ_obj) < 0
        changed = by_sign != s.occ_labels.astype(bool)
        differ[s.name] = differ.get(s.name, 0) + int(changed.sum())
        assert np.all(np.abs(sdf.query(occ_obj[changed])) < 2 * sdf.resolution)  # only near the surface
    assert differ.get("025_mug", 0) > 0, differ


def test_thin_wall_samples_come_from_their_own_stream_and_fall_inside_thin_walls(physical, tmp_path):
    # thin_samples are appended from the view's own "occupancy" stream: without them the same views give the same
    # samples, draw for draw. At thin_sigma (2.5 mm) far more of them fall inside the mug's 3 mm wall than of the
    # surface_sigma (1 cm) samples, which is what they are for.
    import dataclasses

    from assets import load_object_set
    from assets.sdf import object_sdf
    from benchmarks.datagen.targets import AssetData, _near_surface

    _, ds = physical
    plain = ObjectViewDataset(generate(dataclasses.replace(PHYSICAL, views=2, thin_samples=0), tmp_path / "plain",
                                       progress=False))
    assert DatagenConfig().legacy().thin_samples == 0
    assets = {a.name: a for a in load_object_set("ycb:seen").objects}
    n, near_d, thin_d = PHYSICAL.num_occupancy, [], []
    checked = 0
    for i in range(len(ds)):
        s = ds[i]
        if s.view >= 2:
            continue
        p = next(plain[j] for j in range(len(plain)) if plain[j].view == s.view and plain[j].name == s.name)
        assert s.occ_points.shape == (n + PHYSICAL.thin_samples, 3) and p.occ_points.shape == (n, 3)
        np.testing.assert_array_equal(s.occ_points[:n], p.occ_points)
        np.testing.assert_array_equal(s.occ_labels[:n], p.occ_labels)
        np.testing.assert_array_equal(s.points, p.points)
        np.testing.assert_array_equal(s.pose, p.pose)
        checked += 1
        sdf = object_sdf(assets[s.name])
        occ_obj = transform_points(invert_transform(s.T_cam_obj), s.occ_points.astype(np.float64))
        near_d.append(np.abs(sdf.query(occ_obj[n // 2:n])))
        thin_d.append(np.abs(sdf.query(occ_obj[n:])))
    assert checked >= 3
    assert np.median(np.concatenate(thin_d)) < 0.5 * np.median(np.concatenate(near_d))
    # the mug, labelled as the views label it (exact inside test, no dilation), 8192 draws of each kind: 30.8 % of
    # the thin samples inside against 18.5 % of the near ones (its 3 mm wall; the thick bottom and the handle take
    # in near samples too). The views' own few hundred mug samples cannot tell that apart from chance: a 2x test
    # on them passed on one machine's piles and failed on another's (31.6 vs 21.9 %)
    data, mug = AssetData(), assets["025_mug"]
    rng = np.random.default_rng(0)
    share = {sigma: data.inside(mug).grown(_near_surface(data.surface(mug), np.eye(4), 8192, sigma, rng), 0.0).mean()
             for sigma in (PHYSICAL.thin_sigma, PHYSICAL.surface_sigma)}
    assert share[PHYSICAL.thin_sigma] > 1.5 * share[PHYSICAL.surface_sigma], share
    with pytest.raises(ConfigError, match="thin_samples"):
        DatagenConfig(thin_samples=-1)


def test_grown_occupancy_labels_hold_the_samples_near_the_surface(physical, tmp_path):
    # occupancy_dilation relabels the same samples against the object grown by it: the labels of the plain set
    # where the samples lie farther than that from the surface, inside wherever they lie nearer.
    import dataclasses

    from assets import load_object_set
    from assets.sdf import MeshInside, object_sdf

    _, ds = physical
    grow = DatagenConfig().occupancy_dilation  # the default
    assert grow == 0.0015
    grown = ObjectViewDataset(generate(dataclasses.replace(PHYSICAL, views=1, occupancy_dilation=grow),
                                       tmp_path / "grown", progress=False))
    assert DatagenConfig().legacy().occupancy_dilation == 0.0
    assets = {a.name: a for a in load_object_set("ycb:seen").objects}
    flipped = 0
    for j in range(len(grown)):
        g = grown[j]
        p = next(ds[i] for i in range(len(ds)) if ds[i].view == g.view and ds[i].name == g.name)
        np.testing.assert_array_equal(g.occ_points, p.occ_points)
        test = MeshInside(assets[g.name].visual, object_sdf(assets[g.name]))
        occ_obj = transform_points(invert_transform(g.T_cam_obj), g.occ_points.astype(np.float64))
        np.testing.assert_array_equal(g.occ_labels.astype(bool), test.grown(occ_obj, grow))
        assert np.all(g.occ_labels >= p.occ_labels)  # grown: nothing inside becomes outside
        flipped += int((g.occ_labels != p.occ_labels).sum())
    assert flipped > 0
    with pytest.raises(ConfigError, match="occupancy_dilation"):
        DatagenConfig(occupancy_dilation=0.01)


def test_failed_physical_labels_map_onto_the_dense_labels():
    from assets import load_object_set
    from assets.physical_labels import PhysicalLabels
    from assets.sdf import object_grasp_labels
    from benchmarks.datagen.executable import analytic_candidates
    from benchmarks.datagen.targets import failed_label_indices
    from graspfom.grasp.annotate import AnnotatorConfig, labels_to_grasps

    asset = load_object_set("ycb:seen").get("013_apple")
    labels = object_grasp_labels(asset, AnnotatorConfig(num_views=60, max_points=120), progress=False)
    grasps = labels_to_grasps(labels, max_mu=0.4)
    s, coll = labels["scores"], labels["collision"]
    where = np.stack(np.nonzero((s > 0) & (s <= 0.4) & ~coll), axis=1)  # labels_to_grasps' order
    pick = np.array([3, 10, 20])
    phys = PhysicalLabels(grasps[pick], trials=np.array([2, 1, 0]), held=np.array([0, 1, 0]),
                          tugged=np.zeros(3, dtype=np.int32), key="test")
    idx = failed_label_indices(phys, labels)
    np.testing.assert_array_equal(idx, where[pick[:1]])  # tried twice, never held; the others held or untried
    assert failed_label_indices(None, labels).shape == (0, 4)
    all_c, kept = analytic_candidates(labels), analytic_candidates(labels, idx)
    assert len(kept.point) == len(all_c.point) - 1


def test_physical_views_are_written_with_global_graspness(physical):
    _, ds = physical
    assert len(ds) >= 4 and sorted(set(ds.view_ids)) == [0, 1, 2, 3]
    g_max = [float(ds[i].graspness.max()) for i in range(len(ds))]
    pos = [bool(ds[i].positive.any()) for i in range(len(ds))]
    assert any(pos) and all(0.0 <= g <= 1.0 for g in g_max)
    assert len(set(np.round(g_max, 3))) > 1  # not every object normalised to 1 (the v1 rule)


def test_two_workers_write_the_same_data_set_as_one(physical, tmp_path):
    # Every view's samples come from its own seeded streams, so the shards do not depend on who rendered them.
    root, _ = physical
    two = generate(PHYSICAL, tmp_path / "two", progress=False, workers=2)
    one_manifest, two_manifest = (json.loads((r / "manifest.json").read_text()) for r in (root, two))
    assert two_manifest["complete"] and two_manifest["params_hash"] == one_manifest["params_hash"]
    assert [(s["views"], s["sha256"]) for s in two_manifest["shards"]] == \
        [(s["views"], s["sha256"]) for s in one_manifest["shards"]]
    with pytest.raises(ValueError, match="workers"):
        generate(PHYSICAL, tmp_path / "bad", progress=False, workers=0)
