"""Calibration: the oracle's memory and collision tests, physics-validated labels, a small calibration run."""

import json
import warnings
from dataclasses import replace

import gymnasium
import numpy as np
import pytest

import graspfom  # noqa: F401
from assets.mesh import MESH_KIND
from assets.physics import MASS_KIND
from assets.physical_labels import load_physical_labels
from benchmarks.calibration.labels import LabelValidation, label_key, physical_labels
from benchmarks.calibration.run import run_calibration
from benchmarks.calibration.singulated import OUTCOMES, CalibrationConfig
from benchmarks.policies import make_policy
from benchmarks.policies.oracle import near_grasps
from envs.objects import resolve_object_set
from graspfom.grasp import GraspGroup, invert_transform, look_rotation
from graspfom.grasp.approach_check import approach_below_plane, swept_boxes, swept_lowest_point

CHEAP = ("014_lemon", "044_flat_screwdriver", "004_sugar_box")


def _oracle_env(name: str):
    env = gymnasium.make("GraspFoM-Single-v0", objects=[name], robot="floating", width=320, height=180)
    obs, _ = env.reset(seed=0, options={"episode": 0})
    oracle = make_policy("oracle", env=env)
    oracle.reset(np.random.default_rng(0))
    return env, oracle, obs


def test_shipped_physical_labels_load_without_annotating(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPFOM_CACHE", str(tmp_path))  # an empty cache: only shipped data can answer
    pool = resolve_object_set("ycb")
    tried = 0
    for name in pool.names:
        labels = physical_labels(pool.get(name), build=False)
        assert labels is not None, name
        assert len(labels.grasps) > 0, name
        assert (labels.tugged <= labels.held).all() and (labels.held <= labels.trials).all()
        tried += int(labels.trials.sum() > 0)
    assert tried >= len(pool.names) - 2  # objects with no grasp from above in any stable pose keep untried ones
    # nothing was annotated, validated or cached (the prepared meshes and mass properties of the objects are)
    assert not [p for p in tmp_path.rglob("*.npz") if p.parent.name not in (MESH_KIND, MASS_KIND)]


def test_stale_shipped_labels_are_not_used(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPFOM_CACHE", str(tmp_path))
    asset = resolve_object_set("ycb").get("014_lemon")
    heavier = replace(asset, mass=asset.mass * 2)  # same shipped file, another object
    assert label_key(heavier, LabelValidation()) != label_key(asset, LabelValidation())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert load_physical_labels(heavier, label_key(heavier, LabelValidation())) is None
    assert any("014_lemon" in str(w.message) and "not used" in str(w.message) for w in caught)


def test_oracle_never_repeats_a_grasp_that_failed_on_an_unchanged_object():
    env, oracle, obs = _oracle_env("004_sugar_box")
    try:
        base = env.unwrapped
        first = oracle.candidates()
        assert len(first.grasps) >= 2
        T_obj = base.sim.object_pose(0)
        g1 = invert_transform(T_obj) @ first.grasps.poses[0]
        assert np.allclose(oracle(obs).grasps.transformed(base.T_world_cam).poses[0], first.grasps.poses[0])
        second = oracle.candidates()  # the scene is unchanged since that grasp: it failed
        assert len(second.grasps) >= 1
        again = second.grasps.transformed(invert_transform(T_obj))
        assert not near_grasps(again, g1, 0.01, np.deg2rad(20.0)).any()
        # Once the object moves, the failure no longer bans the grasp: it is still offered, ranked lower.
        T_moved = T_obj.copy()
        T_moved[0, 3] += 0.01
        base.sim.set_object_pose(0, T_moved)
        third = oracle.candidates()
        back = third.grasps.transformed(invert_transform(base.sim.object_pose(0)))
        again = near_grasps(back, g1, 0.003, np.deg2rad(2.0))
        assert again.any() and not again[0]
        assert third.grasps.scores[again].max() < first.grasps.scores[0] - oracle.config.repeat_weight + 1e-6
    finally:
        env.close()


def test_oracle_demotes_a_grasp_whose_object_moved_during_the_failed_attempt():
    env, oracle, obs = _oracle_env("004_sugar_box")
    try:
        base = env.unwrapped
        T_obj = base.sim.object_pose(0)
        g1 = invert_transform(T_obj) @ oracle(obs).grasps.transformed(base.T_world_cam).poses[0]
        T_moved = T_obj.copy()
        T_moved[1, 3] += 0.02  # the attempt pushed it (a slip drops it elsewhere): still on the table
        base.sim.set_object_pose(0, T_moved)
        cand = oracle.candidates()
        back = cand.grasps.transformed(invert_transform(base.sim.object_pose(0)))
        assert not near_grasps(back[:1], g1, 0.01, np.deg2rad(20.0)).any()
        assert near_grasps(back, g1, 0.003, np.deg2rad(2.0)).any()  # demoted, not banned
    finally:
        env.close()


def test_oracle_does_not_repeat_through_its_call_interface():
    env, oracle, obs = _oracle_env("044_flat_screwdriver")
    try:
        a, b = oracle(obs).grasps, oracle(obs).grasps  # no attempt in between: the scene is unchanged
        assert not near_grasps(b[:1], a.poses[0], 0.01, np.deg2rad(20.0)).any()
    finally:
        env.close()


def test_oracle_candidates_clear_the_table_and_report_what_ranked_them():
    env, oracle, _ = _oracle_env("044_flat_screwdriver")
    try:
        cand = oracle.candidates()
        sc = env.unwrapped.sim_config
        low = swept_lowest_point(cand.grasps, sc.width_margin, sc.pregrasp_distance)
        assert (low >= oracle.config.table_clearance - 1e-9).all()
        assert len(cand.mu) == len(cand.tilt) == len(cand.torque) == len(cand.loaded) == len(cand.grasps)
        assert (cand.mu > 0).all() and (cand.mu <= oracle.config.max_mu + 1e-6).all()
        assert (cand.tilt <= oracle.config.max_tilt + 1e-9).all() and (cand.torque >= 0).all()
    finally:
        env.close()


def _grasp(approach, closing, tip, depth=0.02, width=0.04):
    R = look_rotation(approach, closing)
    t = np.asarray(tip, dtype=float) - depth * R[:, 0]
    return GraspGroup.from_poses(R[None], t[None], [width], depths=[depth])


def test_table_plane_test_is_exact_at_the_fingertips_and_for_tilted_hands():
    down = _grasp([0, 0, -1], [1, 0, 0], [0, 0, 0.001])
    assert not approach_below_plane(down, 0.02, 0.1)[0]
    assert approach_below_plane(down, 0.02, 0.1, clearance=0.002)[0]
    assert approach_below_plane(_grasp([0, 0, -1], [1, 0, 0], [0, 0, -0.001]), 0.02, 0.1)[0]
    tilted = _grasp([0.6, 0.0, -0.8], [0.0, 1.0, 0.0], [0.0, 0.0, 0.02])
    corners = []
    for lo, hi in swept_boxes(tilted, 0.02, 0.1):
        for c in np.array(np.meshgrid(*zip(lo[0], hi[0]))).T.reshape(-1, 3):
            corners.append(tilted.rotations[0] @ c + tilted.translations[0])
    assert swept_lowest_point(tilted, 0.02, 0.1)[0] == pytest.approx(min(p[2] for p in corners), abs=1e-12)


def test_a_small_calibration_run_writes_the_per_object_table(tmp_path):
    cfg = CalibrationConfig(objects=CHEAP, poses=2, grasps=1, sim_options={"tug": True})
    md = run_calibration(cfg, tmp_path, workers=1)
    doc = json.loads((tmp_path / "calibration.json").read_text())
    rows = doc["objects"]
    assert [r["object"] for r in rows] == [*CHEAP, "all"]
    for r in rows[:-1]:
        assert r["attempts"] + r["no_grasp"] == 2  # one row per pose
        assert sum(r[o] for o in OUTCOMES if o != "no_grasp") == r["attempts"]
        assert np.isfinite(r["volume_ratio"]) and r["volume_ratio"] > 0 and r["hausdorff_mm"] >= 0
        assert r["tug_success_rate"] <= r["success_rate"] + 1e-9
    assert rows[-1]["attempts"] == sum(r["attempts"] for r in rows[:-1])
    text = md.read_text()
    assert all(name in text for name in CHEAP) and "with tug %" in text
    assert (tmp_path / "calibration.png").stat().st_size > 0
    rerun = run_calibration(cfg, tmp_path, workers=1)  # resumes: nothing is run again
    assert rerun.read_text() == text


def test_oracle_ranks_objects_that_others_rest_on_or_touch_last():
    env = gymnasium.make("GraspFoM-Clutter-v0", width=320, height=180)
    try:
        env.reset(seed=0, options={"episode": 3})  # the mustard bottle carries the banana and the cracker box
        supports = env.unwrapped.sim.supporting_slots()
        assert supports, "this pile has an object resting on another"
        for weight in (0.0, 10.0):
            oracle = make_policy("oracle", {"load_weight": weight}, env=env)
            oracle.reset(np.random.default_rng(0))
            cand = oracle.candidates()
            slots = cand.grasps.object_ids.astype(int)
            assert (cand.loaded == np.array([bool(supports.get(s)) for s in slots])).all()
            if weight:
                assert cand.loaded.any() and not cand.loaded[0]
                assert (np.diff(cand.loaded.astype(int)) >= 0).all()  # every unloaded grasp first
        touches = env.unwrapped.sim.touching_slots()
        oracle = make_policy("oracle", {"contact_weight": 10.0, "load_weight": 0.0}, env=env)
        oracle.reset(np.random.default_rng(0))
        cand = oracle.candidates()
        slots = cand.grasps.object_ids.astype(int)
        assert (cand.touching == np.array([len(touches.get(s, ())) for s in slots])).all()
        assert len(set(cand.touching.tolist())) >= 2 and (np.diff(cand.touching) >= 0).all()  # fewest first
    finally:
        env.close()


def test_oracle_ranks_grasps_too_wide_for_the_opening_margin_last():
    env = gymnasium.make("GraspFoM-Clutter-v0", width=320, height=180)
    try:
        env.reset(seed=0, options={"episode": 0})  # 24 of its 41 candidates are wider than 80 mm
        margin = env.unwrapped.sim_config.width_margin
        for weight in (0.0, 10.0):
            policy = make_policy("oracle", {"tight_weight": weight, "load_weight": 0.0}, env=env)
            policy.reset(np.random.default_rng(0))
            tight = policy.candidates().grasps.widths + margin > 0.10 + 1e-9
            assert tight.any() and not tight.all()
            if weight:
                assert (np.diff(tight.astype(int)) >= 0).all()  # every roomy grasp first
    finally:
        env.close()
