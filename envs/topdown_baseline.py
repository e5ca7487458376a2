"""The top-down baseline: a vertical grasp across the narrow side of the highest object.

:func:`highest_object_grasp` reads ``info["objects"]`` (true poses) and the scene's assets, so it needs
no perception; :func:`mask_grasp` does the same from an observation's depth and mask. Sanity baselines
for the protocol and the speed benchmark, not grasp planners: they ignore neighbours and tilts. (The
benchmark's ground-truth ceiling is the ``oracle`` policy of :mod:`benchmarks.policies.oracle`.)
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any

import gymnasium as gym

import numpy as np

from assets.types import ObjectAsset
from envs.layouts import collision_vertices
from graspfom.grasp import DEFAULT_GRIPPER, GraspGroup, GripperGeometry, invert_transform, transform_points

#: Lowest fingertip height above the table [m]; keeps the fingertips off the table top.
MIN_TIP_HEIGHT = 0.012
#: Deepest reach of the fingertips below the object's top [m].
MAX_REACH = 0.035


def grasp_from_points(points_world: np.ndarray, T_world_cam: np.ndarray,
                      gripper: GripperGeometry = DEFAULT_GRIPPER, depth: float = 0.02,
                      margin: float = 0.02) -> np.ndarray:
    """(17,) grasp row in the camera frame for the object sampled by ``points_world`` (P, 3) [m].

    Approach straight down, closing across the minor principal axis of the points' xy spread; the
    grasp point is the centre of their xy bounding box in those axes. The fingertips reach
    ``min(MAX_REACH, 0.6 · height)`` below the top (never below ``MIN_TIP_HEIGHT``); the width is
    the minor extent plus ``margin``, clipped to the max opening.
    """
    V = np.asarray(points_world, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) < 3:
        raise ValueError(f"points_world must have shape (P >= 3, 3), got {V.shape}")
    mean = V[:, :2].mean(axis=0)
    xy = V[:, :2] - mean
    _, vecs = np.linalg.eigh(xy.T @ xy)
    minor, major = vecs[:, 0], vecs[:, 1]
    a, b = xy @ minor, xy @ major
    centre = mean + minor * 0.5 * (a.max() + a.min()) + major * 0.5 * (b.max() + b.min())
    top, bottom = V[:, 2].max(), V[:, 2].min()
    tip_z = max(top - min(MAX_REACH, 0.6 * (top - bottom)), MIN_TIP_HEIGHT)
    x = np.array([0.0, 0.0, -1.0])
    y = np.array([minor[0], minor[1], 0.0])
    R = np.stack([x, y, np.cross(x, y)], axis=-1)
    t = np.array([centre[0], centre[1], tip_z + depth])
    width = min(float(a.max() - a.min()) + margin, gripper.max_opening)
    group = GraspGroup.from_poses(R, t, width, depths=depth)
    return group.transformed(invert_transform(T_world_cam)).array[0].copy()


def top_down_grasp(asset: ObjectAsset, T_world_obj: np.ndarray, T_world_cam: np.ndarray, **kwargs: Any) -> np.ndarray:
    """:func:`grasp_from_points` on the asset's collision vertices at its true pose (ground truth)."""
    return grasp_from_points(transform_points(T_world_obj, collision_vertices(asset)), T_world_cam, **kwargs)


def highest_object_slot(env: gym.Env, info: Mapping[str, Any], exclude: Collection[int] = ()) -> int:
    """Slot of the highest object still on the table, skipping ``exclude`` while others remain.

    Raises:
        ValueError: no object is left on the table.
    """
    assets = env.unwrapped.scene_assets
    tops = {
        slot: transform_points(obj["T_world_obj"], collision_vertices(assets[slot]))[:, 2].max()
        for slot, obj in info["objects"].items() if obj["on_table"]
    }
    if not tops:
        raise ValueError("highest_object_slot: no object is left on the table")
    preferred = {k: v for k, v in tops.items() if k not in set(exclude)} or tops
    return max(preferred, key=preferred.get)


def highest_object_grasp(env: gym.Env, info: Mapping[str, Any], exclude: Collection[int] = ()) -> np.ndarray:
    """The top-down grasp of :func:`highest_object_slot`'s object (``env`` may be wrapped).

    Pass the slots whose grasps already failed as ``exclude`` to try another object next (the
    grasp of an unchanged scene is the same grasp again).
    """
    base = env.unwrapped
    slot = highest_object_slot(env, info, exclude)
    return top_down_grasp(base.scene_assets[slot], info["objects"][slot]["T_world_obj"], base.T_world_cam)


def mask_grasp(obs: Mapping[str, np.ndarray], min_pixels: int = 30) -> np.ndarray:
    """A perception baseline from one observation: top-down grasp of the highest visible object.

    Back-projects the depth pixels of each mask id into the world (``intrinsics``, ``T_world_cam``)
    and grasps the object whose highest point is highest. Works from the observation alone, so it
    runs in vector envs. With nothing visible it returns a grasp 0.2 m above the workspace centre
    (an ``empty`` attempt).
    """
    depth, mask = obs["depth"], obs["mask"]
    K = np.asarray(obs["intrinsics"], dtype=np.float64)
    T_world_cam = np.asarray(obs["T_world_cam"], dtype=np.float64)
    best, best_top = None, -np.inf
    for k in np.unique(mask[(mask > 0) & (depth > 0)]):
        v, u = np.nonzero((mask == k) & (depth > 0))
        if len(u) < min_pixels:
            continue
        z = depth[v, u].astype(np.float64)
        P_cam = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=1)
        P = transform_points(T_world_cam, P_cam)
        if P[:, 2].max() > best_top:
            best, best_top = P, P[:, 2].max()
    if best is None:
        best = np.array([[0.0, -0.02, 0.2], [0.0, 0.02, 0.2], [0.01, 0.0, 0.2]])
    return grasp_from_points(best, T_world_cam)
