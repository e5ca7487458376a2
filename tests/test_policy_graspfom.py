"""The GraspFoM policy wrapper on a real rendered observation (an untrained tiny model: wrapper behaviour,
not grasp quality — the shipped checkpoint's quality is tested in test_train_shipped.py)."""

import gymnasium
import numpy as np
import pytest

import graspfom  # noqa: F401
from benchmarks.run.episode import run_episode
from benchmarks.run.rows import EpisodeKey
from benchmarks.policies import make_policy
from graspfom.grasp import orthonormality_error


@pytest.fixture(scope="module")
def env():
    e = gymnasium.make("GraspFoM-Clutter-v0", num_objects=3, width=320, height=180, render_width=160,
                       render_height=120)
    yield e
    e.close()


def test_predicts_ranked_camera_frame_grasps_and_meshes(tiny_checkpoint, env):
    obs, info = env.reset(seed=2)
    policy = make_policy("graspfom", {"checkpoint": tiny_checkpoint, "N_ref": "2", "updater": "off",
                                      "sweep_filter": "off"})
    assert policy.predictor.config.num_refine == 2 and policy.predictor.model.updater is None
    policy.reset(np.random.default_rng(0))
    out = policy(obs)
    g = out.grasps
    assert 0 < len(g) <= 50 and np.all(np.diff(g.scores) <= 0)
    assert orthonormality_error(g.rotations).max() < 1e-6
    assert np.all((g.widths >= 0) & (g.widths <= 0.10))
    visible = set(np.unique(obs["mask"])) - {0}
    assert set(g.object_ids + 1) <= visible
    assert set(out.meshes) <= visible and out.meshes
    for mesh in out.meshes.values():
        assert mesh.vertices.shape[1] == 3 and np.all(mesh.vertices[:, 2] > 0)  # in front of the camera
    assert {"prepare", "model"} <= set(out.timings)


def test_same_stream_same_grasps(tiny_checkpoint, env):
    obs, _ = env.reset(seed=4)
    a, b = make_policy("graspfom", {"checkpoint": tiny_checkpoint}), make_policy("graspfom", {"checkpoint": tiny_checkpoint})
    a.reset(np.random.default_rng(7))
    b.reset(np.random.default_rng(7))
    np.testing.assert_array_equal(a(obs).grasps.array, b(obs).grasps.array)


def test_closed_loop_episode(tiny_checkpoint, env):
    policy = make_policy("graspfom", {"checkpoint": tiny_checkpoint, "meshes": "off"})
    res = run_episode(env, policy, EpisodeKey("GraspFoM-Clutter-v0", "graspfom", "t", 0, 0))
    assert res.episode.attempts == len(res.attempts) >= 1


def test_training_time_fields_and_missing_checkpoint_are_explained(tiny_checkpoint, tmp_path):
    with pytest.raises(ValueError, match="fixed by training"):
        make_policy("graspfom", {"checkpoint": tiny_checkpoint, "K": "4"})
    with pytest.raises(FileNotFoundError, match="graspfom.train"):
        make_policy("graspfom", {"checkpoint": str(tmp_path / "none.pt")})
    with pytest.raises(ValueError, match="unknown override 'Kay'"):
        make_policy("graspfom", {"checkpoint": tiny_checkpoint, "Kay": "4"})
