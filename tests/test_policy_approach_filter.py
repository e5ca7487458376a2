"""The approach filter on a real rendered scene: a grasp whose hand would sweep through the table or a
neighbour is dropped, a free one kept, the order kept, and nothing is lost when every grasp collides."""

import gymnasium
import numpy as np
import pytest

import graspfom  # noqa: F401
from benchmarks.policies import make_policy
from benchmarks.policies.approach_filter import ApproachFilter, ApproachFilterConfig, split_filter_overrides
from graspfom.errors import ConfigError
from graspfom.grasp import GraspGroup, invert_transform
from graspfom.grasp.approach_check import approach_collides
from graspfom.policy import PolicyOutput
from sim import SimConfig

#: Gripper axes in world: approach straight down, closing along world x.
R_DOWN = np.stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], axis=1)
#: Approach horizontal (+x), closing along world y: fingers at table height sweep along the table top.
R_SIDE = np.stack([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], axis=1)


class Fixed:
    name = "fixed"

    def __init__(self, grasps: GraspGroup) -> None:
        self.grasps = grasps

    def reset(self, rng) -> None:
        pass

    def __call__(self, obs) -> PolicyOutput:
        return PolicyOutput(self.grasps, reasons={1: "note"}, timings={"inner": 0.1})


@pytest.fixture(scope="module")
def scene():
    env = gymnasium.make("GraspFoM-Single-v0", width=320, height=180, render_width=160, render_height=120)
    obs, info = env.reset(seed=4)
    sim = env.unwrapped.sim
    T = sim.object_pose(0)
    v = sim.objects[0].visual.vertices @ T[:3, :3].T + T[:3, 3]
    yield obs, (v.max(0) + v.min(0)) / 2, float(v[:, 2].max())
    env.close()


def _rows(obs, poses):
    """Camera-frame rows from (R_world, t_world, width) triples."""
    R = np.stack([p[0] for p in poses])
    t = np.stack([p[1] for p in poses])
    g = GraspGroup.from_poses(R, t, [p[2] for p in poses], depths=[0.02] * len(poses), scores=[0.9, 0.8, 0.7][: len(poses)])
    return g.transformed(invert_transform(obs["T_world_cam"]))


def test_approach_collides_with_the_passing_fingers_not_the_space_between_them():
    g = GraspGroup.from_poses(np.eye(3)[None], [[0.0, 0.0, 0.0]], [0.04], depths=[0.02])
    margin, pregrasp = 0.02, 0.10
    between = np.array([[0.0, 0.0, 0.0], [-0.03, 0.01, 0.0]])  # between the open fingers, in front of the palm
    behind_palm = np.array([[-0.05, 0.0, 0.0]])  # the palm (final face at x = depth - finger_length) sweeps it
    in_finger_path = np.array([[-0.08, 0.035, 0.0]] * 3)  # where a finger passes 8 cm before the grasp
    beyond_tips = np.array([[0.05, 0.035, 0.0]] * 3)  # past the fingertips (x > depth)
    assert not approach_collides(between, g, margin, pregrasp)[0]
    assert approach_collides(behind_palm, g, margin, pregrasp)[0]
    assert approach_collides(in_finger_path, g, margin, pregrasp, min_points=3)[0]
    assert not approach_collides(in_finger_path, g, margin, pregrasp, min_points=4)[0]
    assert not approach_collides(beyond_tips, g, margin, pregrasp)[0]
    assert not approach_collides(in_finger_path, g, margin, pregrasp=0.0)[0]  # no approach travel: no sweep


