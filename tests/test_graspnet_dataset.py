"""GraspNet-1B reader and the graspfom-eval-graspnet CLI on a fixture dataset in the real layout."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
from scipy.io import savemat

from assets.graspnet_dataset import (
    SPLITS,
    GraspNetRoot,
    quat_wxyz_to_matrix,
    read_annotation_xml,
    split_of_scene,
    split_scene_ids,
)
from benchmarks.cli import eval_graspnet_main
from benchmarks.metrics.golden import GOLDEN_AP, T_TABLE_CAM, write_golden_dump, write_golden_root

H, W = 36, 64


def _write_images(cam_dir, n_images):
    for sub in ("rgb", "depth", "label", "meta"):
        (cam_dir / sub).mkdir(parents=True, exist_ok=True)
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[..., 0] = 200  # red in RGB
    depth = np.full((H, W), 480, np.uint16)
    label = np.zeros((H, W), np.uint8)
    label[:10, :10] = 1  # object 0 (1-indexed in the png)
    label[20:, 40:] = 2  # object 1
    poses = np.zeros((3, 4, 2), np.float32)
    poses[:, :3, 0] = poses[:, :3, 1] = np.eye(3)
    poses[:, 3, 0], poses[:, 3, 1] = (0, 0, 0.48), (0.1, 0, 0.47)
    for ann in range(n_images):
        cv2.imwrite(str(cam_dir / "rgb" / f"{ann:04d}.png"), rgb[:, :, ::-1])
        cv2.imwrite(str(cam_dir / "depth" / f"{ann:04d}.png"), depth)
        cv2.imwrite(str(cam_dir / "label" / f"{ann:04d}.png"), label)
        savemat(str(cam_dir / "meta" / f"{ann:04d}.mat"), {
            "cls_indexes": np.array([[1, 2]], np.int64), "poses": poses,
            "intrinsic_matrix": np.array([[927.17, 0, 651.32], [0, 927.37, 349.62], [0, 0, 1.0]]),
            "factor_depth": np.array([[1000]])})


@pytest.fixture(scope="module")
def fixture_root(tmp_path_factory):
    base = tmp_path_factory.mktemp("graspnet")
    for scene in (100, 130):
        write_golden_root(base / "root", n_images=4, scene_id=scene, cameras=("realsense", "kinect"))
        write_golden_dump(base / "dump", n_images=4, scene_id=scene)
        _write_images(base / "root" / "scenes" / f"scene_{scene:04d}" / "realsense", 2)
    (base / "root" / "collision_label" / "scene_0100").mkdir(parents=True)
    np.savez(base / "root" / "collision_label" / "scene_0100" / "collision_labels.npz",
             np.zeros((3, 300, 12, 4), bool), np.ones((2, 300, 12, 4), bool))
    (base / "root" / "grasp_label").mkdir()
    np.savez(base / "root" / "grasp_label" / "000_labels.npz", points=np.zeros((3, 3), np.float32),
             offsets=np.zeros((3, 300, 12, 4, 3), np.float32), collision=np.zeros((3, 300, 12, 4), bool),
             scores=-np.ones((3, 300, 12, 4), np.float32))
    return base


def test_splits_are_the_official_ranges():
    assert split_scene_ids("train") == tuple(range(100))
    assert split_scene_ids("test_seen") == tuple(range(100, 130))
    assert split_scene_ids("test_similar") == tuple(range(130, 160))
    assert split_scene_ids("test_novel") == tuple(range(160, 190))
    assert SPLITS["test"] == tuple(range(100, 190))
    assert [split_of_scene(s) for s in (0, 99, 100, 129, 130, 160, 189)] == [
        "train", "train", "test_seen", "test_seen", "test_similar", "test_novel", "test_novel"]
    with pytest.raises(ValueError, match="test_seen"):
        split_scene_ids("seen")


def test_scene_reader(fixture_root):
    gn = GraspNetRoot(fixture_root / "root")
    scene = gn.scene(100, "realsense")
    assert scene.object_ids == (0, 1)
    ann = scene.annotation(3)
    assert ann.object_ids == (0, 1)
    np.testing.assert_allclose(ann.T_cam_obj[1, :3, 3], (0.1, 0, 0.47), atol=1e-7)
    np.testing.assert_allclose(ann.T_table_cam, T_TABLE_CAM)
    assert scene.camera_poses.shape == (4, 4, 4) and scene.intrinsics.shape == (3, 3)
    assert scene.rgb(0)[0, 0].tolist() == [200, 0, 0]
    assert scene.depth_mm(0).dtype == np.uint16 and scene.depth(0)[0, 0] == pytest.approx(0.48)
    assert scene.label(1)[0, 0] == 1 and scene.label(1)[-1, -1] == 2 and scene.label(1)[15, 20] == 0
    meta = scene.meta(0)
    assert meta["object_ids"].tolist() == [0, 1]  # cls_indexes are 1-indexed on disk
    np.testing.assert_allclose(meta["T_cam_obj"][1, :3, 3], (0.1, 0, 0.47), atol=1e-7)
    labels = scene.collision_labels()
    assert [a.shape[0] for a in labels] == [3, 2] and labels[1].all()
    assert set(gn.grasp_label(0)) == {"points", "offsets", "collision", "scores"}
    assert gn.model_points(1).shape[1] == 3 and gn.model_sdf(0).dims[0] > 10


def test_reader_errors_name_the_file(fixture_root):
    gn = GraspNetRoot(fixture_root / "root")
    with pytest.raises(FileNotFoundError, match=r"scene_0101"):
        gn.scene(101)
    with pytest.raises(FileNotFoundError, match=r"annotations/0007.xml"):
        gn.scene(100).annotation(7)
    with pytest.raises(FileNotFoundError, match=r"rgb/0003.png"):
        gn.scene(100).rgb(3)
    with pytest.raises(FileNotFoundError, match=r"087_labels.npz"):
        gn.grasp_label(87)
    with pytest.raises(ValueError, match="camera"):
        gn.scene(100, "zed")
    with pytest.raises(ValueError, match="0..87"):
        gn.model_dir(88)
    with pytest.raises(FileNotFoundError, match="root not found"):
        GraspNetRoot(fixture_root / "nope")


def test_xml_pose_from_quaternion(tmp_path):
    q = np.array([0.9, 0.1, -0.3, 0.2])
    xml = ("<scene><obj><obj_id>5</obj_id><obj_name>x</obj_name><obj_path>p</obj_path>"
           "<pos_in_world>0.1 0.2 0.3</pos_in_world><ori_in_world>" + " ".join(map(str, q)) +
           "</ori_in_world></obj></scene>")
    (tmp_path / "a.xml").write_text(xml)
    ids, T = read_annotation_xml(tmp_path / "a.xml")
    R = T[0, :3, :3]
    assert ids == (5,)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-6)
    np.testing.assert_allclose(R, quat_wxyz_to_matrix(q / np.linalg.norm(q)), atol=1e-6)
    w, x, y, z = q / np.linalg.norm(q)  # rotating the x axis by the unit quaternion
    np.testing.assert_allclose(R[:, 0], [1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], atol=1e-6)


def test_cli_json_subset(fixture_root, capsys):
    rc = eval_graspnet_main(["--root", str(fixture_root / "root"), "--dump", str(fixture_root / "dump"),
                             "--scenes", "100,130", "--images", "4", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"AP", "AP0.8", "AP0.4"}
    assert out["AP"] == pytest.approx(100 * GOLDEN_AP, abs=1e-6)


def test_cli_table_per_split_with_workers(fixture_root):
    proc = subprocess.run([sys.executable, "-m", "benchmarks.cli", "eval-graspnet", "--root", str(fixture_root / "root"),
                           "--dump", str(fixture_root / "dump"), "--scenes", "100,130", "--images", "2",
                           "--workers", "2", "--camera", "realsense"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines[0].split() == ["split", "scenes", "AP", "AP0.8", "AP0.4"]
    table = {ln.split()[0]: ln.split()[1:] for ln in lines[1:]}
    assert set(table) == {"test_seen", "test_similar", "all"}
    assert float(table["all"][1]) == pytest.approx(100 * GOLDEN_AP, abs=0.006)


def test_cli_missing_dump_file_fails_cleanly(fixture_root, tmp_path, capsys):
    write_golden_dump(tmp_path / "dump", n_images=3)
    rc = eval_graspnet_main(["--root", str(fixture_root / "root"), "--dump", str(tmp_path / "dump"),
                             "--scenes", "100", "--images", "4"])
    assert rc == 1
    assert "0003.npy" in capsys.readouterr().err
