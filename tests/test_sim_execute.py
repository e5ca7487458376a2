"""Grasp execution with the real MuJoCo physics, mink IK and gripper: outcomes and bad input."""

import numpy as np
import pytest

from benchmarks.analysis.summary import collision_kind
from graspfom.grasp import R_GRASP_TCP, GraspGroup, invert_transform, look_rotation
from sim import Outcome, SimConfig, Simulator
from sim.primitives import box_asset, resting_pose, ycb_asset

BOX = box_asset((0.05, 0.08, 0.05), mass=0.3)
BRICK = ycb_asset("061_foam_brick", mass=0.05)
#: Top-down gripper axes in world: approach −z, closing +x (across the narrow side), z = x × y.
R_TOP = np.stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], axis=1)


def _yaw(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def top_grasp(sim, slot, width, depth=0.03, offset=(0.0, 0.0, 0.0), R=None):
    """A top-down grasp row (camera frame) across the object's file-frame x axis, at its top centre."""
    asset, T = sim.objects[slot], sim.object_pose(slot)
    v = asset.visual.vertices
    centre = T[:3, :3] @ ((v.max(0) + v.min(0)) / 2) + T[:3, 3]
    top = (v @ T[:3, :3].T + T[:3, 3])[:, 2].max()
    R = T[:3, :3] @ R_TOP if R is None else R
    t = np.array([centre[0], centre[1], top]) + offset
    T_wc = sim.config.camera.T_world_cam
    return GraspGroup.from_poses(R[None], t[None], [width], depths=[depth]).transformed(invert_transform(T_wc)).array[0]


def make_sim(asset, robot="panda", xy=(0.0, 0.0), yaw=0.0, **cfg):
    sim = Simulator([asset], [resting_pose(asset, xy, yaw)], SimConfig(robot=robot, **cfg))
    sim.settle(0.5)
    return sim


@pytest.mark.parametrize("robot", ["panda", "floating"])
@pytest.mark.parametrize("asset, width", [(BOX, 0.05), (BRICK, 0.053)], ids=["box", "foam_brick"])
def test_top_down_grasp_succeeds_over_ten_perturbations(robot, asset, width):
    outcomes = []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        xy = rng.uniform(-0.03, 0.03, size=2)
        sim = make_sim(asset, robot, tuple(xy), float(rng.uniform(-0.4, 0.4)))
        noise = np.append(rng.uniform(-0.003, 0.003, size=2), 0.0)
        r = sim.execute(top_grasp(sim, 0, width, offset=noise), sim.config.camera.T_world_cam)
        outcomes.append(r.outcome)
        if r.outcome is Outcome.SUCCESS:
            assert r.lifted_slot == 0 and r.lifted_slots == (0,)
            assert sim.object_states()[0].height_above_table > 0.1  # still in the parked hand
            assert (sim.observe(rgb=False, depth=False).mask == 1).sum() == 0  # parked out of view
    assert outcomes == [Outcome.SUCCESS] * 10, outcomes


@pytest.mark.parametrize("robot", ["panda", "floating"])
def test_grasp_above_object_is_empty(robot):
    sim = make_sim(BOX, robot)
    top = sim.object_pose(0)[2, 3] + 0.025
    row = top_grasp(sim, 0, 0.05, offset=(0, 0, 0.2 - top + 0.03))  # fingertips 0.2 m above the table
    r = sim.execute(row, sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.EMPTY, r.reason
    assert sim.object_states()[0].on_table


@pytest.mark.parametrize("robot", ["panda", "floating"])
def test_fingers_driven_into_table_is_collision(robot):
    sim = make_sim(BOX, robot, xy=(0.15, 0.1))
    row = top_grasp(sim, 0, 0.05, offset=(-0.15, -0.1, -0.06))  # tcp = top - 0.06 - depth 0.03: 4 cm into the table
    r = sim.execute(row, sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.COLLISION, r.reason
    assert r.details["force"] > sim.config.collision_force
    assert "approach" in r.reason
    assert "on the table" in r.reason and "finger" in r.reason  # what pressed on what
    assert collision_kind(r.reason) == "on the table"


def test_fingers_opened_narrower_than_the_object_collide_on_it_and_say_so():
    sim = make_sim(BOX, "panda", xy=(0.05, 0.0))
    r = sim.execute(top_grasp(sim, 0, 0.02), sim.config.camera.T_world_cam)  # 2 cm apart over a 5 cm box
    assert r.outcome is Outcome.COLLISION, r.reason
    assert "on slot 0 (the aimed object)" in r.reason, r.reason
    assert collision_kind(r.reason) == "hand on the aimed object"  # what reports count it as


def test_a_finger_landing_on_a_neighbour_names_the_neighbour():
    # box 1 stands 1.5 cm beside box 0's face; a finger opened for box 0 comes down on box 1's top edge
    sim = Simulator([BOX, BOX], [resting_pose(BOX, (0.05, 0.0)), resting_pose(BOX, (0.05 + 0.065, 0.0))],
                    SimConfig(robot="panda"))
    sim.settle(0.5)
    r = sim.execute(top_grasp(sim, 0, 0.05), sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.COLLISION, r.reason
    assert "on slot 1 " in r.reason and "(the aimed object)" not in r.reason, r.reason
    assert r.details["aimed_slot"] == 0
    assert collision_kind(r.reason) == "hand on another object"


def test_the_finger_on_the_neighbour_follows_the_grasp_turned_about_its_approach():
    # The hand is mirror-symmetric: the same grasp turned 180° about its approach (closing axis reversed) puts the
    # other finger where the first one was. Left is +closing axis: with box 1 on +x, the left finger lands on it.
    # (Both policies' collisions name finger_right about 2.5 times as often as finger_left on Clutter-v0; replayed
    # turned by 180°, 12 of 14 such attempts collided with the other finger: it is the grasps, not the hand.)
    sim = Simulator([BOX, BOX], [resting_pose(BOX, (0.05, 0.0)), resting_pose(BOX, (0.05 + 0.065, 0.0))],
                    SimConfig(robot="panda"))
    sim.settle(0.5)
    snap = sim.snapshot()
    R = sim.object_pose(0)[:3, :3] @ R_TOP
    assert R[:, 1] @ [1.0, 0.0, 0.0] > 0.99  # closing along world +x, towards box 1
    names = []
    for turned in (R, R @ np.diag([1.0, -1.0, -1.0])):
        sim.restore(snap)
        r = sim.execute(top_grasp(sim, 0, 0.05, R=turned), sim.config.camera.T_world_cam)
        assert r.outcome is Outcome.COLLISION and not r.flipped, r.reason
        names.append(r.reason.split("(")[1].split(" on slot 1")[0])
    assert names == ["finger_left", "finger_right"], names


def test_out_of_reach_is_unreachable_with_residual():
    sim = make_sim(BOX, "panda", xy=(0.55, 0.35))
    r = sim.execute(top_grasp(sim, 0, 0.05), sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.UNREACHABLE, r.reason
    assert r.ik_residual["grasp"][0] > sim.config.ik_pos_tol
    assert "mm" in r.reason


@pytest.mark.parametrize("robot", ["panda", "floating"])
def test_hand_behind_the_table_is_unreachable(robot):
    sim = make_sim(BOX, robot)
    R_up = np.stack([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], axis=1)  # approach from below
    row = top_grasp(sim, 0, 0.05, offset=(0.1, 0.0, -0.1), R=R_up)
    r = sim.execute(row, sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.UNREACHABLE and "below the table" in r.reason


def test_flipped_grasp_is_tried_before_unreachable():
    """A tilted pose the arm cannot reach directly, but can with the 180°-symmetric hand (found by search)."""
    tilt, az, yaw = 0.7320800833698843, 0.16441858476561544, -0.22383591369426847
    approach = [np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)]
    T_tcp = np.eye(4)
    T_tcp[:3, :3] = look_rotation(approach, [np.cos(yaw), np.sin(yaw), 0.0]) @ R_GRASP_TCP
    T_tcp[:3, 3] = [-0.03324, 0.10258684, 0.05]
    sim = make_sim(BOX, "panda", xy=(0.2, -0.2))
    T_wc = sim.config.camera.T_world_cam
    row = GraspGroup.from_tcp_poses(T_tcp[None], [0.05], depths=[0.02]).transformed(invert_transform(T_wc))
    r = sim.execute(row.array[0], T_wc)
    assert r.flipped
    assert r.outcome is Outcome.EMPTY, r.reason
    assert max(r.ik_residual["grasp"][0], r.ik_residual["pregrasp"][0]) <= sim.config.ik_pos_tol


def test_held_box_slips_less_than_1mm_over_hold():
    sim = make_sim(BOX, "panda")
    r = sim.execute(top_grasp(sim, 0, 0.05), sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.SUCCESS
    print(f"hold slip of a 0.3 kg box over {sim.config.hold_time} s: {r.details['hold_slip_m'] * 1e3:.4f} mm")
    assert r.details["hold_slip_m"] < 1e-3


def test_shake_keeps_a_firm_grasp_and_is_timed():
    sim = make_sim(BOX, "floating", shake=True)
    r = sim.execute(top_grasp(sim, 0, 0.05), sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.SUCCESS, r.reason
    assert r.timings["shake"] > 0


def test_same_inputs_same_outcome_and_state():
    finals, outcomes = [], []
    for _ in range(2):
        sim = make_sim(BRICK, "panda", xy=(0.01, -0.02), yaw=0.3)
        r = sim.execute(top_grasp(sim, 0, 0.053), sim.config.camera.T_world_cam)
        outcomes.append((r.outcome, r.reason))
        finals.append(sim.data.qpos.copy())
    assert outcomes[0] == outcomes[1]
    assert np.array_equal(finals[0], finals[1])


# ---------------------------------------------------------------------- bad input
@pytest.fixture(scope="module")
def box_sim():
    return make_sim(BOX, "floating")


@pytest.mark.parametrize("col, field", [(1, "width"), (3, "depth"), (6, "rotation"), (14, "translation")])
def test_non_finite_entry_raises_naming_field(box_sim, col, field):
    row = top_grasp(box_sim, 0, 0.05)
    for bad in (np.nan, np.inf):
        row2 = row.copy()
        row2[col] = bad
        with pytest.raises(ValueError, match=field):
            box_sim.execute(row2, box_sim.config.camera.T_world_cam)


def test_wrong_shapes_raise(box_sim):
    row = top_grasp(box_sim, 0, 0.05)
    with pytest.raises(ValueError, match="grasp"):
        box_sim.execute(row[:16], box_sim.config.camera.T_world_cam)
    with pytest.raises(ValueError, match="T_world_cam"):
        box_sim.execute(row, np.eye(3))
    T = np.array(box_sim.config.camera.T_world_cam)
    T[0, 3] = np.nan
    with pytest.raises(ValueError, match="T_world_cam"):
        box_sim.execute(row, T)


def test_non_orthonormal_rotation_is_invalid_small_error_is_fixed():
    sim = make_sim(BOX, "floating")
    row = top_grasp(sim, 0, 0.05)
    bad = row.copy()
    bad[4:13] *= 1.01  # 2 % off SO(3)
    r = sim.execute(bad, sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.INVALID and "orthonormal" in r.reason
    slight = row.copy()
    slight[4] += 4e-4
    r = sim.execute(slight, sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.SUCCESS, r.reason


def test_too_wide_grasp_is_clipped_and_recorded():
    sim = make_sim(BOX, "floating")
    r = sim.execute(top_grasp(sim, 0, 0.16), sim.config.camera.T_world_cam)
    assert r.width_clipped
    assert r.outcome is Outcome.SUCCESS, r.reason
    r2 = make_sim(BOX, "floating").execute(top_grasp(sim, 0, 0.05), sim.config.camera.T_world_cam)
    assert not r2.width_clipped


def test_physics_blow_up_is_invalid_and_state_restored():
    sim = make_sim(BOX, "panda")
    row = top_grasp(sim, 0, 0.05)
    before = sim.snapshot()
    q0 = sim.data.qpos.copy()
    sim.model.opt.timestep = 5.0  # far beyond stability: the integration diverges
    r = sim.execute(row, sim.config.camera.T_world_cam)
    sim.model.opt.timestep = 0.002
    assert r.outcome is Outcome.INVALID and r.reason.startswith("physics unstable: "), r.reason
    assert any(w in r.reason for w in ("MuJoCo warning mjWARN_", "non-finite", "speed")), r.reason  # says what
    np.testing.assert_array_equal(sim.data.qpos, q0)
    np.testing.assert_array_equal(sim.snapshot().state, before.state)
    assert sim.execute(row, sim.config.camera.T_world_cam).outcome is Outcome.SUCCESS


def test_a_step_mujoco_aborts_is_invalid_and_state_restored(monkeypatch):
    """A MuJoCo fatal error inside an attempt (its arena overflowing, as a 329-contact lift once did with the
    size-based default) ends that attempt as ``invalid`` with the state restored, not the episode."""
    import sim.scene

    hits = 0
    for kb in (46, 48, 50, 52):  # enough to settle the box; too little for the hand's noslip solve
        monkeypatch.setattr(sim.scene, "SCENE_MEMORY", kb << 10)
        s = make_sim(BOX, "panda")
        assert s.model.narena == kb << 10
        row = top_grasp(s, 0, 0.05)
        before = s.snapshot()
        r = s.execute(row, s.config.camera.T_world_cam)
        if "MuJoCo error: mj_stackAlloc" not in r.reason:
            continue
        hits += 1
        assert r.outcome is Outcome.INVALID and r.reason.startswith("physics unstable: "), r.reason
        np.testing.assert_array_equal(s.snapshot().state, before.state)
        assert s.execute(row, s.config.camera.T_world_cam).outcome is Outcome.INVALID  # and the sim goes on
    assert hits, "no arena size between 46 and 52 KiB overflowed inside the attempt"
    monkeypatch.undo()
    assert make_sim(BOX, "panda").model.narena == sim.scene.SCENE_MEMORY == 128 << 20


def test_record_returns_frames():
    sim = make_sim(BOX, "floating", hold_time=0.2)
    r = sim.execute(top_grasp(sim, 0, 0.05), sim.config.camera.T_world_cam, record=True)
    assert r.outcome is Outcome.SUCCESS
    frames = r.frames
    assert len(frames) > 20 and frames[0].shape == (360, 480, 3)
    assert not np.array_equal(frames[0], frames[-1])


def test_walls_contain_a_sliding_box_until_removed():
    def slide(walls_on):
        sim = Simulator([BOX], [resting_pose(BOX)], SimConfig(walls=(0.1, 0.1, 0.1, (0.0, 0.0))))
        sim.set_walls(walls_on)
        sim.data.qvel[sim.index.obj_dadr[0]] = 1.5  # push along +x
        sim.step(400)
        return sim.object_pose(0)[0, 3]

    assert slide(True) < 0.1
    assert slide(False) > 0.1


def test_two_boxes_in_one_grasp_is_multiple():
    small = box_asset((0.035, 0.06, 0.05), mass=0.1, name="small")
    poses = [resting_pose(small, (-0.019, 0.0)), resting_pose(small, (0.019, 0.0))]
    sim = Simulator([small, small], poses, SimConfig(robot="floating"))
    sim.settle(0.5)
    T_wc = sim.config.camera.T_world_cam
    row = GraspGroup.from_poses(R_TOP[None], [[0.0, 0.0, 0.05]], [0.076], depths=[0.03])
    r = sim.execute(row.transformed(invert_transform(T_wc)).array[0], T_wc)
    assert r.outcome is Outcome.MULTIPLE, r.reason
    assert r.lifted_slots == (0, 1) and r.lifted_slot is None


def test_weak_grip_on_heavy_box_slips():
    heavy = box_asset((0.05, 0.08, 0.05), mass=1.5, name="heavy", friction=0.3)
    sim = make_sim(heavy, "floating", grip_force=2.0)
    r = sim.execute(top_grasp(sim, 0, 0.05), sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.SLIPPED, r.reason
    assert r.details["opening_after_close"] > 0.04  # the fingers had closed on the box
    assert sim.object_states()[0].on_table


def test_arm_shake_keeps_a_firm_grasp():
    sim = make_sim(BRICK, "panda", shake=True)
    r = sim.execute(top_grasp(sim, 0, 0.053), sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.SUCCESS, r.reason
    assert r.timings["shake"] > 0 and r.details["hold_slip_m"] < 1e-3


def test_empty_scene_and_counts():
    sim = Simulator([], [], SimConfig(robot="floating"))
    assert sim.object_states() == [] and sim.settle(0.2) == 0.0
    obs = sim.observe()
    assert obs.mask.max() == 0
    with pytest.raises(ValueError, match="pose"):
        Simulator([BOX], [], SimConfig())


@pytest.mark.parametrize("robot", ["panda", "floating"])
def test_target_outside_workspace_is_unreachable(robot):
    sim = make_sim(BOX, robot)
    row = top_grasp(sim, 0, 0.05, offset=(10.0, 0.0, 0.5))
    r = sim.execute(row, sim.config.camera.T_world_cam)
    assert r.outcome is Outcome.UNREACHABLE and "workspace" in r.reason


def test_restore_then_replay_is_identical():
    sim = make_sim(BRICK, "panda", xy=(0.02, 0.01), yaw=-0.2)
    row = top_grasp(sim, 0, 0.053)
    snap = sim.snapshot()
    first = sim.execute(row, sim.config.camera.T_world_cam)
    q_first = sim.data.qpos.copy()
    sim.restore(snap)
    second = sim.execute(row, sim.config.camera.T_world_cam)
    assert (first.outcome, first.reason) == (second.outcome, second.reason)
    np.testing.assert_array_equal(sim.data.qpos, q_first)
