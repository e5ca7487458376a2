"""The approach filter on a real rendered scene: a grasp whose hand would sweep through the table or a
neighbour is dropped, a free one kept, the order kept; the predicted meshes catch a hand through an object's
hidden back; the reach model ranks what the arm (real IK) cannot reach below what it can; when nothing
survives, no grasp is returned and the reason says why."""

import dataclasses

import gymnasium
import numpy as np
import pytest

import graspfom  # noqa: F401
from benchmarks.policies import make_policy
from benchmarks.policies.approach_filter import (ApproachFilter, ApproachFilterConfig, mesh_levers,
                                                split_filter_overrides)
from graspfom.errors import ConfigError
from graspfom.grasp import GraspGroup, invert_transform, look_rotation
from graspfom.grasp.approach_check import Obstacles, approach_collides, off_table
from graspfom.grasp.gripper import PAD_FRICTION
from graspfom.grasp.reach import PANDA_REACH
from graspfom.meshes import PredictedMesh
from graspfom.observation import camera_pose, labelled_scene_points, voxel_first
from graspfom.policy import PolicyOutput
from sim import SimConfig, Simulator
from sim.execute import attempts_can_start

#: Gripper axes in world: approach straight down, closing along world x.
R_DOWN = np.stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], axis=1)
#: Approach horizontal (+x), closing along world y: fingers at table height sweep along the table top.
R_SIDE = np.stack([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], axis=1)


FLOATING = SimConfig(robot="floating")
#: The default filter with the widths left as proposed (``widen`` off), for tests of the other stages that
#: compare whole rows.
AS_PROPOSED = ApproachFilterConfig(widen=0.0, plan_checks=0)


class Fixed:
    name = "fixed"

    def __init__(self, grasps: GraspGroup, meshes=None, collision_meshes=None) -> None:
        self.grasps, self.meshes, self.collision_meshes = grasps, meshes or {}, collision_meshes or {}

    def reset(self, rng) -> None:
        pass

    def __call__(self, obs) -> PolicyOutput:
        return PolicyOutput(self.grasps, meshes=self.meshes, collision_meshes=self.collision_meshes,
                            reasons={1: "note"}, timings={"inner": 0.1})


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
    out = ApproachFilter(Fixed(grasps), sim_config=FLOATING)(obs)
    assert len(out.grasps) == 1
    np.testing.assert_allclose(out.grasps.array[0], grasps.array[1])
    assert out.reasons == {1: "note"} and out.timings["inner"] == 0.1 and out.timings["approach_filter"] > 0


def test_filter_can_drop_approaches_far_from_vertical(scene):
    obs, c, top = scene
    side = (R_SIDE, np.array([c[0] - 0.3, c[1], 0.35]), 0.06)  # horizontal approach high above everything
    free = (R_DOWN, np.array([c[0], c[1], top + 0.01]), 0.10)
    grasps = _rows(obs, [side, free])
    tilt = ApproachFilter(Fixed(grasps), dataclasses.replace(AS_PROPOSED, max_tilt_deg=50.0), FLOATING)(obs)
    np.testing.assert_allclose(tilt.grasps.array, grasps.array[1:])
    any_tilt = ApproachFilter(Fixed(grasps), AS_PROPOSED, FLOATING)(obs)  # no tilt cut by default
    np.testing.assert_allclose(any_tilt.grasps.array, grasps.array)  # both approaches are free


def test_filter_returns_no_grasp_and_the_reason_when_every_grasp_collides(scene):
    obs, c, top = scene
    grasps = _rows(obs, [(R_SIDE, np.array([c[0] + 0.2, c[1] + y, 0.005]), 0.06) for y in (0.1, 0.2)])
    out = ApproachFilter(Fixed(grasps))(obs)
    assert len(out.grasps) == 0 and out.grasps.array.shape == (0, 17)
    assert out.reasons[1] == "note" and "none of the 2 proposed grasps" in out.reasons[0]
    assert "below the table top" in out.reasons[0]


