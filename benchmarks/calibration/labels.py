"""Producing physics-validated labels (:mod:`assets.physical_labels`): analytic labels run in the simulator.

For one object: its analytic labels with μ ≤ ``max_mu`` (:func:`graspfom.grasp.annotate.labels_to_grasps`),
pose-NMS'd in the object frame (3 cm, 30°, best μ first), and the ``grasps`` best of them are the selection.
The object is dropped alone on the table in ``poses`` seeded stable poses (as ``GraspFoM-Single-v0``
does); in each, every selected grasp whose approach is within ``max_tilt_deg`` of straight down and whose
swept hand clears the table is executed by the floating hand from the same settled state, with the strict
test and the tug test (``SimConfig(tug=True)``). ``held`` counts attempts that lifted and held the object
through the hold, ``tugged`` those that also kept it through the tug.

    labels = physical_labels(asset)            # cached; shipped for the default set
    labels.success_rate()                      # (N,) P(success), Laplace-smoothed
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from assets.physical_labels import PhysicalLabels, load_physical_labels, physical_label_key, save_physical_labels
from assets.types import ObjectAsset
from graspfom.errors import ConfigError
from graspfom.grasp import GraspGroup
from graspfom.grasp.annotate import labels_to_grasps
from graspfom.grasp.approach_check import approach_below_plane
from graspfom.seeding import EpisodeStreams

#: Distance [m] the swept hand keeps above the table top for a grasp to be executed (the oracle's default).
TABLE_CLEARANCE = 0.001
#: Reason of a ``slipped`` attempt that lost the object only in the tug test (it held through the hold).
LOST_IN_TUG = "lost during tug"


@dataclass(frozen=True)
class LabelValidation:
    """Attributes:
    grasps: label grasps validated per object (after NMS, best μ first).
    poses: stable poses each grasp is tried in.
    seed: seed of the poses (``EpisodeStreams(seed, k).layout`` for pose k, as the Single env draws them).
    max_mu: largest label μ selected.
    max_tilt_deg: largest approach angle from straight down executed [deg].
    """

    grasps: int = 96
    poses: int = 4
    seed: int = 7919
    max_mu: float = 0.4
    max_tilt_deg: float = 50.0

    def __post_init__(self) -> None:
        for name in ("grasps", "poses"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"LabelValidation.{name} must be an int >= 1, got {v!r}")
        if not 0.0 < self.max_mu <= 1.0:
            raise ConfigError(f"LabelValidation.max_mu must be in (0, 1], got {self.max_mu!r}")
        if not 0.0 < self.max_tilt_deg <= 90.0:
            raise ConfigError(f"LabelValidation.max_tilt_deg must be in (0, 90], got {self.max_tilt_deg!r}")


def _sim_config():
    from sim import SimConfig

    return SimConfig(robot="floating", tug=True)


def selected_grasps(asset: ObjectAsset, params: LabelValidation) -> GraspGroup:
    """The object-frame label grasps a validation executes (module docstring)."""
    from assets.sdf import object_grasp_labels

    grasps = labels_to_grasps(object_grasp_labels(asset, progress=False), max_mu=params.max_mu)
    return grasps[grasps.nms_indices()[: params.grasps]]


def validate_object(asset: ObjectAsset, params: LabelValidation | None = None,
                    progress: Callable[[int, int], None] | None = None) -> PhysicalLabels:
    """Runs the validation of ``asset`` (uncached; see :func:`physical_labels`)."""
    from envs.layouts import single_layout
    from sim import Outcome, Simulator
    from sim.fingerprint import physics_fingerprint

    params = params or LabelValidation()
    config = _sim_config()
    key = physical_label_key(asset, dataclasses.asdict(params), physics_fingerprint(config))
    grasps = selected_grasps(asset, params)
    n = len(grasps)
    trials, held, tugged = np.zeros(n, np.int32), np.zeros(n, np.int32), np.zeros(n, np.int32)
    cos_max = np.cos(np.deg2rad(params.max_tilt_deg))
    for pose in range(params.poses):
        T0 = single_layout(asset, EpisodeStreams(params.seed, pose).layout)
        sim = Simulator([asset], [T0], config)
        try:
            sim.settle(max_time=2.0)
            T = sim.object_pose(0)
            world = grasps.transformed(T)
            ok = -world.approaches[:, 2] >= cos_max
            ok &= ~approach_below_plane(world, config.width_margin, config.pregrasp_distance,
                                        clearance=TABLE_CLEARANCE)
            snap = sim.snapshot()
            for i in np.nonzero(ok)[0]:
                sim.restore(snap)
                res = sim.execute(world.array[i], np.eye(4))
                trials[i] += 1
                success = res.outcome is Outcome.SUCCESS
                held[i] += int(success or (res.outcome is Outcome.SLIPPED and res.reason == LOST_IN_TUG))
                tugged[i] += int(success)
            if progress is not None:
                progress(pose + 1, params.poses)
        finally:
            sim.close()
    return PhysicalLabels(grasps, trials, held, tugged, key)


def physical_labels(asset: ObjectAsset, params: LabelValidation | None = None,
                    build: bool = True) -> PhysicalLabels | None:
    """The physical labels of ``asset``: shipped, else cached, else validated now and cached (``build``)."""
    from sim.fingerprint import physics_fingerprint

    params = params or LabelValidation()
    key = physical_label_key(asset, dataclasses.asdict(params), physics_fingerprint(_sim_config()))
    found = load_physical_labels(asset, key)
    if found is not None or not build:
        return found
    labels = validate_object(asset, params)
    save_physical_labels(labels)
    return labels

