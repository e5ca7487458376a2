"""MuJoCo island sleeping in the scene (``SimConfig.sleep``): resting objects sleep, and everything that should
move them still does — the gripper, removing what they rest on, a snapshot restore."""

import numpy as np
import pytest

from sim import Outcome, SimConfig, Simulator
from sim.primitives import box_asset, resting_pose
from sim.simulator import REMOVED_AT
from test_sim_execute import BOX, make_sim, top_grasp

SMALL = box_asset((0.04, 0.04, 0.04), mass=0.1)


def _asleep(sim: Simulator, slot: int) -> bool:
    tree = sim.model.body_treeid[sim.index.obj_body[slot]]
    return bool(sim.data.tree_asleep[tree] >= 0)


def _stack(sleep: bool) -> Simulator:
    """SMALL (slot 1) resting on BOX (slot 0), settled."""
    below = resting_pose(BOX, (0.0, 0.0), 0.0)
    above = resting_pose(SMALL, (0.0, 0.0), 0.3)
    above[2, 3] += 0.05  # on top of the 5 cm box
    sim = Simulator([BOX, SMALL], [below, above], SimConfig(robot="floating", sleep=sleep))
    sim.step(1000)
    return sim


def test_resting_objects_sleep_only_when_enabled():
    assert all(_asleep(_stack(True), k) for k in (0, 1))
    assert not any(_asleep(_stack(False), k) for k in (0, 1))


@pytest.mark.parametrize("robot", ["panda", "floating"])
def test_grasp_of_a_sleeping_object_matches_sleep_off(robot):
    poses = {}
    for sleep in (True, False):
        sim = make_sim(BOX, robot, xy=(0.02, -0.01), yaw=0.3, sleep=sleep)
        sim.step(200)
        assert _asleep(sim, 0) == sleep
        r = sim.execute(top_grasp(sim, 0, 0.05), sim.config.camera.T_world_cam)
        assert r.outcome is Outcome.SUCCESS, (sleep, r.reason)
        poses[sleep] = sim.object_pose(0)
    # the held box ends in the same place in the parked hand either way (to 1 mm)
    np.testing.assert_allclose(poses[True][:3, 3], poses[False][:3, 3], atol=1e-3)


def test_object_resting_on_a_removed_sleeping_object_falls():
    sim = _stack(True)
    z_top = sim.object_pose(1)[2, 3]
    sim.remove_object(0)
    np.testing.assert_allclose(sim.object_pose(0)[:3, 3], REMOVED_AT)  # the sleeping body was moved
    sim.step(500)
    assert sim.object_pose(1)[2, 3] < z_top - 0.04  # fell onto the table
    assert sim.lowest_point(1) < 1e-3


def test_wake_and_snapshot_restore_wake_everything():
    sim = _stack(True)
    sim.wake()
    assert not any(_asleep(sim, k) for k in (0, 1))
    sim.step(200)
    assert all(_asleep(sim, k) for k in (0, 1))
    snap = sim.snapshot()
    assert not any(_asleep(sim, k) for k in (0, 1))
    sim.step(200)
    sim.restore(snap)
    assert not any(_asleep(sim, k) for k in (0, 1))
