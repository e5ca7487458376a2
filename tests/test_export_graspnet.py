"""An exported sim scene reads back through the project's GraspNet-1B reader and AP evaluator unchanged."""

import json

import gymnasium as gym
import numpy as np
import pytest
import trimesh

import graspfom  # noqa: F401
from assets.graspnet_dataset import GraspNetRoot
from assets.sdf import object_grasp_labels
from benchmarks.cli import eval_graspnet_main, main
from benchmarks.export import export_object_ids
from benchmarks.export.graspnet_layout import write_model
from benchmarks.metrics import APResult, EvalObject, evaluate_grasps
from envs.objects import convex_asset, resolve_object_set
from graspfom.grasp import GraspGroup, invert_transform
from graspfom.grasp.annotate import labels_to_grasps

ENV_KWARGS = {"num_objects": 2, "width": 320, "height": 180}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    args = ["export", "--env", "GraspFoM-Clutter-v0", "--episodes", "2", "--seed", "2", "--out", str(out)]
    for k, v in ENV_KWARGS.items():
        args += ["--env-kwarg", f"{k}={v}"]
    assert main(args) == 0
    env = gym.make("GraspFoM-Clutter-v0", **ENV_KWARGS)
    obs, info = env.reset(seed=2, options={"episode": 1})
    yield out, env.unwrapped, obs, info
    env.close()


def test_exported_scene_reads_back_as_the_observation(exported):
    out, env, obs, info = exported
    scene = GraspNetRoot(out).scene(1, "realsense")
    present = [s for s, o in sorted(info["objects"].items()) if not o["removed"]]
    ids = [env.scene_assets[s].graspnet_id for s in present]  # the default YCB set: real GraspNet ids
    assert scene.object_ids == tuple(ids) == scene.annotation(0).object_ids
    np.testing.assert_array_equal(scene.rgb(0), obs["rgb"])
    assert scene.depth_mm(0).dtype == np.uint16 and np.abs(scene.depth(0) - obs["depth"]).max() <= 0.0005 + 1e-7
    expected_label = np.zeros_like(obs["mask"])
    for s, gid in zip(present, ids):
        expected_label[obs["mask"] == s + 1] = gid + 1  # 1-indexed GraspNet ids in the label PNG
    np.testing.assert_array_equal(scene.label(0), expected_label)
    np.testing.assert_allclose(scene.intrinsics, obs["intrinsics"])
    T_cam_world = invert_transform(obs["T_world_cam"].astype(np.float64))
    T_cam_obj = np.stack([T_cam_world @ info["objects"][s]["T_world_obj"] for s in present])
    np.testing.assert_allclose(scene.annotation(0).T_cam_obj, T_cam_obj, atol=1e-6)
    np.testing.assert_allclose(scene.T_table_cam(0), obs["T_world_cam"], atol=1e-7)
    meta = scene.meta(0)
    assert meta["object_ids"].tolist() == ids and meta["factor_depth"].tolist() == [1000.0]
    np.testing.assert_allclose(meta["T_cam_obj"], T_cam_obj, atol=1e-6)
    manifest = json.loads((out / "export.json").read_text())
    assert [s["episode"] for s in manifest["scenes"]] == [0, 1] and manifest["scenes"][1]["objects"] == ids


def test_ap_of_a_dump_on_the_export_equals_the_sims_offline_ap(exported, tmp_path, capsys):
    out, env, obs, info = exported
    present = [s for s, o in sorted(info["objects"].items()) if not o["removed"]]
    T_cam_world = invert_transform(obs["T_world_cam"].astype(np.float64))
    T_cam_obj = np.stack([T_cam_world @ info["objects"][s]["T_world_obj"] for s in present])
    groups = []
    for s, T in zip(present, T_cam_obj):  # ground-truth-like grasps: 30 annotator labels per object
        labels = labels_to_grasps(object_grasp_labels(env.scene_assets[s], progress=False), max_mu=0.4)
        groups.append(labels[np.random.default_rng(s).permutation(len(labels))[:30]].transformed(T))
    predictions = GraspGroup.concatenate(groups)
    sim = evaluate_grasps(predictions, [EvalObject.from_asset(env.scene_assets[s]) for s in present], T_cam_obj,
                          T_cam_world)
    dump = tmp_path / "dump" / "scene_0001" / "realsense"
    dump.mkdir(parents=True)
    predictions.save_npy(str(dump / "0000.npy"))
    rc = eval_graspnet_main(["--root", str(out), "--dump", str(tmp_path / "dump"), "--scenes", "1-1", "--images", "1",
                             "--json"])
    assert rc == 0
    ap = json.loads(capsys.readouterr().out)["AP"]
    assert ap > 5 and ap == pytest.approx(100 * APResult.from_precisions(sim.precision).ap, abs=1e-9)


def test_objects_without_a_graspnet_id_get_stable_ids_from_88(tmp_path):
    box = convex_asset(trimesh.creation.box((0.04, 0.05, 0.06)), "zz_box")
    ball = convex_asset(trimesh.creation.icosphere(2, 0.03), "aa_ball")
    can = convex_asset(trimesh.creation.cylinder(0.03, 0.1), "can", graspnet_id=5)
    assert export_object_ids(resolve_object_set([box, can, ball])) == {"can": 5, "aa_ball": 88, "zz_box": 89}
    write_model(tmp_path, 89, box)
    root = GraspNetRoot(tmp_path)
    np.testing.assert_allclose(root.model_points(89), box.visual.vertices)
    assert root.model_sdf(89).dims[0] > 10
    with pytest.raises(ValueError, match="0..87"):
        root.model_dir(90)  # no such export folder
