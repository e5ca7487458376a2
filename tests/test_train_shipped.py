"""The shipped checkpoint loads as documented and its grasps on held-out rendered sim views (seed 1000;
the training views are seed 0) get a better offline AP than the same number of random grasps on the
observed surface (benchmarks.policies "random")."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graspfom.model import DATA_FIELDS, MODEL_PRESETS, load_checkpoint
from graspfom.policy import SHIPPED_CHECKPOINT, GraspFoMPolicy, GraspFoMPolicyConfig

HELD_OUT_SEED = 1000
VIEWS = (0, 1)


def test_shipped_checkpoint_loads_with_its_provenance():
    assert SHIPPED_CHECKPOINT.exists(), f"{SHIPPED_CHECKPOINT} is missing; see assets/data/checkpoints/MODEL_CARD.md"
    assert SHIPPED_CHECKPOINT.stat().st_size < 20 * 2**20
    model, ckpt = load_checkpoint(SHIPPED_CHECKPOINT, expected_config=MODEL_PRESETS["gfom-S"], ignore=DATA_FIELDS)
    assert len(ckpt["data_hash"]) == 64 and ckpt["step"] > 0 and "opt" not in ckpt
    assert torch.isfinite(model.anchors).all() and model.anchors.shape == (MODEL_PRESETS["gfom-S"].num_anchors, 7)
    assert np.isfinite(ckpt["metrics"]["train_total"]) and np.isfinite(ckpt["metrics"]["val_total"])
    card = (SHIPPED_CHECKPOINT.parent / "MODEL_CARD.md").read_text()
    assert ckpt["data_hash"] in card and "python -m graspfom.train" in card


@pytest.fixture(scope="module")
def held_out():
    import gymnasium

    import graspfom  # noqa: F401  (registers the env ids)
    from benchmarks.metrics.ap import EvalObject
    from benchmarks.datagen.train_eval import evaluate_view

    env = gymnasium.make("GraspFoM-Clutter-v0", object_set="ycb:seen", num_objects=5, width=320, height=240,
                         robot="floating")
    policy = GraspFoMPolicy(GraspFoMPolicyConfig(checkpoint=str(SHIPPED_CHECKPOINT), meshes=False))
    cache: dict[str, EvalObject] = {}
    rows = [evaluate_view(env, view, HELD_OUT_SEED, policy, cache) for view in VIEWS]
    env.close()
    return rows


def test_shipped_grasps_beat_random_grasps_on_held_out_views(held_out):
    for r in held_out:
        assert r.n_grasps > 0
    ap = np.mean([r.ap for r in held_out])
    ap_random = np.mean([r.ap_random for r in held_out])
    assert ap > ap_random, (ap, ap_random)


@pytest.fixture(scope="module")
def completion_pair():
    """Held-out views 0–1 answered by the shipped checkpoint with and without the completion-aware NMS test."""
    import gymnasium

    import graspfom  # noqa: F401
    from benchmarks.datagen.train_eval import scene_objects
    from benchmarks.metrics.ap import evaluate_grasps
    from graspfom.seeding import EpisodeStreams

    env = gymnasium.make("GraspFoM-Clutter-v0", object_set="ycb:seen", num_objects=5, width=320, height=240,
                         robot="floating")
    policies = {on: GraspFoMPolicy(GraspFoMPolicyConfig(checkpoint=str(SHIPPED_CHECKPOINT), meshes=True,
                                                        model={"mesh_collision": on})) for on in (True, False)}
    rows, cache = [], {}
    for view in VIEWS:
        obs, info = env.reset(seed=HELD_OUT_SEED, options={"episode": view})
        objs, T_cam_obj, T_cam_world, _ = scene_objects(env, info, obs, cache)
        for on, policy in policies.items():
            policy.reset(EpisodeStreams(HELD_OUT_SEED, view).policy)
            out = policy(obs)
            ev = evaluate_grasps(out.grasps, objs, T_cam_obj, T_cam_world)
            rows.append((on, out, int(ev.collision.sum())))
    env.close()
    return rows, policies[True].predictor.config


def test_completion_aware_nms_keeps_hands_clear_of_every_decoded_mesh(completion_pair):
    from graspfom.grasp.approach_check import approach_collides
    from graspfom.model.infer import completed_obstacles, decoded_surface

    rows, cfg = completion_pair
    hits = {True: 0, False: 0}
    for on, out, _ in rows:
        assert len(out.grasps) > 0 and len(out.meshes) >= 3
        # what the model tests against: every object's decoded surface at the collision level (mesh_collision_level,
        # out.collision_meshes), the target's own hidden back included
        obstacles = completed_obstacles([decoded_surface(out.collision_meshes.get(label, m), cfg.voxel_size)
                                         for label, m in out.meshes.items()])
        hit = approach_collides(obstacles, out.grasps, cfg.hand_open_margin, cfg.hand_pregrasp,
                                min_points=cfg.mesh_collision_points, clearance=-cfg.mesh_collision_tolerance)
        hits[on] += int(hit.sum())
    assert hits[True] == 0
    assert hits[False] > 0  # the observed cloud alone lets such hands through


def test_completion_aware_nms_cuts_graspnet_collisions_on_held_out_views(completion_pair):
    rows, _ = completion_pair
    # graspnetAPI's box hand against the true meshes of every object: the hidden geometry the model completed
    collisions = {on: sum(c for o, _, c in rows if o == on) for on in (True, False)}
    assert collisions[True] < collisions[False], collisions


def _volume(mesh) -> float:
    tri = mesh.vertices[mesh.faces]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def test_a_lower_collision_level_keeps_the_meshes_and_keeps_hands_clear_of_the_wider_surface():
    import gymnasium

    import graspfom  # noqa: F401
    from graspfom.grasp.approach_check import approach_collides
    from graspfom.model.infer import completed_obstacles, decoded_surface
    from graspfom.seeding import EpisodeStreams

    env = gymnasium.make("GraspFoM-Clutter-v0", object_set="ycb:seen", num_objects=5, width=320, height=240,
                         robot="floating")
    obs, _ = env.reset(seed=HELD_OUT_SEED, options={"episode": VIEWS[0]})
    env.close()
    outs = {}
    for level in (0.0, -1.0):
        policy = GraspFoMPolicy(GraspFoMPolicyConfig(checkpoint=str(SHIPPED_CHECKPOINT),
                                                     model={"mesh_collision_level": level}))
        policy.reset(EpisodeStreams(HELD_OUT_SEED, VIEWS[0]).policy)
        outs[level] = policy(obs)
    plain, wide = outs[0.0], outs[-1.0]
    assert plain.collision_meshes == {} and len(wide.meshes) >= 3 and set(wide.collision_meshes) == set(wide.meshes)
    for label, mesh in wide.meshes.items():  # the metrics' meshes are the same; the hand's surface lies around them
        np.testing.assert_array_equal(mesh.vertices, plain.meshes[label].vertices)
        assert _volume(wide.collision_meshes[label]) > 1.05 * _volume(mesh) > 0
    cfg = policy.predictor.config
    obstacles = completed_obstacles([decoded_surface(m, cfg.voxel_size) for m in wide.collision_meshes.values()])
    hit = approach_collides(obstacles, wide.grasps, cfg.hand_open_margin, cfg.hand_pregrasp,
                            min_points=cfg.mesh_collision_points, clearance=-cfg.mesh_collision_tolerance)
    assert len(wide.grasps) > 0 and not hit.any()
    assert approach_collides(obstacles, plain.grasps, cfg.hand_open_margin, cfg.hand_pregrasp,
                             min_points=cfg.mesh_collision_points, clearance=-cfg.mesh_collision_tolerance).any()