def test_min_score_declines_when_the_grasp_that_would_be_sent_scores_below_it(scene):
    obs, c, top = scene
    table = (R_SIDE, np.array([c[0] + 0.2, c[1] + 0.2, 0.005]), 0.06)  # 0.9, dropped: fingers along the table
    free = (R_DOWN, np.array([c[0], c[1], top + 0.01]), 0.10)  # 0.8, the grasp that would be sent
    grasps = _rows(obs, [table, free])
    kept = ApproachFilter(Fixed(grasps), dataclasses.replace(AS_PROPOSED, min_score=0.75), FLOATING)(obs)
    np.testing.assert_allclose(kept.grasps.array, grasps.array[1:])
    out = ApproachFilter(Fixed(grasps), dataclasses.replace(AS_PROPOSED, min_score=0.85), FLOATING)(obs)
    assert len(out.grasps) == 0 and out.reasons[1] == "note"
    assert "declined" in out.reasons[0] and "0.8 < min_score 0.85" in out.reasons[0]
    with pytest.raises(ConfigError, match="min_score must be a finite number >= 0.0, got -0.1"):
        split_filter_overrides({"approach_filter.min_score": "-0.1"})


@pytest.fixture(scope="module")
def cracker_box():
    """(observation, sim, world-frame vertices) of the cracker box alone on the table."""
    env = gymnasium.make("GraspFoM-Single-v0", objects=["003_cracker_box"], width=320, height=180,
                         render_width=160, render_height=120)
    obs, _ = env.reset(seed=0)
    sim = env.unwrapped.sim
    T = sim.object_pose(0)
    yield obs, sim, sim.objects[0].visual.vertices @ T[:3, :3].T + T[:3, 3]
    env.close()


def test_predicted_meshes_catch_a_hand_through_the_hidden_back_of_a_box(cracker_box):
    obs, sim, v = cracker_box
    T_wc = camera_pose(obs)
    c = (v.max(0) + v.min(0)) / 2
    away = np.r_[(c - T_wc[:3, 3])[:2], 0.0]
    away /= np.linalg.norm(away)  # horizontal, away from the camera: the box's back faces this way
    beta = np.deg2rad(30.0)  # approach from behind and above, towards the camera, into the back face
    approach = -away * np.cos(beta) - np.array([0.0, 0.0, np.sin(beta)])
    closing = np.cross([0.0, 0.0, 1.0], away)
    R = np.stack([approach, closing, np.cross(approach, closing)], axis=1)
    origin = c + away * ((v @ away).max() - c @ away - 0.015)  # 1.5 cm inside the back face
    origin[2] = c[2] + 0.005
    grasps = GraspGroup.from_poses(R[None], origin[None], [0.02], depths=[0.02]).transformed(invert_transform(T_wc))
    T_cw = invert_transform(T_wc)
    box = PredictedMesh(v @ T_cw[:3, :3].T + T_cw[:3, 3], np.asarray(sim.objects[0].visual.faces))
    alone = ApproachFilter(Fixed(grasps), sim_config=FLOATING)(obs)
    assert len(alone.grasps) == 1  # the observed cloud (front, top) lets the hand through
    completed = ApproachFilter(Fixed(grasps, meshes={1: box}), sim_config=FLOATING)(obs)
    assert len(completed.grasps) == 0 and "1 collide with the predicted meshes" in completed.reasons[0]
    off = ApproachFilter(Fixed(grasps, meshes={1: box}), ApproachFilterConfig(meshes=False), FLOATING)(obs)
    assert len(off.grasps) == 1
    # a completion that stops short of the back (the box scaled by half about its centre) lets the hand through;
    # the policy's collision surface for that label (the whole box: its uncertain hidden side) is tested instead
    centre = box.vertices.mean(0)
    short = PredictedMesh(centre + 0.5 * (box.vertices - centre), box.faces)
    assert len(ApproachFilter(Fixed(grasps, meshes={1: short}), sim_config=FLOATING)(obs).grasps) == 1
    wider = ApproachFilter(Fixed(grasps, meshes={1: short}, collision_meshes={1: box}), sim_config=FLOATING)(obs)
    assert len(wider.grasps) == 0 and "1 collide with the predicted meshes" in wider.reasons[0]


