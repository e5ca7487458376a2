"""Offline metrics of one closed-loop observation, logged next to its physical outcome.

For the policy's full ranked list: GraspNet AP / AP_0.8 / AP_0.4 against the scene's ground truth
(objects still in the scene, their SDFs, the table at world z = 0), exactly as graspnetAPI scores a
GraspNet-1B image. For each predicted mesh: Chamfer-L1 [mm], F1@10 mm and normal consistency (×100)
against the object's true mesh, in the camera frame, averaged over the objects with a mesh.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np

from assets.types import ObjectAsset
from benchmarks.metrics import APResult, EvalObject, ReconConfig, evaluate_grasps, recon_metrics
from benchmarks.run.episode import MetricsFn
from graspfom.grasp import invert_transform
from graspfom.observation import camera_pose
from graspfom.policy import PolicyOutput


def observation_metrics(obs: Mapping[str, np.ndarray], out: PolicyOutput, objects: Mapping[int, Mapping[str, Any]],
                        assets: tuple[ObjectAsset, ...], eval_objects: Callable[[ObjectAsset], EvalObject],
                        recon: ReconConfig | None = None) -> dict[str, float]:
    """AP of ``out.grasps`` and recon metrics of ``out.meshes`` for one observation.

    Args:
        objects: ``info["objects"]`` (slot → name, T_world_obj, removed, ...), the state the observation shows.
        assets: the scene's ObjectAssets by slot.
        eval_objects: asset → :class:`EvalObject` (cached by the caller).
    """
    T_cam_world = invert_transform(camera_pose(obs))
    present = [slot for slot, o in sorted(objects.items()) if not o["removed"]]
    if not present:
        return {}
    ev = evaluate_grasps(out.grasps, [eval_objects(assets[s]) for s in present],
                         np.stack([T_cam_world @ np.asarray(objects[s]["T_world_obj"]) for s in present]),
                         T_cam_world, source="policy output")
    ap = APResult.from_precisions(ev.precision)
    metrics = {"ap": ap.ap, "ap08": ap.ap08, "ap04": ap.ap04}
    scores = []
    h, w = np.asarray(obs["depth"]).shape
    for label, mesh in out.meshes.items():
        slot = label - 1
        if slot not in present or mesh.is_empty:
            continue
        asset = assets[slot]
        T_cam_obj = T_cam_world @ np.asarray(objects[slot]["T_world_obj"])
        scores.append(recon_metrics(mesh.vertices, mesh.faces, asset.visual.vertices, asset.visual.faces,
                                    T_cam_obj, recon, K=obs["intrinsics"], image_size=(w, h)).as_dict())
    if scores:
        for key in ("cd_mm", "f1", "nc"):
            metrics[key] = float(np.mean([s[key] for s in scores]))
    return metrics


def make_metrics_fn(env: gym.Env, recon: ReconConfig | None = None) -> MetricsFn:
    """The per-observation metrics function of a GraspFoM env (reads its ground-truth scene assets)."""
    base = env.unwrapped
    cache: dict[str, EvalObject] = {}

    def eval_object(asset: ObjectAsset) -> EvalObject:
        if asset.name not in cache:
            cache[asset.name] = EvalObject.from_asset(asset)
        return cache[asset.name]

    def metrics(obs: Mapping[str, np.ndarray], out: PolicyOutput, info: Mapping[str, Any]) -> dict[str, float]:
        return observation_metrics(obs, out, info["objects"], base.scene_assets, eval_object, recon)

    return metrics
