"""Gymnasium environments of GraspFoM-Bench (registered by ``import graspfom``; see graspfom.registration).

    import gymnasium, graspfom
    env = gymnasium.make("GraspFoM-Clutter-v0", num_objects=5, robot="panda")
"""

from envs.base import GraspEnv
from envs.clutter import ClutterConfig, ClutterEnv
from envs.config import EnvConfig, config_from_kwargs, valid_kwargs
from envs.graspnet_scene import GraspNetSceneConfig, GraspNetSceneEnv
from envs.layouts import PackedParams, PileParams
from envs.objects import convex_asset
from envs.topdown_baseline import (grasp_from_points, highest_object_grasp, highest_object_slot, mask_grasp,
                                   top_down_grasp)
from envs.packed import PackedConfig, PackedEnv
from envs.single import SingleConfig, SingleEnv
from envs.wrappers import RecordAttemptVideo

__all__ = [
    "ClutterConfig",
    "ClutterEnv",
    "EnvConfig",
    "GraspEnv",
    "GraspNetSceneConfig",
    "GraspNetSceneEnv",
    "PackedConfig",
    "PackedEnv",
    "PackedParams",
    "PileParams",
    "RecordAttemptVideo",
    "SingleConfig",
    "SingleEnv",
    "config_from_kwargs",
    "convex_asset",
    "grasp_from_points",
    "mask_grasp",
    "highest_object_grasp",
    "highest_object_slot",
    "top_down_grasp",
    "valid_kwargs",
]