def test_clearance_drops_fingertips_that_would_land_just_above_a_surface(cracker_box):
    obs, _, v = cracker_box
    c = (v.max(0) + v.min(0)) / 2
    top = float(v[:, 2].max())
    depth = 0.02
    # Straight down over the middle of the box's flat top, fingers nearly closed: the fingertips stop
    # 2 mm above the top face, so no observed point lies inside the swept hand itself.
    grasps = GraspGroup.from_poses(R_DOWN[None], [[c[0], c[1], top + 0.002 + depth]], [0.01], depths=[depth])
    grasps = grasps.transformed(invert_transform(obs["T_world_cam"]))
    config = ApproachFilterConfig(meshes=False, repeat_distance=0.0, clearance=0.0)
    assert len(ApproachFilter(Fixed(grasps), config, FLOATING)(obs).grasps) == 1
    grown = ApproachFilter(Fixed(grasps), dataclasses.replace(config, clearance=0.004), FLOATING)(obs)
    assert len(grown.grasps) == 0 and "1 collide with the observed scene" in grown.reasons[0]


def _random_world_grasps(rng: np.random.Generator, n: int) -> GraspGroup:
    """n world-frame grasps over the table, approaches tilted 0–85° from straight down, some out of reach."""
    tilt, az = np.deg2rad(rng.uniform(0, 85, n)), rng.uniform(0, 2 * np.pi, n)
    a = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)], axis=1)
    R = np.stack([look_rotation(ai, [0.0, 0.0, 1.0]) for ai in a])
    centres = np.column_stack([rng.uniform(-0.25, 0.25, n), rng.uniform(-0.25, 0.25, n), rng.uniform(0.0, 0.2, n)])
    return GraspGroup.from_poses(R, centres, np.full(n, 0.05), depths=np.full(n, 0.02))


def test_the_start_check_agrees_with_the_attempts_own_ik(scene):
    # attempts_can_start is what the filter asks; Simulator.precheck is what executing the grasp would do first.
    obs, c, top = scene
    sim = Simulator([], [], SimConfig())
    try:
        world = _random_world_grasps(np.random.default_rng(3), 24)
        ok = attempts_can_start(world, SimConfig())
        expected = np.array([sim.precheck(world.array[i], np.eye(4)) is None for i in range(len(world))])
        np.testing.assert_array_equal(ok, expected)
        assert 0 < ok.sum() < len(ok)  # both kinds are in the sample
        assert attempts_can_start(world, SimConfig(robot="floating")).sum() >= ok.sum()
    finally:
        sim.close()


def test_the_start_check_of_camera_frame_grasps_is_the_attempts_check(scene):
    # the filter passes camera-frame rows and the camera pose, as the env's attempt receives them
    obs, c, top = scene
    T_wc = obs["T_world_cam"].astype(np.float64)
    sim = Simulator([], [], SimConfig())
    try:
        cam = _random_world_grasps(np.random.default_rng(5), 12).transformed(invert_transform(T_wc))
        rows = cam.array.copy()
        rows[0, 4:13] *= 1.01  # a rotation 1 % off orthonormal: the attempt would end invalid
        cam = GraspGroup(rows)
        ok = attempts_can_start(cam, SimConfig(), T_wc)
        expected = np.array([sim.precheck(cam.array[i], T_wc) is None for i in range(len(cam))])
        np.testing.assert_array_equal(ok, expected)
        assert not ok[0] and 0 < ok.sum() < len(ok)
    finally:
        sim.close()


