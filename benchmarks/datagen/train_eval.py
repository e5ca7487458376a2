"""Validation of a GraspFoM checkpoint on held-out rendered sim views: offline AP vs the random baseline,
and reconstruction metrics of the predicted meshes.

    python -m benchmarks.datagen.train_eval --checkpoint assets/data/checkpoints/graspfom-S.pt --views 8 --seed 1000

View k is episode k of ``--seed`` in ``GraspFoM-Clutter-v0`` (default camera). Per view, the GraspFoM
policy (:class:`graspfom.policy.GraspFoMPolicy`, 50 grasps) and the random policy (the same number of
grasps on the observed surface, :mod:`benchmarks.policies.random_policy`) are scored with
:func:`benchmarks.metrics.ap.evaluate_grasps` against the objects on the table (their meshes + SDFs,
``T_cam_obj``, the table top as ``T_cam_table``). Each predicted mesh is compared with its object's true
mesh (:func:`benchmarks.metrics.recon.recon_metrics`, camera frame). Prints one JSON line per view and
a summary; seeds other than the training seed give views the model never saw.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from typing import Any, Mapping

import gymnasium as gym
import numpy as np

from benchmarks.metrics.ap import APResult, EvalObject, evaluate_grasps
from benchmarks.metrics.recon import recon_metrics
from benchmarks.policies import make_policy
from graspfom.grasp import invert_transform
from graspfom.observation import camera_pose
from graspfom.policy import GraspFoMPolicy, GraspFoMPolicyConfig
from graspfom.seeding import EpisodeStreams


@dataclass(frozen=True)
class ViewEval:
    """Attributes: view, ap / ap_random (fractions), n_grasps of the model, recon: list of per-object dicts."""

    view: int
    ap: float
    ap_random: float
    ap08: float
    ap04: float
    n_grasps: int
    recon: list[dict[str, float]]


def scene_objects(env: gym.Env, info: Mapping[str, Any], obs: Mapping[str, np.ndarray], cache: dict[str, EvalObject]
                  ) -> tuple[list[EvalObject], np.ndarray, np.ndarray, list[int]]:
    """EvalObjects, (n, 4, 4) T_cam_obj and T_cam_world of the on-table objects, and their slots."""
    T_cam_world = invert_transform(camera_pose(obs))
    assets = env.unwrapped.scene_assets
    objs, poses, slots = [], [], []
    for slot, meta in sorted(info["objects"].items()):
        if not meta.get("on_table", False):
            continue
        a = assets[slot]
        if a.name not in cache:
            cache[a.name] = EvalObject.from_asset(a)
        objs.append(cache[a.name])
        poses.append(T_cam_world @ np.asarray(meta["T_world_obj"], dtype=np.float64))
        slots.append(slot)
    return objs, np.asarray(poses), T_cam_world, slots


def evaluate_view(env: gym.Env, view: int, seed: int, model: GraspFoMPolicy, cache: dict[str, EvalObject]) -> ViewEval:
    """Renders episode ``view`` of ``seed`` and scores the model and the random baseline on it."""
    obs, info = env.reset(seed=seed, options={"episode": view})
    objs, T_cam_obj, T_cam_world, slots = scene_objects(env, info, obs, cache)
    model.reset(EpisodeStreams(seed, view).policy)
    out = model(obs)
    baseline = make_policy("random", {"num_grasps": str(max(len(out.grasps), 1))})
    baseline.reset(np.random.default_rng([seed, view, 1]))
    rand = baseline(obs)
    ev = evaluate_grasps(out.grasps, objs, T_cam_obj, T_cam_world)
    ev_rand = evaluate_grasps(rand.grasps, objs, T_cam_obj, T_cam_world)
    recon = []
    assets = env.unwrapped.scene_assets
    for label, mesh in out.meshes.items():
        slot = label - 1
        if slot in slots:
            a = assets[slot]
            r = recon_metrics(mesh.vertices, mesh.faces, a.visual.vertices, a.visual.faces, T_cam_obj[slots.index(slot)])
            recon.append({"name": a.name, **r.as_dict()})
    res, res_rand = APResult.from_precisions(ev.precision), APResult.from_precisions(ev_rand.precision)
    return ViewEval(view, res.ap, res_rand.ap, res.ap08, res.ap04, len(out.grasps), recon)


def evaluate_checkpoint(checkpoint: str | None, object_set: str = "ycb:seen", views: int = 8, seed: int = 1000,
                        num_objects: int = 5, width: int = 320, height: int = 240,
                        verbose: bool = True) -> dict[str, Any]:
    """Mean AP (×100) of the model and the random baseline and mean recon metrics over ``views`` views."""
    import gymnasium

    import graspfom  # noqa: F401

    env = gymnasium.make("GraspFoM-Clutter-v0", object_set=object_set, num_objects=num_objects, width=width,
                         height=height, robot="floating")
    model = GraspFoMPolicy(GraspFoMPolicyConfig(checkpoint=checkpoint, meshes=True))
    cache: dict[str, EvalObject] = {}
    rows = []
    for k in range(views):
        r = evaluate_view(env, k, seed, model, cache)
        rows.append(r)
        if verbose:
            print(json.dumps({"view": k, "ap": 100 * r.ap, "ap_random": 100 * r.ap_random, "n_grasps": r.n_grasps,
                              "recon": r.recon}), flush=True)
    env.close()
    recon = [x for r in rows for x in r.recon]
    summary = {"object_set": object_set, "seed": seed, "views": views,
               "AP": 100 * float(np.mean([r.ap for r in rows])), "AP0.8": 100 * float(np.mean([r.ap08 for r in rows])),
               "AP0.4": 100 * float(np.mean([r.ap04 for r in rows])),
               "AP_random": 100 * float(np.mean([r.ap_random for r in rows])),
               "views_model_beats_random": int(sum(r.ap > r.ap_random for r in rows)),
               "recon_objects": len(recon)}
    for key in ("cd_mm", "f1", "nc"):
        summary[key] = float(np.mean([x[key] for x in recon])) if recon else float("nan")
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.datagen.train_eval", description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", default=None, help="checkpoint path (default: the shipped one)")
    parser.add_argument("--object-set", default="ycb:seen")
    parser.add_argument("--views", type=int, default=8)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--num-objects", type=int, default=5)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    args = parser.parse_args(argv)
    summary = evaluate_checkpoint(args.checkpoint, args.object_set, args.views, args.seed, args.num_objects,
                                  args.width, args.height)
    print(json.dumps({"summary": summary}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
