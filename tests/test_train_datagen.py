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
                    label_views=60, label_points=120)


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    root = generate(CFG, tmp_path_factory.mktemp("sim") / "ds", progress=False)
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