def test_reach_ranks_an_unreachable_high_score_grasp_below_a_reachable_one(scene):
    obs, c, top = scene
    sim = Simulator([], [], SimConfig())
    try:
        t, az = np.deg2rad(79.8), np.deg2rad(236.8)
        a = np.array([np.sin(t) * np.cos(az), np.sin(t) * np.sin(az), -np.cos(t)])
        far = GraspGroup.from_poses(look_rotation(a, [0.0, 0.0, 1.0])[None], [[0.055, 0.096, 0.143]], [0.05],
                                    depths=[0.02], scores=[0.9])  # steep, from beside: IK fails
        near = GraspGroup.from_poses(R_DOWN[None], [[0.0, 0.0, 0.15]], [0.05], depths=[0.02], scores=[0.5])
        assert sim.precheck(far.array[0], np.eye(4)) is not None and sim.precheck(near.array[0], np.eye(4)) is None
        assert not PANDA_REACH.certainly_unreachable(far)[0]  # the soft term, not the hard limit, decides
        grasps = GraspGroup.concatenate([far, near]).transformed(invert_transform(camera_pose(obs)))
        out = ApproachFilter(Fixed(grasps))(obs)
        assert len(out.grasps) == 2 and np.all(np.diff(out.grasps.scores) <= 0)
        np.testing.assert_allclose(out.grasps.translations[0], grasps.translations[1])  # the reachable one first
        assert out.grasps.scores[0] > 0.45 and out.grasps.scores[1] < 0.3  # score × P(reach)
        raw = ApproachFilter(Fixed(grasps), dataclasses.replace(AS_PROPOSED, reach_weight=0.0))(obs)
        np.testing.assert_allclose(raw.grasps.array, grasps.array)  # unweighted: the policy's order
        started = ApproachFilter(Fixed(grasps), dataclasses.replace(AS_PROPOSED, reach_weight=0.0,
                                                                    plan_checks=8))(obs)
        np.testing.assert_allclose(started.grasps.array, grasps.array[1:])  # the grasp the IK cannot plan is dropped
        floating = ApproachFilter(Fixed(grasps), AS_PROPOSED, FLOATING)(obs)
        np.testing.assert_allclose(floating.grasps.array, grasps.array)  # the floating hand reaches everything
    finally:
        sim.close()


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
    assert split_filter_overrides({"approach_filter.meshes": "off"})[1].meshes is False
    assert split_filter_overrides({"approach_filter.max_tilt_deg": "none"})[1].max_tilt_deg is None
    assert make_policy("antipodal", {"approach_filter.voxel": "0.008"}).config.voxel == 0.008
    with pytest.raises(ConfigError, match="ApproachFilterConfig.voxel must be"):
        split_filter_overrides({"approach_filter.voxel": "1.0"})
    assert split_filter_overrides({"approach_filter.clearance": "0.003"})[1].clearance == 0.003
    with pytest.raises(ConfigError, match="ApproachFilterConfig.clearance must be"):
        split_filter_overrides({"approach_filter.clearance": "0.05"})
    with pytest.raises(ConfigError, match="unknown override 'tilt'"):
        split_filter_overrides({"approach_filter.tilt": "40"})


def test_obstacles_give_the_same_counts_whether_grasps_share_origins_or_not():
    from graspfom.grasp.approach_check import Obstacles, swept_boxes

    rng = np.random.default_rng(1)
    points = rng.uniform(-0.15, 0.15, (150, 3)) * [1.0, 1.0, 0.4]
    origins = rng.uniform(-0.05, 0.05, (20, 3))
    R = np.stack([look_rotation([*rng.normal(size=2) * 0.4, -1.0], rng.normal(size=3)) for _ in range(120)])
    shared = GraspGroup.from_poses(R, np.repeat(origins, 6, axis=0), rng.uniform(0.0, 0.1, 120),
                                   depths=rng.uniform(0.01, 0.04, 120))  # 6 grasps per origin
    ob = Obstacles(points)
    counts = ob.counts(shared, 0.02, 0.10, clearance=0.003)
    one_by_one = np.array([ob.counts(shared[i : i + 1], 0.02, 0.10, clearance=0.003)[0] for i in range(120)])
    np.testing.assert_array_equal(counts, one_by_one)
    brute = np.zeros(120, dtype=np.int64)  # every point, every box, no KD-tree
    boxes = list(swept_boxes(shared, 0.02, 0.10, clearance=0.003))
    for i in range(120):
        local = (points - shared.translations[i]) @ shared.rotations[i]
        inside = np.zeros(len(points), dtype=bool)
        for lo, hi in boxes:
            inside |= np.all((local > lo[i]) & (local < hi[i]), axis=1)
        brute[i] = inside.sum()
    np.testing.assert_array_equal(counts, brute)
    assert 0 < (counts > 0).mean() < 1


