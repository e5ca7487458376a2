"""Approach filter: drop proposed grasps the arm cannot carry out — approached from too low an angle, or
with a hand that would sweep through the observed scene on its way in.

A policy's ranked list says where to grasp; the attempt then moves the physical hand (fingers open to
width + ``SimConfig.width_margin``, palm, wrist) in a straight line from ``SimConfig.pregrasp_distance``
back. A grasp whose fingers close around an object can still be unexecutable because that line runs
through a neighbour or the table, which the env reports as ``collision``, or approach so far from
vertical that the arm standing beside the table cannot reach the pose above it (``unreachable``). This
wrapper first drops grasps whose approach is more than ``max_tilt_deg`` from world −z
(:data:`MAX_APPROACH_TILT_DEG`, which the oracle uses too), then tests the ``candidates`` best of the
rest against the observed point cloud of the whole scene (every valid depth pixel, table included,
voxel-downsampled) with :func:`graspfom.grasp.sweep.hand_sweep_hits` and keeps the order of the
survivors. It sees only what the camera sees (surfaces hidden behind objects are not
tested). When no candidate survives, the policy's own list is returned unchanged, so the attempt is
still made with its best grasp, and ``reasons[0]`` says so.

``sweep_filter=off`` on the command line evaluates a policy's raw ranking.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from benchmarks.overrides import FALSE_WORDS, TRUE_WORDS
from graspfom.grasp.sweep import hand_sweep_hits
from graspfom.observation import scene_points, voxel_first
from graspfom.policy import Policy, PolicyOutput
from sim import SimConfig


#: Largest angle between an approach and world −z that the arm beside the table reaches reliably [deg]
#: (beyond it most of GraspFoM's attempts fail as unreachable at the pose above the pre-grasp).
MAX_APPROACH_TILT_DEG = 50.0


@dataclass(frozen=True)
class ApproachFilterConfig:
    """Attributes:
    max_tilt_deg: largest angle between a grasp's approach and world −z [deg]; None keeps every angle.
    candidates: best grasps of the policy's list that are tested (the rest are dropped when any survives).
    min_points: observed points inside the swept hand that make a grasp collide (depth noise tolerance).
    voxel: voxel size of the downsampled scene cloud [m].
    stride: pixel stride of the back-projected depth image.
    """

    max_tilt_deg: float | None = MAX_APPROACH_TILT_DEG
    candidates: int = 64
    min_points: int = 3
    voxel: float = 0.004
    stride: int = 2

    def __post_init__(self) -> None:
        for name in ("candidates", "min_points", "stride"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"ApproachFilterConfig.{name} must be an int >= 1, got {v!r}")
        if self.max_tilt_deg is not None and not 0.0 < float(self.max_tilt_deg) <= 180.0:
            raise ValueError(f"ApproachFilterConfig.max_tilt_deg must be in (0, 180] or None, got {self.max_tilt_deg!r}")
        if not 0.0 < float(self.voxel) <= 0.05:
            raise ValueError(f"ApproachFilterConfig.voxel must be in (0, 0.05] m, got {self.voxel!r}")


class ApproachFiltered:
    """Wraps a policy: same name, meshes and reasons; its grasps filtered as this module describes."""

    def __init__(self, inner: Policy, config: ApproachFilterConfig | None = None,
                 sim_config: SimConfig | None = None) -> None:
        self.inner = inner
        self.name = inner.name
        self.config = config or ApproachFilterConfig()
        sim_config = sim_config or SimConfig()  # the margins the attempt will use
        self._open_margin, self._pregrasp = sim_config.width_margin, sim_config.pregrasp_distance

    def reset(self, rng: np.random.Generator) -> None:
        self.inner.reset(rng)

    def __call__(self, obs: Mapping[str, np.ndarray]) -> PolicyOutput:
        out = self.inner(obs)
        if len(out.grasps) == 0:
            return out
        t0 = time.perf_counter()
        cfg = self.config
        grasps = out.grasps
        if cfg.max_tilt_deg is not None:
            down = -(grasps.approaches @ np.asarray(obs["T_world_cam"], dtype=np.float64)[:3, :3].T)[:, 2]
            grasps = grasps[down >= np.cos(np.deg2rad(cfg.max_tilt_deg))]
        head = grasps[: cfg.candidates]
        kept = head
        if len(head):  # the scene cloud is only needed when some grasp passed the tilt limit
            cloud = scene_points(obs, stride=cfg.stride)
            cloud = cloud[voxel_first(cloud, cfg.voxel)]
            kept = head[~hand_sweep_hits(cloud, head, self._open_margin, self._pregrasp, min_points=cfg.min_points)]
        timings = dict(out.timings, approach_filter=time.perf_counter() - t0)
        if len(kept):
            return replace(out, grasps=kept, timings=timings)
        why = (f"all {len(head)} tested grasps sweep through the observed scene" if len(head)
               else f"none of the {len(out.grasps)} grasps approaches within {cfg.max_tilt_deg}° of vertical")
        reasons = dict(out.reasons)
        reasons[0] = f"approach filter: {why}; the unfiltered list is kept"
        return replace(out, reasons=reasons, timings=timings)


def split_filter_override(overrides: Mapping[str, str | bool]) -> tuple[dict, bool]:
    """(the other overrides, whether the approach filter is on) from a policy's ``sweep_filter=on|off``."""
    rest = dict(overrides)
    value = rest.pop("sweep_filter", True)
    if isinstance(value, bool):
        return rest, value
    text = str(value).strip().lower()
    if text in TRUE_WORDS:
        return rest, True
    if text in FALSE_WORDS:
        return rest, False
    raise ValueError(f"sweep_filter must be on or off, got {value!r}")
