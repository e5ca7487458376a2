"""The declutter protocol end to end with the real sim: the top-down baseline clears, empty truncates, seeds, bad input."""

import gymnasium
import numpy as np
import pytest
import trimesh
from gymnasium.error import ResetNeeded

from envs.episode import EpisodeTracker, Timings
from envs.objects import convex_asset
from envs.topdown_baseline import highest_object_grasp, highest_object_slot
from graspfom.grasp import GraspGroup, invert_transform, look_rotation, make_transform
from graspfom.registration import register_envs

YCB = ["004_sugar_box", "005_tomato_soup_can", "010_potted_meat_can"]
SMALL = {"width": 128, "height": 72, "render_width": 96, "render_height": 72}


def _above_table_grasp(T_world_cam: np.ndarray) -> np.ndarray:
    """A top-down grasp 0.2 m above the workspace centre: closes on nothing."""
    R = look_rotation([0, 0, -1], [0, 1, 0])
    g = GraspGroup.from_poses(R, [0.0, 0.0, 0.2], 0.05, depths=0.02)
    return g.transformed(invert_transform(T_world_cam)).array[0].copy()


@pytest.fixture(scope="module")
def clutter():
    register_envs()
    env = gymnasium.make("GraspFoM-Clutter-v0", objects=YCB, robot="panda", **SMALL)
    yield env
    env.close()


def _top_down_episode(env, seed):
    obs, info = env.reset(seed=seed)
    assert info["episode"]["objects"] + info["episode"]["pruned"] == len(YCB)
    assert set(np.unique(obs["mask"])) <= {0, 1, 2, 3}
    outcomes, failed, done = [], [], False
    while not done:
        target = highest_object_slot(env, info, failed)
        obs, reward, terminated, truncated, info = env.step(highest_object_grasp(env, info, failed))
        outcomes.append(info["outcome"])
        assert reward == (1.0 if info["outcome"] == "success" else 0.0)
        assert info["aimed_slot"] == target  # the baseline's grasp is centred on its target's top
        assert info["aimed_name"] == env.unwrapped.scene_assets[target].name
        if info["outcome"] == "success":
            slot = info["lifted_slot"]
            assert slot == info["aimed_slot"]
            assert info["objects"][slot]["status"] == "cleared" and info["objects"][slot]["removed"]
            assert info["graspnet_id"] == env.unwrapped.scene_assets[slot].graspnet_id >= 0
        else:
            assert info["lifted_slot"] == -1 and info["graspnet_id"] == -1
            failed.append(target)
        done = terminated or truncated
    stats = info["episode"]
    assert (info["seed"], info["episode_index"]) == (seed, 0)
    assert stats["successes"] == stats["cleared"] and stats["attempts"] == len(outcomes)
    assert stats["declutter_rate"] == pytest.approx(stats["cleared"] / stats["objects"])
    assert terminated == (stats["remaining"] == 0)
    assert truncated == (not terminated and stats["consecutive_failures"] == 2)
    with pytest.raises(ResetNeeded):
        env.step(obs["T_world_cam"].ravel()[:17].astype(np.float64))
    print(f"seed {seed} top-down baseline outcomes:", outcomes, stats)
    return stats


def test_top_down_baseline_clears_part_of_the_pile(clutter):
    # The first seeds whose top-down baseline episode clears something (each episode also checks the protocol).
    cleared = [_top_down_episode(clutter, seed)["cleared"] for seed in range(3)]
    assert max(cleared) >= 1, cleared


def test_always_empty_truncates_after_two_failures(clutter):
    obs, info = clutter.reset(seed=1)
    T = obs["T_world_cam"].astype(np.float64)
    for attempt in (1, 2):
        obs, reward, terminated, truncated, info = clutter.step(_above_table_grasp(T))
        assert info["outcome"] == "empty" and reward == 0.0 and not terminated
        assert truncated == (attempt == 2)
    assert info["episode"]["consecutive_failures"] == 2 and info["episode"]["cleared"] == 0


def test_reset_seed_is_reproducible_and_episodes_differ(clutter):
    obs_a, info_a = clutter.reset(seed=5)
    obs_b, info_b = clutter.reset(seed=5)
    for key in ("rgb", "depth", "mask"):
        assert np.array_equal(obs_a[key], obs_b[key])
    obs_c, info_c = clutter.reset()  # episode 1 of seed 5
    assert info_c["episode_index"] == 1 and not np.array_equal(obs_a["depth"], obs_c["depth"])
    obs_d, _ = clutter.reset(seed=5, options={"episode": 1})
    assert np.array_equal(obs_c["depth"], obs_d["depth"])
    with pytest.raises(ValueError, match="episode"):
        clutter.reset(options={"episodes": 2})


def test_bad_actions(clutter):
    obs, info = clutter.reset(seed=2)
    with pytest.raises(ValueError, match="shape"):
        clutter.step(np.zeros(16))
    nan = _above_table_grasp(obs["T_world_cam"].astype(np.float64))
    nan[13] = np.nan
    with pytest.raises(ValueError, match="translation"):
        clutter.step(nan)
    skew = _above_table_grasp(obs["T_world_cam"].astype(np.float64))
    skew[4:13] *= 1.1  # 10 % off SO(3)
    _, _, _, _, info = clutter.step(skew)
    assert info["outcome"] == "invalid" and info["episode"]["attempts"] == 1


def test_objects_outside_the_workspace_are_pruned_and_counted():
    register_envs()
    env = gymnasium.make("GraspFoM-Packed-v0", objects=YCB, robot="floating", workspace_size=0.02,
                         **SMALL)
    _, info = env.reset(seed=0)
    stats = info["episode"]
    assert stats["pruned"] >= 1 and stats["objects"] + stats["pruned"] == info["layout"]["placed"]
    assert {o["status"] for o in info["objects"].values()} <= {"on_table", "pruned"}
    assert all(o["removed"] for o in info["objects"].values() if o["status"] == "pruned")
    env.close()


def test_knocked_off_objects_are_counted_as_lost():
    from sim import SimConfig, Simulator

    box = convex_asset(trimesh.creation.box((0.04, 0.06, 0.05)), "box")
    poses = [make_transform(np.eye(3), [0.0, 0.0, 0.026]), make_transform(np.eye(3), [0.0, 0.0, 0.2])]
    sim = Simulator([box, box], poses, SimConfig(robot="floating"))
    tracker = EpisodeTracker([("box", None, box.com)] * 2, 0.30, 2, None)
    sim.settle(max_time=0.05)  # slot 1 is still up in the air: not lost yet ...
    sim.data.qvel[sim.index.obj_dadr[1]:sim.index.obj_dadr[1] + 3] = [4.0, 0.0, 0.0]  # ... then flung off the table
    sim.settle(max_time=1.5)
    assert tracker.record(sim, success=False, lifted_slot=None) == [1]
    stats = tracker.info(sim)["episode"]
    assert (stats["lost"], stats["remaining"], stats["objects"], stats["cleared"]) == (1, 1, 2, 0)
    assert tracker.info(sim)["objects"][1]["status"] == "lost" and sim.object_states()[1].removed
    sim.close()


def test_timings_compare_by_stage_not_value():
    assert Timings({"a": 1.0}) == Timings({"a": 2.0}) != Timings({"b": 1.0})
    assert dict(Timings({"a": 1.5})) == {"a": 1.5}
