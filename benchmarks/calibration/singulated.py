"""Singulated trials: each object alone on the table, the oracle's best grasps executed from one settled state.

Pose k of an object is episode k of ``GraspFoM-Single-v0`` for that object and the calibration seed (a
random orientation dropped from 5 mm, settled into a stable pose). The oracle ranks its collision-free
label grasps there (:meth:`benchmarks.policies.oracle.OraclePolicy.candidates`); the ``grasps`` best are
executed one by one, each from the same snapshot of the settled scene. Each attempt gives one row; a pose
without any candidate gives one row with outcome ``no_grasp``.

With ``sim_options={"tug": True}`` each attempt runs the tug test after the hold and its row gives both
verdicts: ``outcome`` under the default test (a grasp that kept the object through the hold but lost it to
a tug is a ``success`` there) and ``tug_outcome`` under the stricter one.

Rows are written per object (``objects/<name>.jsonl``, atomically, once the object is done), so an
interrupted calibration resumes with the objects it has not finished.
"""

from __future__ import annotations

import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from graspfom.errors import ConfigError

#: Outcome columns of the per-object table, in order (``no_grasp``: the oracle had no candidate).
OUTCOMES = ("success", "slipped", "empty", "multiple", "collision", "unreachable", "invalid", "no_grasp")
ROBOTS = ("floating", "panda")


@dataclass(frozen=True)
class CalibrationConfig:
    """What a calibration runs (its JSON guards the output folder).

    Attributes:
        object_set: an object-set string (``ycb``, ``ycb:novel``, ``dir:<path>``, ...).
        objects: names to calibrate (default: every object of the set).
        robot: ``floating`` (the hand alone, as label generators use) or ``panda`` (the arm with IK).
        poses: stable poses per object (episodes 0..poses−1 of the Single env).
        grasps: best oracle grasps executed per pose.
        seed: the Single env's seed.
        sim_options: ``SimConfig`` fields (e.g. ``{"tug": True}``, ``{"grip_force": 70}``).
        oracle: oracle overrides (``OracleConfig`` fields, as strings or values).
    """

    object_set: str = "ycb"
    objects: tuple[str, ...] | None = None
    robot: str = "floating"
    poses: int = 5
    grasps: int = 1
    seed: int = 0
    sim_options: Mapping[str, Any] = field(default_factory=dict)
    oracle: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ConfigError(f"CalibrationConfig.robot must be one of {ROBOTS}, got {self.robot!r}")
        for name in ("poses", "grasps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"CalibrationConfig.{name} must be an int >= 1, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"CalibrationConfig.seed must be an int >= 0, got {self.seed!r}")
        if self.objects is not None:
            object.__setattr__(self, "objects", tuple(str(n) for n in self.objects))
        object.__setattr__(self, "sim_options", dict(self.sim_options))
        object.__setattr__(self, "oracle", dict(self.oracle))

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _env(cfg: CalibrationConfig, name: str):
    import gymnasium

    import graspfom  # noqa: F401  (registers the env ids)

    return gymnasium.make("GraspFoM-Single-v0", object_set=cfg.object_set, objects=[name], robot=cfg.robot,
                          sim_options=dict(cfg.sim_options))


def _row(name: str, graspnet_id: int | None, pose: int, rank: int, **kw: Any) -> dict[str, Any]:
    return {"object": name, "graspnet_id": graspnet_id, "pose": pose, "rank": rank, **kw}


