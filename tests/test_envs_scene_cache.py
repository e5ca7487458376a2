"""The settled-scene cache: a restored scene gives bit-identical observations and outcomes."""

import gymnasium
import numpy as np

import graspfom  # noqa: F401
from benchmarks.policies import make_policy
from sim.primitives import box_asset, cylinder_asset

OBJECTS = [box_asset((0.05, 0.07, 0.05), mass=0.3, name="box_a"), box_asset((0.04, 0.04, 0.09), mass=0.2, name="box_b"),
           cylinder_asset(0.03, 0.08, mass=0.25, name="can")]
KWARGS = dict(object_set=OBJECTS, num_objects=3, width=320, height=180)


def _episode(scene_cache: bool, steps: int = 2):
    env = gymnasium.make("GraspFoM-Clutter-v0", scene_cache=scene_cache, **KWARGS)
    policy = make_policy("topdown")
    try:
        obs, info = env.reset(seed=5, options={"episode": 2})
        policy.reset(np.random.default_rng(0))
        trace = [(obs["depth"].copy(), obs["mask"].copy(), info["layout"])]
        for _ in range(steps):
            obs, reward, terminated, truncated, info = env.step(policy(obs).grasps.array[0])
            trace.append((obs["depth"].copy(), obs["mask"].copy(), info["outcome"], info["reason"], reward))
            if terminated or truncated:
                break
        return trace
    finally:
        env.close()


def _same(a, b) -> bool:
    return len(a) == len(b) and all(
        all(np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y for x, y in zip(p, q)) for p, q in zip(a, b))


def test_restored_settled_scenes_give_identical_episodes(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPFOM_CACHE", str(tmp_path))
    settled = _episode(scene_cache=False)
    assert not (tmp_path / "settled_scenes").exists()
    first = _episode(scene_cache=True)  # a miss: settles and stores the scene
    entries = list((tmp_path / "settled_scenes").glob("*.npz"))
    assert len(entries) == 1
    stamp = entries[0].stat().st_mtime_ns
    second = _episode(scene_cache=True)  # a hit: restores it
    assert entries[0].stat().st_mtime_ns == stamp and len(list((tmp_path / "settled_scenes").glob("*.npz"))) == 1
    assert _same(settled, first) and _same(first, second)


def test_another_layout_or_physics_is_another_entry(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPFOM_CACHE", str(tmp_path))
    for kwargs in ({}, {"sim_options": {"grip_force": 40.0}}):
        env = gymnasium.make("GraspFoM-Clutter-v0", **KWARGS, **kwargs)
        env.reset(seed=5, options={"episode": 0})
        env.reset(seed=5, options={"episode": 1})
        env.close()
    assert len(list((tmp_path / "settled_scenes").glob("*.npz"))) == 4