def test_a_grasp_sent_on_an_unchanged_scene_goes_last_until_the_scene_changes():
    # A real closed loop: the filter's top grasp fails without moving anything (the same observation comes
    # back), so the next list leads with another grasp; once the depth around it changed, it may lead again.
    from benchmarks.policies.repeats import RepeatConfig, near_grasps

    env = gymnasium.make("GraspFoM-Single-v0", width=320, height=180)
    obs, _ = env.reset(seed=4)
    sim = env.unwrapped.sim
    T = sim.object_pose(0)
    v = sim.objects[0].visual.vertices @ T[:3, :3].T + T[:3, 3]
    c, top = (v.max(0) + v.min(0)) / 2, float(v[:, 2].max())
    R_flip = R_DOWN @ np.diag([1.0, -1.0, -1.0])  # the same jaw grasp turned by 180° about its approach
    rows = _rows(obs, [(R_DOWN, [c[0], c[1], top], 0.06), (R_flip, [c[0] + 0.005, c[1], top], 0.06),
                       (R_DOWN, [c[0] + 0.05, c[1], top], 0.06)])
    filt = ApproachFilter(Fixed(rows), ApproachFilterConfig(max_grasps=3, min_points=10**6, mesh_min_points=10**6),
                          FLOATING)
    filt.reset(np.random.default_rng(0))
    first = filt(obs).grasps
    assert np.allclose(first.translations, rows.translations)  # nothing sent yet: the inner order
    second = filt(obs).grasps  # same scene: grasps 0 and 1 are the one that was sent
    assert np.allclose(second.translations, rows.translations[[2, 0, 1]])
    assert list(second.scores) == sorted(second.scores, reverse=True)  # still ranked by score
    third = filt(obs).grasps  # grasp 2 was sent on the same scene too: all repeat one, nothing to prefer
    assert np.allclose(third.translations, rows.translations)
    moved = dict(obs, depth=np.where(obs["mask"] > 0, obs["depth"] - 0.03, obs["depth"]).astype(np.float32))
    assert np.allclose(filt(moved).grasps.translations, rows.translations)  # the object moved: memory cleared
    filt.reset(np.random.default_rng(0))
    assert np.allclose(filt(obs).grasps.translations, rows.translations)  # a new episode forgets
    world = rows.transformed(camera_pose(obs))
    T_sent = np.eye(4)
    T_sent[:3, :3], T_sent[:3, 3] = R_DOWN, [c[0], c[1], top]
    assert list(near_grasps(world, T_sent, 0.02, np.deg2rad(30.0))) == [True, True, False]
    off = ApproachFilter(Fixed(rows), ApproachFilterConfig(max_grasps=3, min_points=10**6, mesh_min_points=10**6,
                                                           repeat_distance=0.0), FLOATING)
    off(obs)
    assert np.allclose(off(obs).grasps.translations, rows.translations)
    with pytest.raises(ConfigError, match="distance"):
        RepeatConfig(distance=-1.0)
    env.close()


def _boxes_observed(boxes):
    """The env-style observation of upright boxes ``(extents, xy)`` on the table (floating hand parked)."""
    from envs.spaces import to_observation
    from sim.primitives import box_asset, resting_pose

    assets = [box_asset(extents, name=f"box{i}") for i, (extents, _) in enumerate(boxes)]
    sim = Simulator(assets, [resting_pose(a, xy) for a, (_, xy) in zip(assets, boxes)], FLOATING)
    try:
        return to_observation(sim.observe(), ())
    finally:
        sim.close()


