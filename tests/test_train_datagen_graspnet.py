"""GraspNet-1B → training shards on a fixture in the real on-disk layout: two spheres on a table, depth /
label PNGs ray-cast analytically, grasp labels from the project's annotator, official-style collision
labels; the shards load through the same dataset reader and trainer-facing batching."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from benchmarks.datagen.config import DatagenConfig
from graspfom.errors import ConfigError
from benchmarks.datagen.graspnet import GraspNetDatagenConfig, generate_graspnet, parse_scenes
from benchmarks.metrics.golden import SPHERES, sphere_mesh, sphere_sdf, write_golden_root
from graspfom.grasp.annotate import AnnotatorConfig, annotate_object, scene_collision_labels
from graspfom.model import MODEL_PRESETS
from graspfom.train import ObjectViewDataset, make_batch

SCENE = 100
H, W = 120, 200
K = np.array([[400.0, 0.0, 70.0], [0.0, 400.0, 60.0], [0.0, 0.0, 1.0]])
TABLE_Z = 0.5  # the table top in the camera frame (T_TABLE_CAM: camera 0.5 m above it, looking down)


def _render() -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0:H, 0:W]
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((H, W))], -1)
    depth, label = np.full((H, W), TABLE_Z), np.zeros((H, W), np.uint8)
    for obj_id, r, c in SPHERES:
        c = np.asarray(c)
        a, b = np.sum(d * d, -1), -2 * d @ c
        disc = b * b - 4 * a * (c @ c - r * r)
        t = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
        closer = t < depth
        depth, label = np.where(closer, t, depth), np.where(closer, obj_id + 1, label)
    return depth, label


@pytest.fixture(scope="module")
def graspnet_root(tmp_path_factory):
    root = write_golden_root(tmp_path_factory.mktemp("gn") / "root", n_images=2, scene_id=SCENE)
    cam = root / "scenes" / f"scene_{SCENE:04d}" / "realsense"
    np.save(cam / "camK.npy", K)
    depth, label = _render()
    for sub in ("rgb", "depth", "label"):
        (cam / sub).mkdir(exist_ok=True)
    for ann in range(2):
        cv2.imwrite(str(cam / "rgb" / f"{ann:04d}.png"), np.full((H, W, 3), 90, np.uint8))
        cv2.imwrite(str(cam / "depth" / f"{ann:04d}.png"), np.round(depth * 1000).astype(np.uint16))
        cv2.imwrite(str(cam / "label" / f"{ann:04d}.png"), label)
    cfg = AnnotatorConfig(num_views=60, max_points=80)
    (root / "grasp_label").mkdir()
    surfaces, labels = {}, {}
    for obj_id, r, _ in SPHERES:
        surfaces[obj_id] = np.asarray(sphere_mesh(r).vertices)
        labels[obj_id] = annotate_object(surfaces[obj_id], sphere_sdf(r), cfg, progress=False)
        np.savez(root / "grasp_label" / f"{obj_id:03d}_labels.npz", **labels[obj_id])
    table = np.stack(np.meshgrid(np.linspace(-0.15, 0.25, 81), np.linspace(-0.15, 0.15, 61), [TABLE_Z]), -1)
    collisions = []
    for obj_id, _, c in SPHERES:  # label grasps posed in the camera frame vs the other sphere and the table
        T = np.eye(4)
        T[:3, 3] = c
        others = [surfaces[o] + np.asarray(co) for o, _, co in SPHERES if o != obj_id]
        collisions.append(scene_collision_labels(labels[obj_id], T, np.concatenate(others + [table.reshape(-1, 3)])))
    (root / "collision_label" / f"scene_{SCENE:04d}").mkdir(parents=True)
    np.savez(root / "collision_label" / f"scene_{SCENE:04d}" / "collision_labels.npz", *collisions)
    return root


def test_graspnet_images_become_training_shards(graspnet_root, tmp_path):
    sample_cfg = DatagenConfig(min_points=40, max_points=512, num_occupancy=256, occupancy="sdf")
    cfg = GraspNetDatagenConfig(scenes=(SCENE,), anns=(0, 1), sample=sample_cfg)
    with pytest.raises(ConfigError, match="sample.occupancy must be 'sdf'"):
        GraspNetDatagenConfig(scenes=(SCENE,), sample=DatagenConfig())
    out = generate_graspnet(graspnet_root, cfg, tmp_path / "ds", progress=False)
    ds = ObjectViewDataset(out)
    assert len(ds) == 4 and sorted(set(ds.view_ids)) == [SCENE * 256, SCENE * 256 + 1]
    for i in range(len(ds)):
        s = ds[i]
        _, r, c = SPHERES[s.object_id]
        np.testing.assert_allclose(s.T_cam_obj[:3, 3], c, atol=1e-6)
        dist = np.linalg.norm(s.points - np.asarray(c), axis=1)
        assert np.abs(dist - r).max() < 0.002  # observed pixels on the true sphere, camera frame
        assert s.positive.mean() > 0.3
        inside = s.occ_labels.astype(bool)
        occ_r = np.linalg.norm(s.occ_points - np.asarray(c), axis=1)
        grown = r + sample_cfg.occupancy_dilation  # labelled against the sphere grown by it (the default, 1.5 mm)
        assert np.all(occ_r[inside] < grown + 0.002) and np.all(occ_r[~inside] > grown - 0.002)
    tb = make_batch([ds[i] for i in range(len(ds))], MODEL_PRESETS["gfom-tiny"], np.random.default_rng(0))
    assert tb is not None and tb.used == 4 and bool(tb.targets.positive.any())


def test_parse_scenes():
    assert parse_scenes("0-2,5") == (0, 1, 2, 5)
    assert parse_scenes("test_seen") == tuple(range(100, 130))
