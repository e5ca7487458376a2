"""Producing physics-validated labels (:mod:`assets.physical_labels`): analytic labels run in the simulator.

For one object, in each of ``poses`` seeded stable poses (the object dropped alone on the table, as
``GraspFoM-Single-v0`` drops it): its analytic labels with μ ≤ ``max_mu``
(:func:`graspfom.grasp.annotate.labels_to_grasps`) are moved to the settled pose; those approaching within
``max_tilt_deg`` of straight down whose swept hand stays :data:`TABLE_CLEARANCE` above the table are ranked
as the oracle ranks them (1.1 − μ + ``tilt_weight`` · cos tilt), pose-NMS'd (3 cm, 30°), and the
``per_pose`` best are executed by the floating hand, each from the same settled state, with the strict test
and the tug test (``SimConfig(tug=True)``). A label chosen in several poses keeps one entry with its counts
summed. ``held`` counts attempts that lifted and held the object through the hold, ``tugged`` those that
also kept it through the tug.

Stable poses leave some of an object's sides facing the table or too steep to reach (a cracker box lying
flat offers no grasp from above), but in a pile it may lean on a neighbour with those sides free. So the
labels also keep ``diverse`` grasps spread over the whole object (:func:`diverse_grasps`), untried
(``trials`` 0) unless a pose chose them: the oracle can still grasp such an object, with its analytic
score alone.

    labels = physical_labels(asset)            # shipped for the default set, else cached, else built
    labels.success_rate()                      # (N,) P(success with the tug), Laplace-smoothed
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Callable, Sequence
import warnings

import numpy as np

from assets.physical_labels import PhysicalLabels, load_physical_labels, physical_label_key, save_physical_labels
from assets.types import ObjectAsset
from graspfom.errors import ConfigError
from graspfom.grasp import GraspGroup
from graspfom.grasp.annotate import AnnotatorConfig, labels_to_grasps
from graspfom.grasp.approach_check import approach_below_plane
from graspfom.seeding import EpisodeStreams

#: Distance [m] the swept hand keeps above the table top for a grasp to be executed (the oracle's default).
TABLE_CLEARANCE = 0.001


@dataclass(frozen=True)
class LabelValidation:
    """Attributes:
    per_pose: label grasps executed in each pose (the best after ranking and NMS).
    diverse: label grasps kept spread over the whole object (:func:`diverse_grasps`), tried or not.
    poses: stable poses per object.
    seed: seed of the poses (``EpisodeStreams(seed, k).layout`` for pose k, as the Single env draws them).
    max_mu: largest label μ selected.
    max_tilt_deg: largest approach angle from straight down executed [deg].
    tilt_weight: weight of cos(tilt) in the ranking (the oracle's).
    """

    per_pose: int = 32
    diverse: int = 192
    poses: int = 6
    seed: int = 7919
    max_mu: float = 0.4
    max_tilt_deg: float = 50.0
    tilt_weight: float = 0.3

    def __post_init__(self) -> None:
        for name in ("per_pose", "poses", "diverse"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"LabelValidation.{name} must be an int >= 1, got {v!r}")
        if not 0.0 < self.max_mu <= 1.0:
            raise ConfigError(f"LabelValidation.max_mu must be in (0, 1], got {self.max_mu!r}")
        if not 0.0 < self.max_tilt_deg <= 90.0:
            raise ConfigError(f"LabelValidation.max_tilt_deg must be in (0, 90], got {self.max_tilt_deg!r}")

    def key_params(self) -> dict:
        """Everything the labels depend on besides the object and the physics (part of their key)."""
        return {"validation": dataclasses.asdict(self), "annotator": dataclasses.asdict(AnnotatorConfig()),
                "table_clearance": TABLE_CLEARANCE}


def validation_sim_config():
    """The simulator settings labels are validated with: the floating hand and the tug test."""
    from sim import SimConfig

    return SimConfig(robot="floating", tug=True)


def label_key(asset: ObjectAsset, params: LabelValidation) -> str:
    from sim.fingerprint import physics_fingerprint, version_hint

    hint = version_hint()
    if hint:  # warned once per process (warnings' default filter): every shipped label file will miss
        warnings.warn(f"{hint}; the shipped physical labels do not match it and are rebuilt into the cache "
                      "(about 45 minutes for the default set on 2 cores)", stacklevel=2)
    return physical_label_key(asset, params.key_params(), physics_fingerprint(validation_sim_config()))


def _pose_choice(world: GraspGroup, params: LabelValidation, config) -> np.ndarray:
    """Indices into ``world`` of the grasps executed in this pose, best first."""
    cos_tilt = -world.approaches[:, 2]
    ok = cos_tilt >= np.cos(np.deg2rad(params.max_tilt_deg))
    ok[ok] = ~approach_below_plane(world[ok], config.width_margin, config.pregrasp_distance,
                                   clearance=TABLE_CLEARANCE)
    idx = np.nonzero(ok)[0]
    if idx.size == 0:
        return idx
    ranked = world[idx].with_scores(world.scores[idx] + params.tilt_weight * cos_tilt[idx])
    return idx[ranked.nms_indices()[: params.per_pose]]


def diverse_grasps(grasps: GraspGroup, count: int, seed: int) -> np.ndarray:
    """Indices of ``count`` grasps spread over the object: pose-NMS (3 cm, 30°) of ``grasps`` best score first,
    equal scores in a seeded random order (the label order runs along the object, so NMS in that order
    would keep grasps of one end first)."""
    shuffle = np.random.default_rng(seed).permutation(len(grasps))
    order = np.lexsort((shuffle, -grasps.scores))
    return order[grasps[order].nms_indices()[:count]]


def validate_object(asset: ObjectAsset, params: LabelValidation | None = None,
                    progress: Callable[[int, int], None] | None = None) -> PhysicalLabels:
    """Runs the validation of ``asset`` (uncached; see :func:`physical_labels`)."""
    from assets.sdf import object_grasp_labels
    from envs.layouts import single_layout
    from sim import Outcome, Simulator
    from sim.outcome import LOST_IN_TUG

    params = params or LabelValidation()
    config = validation_sim_config()
    dense = labels_to_grasps(object_grasp_labels(asset, progress=False), max_mu=params.max_mu)
    counts: dict[int, np.ndarray] = {}  # dense label index -> (trials, held, tugged)
    for pose in range(params.poses):
        sim = Simulator([asset], [single_layout(asset, EpisodeStreams(params.seed, pose).layout)], config)
        try:
            sim.settle(max_time=2.0)
            world = dense.transformed(sim.object_pose(0))
            snap = sim.snapshot()
            for i in _pose_choice(world, params, config):
                sim.restore(snap)
                res = sim.execute(world.array[i], np.eye(4))
                success = res.outcome is Outcome.SUCCESS
                held = success or (res.outcome is Outcome.SLIPPED and res.reason == LOST_IN_TUG)
                counts.setdefault(int(i), np.zeros(3, np.int32))[:] += (1, int(held), int(success))
        finally:
            sim.close()
        if progress is not None:
            progress(pose + 1, params.poses)
    spread = diverse_grasps(dense, params.diverse, params.seed)
    order = np.array(sorted(set(counts) | {int(i) for i in spread}), dtype=np.int64)
    table = np.array([counts.get(int(i), np.zeros(3, np.int32)) for i in order], dtype=np.int32).reshape(-1, 3)
    return PhysicalLabels(dense[order], table[:, 0], table[:, 1], table[:, 2], label_key(asset, params))


def physical_labels(asset: ObjectAsset, params: LabelValidation | None = None,
                    build: bool = True) -> PhysicalLabels | None:
    """The physical labels of ``asset``: shipped, else cached, else validated now and cached (``build``)."""
    params = params or LabelValidation()
    found = load_physical_labels(asset, label_key(asset, params))
    if found is not None or not build:
        return found
    labels = validate_object(asset, params)
    save_physical_labels(labels)
    return labels


def _build_one(args: tuple[str, str, LabelValidation]) -> tuple[str, int, int]:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from envs.objects import resolve_object_set

    object_set, name, params = args
    labels = physical_labels(resolve_object_set(object_set).get(name), params)
    return name, len(labels.grasps), int(labels.tugged.sum())


def build_set(object_set: str, names: Sequence[str] | None = None, params: LabelValidation | None = None,
              workers: int = 1, progress: Callable[[str, int, int], None] | None = None) -> None:
    """Builds (or finds) the physical labels of every object of ``object_set`` (or of ``names``), one object per
    process; ``progress(name, grasps, tug successes)`` after each."""
    from envs.objects import resolve_object_set

    params = params or LabelValidation()
    jobs = [(object_set, n, params) for n in (names or resolve_object_set(object_set).names)]
    if workers <= 1:
        done = map(_build_one, jobs)
        for item in done:
            if progress:
                progress(*item)
        return
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        for item in pool.map(_build_one, jobs):
            if progress:
                progress(*item)


def ship_set(object_set: str, dest: str | Path, params: LabelValidation | None = None) -> list[Path]:
    """Copies the labels of every object of ``object_set`` (built or cached) to ``dest/<name>.npz``, stamped
    with their keys; returns the files written. Building must have run (``build_set``)."""
    from envs.objects import resolve_object_set

    params = params or LabelValidation()
    pool = resolve_object_set(object_set)
    out = []
    for name in pool.names:
        labels = physical_labels(pool.get(name), params, build=False)
        if labels is None:
            raise FileNotFoundError(f"object {name!r}: no physical labels built for the current physics and "
                                    f"parameters; run `graspfom-bench physical-labels --object-set {object_set}` first")
        out.append(save_physical_labels(labels, path=Path(dest) / f"{name}.npz"))
    return out