def test_single_object_drops_a_grasp_whose_fingers_would_close_on_two_objects():
    obs = _boxes_observed([((0.03, 0.06, 0.05), (0.0, 0.0)), ((0.03, 0.06, 0.05), (0.06, 0.0))])
    # Straight down, closing along world x, fingertips 2 cm below the tops. One grasp on box a alone (open to
    # 5 cm, both fingers in the 3 cm gaps beside it); one centred between the boxes, open to 10 cm: its
    # fingers pass outside both boxes, so nothing is in their way, but both boxes are between them.
    on_a = (R_DOWN, np.array([0.0, 0.0, 0.05]), 0.03)
    across = (R_DOWN, np.array([0.03, 0.0, 0.05]), 0.09)
    grasps = _rows(obs, [across, on_a])
    config = ApproachFilterConfig(meshes=False, repeat_distance=0.0, single_object=False, widen=0.0)
    plain = ApproachFilter(Fixed(grasps), config, FLOATING)(obs)
    np.testing.assert_allclose(plain.grasps.array, grasps.array)  # neither hand touches anything on its way in
    assert ApproachFilterConfig().single_object  # on by default
    single = ApproachFilter(Fixed(grasps), dataclasses.replace(config, single_object=True), FLOATING)(obs)
    np.testing.assert_allclose(single.grasps.array, grasps.array[1:])
    only_across = ApproachFilter(Fixed(grasps[:1]), dataclasses.replace(config, single_object=True), FLOATING)(obs)
    assert len(only_across.grasps) == 0 and "1 would close on two objects" in only_across.reasons[0]


def test_deepen_takes_the_deepest_free_depth_above_the_table():
    obs = _boxes_observed([((0.03, 0.06, 0.05), (0.0, 0.0)), ((0.03, 0.06, 0.02), (0.0, 0.15))])  # tall, low
    # Straight down across the 3 cm side of each box, grasp points at the top faces, 1 cm deep as proposed.
    on_tall = (R_DOWN, np.array([0.0, 0.0, 0.05]), 0.03)
    on_low = (R_DOWN, np.array([0.0, 0.15, 0.021]), 0.03)  # 1 mm above the top face: 2 cm deeper ends 1 mm up
    poses = [on_tall, on_low]
    grasps = GraspGroup.from_poses(np.stack([p[0] for p in poses]), np.stack([p[1] for p in poses]), [0.03, 0.03],
                                   depths=[0.01, 0.01], scores=[0.9, 0.8]).transformed(invert_transform(obs["T_world_cam"]))
    config = ApproachFilterConfig(meshes=False, repeat_distance=0.0, widen=0.0)
    kept = ApproachFilter(Fixed(grasps), config, FLOATING)(obs).grasps
    np.testing.assert_allclose(kept.depths, [0.01, 0.01])  # off by default: the proposed depths
    deep = ApproachFilter(Fixed(grasps), dataclasses.replace(config, deepen=0.03), FLOATING)(obs).grasps
    # The tall box's fingers go the whole 3 cm further down its sides; the low box's stop where the fingertips
    # would go below the table top (2 cm); nothing else in the rows changes.
    np.testing.assert_allclose(deep.depths, [0.04, 0.02])
    np.testing.assert_allclose(np.delete(deep.array, 3, axis=1), np.delete(grasps.array, 3, axis=1))
    capped = ApproachFilter(Fixed(grasps), dataclasses.replace(config, deepen=0.03, max_depth=0.03), FLOATING)(obs)
    np.testing.assert_allclose(capped.grasps.depths, [0.03, 0.02])