def calibrate_object(cfg: CalibrationConfig, name: str) -> list[dict[str, Any]]:
    """The rows of one object (see the module docstring)."""
    from benchmarks.policies import make_policy
    from graspfom.seeding import EpisodeStreams
    from sim.outcome import LOST_IN_TUG

    env = _env(cfg, name)
    rows: list[dict[str, Any]] = []
    try:
        oracle = make_policy("oracle", cfg.oracle, env=env)
        base = env.unwrapped
        for pose in range(cfg.poses):
            env.reset(seed=cfg.seed, options={"episode": pose})
            oracle.reset(EpisodeStreams(cfg.seed, pose).policy)
            asset = base.scene_assets[0]
            sim = base.sim
            cand = oracle.candidates()
            if len(cand.grasps) == 0:
                rows.append(_row(name, asset.graspnet_id, pose, 0, outcome="no_grasp",
                                 reason="; ".join(cand.reasons.values()) or "no candidate", mass=asset.mass))
                continue
            T_obj = sim.object_pose(0)
            com = T_obj[:3, :3] @ asset.com + T_obj[:3, 3]
            snap = sim.snapshot()
            for rank in range(min(cfg.grasps, len(cand.grasps))):
                sim.restore(snap)
                g = cand.grasps[rank]
                centre = g.translations[0] + g.depths[0] * g.approaches[0]
                res = sim.execute(g.array[0], np.eye(4))  # a world-frame row: the identity camera
                det = res.details
                outcome, tug = res.outcome.value, {}
                if sim.config.tug:
                    tug = {"tug_outcome": outcome}
                    if res.outcome.value == "slipped" and res.reason == LOST_IN_TUG:
                        outcome = "success"
                rows.append(_row(
                    name, asset.graspnet_id, pose, rank, outcome=outcome, reason=res.reason, **tug,
                    mu=float(cand.mu[rank]), tilt_deg=math.degrees(float(cand.tilt[rank])),
                    torque_nm=float(cand.torque[rank]), com_offset_mm=1e3 * float(np.linalg.norm(com - centre)),
                    width_mm=1e3 * float(g.widths[0]), depth_mm=1e3 * float(g.depths[0]), mass=asset.mass,
                    opening_mm=1e3 * float(det.get("opening_after_close", float("nan"))),
                    hold_slip_mm=1e3 * float(det.get("hold_slip_m", float("nan"))),
                    hold_rot_deg=float(det.get("hold_rot_deg", float("nan"))),
                    max_rise_m=float(det.get("max_rise", float("nan"))), flipped=bool(res.flipped)))
    finally:
        env.close()
    return rows


def _write_rows(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    from assets.cache import atomic_write_bytes
    from benchmarks.run.records import jsonable

    atomic_write_bytes(path, "".join(json.dumps(jsonable(r)) + "\n" for r in rows).encode())


def _object_names(cfg: CalibrationConfig) -> tuple[str, ...]:
    if cfg.objects is not None:
        return cfg.objects
    from envs.objects import resolve_object_set

    return tuple(resolve_object_set(cfg.object_set).names)


def _work(args: tuple[CalibrationConfig, str, str]) -> str:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cfg, name, path = args
    _write_rows(Path(path), calibrate_object(cfg, name))
    return name


def run_singulated(cfg: CalibrationConfig, out: str | os.PathLike, workers: int = 2,
                   progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Runs (or resumes) the singulated trials of every object into ``out/objects/``; returns all rows.

    Raises:
        ConfigError: ``out`` holds a calibration with another config.
    """
    out = Path(out)
    (out / "objects").mkdir(parents=True, exist_ok=True)
    cfg_path = out / "config.json"
    spec = json.loads(json.dumps(cfg.as_dict()))
    if cfg_path.exists() and json.loads(cfg_path.read_text()) != spec:
        raise ConfigError(f"{out} holds a calibration with another config; use a new --out folder")
    cfg_path.write_text(json.dumps(spec, indent=2, sort_keys=True))
    names = _object_names(cfg)
    paths = {n: out / "objects" / f"{n}.jsonl" for n in names}
    todo = [(cfg, n, str(paths[n])) for n in names if not paths[n].exists()]
    if todo:
        if workers <= 1:
            for job in todo:
                done = _work(job)
                if progress:
                    progress(done)
        else:
            with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
                for done in pool.map(_work, todo):
                    if progress:
                        progress(done)
    rows: list[dict[str, Any]] = []
    for n in names:
        rows.extend(json.loads(line) for line in paths[n].read_text().splitlines() if line.strip())
    return rows
