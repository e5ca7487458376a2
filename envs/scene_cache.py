"""Settled-scene cache: the physics state of a laid-out, settled scene, stored so that the second and later
policies run on the same episodes skip the drop and the settling.

An entry is the scene's MuJoCo state after :meth:`envs.base.GraspEnv._settle_scene` (``mjSTATE_INTEGRATION``,
every object awake) plus what settling measured, under ``$GRASPFOM_CACHE/settled_scenes/<key>.npz``. The key
is the sha256 of everything that decides that state: :data:`SCENE_CACHE_VERSION`, the env class, each slot's
object as physics sees it (name, collision hulls, mass, centre of mass, inertia, friction), the initial poses
from the layout, the scene's physics (:func:`sim.fingerprint.physics_fingerprint` and its walls), the settle
parameters and MuJoCo's version. Restoring an entry gives bit-identical observations and rows (tested), so
the cache is on by default; ``scene_cache=False`` turns it off.
"""

from __future__ import annotations

import json
from typing import Mapping, Sequence

import numpy as np

from assets.cache import cache_key, cache_root, load_npz, save_npz
from assets.types import ObjectAsset
from graspfom.errors import CacheError
from sim import SimConfig, Simulator
from sim.simulator import SETTLE_WINDOW, Snapshot

SCENE_CACHE_VERSION = "settled-scene-v1"
KIND = "settled_scenes"


def _asset_part(asset: ObjectAsset) -> np.ndarray:
    hulls = [np.concatenate([p.vertices.ravel(), p.faces.ravel().astype(np.float64)]) for p in asset.collision]
    props = np.concatenate([[asset.mass, asset.friction], asset.com, asset.inertia.ravel()])
    return np.concatenate([props, *hulls])


def scene_key(env_name: str, assets: Sequence[ObjectAsset], poses: Sequence[np.ndarray], physics: str,
              config: SimConfig, settle_time: float) -> str:
    """The key of a scene's settled state (module docstring); ``physics`` is the scene config's fingerprint."""
    import mujoco

    settle = {"settle_time": float(settle_time), "settle_tol": float(config.settle_tol), "window": SETTLE_WINDOW,
              "walls": config.as_dict()["walls"], "sleep": config.sleep, "mujoco": mujoco.__version__}
    return cache_key(SCENE_CACHE_VERSION, env_name, physics, settle, [a.name for a in assets],
                     *[_asset_part(a) for a in assets], np.stack([np.asarray(T, dtype=np.float64) for T in poses]))


def load_settled(key: str, sim: Simulator) -> dict[str, float] | None:
    """Puts ``sim`` in the settled state stored for ``key`` and returns what settling measured, or None (absent
    or unreadable; the caller settles)."""
    path = cache_root() / KIND / f"{key}.npz"
    try:
        data = load_npz(path, key)
    except CacheError:
        return None
    if data is None:
        return None
    snap = sim.snapshot()
    state = np.asarray(data["state"], dtype=np.float64)
    if state.shape != snap.state.shape:
        return None
    sim.restore(Snapshot(state, frozenset(), bool(data["walls"]), None))
    return json.loads(str(data["info"]))


def save_settled(key: str, sim: Simulator, info: Mapping[str, float]) -> None:
    """Stores ``sim``'s current (settled) state and ``info`` (str → float, as JSON) under ``key``."""
    snap = sim.snapshot()
    save_npz(cache_root() / KIND / f"{key}.npz",
             {"state": snap.state, "walls": np.array(snap.walls), "info": np.array(json.dumps(dict(info)))}, key)

