"""Gymnasium ids of GraspFoM-Bench, registered with *string* entry points (nothing heavy imported).

    import graspfom                      # calls register_envs()
    env = gymnasium.make("GraspFoM-Clutter-v0", num_objects=5, robot="panda")

Keyword arguments every id accepts (``envs.config.EnvConfig``; unknown names raise with this list):

    object_set="ycb"             set string of ``assets.load_object_set`` or a list of ObjectAsset
    objects=None                 exact object names (no sampling); None samples ``num_objects``
    num_objects=5                objects per scene (Single-v0: 1)
    robot="panda"                "panda" (7-DoF arm, IK) or "floating" (hand only, VGN/GIGA style)
    width=640, height=360        camera resolution [px] (intrinsics scaled from 640×360)
    T_world_cam=None             (4, 4) OpenCV camera pose; None = the sim's default view
    depth_noise=None             None, sim.DepthNoise or (sigma_m, dropout)
    render_width=640, render_height=480   third-person render() size [px]
    max_consecutive_failures=2   VGN rule: truncate after this many failures in a row
    max_attempts=None            truncate after this many attempts (None: no cap)
    workspace_size=0.30          workspace square [m]; objects leaving it count as lost
    settle_time=2.0              longest settle [s of sim time]
    sim_options={}               extra sim.SimConfig fields (lift_height, hold_time, shake, tug, grip_force, ...)
    scene_cache=True             restore settled scenes from the cache (identical rows; False settles each time)
    config=None                  a ready config instance (kwargs override its fields)
    render_mode=None             "rgb_array" or "rgb_array_list" (frames of the whole last attempt)

Per id: Clutter-v0 adds ``pile`` (envs.layouts.PileParams); Packed-v0 adds ``packed``
(envs.layouts.PackedParams); GraspNetScene-v0 adds ``graspnet_root`` (required), ``scene_id`` (0–189),
``ann_id`` (0–255), ``camera`` ("realsense" | "kinect"), ``recentre`` (True).
"""

from __future__ import annotations

#: id → (entry point, one-line description). A published id never changes behaviour; a change gets v1.
ENV_IDS: dict[str, tuple[str, str]] = {
    "GraspFoM-Clutter-v0": ("envs.clutter:ClutterEnv", "pile of N objects dropped into a box (VGN/GIGA pile)"),
    "GraspFoM-Packed-v0": ("envs.packed:PackedEnv", "N upright objects packed without overlap (VGN/GIGA packed)"),
    "GraspFoM-Single-v0": ("envs.single:SingleEnv", "one object in a random stable pose"),
    "GraspFoM-GraspNetScene-v0": (
        "envs.graspnet_scene:GraspNetSceneEnv",
        "a GraspNet-1B scene at its annotated poses, seen from the dataset's camera",
    ),
}


def register_envs() -> list[str]:
    """Registers every id in :data:`ENV_IDS` with Gymnasium; idempotent (already registered ids are kept).

    Returns the ids registered. Imports ``gymnasium`` only (cheap); the env modules load at ``make``.
    """
    import gymnasium

    for env_id, (entry_point, _) in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, nondeterministic=False)
    return list(ENV_IDS)
