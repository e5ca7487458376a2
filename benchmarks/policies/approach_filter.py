"""Approach filter: drop proposed grasps the arm cannot carry out — approached from too low an angle, or
with a hand that would run into the observed scene on its way in.

A policy's ranked list says where to grasp; the attempt then moves the physical hand (fingers open to
width + ``SimConfig.width_margin``, palm, wrist) in a straight line from ``SimConfig.pregrasp_distance``
back — the margins of the env's own ``SimConfig`` (its ``sim_options``), which the filter is built with.
A grasp whose fingers close around an object can still be unexecutable because that line runs through a
neighbour or the table, which the env reports as ``collision``, or approach so far from
vertical that the arm standing beside the table cannot reach the pose above it (``unreachable``). This
wrapper first drops grasps whose approach is more than ``max_tilt_deg`` from world −z
(:data:`MAX_APPROACH_TILT_DEG`, which the oracle uses too), then tests the ``candidates`` best of the
rest against the observed point cloud of the whole scene (every valid depth pixel, table included,
voxel-downsampled) with :func:`graspfom.grasp.approach_check.approach_collides` and keeps the order of the
survivors. It sees only what the camera sees (surfaces hidden behind objects are not
tested). When no candidate survives, the policy's own list is returned unchanged, so the attempt is
still made with its best grasp, and ``reasons[0]`` says so.

On the command line (policy overrides): ``approach_filter=off`` evaluates a policy's raw ranking;
``approach_filter.<field>=value`` sets a field of :class:`ApproachFilterConfig` (``approach_filter.max_tilt_deg=40``,
``approach_filter.max_tilt_deg=none``, ``approach_filter.candidates=32``). ``sweep_filter=on|off`` is the old,
deprecated spelling of ``approach_filter``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from benchmarks.overrides import apply_overrides, parse_switch
from graspfom.grasp.approach_check import approach_collides
from graspfom.observation import scene_points, voxel_first
from graspfom.policy import Policy, PolicyOutput
from graspfom.validation import check_int, check_number
from sim import SimConfig

#: The policy override that switches the filter, and the prefix of the overrides of its config fields.
SWITCH = "approach_filter"
DEPRECATED_SWITCH = "sweep_filter"
FIELD_PREFIX = SWITCH + "."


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
            check_int("ApproachFilterConfig", name, getattr(self, name), minimum=1)
        if self.max_tilt_deg is not None:
            check_number("ApproachFilterConfig", "max_tilt_deg", self.max_tilt_deg, 0.0, 180.0, high_inclusive=True)
        check_number("ApproachFilterConfig", "voxel", self.voxel, 0.0, 0.05, high_inclusive=True)


class ApproachFilter:
    """Wraps a policy: same name, meshes and reasons; its grasps filtered as this module describes.

    Args:
        inner: the policy whose ranked list is filtered.
        config: the filter's settings (default :class:`ApproachFilterConfig`).
        sim_config: the env's ``SimConfig`` (``env.unwrapped.sim_config``): the opening margin and the
            approach distance of its attempts. None: ``SimConfig()`` defaults (an env with other
            ``sim_options`` would then be tested against the wrong hand).
    """

    def __init__(self, inner: Policy, config: ApproachFilterConfig | None = None,
                 sim_config: SimConfig | None = None) -> None:
        self.inner = inner
        self.name = inner.name
        self.config = config or ApproachFilterConfig()
        self.sim_config = sim_config or SimConfig()

    @property
    def open_margin(self) -> float:
        """Opening beyond the grasp width before the approach [m] (``SimConfig.width_margin``)."""
        return self.sim_config.width_margin

    @property
    def pregrasp_distance(self) -> float:
        """Length of the straight approach [m] (``SimConfig.pregrasp_distance``)."""
        return self.sim_config.pregrasp_distance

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
            kept = head[~approach_collides(cloud, head, self.open_margin, self.pregrasp_distance,
                                           min_points=cfg.min_points)]
        timings = dict(out.timings, approach_filter=time.perf_counter() - t0)
        if len(kept):
            return replace(out, grasps=kept, timings=timings)
        why = (f"all {len(head)} tested grasps collide with the observed scene on their approach" if len(head)
               else f"none of the {len(out.grasps)} grasps approaches within {cfg.max_tilt_deg}° of vertical")
        reasons = dict(out.reasons)
        reasons[0] = f"approach filter: {why}; the unfiltered list is kept"
        return replace(out, reasons=reasons, timings=timings)


def split_filter_overrides(overrides: Mapping[str, str | bool]
                           ) -> tuple[dict[str, str | bool], ApproachFilterConfig | None]:
    """(the policy's own overrides, the approach filter's config or None when it is off) from a policy's
    overrides: ``approach_filter=on|off`` (default on; ``sweep_filter`` is the deprecated spelling) and
    ``approach_filter.<field>=value``.

    Raises:
        ConfigError: an on/off value that is neither, or an unknown or bad filter field.
    """
    rest = {k: v for k, v in overrides.items() if not k.startswith(FIELD_PREFIX)}
    fields = {k[len(FIELD_PREFIX):]: v for k, v in overrides.items() if k.startswith(FIELD_PREFIX)}
    enabled = True
    for key in (DEPRECATED_SWITCH, SWITCH):
        if key in rest:
            enabled = parse_switch(key, rest.pop(key))
    config = apply_overrides(ApproachFilterConfig(), fields)
    return rest, (config if enabled else None)
