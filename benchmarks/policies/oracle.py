"""Oracle: the best collision-free, reachable grasp from the object's labels at the true poses.

The ceiling every model is compared with. It reads ground truth from the env (object poses, assets and
which object rests on which), never the image: for each object still in the scene it takes its label
grasps — by default the physics-validated labels (:mod:`benchmarks.calibration.labels`: analytic labels
already executed on the object alone, with their physical outcome; shipped for the default set), or every
analytic label (``labels=analytic``) — with force-closure μ ≤ ``max_mu``, moves them to the true pose,
keeps grasps whose approach is within ``max_tilt`` of straight down (what the arm and the overhead camera
reach), tests them best first for collisions of the *physical* hand along its whole approach, fingers
opened by the env's own width margin: against the table top exactly, kept ``table_clearance`` above it
(:func:`graspfom.grasp.approach_check.approach_below_plane`), and against surface samples of every object,
kept ``clearance`` away from them (:func:`graspfom.grasp.approach_check.approach_collides`); and ranks the
survivors (:class:`OracleConfig` documents the weights):

- label quality (1.1 − μ) plus ``tilt_weight`` · cos(tilt);
- plus ``physical_weight`` · the label's physical success probability (0.5 for analytic labels);
- minus ``torque_weight`` · the gravity torque about the closing axis in units of the object's weight
  times 1 cm (an off-centre grasp is held against rotation only by the pads' friction);
- minus ``load_weight`` for an object another object rests on (lifting it lifts both: ``multiple``), and
  ``contact_weight`` for each other object it touches (a neighbour drags on it as it rises: ``slipped``);
- minus ``tight_weight`` for a grasp too wide for the hand to open by the env's whole width margin;
- minus ``repeat_weight`` for a grasp near one that failed on the object earlier (below).

Then the best ``reach_checks`` grasps are checked in order as the env would check them before moving
(:meth:`sim.Simulator.precheck`: the hand's place and the arm's IK at every waypoint); those it would
report ``unreachable`` are dropped until one passes.

Memory within an episode: when the oracle's last top grasp left its object on the table, that grasp
failed. It and grasps near it on that object (:data:`REPEAT_RADIUS`, :data:`REPEAT_ANGLE`, either finger
order; in the object's frame) are never proposed again while the object stays put, and rank
``repeat_weight`` lower for the rest of the episode once it moved (a grasp that slipped once on an object
will likely slip again wherever the object now lies; it stays available when nothing better is left).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import gymnasium as gym

import numpy as np

from assets.types import ObjectAsset
from benchmarks.policies.approach_filter import MAX_APPROACH_TILT_DEG
from benchmarks.policies.repeats import near_grasps
from graspfom.errors import ConfigError
from graspfom.grasp import DEFAULT_GRIPPER, GraspGroup, invert_transform, rotation_angle_between, transform_points
from graspfom.grasp.annotate import labels_to_grasps
from graspfom.grasp.approach_check import approach_below_plane, approach_collides
from graspfom.grasp.lever import gravity_lever
from graspfom.observation import camera_pose
from graspfom.policy import PolicyOutput

GRAVITY = 9.81
LABEL_SOURCES = ("physical", "analytic")
#: A failed grasp bans the grasps of its object within this distance [m] and rotation [rad] of it.
REPEAT_RADIUS = 0.01
REPEAT_ANGLE = float(np.deg2rad(20.0))
#: An object counts as not moved when its pose changed by less than this [m] / [rad].
UNMOVED_POS, UNMOVED_ROT = 1e-3, float(np.deg2rad(1.0))
#: Lever arm [m] of the torque unit: the weight of the object 1 cm off the closing axis.
TORQUE_UNIT_ARM = 0.01


@dataclass(frozen=True)
class OracleConfig:
    """Attributes:
    labels: where the label grasps come from: ``"physical"`` (the object's physics-validated labels,
        :mod:`benchmarks.calibration.labels`: shipped for the default set, built and cached otherwise) or
        ``"analytic"`` (every analytic label, :func:`assets.sdf.object_grasp_labels`; no physical outcome).
    max_mu: largest friction coefficient a label may need.
    max_tilt: largest angle between the approach and world −z [rad].
    candidates: label grasps per object collision-tested in one batch (best first).
    max_batches: batches tested per object at most, until ``max_grasps`` are free.
    tilt_weight: weight of cos(tilt) in the score.
    physical_weight: weight of the label's physical success probability in the score (with the tug test,
        Laplace-smoothed; 0.5 for analytic labels).
    torque_weight: score penalty per unit of gravity torque about the closing axis (the object's weight
        with a 1 cm lever arm), capped at ``max_torque_units`` units.
    max_torque_units: cap of the torque term.
    load_weight: score penalty of an object that another object rests on (lifting it lifts both or drags
        the other along; paired on the 100-episode pile table: see the README's calibration section).
    repeat_weight: score penalty of a grasp near one that failed on its object earlier in the episode,
        after the object moved (module docstring).
    clearance: distance [m] every part of the hand keeps from the objects' surface samples on its way in
        (covers the samples' spacing: MuJoCo collides with the hulls, which the samples only approximate).
    table_clearance: distance [m] the swept hand keeps above the table top (the plane test is exact; this
        covers the hand's tracking lag on its way in).
    surface_samples: points sampled on each object's surface for the collision test.
    max_grasps: length of the returned list.
    contact_weight: score penalty per other object the grasped one touches.
    tight_weight: score penalty of a grasp whose width plus the env's ``width_margin`` exceeds the hand's
        opening (a 99 mm grasp on a 100 mm hand passes its fingers 0.5 mm from the object on the way in).
        Both 0: measured paired on the 100-episode pile table, neither raised success (GSR 83.6 % with
        ``tight_weight=1``, 83.2 % with both, against 84.9 % without).
    avoid_repeats: never propose again a grasp that failed on its unchanged object (module docstring).
    reach_checks: best grasps checked for reachability (IK) at most; 0 skips the check.
    """

    labels: str = "physical"
    max_mu: float = 0.4
    max_tilt: float = float(np.deg2rad(MAX_APPROACH_TILT_DEG))
    candidates: int = 400
    max_batches: int = 8
    tilt_weight: float = 0.3
    physical_weight: float = 1.0
    torque_weight: float = 0.0
    max_torque_units: float = 10.0
    load_weight: float = 1.0
    repeat_weight: float = 1.0
    clearance: float = 0.003
    table_clearance: float = 0.001
    surface_samples: int = 4000
    max_grasps: int = 50
    contact_weight: float = 0.0
    tight_weight: float = 0.0
    avoid_repeats: bool = True
    reach_checks: int = 8

    def __post_init__(self) -> None:
        if self.labels not in LABEL_SOURCES:
            raise ConfigError(f"OracleConfig.labels must be one of {LABEL_SOURCES}, got {self.labels!r}")


@dataclass(frozen=True)
class OracleCandidates:
    """The oracle's ranked, collision-free grasps of one observation (world frame), with what ranked them.

    Attributes:
        grasps: world-frame grasps, best first; ``object_ids`` hold the scene slot.
        mu: the label's friction coefficient. tilt: approach angle from world −z [rad].
        torque: gravity torque about the closing axis through the contact centre [N m].
        loaded: another object rests on the grasped one. touching: other objects in contact with it.
        reasons: slot + 1 → why an object has no candidate.
    """

    grasps: GraspGroup
    mu: np.ndarray
    tilt: np.ndarray
    torque: np.ndarray
    loaded: np.ndarray
    touching: np.ndarray
    reasons: dict[int, str] = field(default_factory=dict)


def gravity_torque(grasps: GraspGroup, com_world: np.ndarray, mass: float) -> np.ndarray:
    """(N,) |torque| [N m] of the object's weight about each grasp's closing axis through its contact centre
    (:func:`graspfom.grasp.lever.gravity_lever` times the weight)."""
    return gravity_lever(grasps, com_world) * mass * GRAVITY


def _same_pose(A: np.ndarray, B: np.ndarray) -> bool:
    return bool(np.linalg.norm(A[:3, 3] - B[:3, 3]) < UNMOVED_POS
                and rotation_angle_between(A[:3, :3], B[:3, :3]) < UNMOVED_ROT)


class OraclePolicy:
    name = "oracle"

    def __init__(self, env: gym.Env | None, config: OracleConfig | None = None) -> None:
        if env is None:
            raise ValueError("the oracle policy reads ground truth and needs the env: make_policy('oracle', env=env)")
        self.env = env.unwrapped
        self.config = config or OracleConfig()
        self.sim_config = self.env.sim_config  # the execution margins the hand will use
        self._labels: dict[str, tuple[GraspGroup, np.ndarray]] = {}
        self._surface: dict[str, np.ndarray] = {}
        self._last: tuple[int, np.ndarray, np.ndarray] | None = None  # slot, T_obj_grasp, T_world_obj
        self._failed: dict[int, tuple[np.ndarray, list[np.ndarray]]] = {}  # slot → (T_world_obj, T_obj_grasp list)
        self._failed_before: dict[int, list[np.ndarray]] = {}  # slot → T_obj_grasp of failures before it moved

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._last = None
        self._failed = {}
        self._failed_before = {}

    def _object_data(self, asset: ObjectAsset) -> tuple[GraspGroup, np.ndarray, np.ndarray]:
        """The object's label grasps (file frame), their physical success probability (0.5 when unknown) and
        its surface samples."""
        if asset.name not in self._labels:
            from assets.sdf import surface_samples

            if self.config.labels == "physical":
                from benchmarks.calibration.labels import physical_labels

                phys = physical_labels(asset)
                keep = (1.1 - phys.grasps.scores) <= self.config.max_mu + 1e-6
                grasps, p = phys.grasps[keep], phys.success_rate()[keep]
            else:
                from assets.sdf import object_grasp_labels

                grasps = labels_to_grasps(object_grasp_labels(asset, progress=False), max_mu=self.config.max_mu)
                p = np.full(len(grasps), 0.5)
            self._labels[asset.name] = (grasps, p)
            self._surface[asset.name] = surface_samples(asset, self.config.surface_samples)
        grasps, p = self._labels[asset.name]
        return grasps, p, self._surface[asset.name]

    def _remember_failure(self, poses: Mapping[int, np.ndarray]) -> None:
        """Books the last top grasp as failed when its object is still on the table: banned while the object
        stays at that pose, demoted once it moved (or when it already moved during the attempt)."""
        for slot in [k for k, (T, _) in self._failed.items() if k not in poses or not _same_pose(T, poses[k])]:
            # the object moved or left: its failures no longer ban, they demote
            self._failed_before.setdefault(slot, []).extend(self._failed.pop(slot)[1])
        if self._last is None or not self.config.avoid_repeats:
            return
        slot, T_obj_grasp, T_then = self._last
        self._last = None
        if slot not in poses:
            return  # lifted (or off the table): nothing to remember
        if _same_pose(T_then, poses[slot]):
            self._failed.setdefault(slot, (poses[slot], []))[1].append(T_obj_grasp)
        else:
            self._failed_before.setdefault(slot, []).append(T_obj_grasp)

    def _not_repeated(self, slot: int, grasps_obj: GraspGroup) -> np.ndarray:
        """(N,) bool: not near a grasp that failed on the object at its current pose."""
        keep = np.ones(len(grasps_obj), dtype=bool)
        for T in self._failed.get(slot, (None, []))[1]:
            keep &= ~near_grasps(grasps_obj, T, REPEAT_RADIUS, REPEAT_ANGLE)
        return keep

    def _failed_earlier(self, slot: int, grasps_obj: GraspGroup) -> np.ndarray:
        """(N,) bool: near a grasp that failed on the object at an earlier pose."""
        near = np.zeros(len(grasps_obj), dtype=bool)
        for T in self._failed_before.get(slot, []):
            near |= near_grasps(grasps_obj, T, REPEAT_RADIUS, REPEAT_ANGLE)
        return near

    def _free(self, grasps: GraspGroup, points: np.ndarray) -> np.ndarray:
        """(N,) bool: collision-free along the approach, tested best first in batches of ``candidates``
        until ``max_grasps`` are free or ``max_batches`` batches were tested (the rest count as untested:
        False)."""
        cfg = self.config
        free = np.zeros(len(grasps), dtype=bool)
        for b in range(cfg.max_batches):
            lo, hi = b * cfg.candidates, min((b + 1) * cfg.candidates, len(grasps))
            if lo >= hi or free.sum() >= cfg.max_grasps:
                break
            batch, sc = grasps[lo:hi], self.sim_config
            hits = approach_below_plane(batch, sc.width_margin, sc.pregrasp_distance, clearance=cfg.table_clearance)
            test = np.nonzero(~hits)[0]
            if len(test):
                hits[test] = approach_collides(points, batch[test], sc.width_margin, sc.pregrasp_distance,
                                               clearance=cfg.clearance)
            free[lo:hi] = ~hits
        return free

    def _reachable_from(self, grasps: GraspGroup) -> int:
        """Index of the first of ``grasps`` (world frame) the env would execute, among the first
        ``reach_checks``; 0 when none of them is (the list is then kept whole) or the check is off."""
        sim = self.env.sim
        for i in range(min(self.config.reach_checks, len(grasps))):
            if sim.precheck(grasps.array[i], np.eye(4)) is None:
                return i
        return 0

    def candidates(self) -> OracleCandidates:
        """The ranked collision-free grasps of the current scene (world frame)."""
        cfg = self.config
        sim = self.env.sim
        states = [s for s in sim.object_states() if s.on_table and not s.removed]
        poses = {s.slot: s.T_world_obj for s in states}
        self._remember_failure(poses)
        assets = self.env.scene_assets
        data = {s.slot: self._object_data(assets[s.slot]) for s in states}
        clouds = {s.slot: transform_points(s.T_world_obj, data[s.slot][2]) for s in states}
        supports, touches = sim.supporting_slots(), sim.touching_slots()
        parts: list[tuple[GraspGroup, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        reasons: dict[int, str] = {}
        for s in states:
            grasps, p_phys = data[s.slot][:2]
            if len(grasps) == 0:
                reasons[s.slot + 1] = "no label grasp with force closure"
                continue
            fresh = self._not_repeated(s.slot, grasps)
            if not fresh.any():
                reasons[s.slot + 1] = "every label grasp near one that failed on this unchanged object"
                continue
            earlier = self._failed_earlier(s.slot, grasps)[fresh]
            world, p_phys = grasps[fresh].transformed(s.T_world_obj), p_phys[fresh]
            from_above = -world.approaches[:, 2] >= np.cos(cfg.max_tilt)
            top, p_phys, earlier = world[from_above], p_phys[from_above], earlier[from_above]
            if len(top) == 0:
                reasons[s.slot + 1] = "no label grasp approaches from above"
                continue
            asset = assets[s.slot]
            com = s.T_world_obj[:3, :3] @ asset.com + s.T_world_obj[:3, 3]
            mu = 1.1 - top.scores  # labels_to_grasps scores a label 1.1 - mu
            torque = gravity_torque(top, com, asset.mass)
            units = np.minimum(torque / (asset.mass * GRAVITY * TORQUE_UNIT_ARM), cfg.max_torque_units)
            loaded, touching = bool(supports.get(s.slot)), len(touches.get(s.slot, ()))
            rank = (top.scores + cfg.tilt_weight * -top.approaches[:, 2] + cfg.physical_weight * p_phys
                    - cfg.torque_weight * units - cfg.load_weight * float(loaded) - cfg.contact_weight * touching
                    - cfg.repeat_weight * earlier
                    - cfg.tight_weight * (top.widths + self.sim_config.width_margin > DEFAULT_GRIPPER.max_opening + 1e-9))
            order = np.argsort(-rank, kind="stable")
            top, mu, torque = top[order].with_scores(rank[order]), mu[order], torque[order]
            near = np.concatenate(list(clouds.values()))
            near = near[np.linalg.norm(near[:, :2] - s.T_world_obj[:2, 3], axis=1) < 0.25]
            free = self._free(top, near)
            if not free.any():
                tested = min(len(top), cfg.max_batches * cfg.candidates)
                reasons[s.slot + 1] = f"the approach of every tested top grasp ({tested}) collides with the scene"
                continue
            n = int(free.sum())
            parts.append((top[free].with_object_ids(s.slot), mu[free], torque[free], np.full(n, loaded),
                          np.full(n, touching)))
        if not parts:
            empty = np.zeros(0)
            return OracleCandidates(GraspGroup(), empty, empty, empty, empty.astype(bool), empty.astype(int),
                                    reasons=reasons or {0: "no object on the table"})
        grasps = GraspGroup.concatenate([p[0] for p in parts])
        mu, torque, loaded, touching = (np.concatenate([p[i] for p in parts]) for i in (1, 2, 3, 4))
        keep = grasps.nms_indices()[: cfg.max_grasps]
        keep = keep[self._reachable_from(grasps[keep]):]
        grasps = grasps[keep]
        tilt = np.arccos(np.clip(-grasps.approaches[:, 2], -1.0, 1.0))
        return OracleCandidates(grasps, mu[keep], tilt, torque[keep], loaded[keep].astype(bool),
                                touching[keep].astype(int), reasons)

    def __call__(self, obs: Mapping[str, np.ndarray]) -> PolicyOutput:
        T_world_cam = camera_pose(obs)
        cand = self.candidates()
        if len(cand.grasps):
            slot = int(cand.grasps.object_ids[0])
            T_world_obj = self.env.sim.object_pose(slot)
            self._last = (slot, invert_transform(T_world_obj) @ cand.grasps.poses[0], T_world_obj)
        return PolicyOutput(cand.grasps.transformed(invert_transform(T_world_cam)), reasons=cand.reasons)
