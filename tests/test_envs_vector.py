"""Vector envs: sync and async give the same observations and outcomes; async closes cleanly."""

import multiprocessing

import gymnasium
import numpy as np
import pytest
import trimesh

from envs.objects import convex_asset
from envs.topdown_baseline import mask_grasp
from graspfom.registration import register_envs

KWARGS = {"num_objects": 2, "robot": "floating", "width": 96, "height": 54, "render_width": 64,
          "render_height": 48, "settle_time": 1.0}


def _objects():
    return [
        convex_asset(trimesh.creation.box((0.04, 0.06, 0.05)), "box"),
        convex_asset(trimesh.creation.cylinder(0.025, 0.08), "cylinder"),
        convex_asset(trimesh.creation.box((0.03, 0.05, 0.03)), "brick"),
    ]


def _rollout(mode: str, steps: int = 2):
    # This process has rendered before (other tests), so async workers must not be forked from it.
    vector_kwargs = {"context": "spawn"} if mode == "async" else {}
    envs = gymnasium.make_vec("GraspFoM-Clutter-v0", num_envs=2, vectorization_mode=mode,
                              vector_kwargs=vector_kwargs, object_set=_objects(), **KWARGS)
    obs, _ = envs.reset(seed=[11, 12])
    trace = [obs["depth"].copy()]
    outcomes = []
    for _ in range(steps):
        actions = np.stack([mask_grasp({k: v[i] for k, v in obs.items()}) for i in range(2)])
        obs, reward, terminated, truncated, info = envs.step(actions)
        trace.append(obs["depth"].copy())
        outcomes.append((reward.tolist(), list(info["outcome"])))
    envs.close()
    return trace, outcomes


def test_sync_and_async_agree_and_close_cleanly():
    register_envs()
    sync_trace, sync_outcomes = _rollout("sync")
    async_trace, async_outcomes = _rollout("async")
    assert sync_outcomes == async_outcomes
    assert all(np.array_equal(a, b) for a, b in zip(sync_trace, async_trace))
    assert not np.array_equal(sync_trace[0][0], sync_trace[0][1])  # the two seeds differ
    assert multiprocessing.active_children() == []


@pytest.mark.filterwarnings("ignore::UserWarning")  # gymnasium logs the worker's error before re-raising it
def test_fork_after_rendering_fails_loudly_instead_of_hanging():
    register_envs()
    env = gymnasium.make("GraspFoM-Single-v0", object_set=_objects()[:1], robot="floating", width=32, height=18)
    env.reset(seed=0)  # this process now holds a GL context
    env.close()
    envs = gymnasium.make_vec("GraspFoM-Single-v0", num_envs=1, vectorization_mode="async",
                              vector_kwargs={"context": "fork"}, object_set=_objects()[:1], robot="floating",
                              width=32, height=18)
    with pytest.raises(Exception, match="spawn"):
        envs.reset(seed=0)
    envs.close(terminate=True)
    assert multiprocessing.active_children() == []