def test_filter_drops_a_grasp_through_the_table_and_keeps_order(scene):
    obs, c, top = scene
    free = (R_DOWN, np.array([c[0], c[1], top + 0.01]), 0.10)  # fingertips 1 cm below the top, fully open
    table = (R_SIDE, np.array([c[0] + 0.2, c[1] + 0.2, 0.005]), 0.06)  # fingers along the table top
    grasps = _rows(obs, [table, free])
    out = ApproachFilter(Fixed(grasps))(obs)
    assert len(out.grasps) == 1
    np.testing.assert_allclose(out.grasps.array[0], grasps.array[1])
    assert out.reasons == {1: "note"} and out.timings["inner"] == 0.1 and out.timings["approach_filter"] > 0


def test_filter_drops_approaches_far_from_vertical(scene):
    obs, c, top = scene
    side = (R_SIDE, np.array([c[0] - 0.3, c[1], 0.35]), 0.06)  # horizontal approach high above everything
    free = (R_DOWN, np.array([c[0], c[1], top + 0.01]), 0.10)
    grasps = _rows(obs, [side, free])
    np.testing.assert_allclose(ApproachFilter(Fixed(grasps))(obs).grasps.array, grasps.array[1:])
    any_tilt = ApproachFilter(Fixed(grasps), ApproachFilterConfig(max_tilt_deg=None))(obs)
    np.testing.assert_allclose(any_tilt.grasps.array, grasps.array)  # both approaches are free


def test_filter_returns_the_policy_list_when_every_grasp_collides(scene):
    obs, c, top = scene
    grasps = _rows(obs, [(R_SIDE, np.array([c[0] + 0.2, c[1] + y, 0.005]), 0.06) for y in (0.1, 0.2)])
    out = ApproachFilter(Fixed(grasps))(obs)
    np.testing.assert_array_equal(out.grasps.array, grasps.array)
    assert out.reasons[1] == "note" and "unfiltered list is kept" in out.reasons[0]


def test_filter_uses_the_attempt_margins_of_the_sim():
    f = ApproachFilter(Fixed(GraspGroup()), sim_config=SimConfig(pregrasp_distance=0.2, width_margin=0.01))
    assert (f.pregrasp_distance, f.open_margin) == (0.2, 0.01)


def test_filter_is_built_with_the_env_sim_options():
    env = gymnasium.make("GraspFoM-Single-v0", width=64, height=36, sim_options={"width_margin": 0.03,
                                                                                 "pregrasp_distance": 0.12})
    try:
        f = make_policy("antipodal", env=env)
        assert (f.pregrasp_distance, f.open_margin) == (0.12, 0.03)
        assert make_policy("oracle", env=env).sim_config == env.unwrapped.sim_config
    finally:
        env.close()


def test_sweep_filter_override():
    assert split_filter_overrides({"a": "1"}) == ({"a": "1"}, ApproachFilterConfig())
    assert split_filter_overrides({"sweep_filter": "off", "a": "1"}) == ({"a": "1"}, None)
    with pytest.raises(ValueError, match="sweep_filter must be on or off"):
        split_filter_overrides({"sweep_filter": "maybe"})
    assert isinstance(make_policy("antipodal"), ApproachFilter)
    assert not isinstance(make_policy("antipodal", {"sweep_filter": "off"}), ApproachFilter)


def test_approach_filter_overrides_switch_and_set_fields():
    assert split_filter_overrides({"approach_filter": "off"}) == ({}, None)
    own, cfg = split_filter_overrides({"approach_filter.max_tilt_deg": "40", "approach_filter.candidates": "8",
                                       "a": "1"})
    assert own == {"a": "1"} and (cfg.max_tilt_deg, cfg.candidates) == (40.0, 8)
    assert split_filter_overrides({"approach_filter.max_tilt_deg": "none"})[1].max_tilt_deg is None
    assert make_policy("antipodal", {"approach_filter.voxel": "0.008"}).config.voxel == 0.008
    with pytest.raises(ConfigError, match="ApproachFilterConfig.voxel must be"):
        split_filter_overrides({"approach_filter.voxel": "1.0"})
    with pytest.raises(ConfigError, match="unknown override 'tilt'"):
        split_filter_overrides({"approach_filter.tilt": "40"})