def test_widen_opens_to_the_widest_width_that_stays_clear_of_a_neighbour():
    # Box a stands alone; box b has box c 1.15 cm beside its +x face. Both 3 cm across x, grasped straight down
    # across x at their top faces, 3 cm wide as proposed (the hand then opens to 5 cm).
    obs = _boxes_observed([((0.03, 0.06, 0.05), (0.0, 0.0)), ((0.03, 0.06, 0.05), (0.0, 0.15)),
                           ((0.03, 0.06, 0.05), (0.0415 + 0.015, 0.15))])
    grasps = _rows(obs, [(R_DOWN, np.array([0.0, 0.0, 0.05]), 0.03), (R_DOWN, np.array([0.0, 0.15, 0.05]), 0.03)])
    config = ApproachFilterConfig(meshes=False, repeat_distance=0.0)
    assert config.widen == 0.02  # on by default
    off = dataclasses.replace(config, widen=0.0)
    np.testing.assert_allclose(ApproachFilter(Fixed(grasps), off, FLOATING)(obs).grasps.widths, [0.03, 0.03])
    wide = ApproachFilter(Fixed(grasps), config, FLOATING)
    out = wide(obs).grasps
    assert out.widths[0] == pytest.approx(0.05)  # nothing beside a: the full 2 cm more
    # b: wider than proposed, narrower than the full 2 cm, and the widest free step (5 mm more collides with c)
    assert 0.03 < out.widths[1] < 0.05
    cloud, _ = labelled_scene_points(obs, stride=config.stride)
    cloud = cloud[voxel_first(cloud, config.voxel)]
    scene = Obstacles(cloud[off_table(cloud, obs["T_world_cam"])])  # the scene test as the filter runs it
    hit, _ = wide.blocked(out[1:].with_widths(out.widths[1:] + 0.005), scene, Obstacles(np.zeros((0, 3))))
    assert hit[0]
    np.testing.assert_allclose(np.delete(out.array, 1, axis=1), np.delete(grasps.array, 1, axis=1))  # only widths


def _disc(centre, radius, z, n=200, seed=0):
    rng = np.random.default_rng(seed)
    r, a = radius * np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), np.full(n, z)])


def test_an_object_in_a_bowl_makes_the_bowl_its_carrier_and_the_bowls_grasps_go_last():
    from benchmarks.policies.approach_filter import carriers, carriers_last

    a = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    bowl = np.column_stack([0.08 * np.cos(a), 0.08 * np.sin(a), np.full(120, 0.05)])  # its rim, seen from above
    bowl = np.concatenate([bowl, _disc((0, 0), 0.07, 0.01, seed=1)])
    fruit = _disc((0.01, 0.0), 0.03, 0.04, seed=2)  # in the bowl
    beside = _disc((0.2, 0.0), 0.03, 0.03, seed=3)  # on the table next to it
    np.testing.assert_array_equal(carriers([bowl, fruit, beside]), [True, False, False])
    np.testing.assert_array_equal(carriers([bowl, beside]), [False, False])
    # a grasp on the bowl's rim (best) and one on the fruit: the fruit's comes first, scores stay ranked
    on_rim = GraspGroup.from_poses(R_DOWN[None], [[0.08, 0.0, 0.06]], [0.02], depths=[0.02], scores=[0.9])
    on_fruit = GraspGroup.from_poses(R_DOWN[None], [[0.01, 0.0, 0.05]], [0.07], depths=[0.03], scores=[0.6])
    grasps = GraspGroup.concatenate([on_rim, on_fruit])
    objects = [Obstacles(p) for p in (bowl, fruit, beside)]
    out = carriers_last(grasps, objects, np.eye(4), 0.01, 0.5)
    np.testing.assert_allclose(out.translations, grasps.translations[::-1])
    assert out.scores[0] == 0.6 and 0 < out.scores[1] < 0.6
    alone = carriers_last(grasps, [Obstacles(bowl), Obstacles(beside)], np.eye(4), 0.01, 0.5)
    np.testing.assert_allclose(alone.array, grasps.array)  # nothing in the bowl: the order stays


