"""Offline metrics logged per closed-loop observation: AP of the ranked list and recon of predicted meshes."""

import gymnasium
import numpy as np
import pytest

import graspfom  # noqa: F401
from benchmarks.run.episode import run_episode
from benchmarks.run.rows import EpisodeKey
from benchmarks.run.offline import make_metrics_fn
from benchmarks.policies import make_policy
from graspfom.meshes import PredictedMesh
from graspfom.policy import PolicyOutput


@pytest.fixture(scope="module")
def scene():
    env = gymnasium.make("GraspFoM-Clutter-v0", num_objects=3, width=320, height=180)
    obs, info = env.reset(seed=0, options={"episode": 1})
    yield env, obs, info
    env.close()


def test_ground_truth_grasps_outscore_random_ones(scene):
    env, obs, info = scene
    metrics = make_metrics_fn(env)
    oracle, rand = make_policy("oracle", env=env), make_policy("random")
    for p in (oracle, rand):
        p.reset(np.random.default_rng(0))
    m_oracle, m_random = metrics(obs, oracle(obs), info), metrics(obs, rand(obs), info)
    for m in (m_oracle, m_random):
        assert set(m) >= {"ap", "ap08", "ap04"} and all(0.0 <= m[k] <= 1.0 for k in ("ap", "ap08", "ap04"))
    assert m_oracle["ap"] > m_random["ap"] + 0.1


def test_true_mesh_scores_perfectly_and_shifted_mesh_does_not(scene):
    env, obs, info = scene
    metrics = make_metrics_fn(env)
    T_cam_world = np.linalg.inv(obs["T_world_cam"].astype(np.float64))
    slot = next(s for s, o in info["objects"].items() if not o["removed"])
    asset = env.unwrapped.scene_assets[slot]
    T_cam_obj = T_cam_world @ info["objects"][slot]["T_world_obj"]
    v_cam = asset.visual.vertices @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
    exact = metrics(obs, PolicyOutput(make_policy("random")(obs).grasps,
                                      meshes={slot + 1: PredictedMesh(v_cam, asset.visual.faces)}), info)
    assert exact["cd_mm"] < 1e-3  # mm; the float32 camera pose of the observation and exact["f1"] == pytest.approx(100.0)
    shifted = metrics(obs, PolicyOutput(make_policy("random")(obs).grasps,
                                        meshes={slot + 1: PredictedMesh(v_cam + [0.0, 0.0, 0.02], asset.visual.faces)}),
                      info)
    assert shifted["cd_mm"] > 5.0 and shifted["f1"] < exact["f1"]


def test_sweep_rows_carry_ap_and_recon(tiny_checkpoint):
    env = gymnasium.make("GraspFoM-Clutter-v0", num_objects=2, width=320, height=180)
    try:
        res = run_episode(env, make_policy("graspfom", {"checkpoint": tiny_checkpoint}),
                          EpisodeKey("GraspFoM-Clutter-v0", "graspfom", "t", 0, 1), make_metrics_fn(env))
    finally:
        env.close()
    row = res.attempts[0].metrics
    assert 0.0 <= row["ap"] <= 1.0 and row["cd_mm"] > 0 and 0 <= row["f1"] <= 100 and 0 <= row["nc"] <= 100
    assert res.attempts[0].timings["metrics"] > 0  # their cost is recorded beside the stages (t_metrics)
