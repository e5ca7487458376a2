"""The GraspFoM policy wrapper on a real rendered observation (an untrained tiny model: wrapper behaviour,
not grasp quality — the shipped checkpoint's quality is tested in test_train_shipped.py): ranked camera-frame
grasps and meshes, determinism, and bad input (an empty or tiny mask, an object cut by the image border,
depth with holes, a corrupt checkpoint or one of another config) answered with fewer or no grasps and the
reason, or a refusal naming the field — never an unexplained exception."""

import gymnasium
import numpy as np
import pytest

import graspfom  # noqa: F401
from benchmarks.run.episode import run_episode
from benchmarks.run.rows import EpisodeKey
from benchmarks.policies import make_policy
from graspfom.grasp import orthonormality_error


#: The untrained tiny model's field is inside in ~0.05 % of its cube: on these views a 48³ grid keeps a piece of its
#: surface above the table and behind what the camera sees, the default 40³ none (what it finds lies in the cut space).
#: The mesh tests below are about the wrapper's cuts and outputs, so they read it on 48³.
TINY_MESHES = {"mesh_resolution": "48"}


@pytest.fixture(scope="module")
def env():
    e = gymnasium.make("GraspFoM-Clutter-v0", num_objects=3, width=320, height=180, render_width=160,
                       render_height=120)
    yield e
    e.close()


def test_predicts_ranked_camera_frame_grasps_and_meshes(tiny_checkpoint, env):
    obs, info = env.reset(seed=2)
    policy = make_policy("graspfom", {"checkpoint": tiny_checkpoint, "N_ref": "2", "updater": "off",
                                      "sweep_filter": "off", **TINY_MESHES})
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


def test_meshes_stand_on_the_table_and_stay_behind_what_the_camera_sees(tiny_checkpoint, env):
    # An untrained model's completion is anywhere; the policy's meshes are cut to the space above the table and
    # behind the observed surface (mesh_table_cut, mesh_free_space), and reach outside it with the cuts off.
    from graspfom.observation import camera_pose
    from graspfom.model.mesh import behind_depth

    obs, _ = env.reset(seed=2)
    T = camera_pose(obs)
    free = behind_depth(obs["depth"], obs["intrinsics"], 0.01)
    reach = {}
    for cut in ("on", "off"):
        policy = make_policy("graspfom", {"checkpoint": tiny_checkpoint, "mesh_table_cut": cut,
                                          "mesh_free_space": cut, "sweep_filter": "off", **TINY_MESHES})
        policy.reset(np.random.default_rng(0))
        meshes = policy(obs).meshes
        assert meshes
        v = np.concatenate([m.vertices for m in meshes.values()])
        reach[cut] = (float((v @ T[:3, :3].T + T[:3, 3])[:, 2].min()), float(free(v).min()))
    assert reach["on"][0] > -1e-6 and reach["on"][1] > -1e-6, reach  # world z >= 0; not in front of the surface
    assert reach["off"][0] < -0.005 or reach["off"][1] < -0.005, reach


def test_same_stream_same_grasps(tiny_checkpoint, env):
    obs, _ = env.reset(seed=4)
    a, b = make_policy("graspfom", {"checkpoint": tiny_checkpoint}), make_policy("graspfom", {"checkpoint": tiny_checkpoint})
    a.reset(np.random.default_rng(7))
    b.reset(np.random.default_rng(7))
    np.testing.assert_array_equal(a(obs).grasps.array, b(obs).grasps.array)


def test_closed_loop_episode(tiny_checkpoint, env):
    policy = make_policy("graspfom", {"checkpoint": tiny_checkpoint, "meshes": "off", "approach_filter": "off"})
    res = run_episode(env, policy, EpisodeKey("GraspFoM-Clutter-v0", "graspfom", "t", 0, 0))
    assert res.episode.attempts == len(res.attempts) >= 1


def test_the_filtered_policy_sees_the_whole_list(tiny_checkpoint, env):
    obs, _ = env.reset(seed=2)
    raw = make_policy("graspfom", {"checkpoint": tiny_checkpoint, "approach_filter": "off"})
    inner = make_policy("graspfom", {"checkpoint": tiny_checkpoint}, env=env).inner
    assert raw.config.max_grasps == 50 and inner.config.max_grasps is None  # the filter makes the cut
    assert inner.predictor.config.hand_pregrasp == env.unwrapped.sim_config.pregrasp_distance