def test_lever_scale_ranks_an_off_centre_grasp_below_one_through_the_centre_of_mass(cracker_box):
    obs, sim, v = cracker_box
    T_wc, T_cw = camera_pose(obs), invert_transform(camera_pose(obs))
    box = PredictedMesh(v @ T_cw[:3, :3].T + T_cw[:3, 3], np.asarray(sim.objects[0].visual.faces))
    com = sim.object_pose(0)[:3, :3] @ sim.objects[0].com + sim.object_pose(0)[:3, 3]
    # Top-down grasps closing along world x, one through the centre of mass, one 6 cm off it along y.
    t = np.stack([com, com + [0.0, 0.06, 0.0]])
    world = GraspGroup.from_poses(np.stack([R_DOWN, R_DOWN]), t, [0.05, 0.05], depths=[0.0, 0.0],
                                  scores=[0.5, 0.9], object_ids=[0, 0])
    grasps = world.transformed(T_cw)
    lever = mesh_levers(world, {1: box}, T_wc)
    np.testing.assert_allclose(lever, [0.0, 0.06], atol=1e-3)  # the mesh's centroid is the object's CoM
    assert np.isnan(mesh_levers(world, {2: box}, T_wc)).all()  # another object's mesh says nothing
    flt = ApproachFilter(Fixed(grasps), dataclasses.replace(AS_PROPOSED, reach_weight=0.0, lever_scale=0.02), FLOATING)
    ranked, _ = flt.rank(grasps, T_wc, {1: box})
    np.testing.assert_allclose(ranked.translations[0], grasps.translations[0])  # the centred grasp first
    np.testing.assert_allclose(ranked.scores, [0.5 * np.exp(-lever[0] / 0.02), 0.9 * np.exp(-3.0)], rtol=1e-6)
    plain, _ = ApproachFilter(Fixed(grasps), dataclasses.replace(AS_PROPOSED, reach_weight=0.0), FLOATING).rank(
        grasps, T_wc, {1: box})
    np.testing.assert_allclose(plain.array, grasps.array[::-1])  # off: the policy's scores decide
    no_mesh, _ = flt.rank(grasps, T_wc, {})
    np.testing.assert_allclose(no_mesh.array, grasps.array[::-1])  # no mesh: scores unchanged


def test_a_grasp_whose_pads_would_close_on_a_sloping_surface_is_dropped_for_want_of_friction(scene):
    import trimesh

    obs, c, top = scene
    T_cw = invert_transform(camera_pose(obs))
    base = np.array([c[0] + 0.25, c[1], 0.0])  # a predicted low cone on the free table beside the object: its flank's
    # normal is atan(5 / 3) = 59° from the horizontal closing axis, so the pads need μ = 5 / 3 there

    def dense(mesh):  # as dense as a decoded mesh: 3 mm edges
        return trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=0.003))

    cone = dense(trimesh.creation.cone(0.05, 0.03, sections=64))
    cone_cam = PredictedMesh((cone.vertices + base) @ T_cw[:3, :3].T + T_cw[:3, 3], np.asarray(cone.faces))
    flat = dense(trimesh.creation.box((0.04, 0.04, 0.06)))  # ... and a box with faces square to the closing axis
    box_base = np.array([c[0] + 0.25, c[1] + 0.2, 0.03])
    box_cam = PredictedMesh((flat.vertices + box_base) @ T_cw[:3, :3].T + T_cw[:3, 3], np.asarray(flat.faces))
    on_cone = (R_DOWN, base + [0.0, 0.0, 0.03], 0.02)
    on_box = (R_DOWN, box_base + [0.0, 0.0, 0.01], 0.04)
    grasps = _rows(obs, [on_cone, on_box])
    ids = np.array([0, 1])
    grasps = GraspGroup(np.column_stack([grasps.array[:, :16], ids]))
    meshes = {1: cone_cam, 2: box_cam}
    config = dataclasses.replace(AS_PROPOSED, meshes=False, contact_mu=PAD_FRICTION)  # the contact test alone
    assert ApproachFilterConfig().contact_mu is None  # (off by default)
    out = ApproachFilter(Fixed(grasps, meshes=meshes), config, FLOATING)(obs)
    np.testing.assert_allclose(out.grasps.array, grasps.array[1:])  # the flank needs μ ≈ 1.7 > the pads' 1
    assert ApproachFilter(Fixed(grasps, meshes=meshes), dataclasses.replace(config, contact_mu=2.0), FLOATING
                          )(obs).grasps.array.shape == (2, 17)
    none = ApproachFilter(Fixed(grasps[:1], meshes=meshes), config, FLOATING)(obs)
    assert len(none.grasps) == 0 and "1 need more friction than the pads have" in none.reasons[0]
    kept = ApproachFilter(Fixed(grasps, meshes=meshes), dataclasses.replace(config, contact_drop=False), FLOATING)(obs)
    np.testing.assert_allclose(kept.grasps.array[:, 1:], grasps.array[::-1, 1:])  # the cone's grasp goes last
    assert kept.grasps.scores[1] < kept.grasps.scores[0]
