"""Baseline policies on real rendered observations: valid camera-frame grasps, and 2 closed-loop episodes."""

import gymnasium
import numpy as np
import pytest
from scipy.spatial import cKDTree

import graspfom  # noqa: F401
from benchmarks.run.episode import run_episode
from benchmarks.run.rows import EpisodeKey
from benchmarks.policies import POLICIES, make_policy
from graspfom.grasp import orthonormality_error
from graspfom.observation import object_clouds
from graspfom.policy import Policy

ENV_KWARGS = {"num_objects": 3, "width": 320, "height": 180, "render_width": 160, "render_height": 120}
BASELINES = ["topdown", "antipodal", "random"]


@pytest.fixture(scope="module")
def env():
    e = gymnasium.make("GraspFoM-Clutter-v0", **ENV_KWARGS)
    yield e
    e.close()


@pytest.mark.parametrize("name", BASELINES)
def test_grasps_are_valid_and_on_visible_objects(env, name):
    obs, info = env.reset(seed=11)
    policy = make_policy(name)
    assert isinstance(policy, Policy)
    policy.reset(np.random.default_rng(0))
    out = policy(obs)
    g = out.grasps
    assert len(g) > 0, out.reasons
    assert np.all(np.diff(g.scores) <= 0), "best first"
    assert orthonormality_error(g.rotations).max() < 1e-9
    assert np.all((g.widths >= 0) & (g.widths <= 0.10))
    # Every grasp point lies on (within 2 cm of) the observed surface of an object.
    surface = np.concatenate([c.points for c in object_clouds(obs)])
    dist, _ = cKDTree(surface).query(g.translations)
    assert dist.max() < 0.02
    assert set(g.object_ids) <= {slot for slot, o in info["objects"].items() if o["on_table"]}


@pytest.mark.parametrize("name", BASELINES)
def test_two_closed_loop_episodes(env, name):
    policy = make_policy(name)
    outcomes = []
    for episode in range(2):
        res = run_episode(env, policy, EpisodeKey("GraspFoM-Clutter-v0", name, "test", 5, episode))
        assert res.episode.attempts == len(res.attempts) >= 1
        assert res.episode.successes <= res.episode.objects
        outcomes += [r.outcome for r in res.attempts]
    assert set(outcomes) <= {"success", "multiple", "empty", "slipped", "collision", "unreachable", "invalid"}


def test_topdown_lifts_a_lone_object():
    env = gymnasium.make("GraspFoM-Single-v0", objects=["005_tomato_soup_can"], width=320, height=180)
    try:
        obs, _ = env.reset(seed=0)
        policy = make_policy("topdown")
        policy.reset(np.random.default_rng(0))
        _, reward, *_, info = env.step(policy(obs).grasps.array[0])
        assert info["outcome"] == "success" and reward == 1.0, info["reason"]
    finally:
        env.close()


def test_oracle_reads_ground_truth_and_clears_objects():
    env = gymnasium.make("GraspFoM-Clutter-v0", num_objects=3, width=320, height=180)
    try:
        with pytest.raises(ValueError, match="needs the env"):
            make_policy("oracle")
        policy = make_policy("oracle", env=env)
        res = run_episode(env, policy, EpisodeKey("GraspFoM-Clutter-v0", "oracle", "t", 0, 1))
        assert res.episode.successes >= 1, [(r.outcome, r.reason) for r in res.attempts]
        assert all(r.graspnet_id is not None for r in res.attempts if r.outcome == "success")
    finally:
        env.close()


def test_unknown_policy_lists_the_registered_ones():
    with pytest.raises(ValueError, match="available"):
        make_policy("gpd")
    assert set(BASELINES) <= set(POLICIES)