def _policy(tiny_checkpoint):
    policy = make_policy("graspfom", {"checkpoint": tiny_checkpoint, "approach_filter": "off"})
    policy.reset(np.random.default_rng(0))
    return policy


def test_empty_and_tiny_masks_give_reasons(tiny_checkpoint, env):
    obs, _ = env.reset(seed=2)
    policy = _policy(tiny_checkpoint)
    empty = policy({**obs, "mask": np.zeros_like(obs["mask"])})
    assert len(empty.grasps) == 0 and "no object has enough visible points" in empty.reasons[0]
    labels = [int(v) for v in np.unique(obs["mask"]) if v > 0]
    tiny = obs["mask"].copy()
    rows, cols = np.nonzero(tiny == labels[0])
    tiny[tiny == labels[0]] = 0
    tiny[rows[:5], cols[:5]] = labels[0]
    out = policy({**obs, "mask": tiny})
    assert "only 5 visible points" in out.reasons[labels[0]] and labels[0] - 1 not in set(out.grasps.object_ids)


def test_an_object_cut_by_the_border_and_depth_holes_give_reasons(tiny_checkpoint, env):
    obs, _ = env.reset(seed=2)
    policy = _policy(tiny_checkpoint)
    label = int(np.bincount(obs["mask"].ravel())[1:].argmax()) + 1
    cols = np.nonzero((obs["mask"] == label).any(axis=0))[0]
    cut = (cols.min() + cols.max()) // 2  # the image now starts in the middle of that object
    K = np.array(obs["intrinsics"], dtype=np.float64)
    K[0, 2] -= cut
    cropped = {**obs, "rgb": obs["rgb"][:, cut:], "depth": obs["depth"][:, cut:], "mask": obs["mask"][:, cut:],
               "intrinsics": K}
    out = policy(cropped)
    assert "cut off by the image border" in out.reasons[label] and label - 1 not in set(out.grasps.object_ids)
    holes = obs["depth"].copy()
    holes[obs["mask"] == label] = 0.0  # no return on that object at all
    holes[np.random.default_rng(0).random(holes.shape) < 0.3] = 0.0  # and 30 % dropout elsewhere
    out = policy({**obs, "depth": holes})
    assert "no pixel with depth" in out.reasons[label] and label - 1 not in set(out.grasps.object_ids)


def test_a_noisy_observation_is_answered(tiny_checkpoint):
    noisy = gymnasium.make("GraspFoM-Clutter-v0", num_objects=3, width=320, height=180, depth_noise=(0.002, 0.2))
    try:
        obs, _ = noisy.reset(seed=2)
        out = make_policy("graspfom", {"checkpoint": tiny_checkpoint}, env=noisy)(obs)
        assert len(out.grasps) > 0 or 0 in out.reasons
    finally:
        noisy.close()


def test_corrupt_checkpoints_and_other_configs_are_refused_by_name(tiny_checkpoint, tmp_path):
    from graspfom.model import CheckpointError

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt"):
        make_policy("graspfom", {"checkpoint": str(bad)})
    with pytest.raises(CheckpointError, match=r"another config \(.*d_model: expected 64, checkpoint has 32"):
        make_policy("graspfom", {"checkpoint": tiny_checkpoint, "preset": "gfom-S"})
    assert make_policy("graspfom", {"checkpoint": tiny_checkpoint, "preset": "gfom-tiny"})


def test_training_time_fields_and_missing_checkpoint_are_explained(tiny_checkpoint, tmp_path):
    with pytest.raises(ValueError, match="fixed by training"):
        make_policy("graspfom", {"checkpoint": tiny_checkpoint, "K": "4"})
    with pytest.raises(FileNotFoundError, match="graspfom.train"):
        make_policy("graspfom", {"checkpoint": str(tmp_path / "none.pt")})
    with pytest.raises(ValueError, match="unknown override 'Kay'"):
        make_policy("graspfom", {"checkpoint": tiny_checkpoint, "Kay": "4"})
