"""Grasp physics that a perfect policy relies on: a firm grasp holds still, the tug test separates a firm
grasp from one held by a thread of friction, settling never freezes a falling object, support contacts."""

import numpy as np
import pytest

from sim import Outcome, SimConfig, Simulator
from sim.fingerprint import physics_fingerprint
from sim.primitives import box_asset, resting_pose
from tests.test_sim_execute import make_sim, top_grasp

HEAVY_BOX = box_asset((0.05, 0.08, 0.05), mass=1.0)


@pytest.mark.parametrize("robot", ["floating", "panda"])
def test_box_held_at_its_centre_rotates_less_than_2_degrees_over_the_hold(robot):
    sim = make_sim(box_asset((0.05, 0.08, 0.12), mass=0.5), robot)
    r = sim.execute(top_grasp(sim, 0, 0.05, depth=0.03), sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.SUCCESS, r.reason
    print(f"{robot}: rotation in the hand over the hold {r.details['hold_rot_deg']:.4f} deg")
    assert 0.0 <= r.details["hold_rot_deg"] < 2.0


def test_tug_fails_a_grasp_held_by_a_thread_of_friction_and_passes_a_firm_one():
    # 1 kg held with 6 N per finger at pad friction 1: 12 N of friction against 9.8 N of weight holds through
    # the hold; a tilted 1 g pull adds 4.4 N downwards-equivalent load (and 8.8 N sideways) and pulls it out.
    thread = make_sim(HEAVY_BOX, "floating", grip_force=6.0)
    r = thread.execute(top_grasp(thread, 0, 0.05), thread.config.camera.T_world_cam)
    assert r.outcome is Outcome.SUCCESS, r.reason  # the default test passes it
    thread = make_sim(HEAVY_BOX, "floating", grip_force=6.0, tug=True)
    r = thread.execute(top_grasp(thread, 0, 0.05), thread.config.camera.T_world_cam)
    assert r.outcome is Outcome.SLIPPED and r.reason == "lost during tug", r.reason
    assert r.timings["tug"] > 0
    firm = make_sim(HEAVY_BOX, "floating", grip_force=70.0, tug=True)
    r = firm.execute(top_grasp(firm, 0, 0.05), firm.config.camera.T_world_cam)
    assert r.outcome is Outcome.SUCCESS, r.reason
    assert "tug" in r.timings


def test_tug_is_off_by_default():
    assert SimConfig().tug is False
    sim = make_sim(HEAVY_BOX, "floating")
    r = sim.execute(top_grasp(sim, 0, 0.05), sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.SUCCESS and "tug" not in r.timings


def test_settling_lets_a_slowly_tipping_object_fall_instead_of_freezing_it_asleep():
    # A 2 x 2 x 20 cm stick balanced on one bottom edge, 0.1 degrees past its tipping angle (atan(0.1)): it
    # starts to fall slower than MuJoCo's sleep tolerance (1 mm/s) for tens of steps, so with sleeping on
    # while settling it would be put to sleep leaning, read speed 0 and be observed standing, then fall when
    # an attempt wakes it.
    stick = box_asset((0.02, 0.02, 0.20), mass=0.2, name="stick")
    lean = np.arctan2(0.02, 0.20) + np.deg2rad(0.1)
    R = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(lean), -np.sin(lean)], [0.0, np.sin(lean), np.cos(lean)]])
    V = stick.collision[0].vertices @ R.T
    T = np.eye(4)
    T[:3, :3], T[2, 3] = R, 0.0002 - V[:, 2].min()
    sim = Simulator([stick], [T], SimConfig(robot="floating", sleep=True))
    flags = sim.model.opt.enableflags
    speed = sim.settle(max_time=4.0)
    assert sim.model.opt.enableflags == flags  # sleeping is on again for the attempts
    assert speed < sim.config.settle_tol
    V_now = stick.collision[0].vertices @ sim.object_pose(0)[:3, :3].T + sim.object_pose(0)[:3, 3]
    assert V_now[:, 2].max() < 0.05  # fell over: it lies on the table


def test_supporting_slots_names_what_rests_on_what():
    base, top = box_asset((0.10, 0.10, 0.04), mass=0.3, name="base"), box_asset((0.04, 0.04, 0.04), mass=0.1, name="top")
    T_top = resting_pose(top)
    T_top[2, 3] += 0.04
    sim = Simulator([base, top, box_asset(name="alone")], [resting_pose(base), T_top, resting_pose(box_asset(), (0.2, 0.2))],
                    SimConfig(robot="floating"))
    sim.settle(1.0)
    assert sim.supporting_slots() == {0: {1}}


def test_physics_fingerprint_follows_the_grasp_physics_only():
    base = physics_fingerprint(SimConfig(robot="floating"))
    assert physics_fingerprint(SimConfig(robot="floating")) == base
    assert physics_fingerprint(SimConfig(robot="floating", grip_force=30.0)) != base
    assert physics_fingerprint(SimConfig(robot="floating", tug=True)) != base
    assert physics_fingerprint(SimConfig(robot="panda")) != base
    moved = SimConfig(robot="floating").camera.scaled(320, 180)
    assert physics_fingerprint(SimConfig(robot="floating", camera=moved)) == base


def test_the_arm_closes_only_once_it_has_arrived_at_the_grasp_pose():
    # The joint servos trail a moving reference (kv / kp = 0.1 s): at the end of the approach the hand is
    # still short of the grasp pose. The arrive stage holds the reference until the tcp is within
    # ARRIVE_POS_TOL; with arrive_timeout 0 the fingers close where the hand happens to be.
    from sim.execute import ARRIVE_POS_TOL

    box = box_asset((0.05, 0.08, 0.12), mass=0.5)
    waited = make_sim(box, "panda")
    r = waited.execute(top_grasp(waited, 0, 0.05, depth=0.03), waited.config.camera.T_world_cam)
    assert r.outcome is Outcome.SUCCESS, r.reason
    at_once = make_sim(box, "panda", arrive_timeout=0.0)
    r0 = at_once.execute(top_grasp(at_once, 0, 0.05, depth=0.03), at_once.config.camera.T_world_cam)
    print(f"tcp error at the close: waiting {r.details['arrive_mm']:.2f} mm after {r.details['arrive_s']:.2f} s, "
          f"at once {r0.details['arrive_mm']:.2f} mm")
    assert r.details["arrive_mm"] <= 1e3 * ARRIVE_POS_TOL and 0.0 < r.details["arrive_s"] <= 0.6
    assert r0.details["arrive_s"] == 0.0 and r0.details["arrive_mm"] > 3 * 1e3 * ARRIVE_POS_TOL
    assert "arrive" in r.timings
    with pytest.raises(Exception, match="arrive_timeout"):
        SimConfig(arrive_timeout=-1.0)


def test_the_tug_pulls_only_what_is_still_in_the_hand():
    # 3 N per finger cannot lift 1 kg: the box drops back at the lift. The tug must leave it lying where it
    # fell (a 1 g pull upward would float it and the tilted ones push it across the table, into a pile).
    sim = make_sim(HEAVY_BOX, "floating", grip_force=3.0, tug=True)
    start = sim.object_pose(0)[:3, 3].copy()
    r = sim.execute(top_grasp(sim, 0, 0.05), sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.SLIPPED and r.reason == "lost during lift", r.reason
    moved = np.linalg.norm(sim.object_pose(0)[:2, 3] - start[:2])
    print(f"box moved {1e3 * moved:.1f} mm across the table")
    assert moved < 0.01
