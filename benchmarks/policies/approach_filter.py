"""Approach filter: rank a policy's grasps by what the arm can carry out, and drop those it cannot — out of
the arm's reach, or with a hand that would run into the table, the observed scene or the objects' hidden
backs on its way in.

A policy's ranked list says where to grasp; the attempt then moves the physical hand (fingers open to
width + ``SimConfig.width_margin``, palm, wrist) in a straight line from ``SimConfig.pregrasp_distance``
back — the margins of the env's own ``SimConfig`` (its ``sim_options``), which the filter is built with.
The wrapper, in order:

1. **reach** (the arm only): each grasp's score is multiplied by P(reachable)^``reach_weight`` of the
   analytic Panda reach model (:data:`graspfom.grasp.reach.PANDA_REACH`, fitted to the project's IK),
   and grasps beyond its hard limit (a wrist farther from the shoulder than the arm extends) are
   dropped; the list is re-ranked by the new scores, which the returned rows carry. ``max_tilt_deg``
   optionally also drops approaches farther than that from world −z (off by default; it was the old
   fixed 50° cut, :data:`MAX_APPROACH_TILT_DEG`, which the oracle keeps). With ``lever_scale`` each grasp's
   score is also multiplied by exp(−lever / ``lever_scale``), the lever of the object's weight about the
   closing axis (:func:`graspfom.grasp.lever.gravity_lever`) with the centre of mass of the policy's
   predicted mesh of the object (``PolicyOutput.meshes``, uniform density): an off-centre grasp on a heavy
   box is held against turning only by the pads' friction. Grasps on objects without a mesh keep their score.
2. **table**: the swept hand reaching below the table top (world z = 0) by more than ``table_clearance``
   is dropped (exact plane test, :func:`graspfom.grasp.approach_check.approach_below_plane`).
3. **scene**: best first, in batches, until ``max_grasps`` survive or ``candidates`` were tested: the
   swept hand (grown by ``clearance``) against the observed point cloud of the whole scene (every valid depth pixel,
   voxel-downsampled, the table band left to step 2) and — completion-aware — against surface points of every mesh the policy
   predicted (``PolicyOutput.meshes``, camera frame: the hidden backs and sides the camera cannot see; a label's
   ``PolicyOutput.collision_meshes`` entry in place of its mesh where the policy gives one),
   with :func:`graspfom.grasp.approach_check.approach_collides`. Mesh points count only inside the hand
   shrunk by ``mesh_tolerance`` (a reconstruction a few millimetres too fat must not veto a tight grasp).

   With ``single_object`` (default) a grasp is also dropped when the space between its open fingers (what closing
   sweeps, :func:`graspfom.grasp.approach_check.closing_box`) holds ``min_points`` or more observed points of
   objects other than the one with most points there (instance mask): the hand would close on two objects.
   With ``deepen`` > 0 each surviving grasp is then tried deeper, deepest first in 1 cm steps up to ``deepen``
   more (and at most ``max_depth``), and takes the deepest depth at which it passes every test of steps 2–3;
   with ``widen`` > 0 (2 cm by default) it is then opened wider the same way, in 5 mm steps, widest first.
   With ``carriers_last`` (off by default: measured, no gain) the grasps whose target — the object with most observed points between
   the open fingers — carries another object go behind the others (order kept, scores scaled below theirs):
   B carries A when ``carry_fraction`` or more of A's observed points lie, seen from above (world xy),
   inside the convex hull of B's (:func:`carriers`) — fruit in a bowl, a can in a cup, a screwdriver on a
   box. Lifting B would lift A with it (a ``multiple`` lift, a failure); A comes out first.
   With ``contact_mu`` (off by default) each surviving grasp's first contacts on its target's predicted mesh
   (``PolicyOutput.meshes``: vertices and face centroids with their normals) must need no more friction than that
   (:func:`graspfom.grasp.contacts.contact_friction`; the pads have :data:`graspfom.grasp.gripper.PAD_FRICTION`): a
   pad that closes on a surface sloping away from it — the dome of an upturned bowl, a chamfered edge — squeezes the
   object out of the hand as it lifts (``slipped``) or slides off before it holds (``empty``). Grasps on objects
   without a mesh, or with too few mesh points between the fingers for an estimate, pass.
4. **repeats**: a grasp like one sent before, on a scene that has not changed around it (that attempt lifted
   and moved nothing), goes last (:mod:`benchmarks.policies.repeats`).
5. **start**: the grasps are taken best first and each one the arm cannot start is dropped, until one can
   (at most ``plan_checks``): the attempt's own placement test and waypoint IK —
   :func:`sim.execute.attempts_can_start`, kinematics only (the IK model holds the robot and the table),
   the same solves with the same seeds the attempt would run, on the target it computes
   (:func:`sim.execute.tcp_target`) — so the executed grasp never ends ``unreachable``. What step 1's reach
   model only estimates, this decides for the grasp that is sent.
6. **decline** (off by default): with ``min_score`` > 0 the filter returns no grasp when the one it would send
   scores below it — a policy that passes on a pile it does not trust, as the oracle passes on objects its labels
   hold no grasp for. The episode then ends (``policy proposed no grasp``), so a run with ``min_score`` is the
   same run without it cut at the first attempt whose grasp scored below it: ``graspfom-bench decline RUN``
   reads that trade-off (grasp success against the cleared fraction) off any finished run without running it.

The survivors keep their order (but for step 4). When none survives, the output holds no grasp and ``reasons[0]`` says
how many each test dropped (the env then makes no attempt, as for a policy that proposes nothing).

On the command line (policy overrides): ``approach_filter=off`` evaluates a policy's raw ranking;
``approach_filter.<field>=value`` sets a field of :class:`ApproachFilterConfig` (``approach_filter.meshes=off``,
``approach_filter.reach_weight=0``, ``approach_filter.max_tilt_deg=50``, ``approach_filter.candidates=64``).
``sweep_filter=on|off`` is the old, deprecated spelling of ``approach_filter``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, replace
from typing import Callable, Iterator, Mapping, Sequence

import numpy as np

from benchmarks.policies.repeats import RepeatConfig, RepeatMemory, demoted
from graspfom.overrides import apply_overrides, parse_switch
from graspfom.errors import ConfigError
from graspfom.grasp import DEFAULT_GRIPPER, GraspGroup
from graspfom.grasp.approach_check import (Obstacles, approach_below_plane, approach_collides, closing_box,
                                           off_table)
from graspfom.grasp.contacts import contact_friction
from graspfom.grasp.lever import gravity_lever
from graspfom.grasp.reach import PANDA_REACH, ReachModel
from graspfom.grasp.transforms import transform_points
from graspfom.meshes import PredictedMesh, oriented_surface_points, surface_points, volume_centroid
from graspfom.observation import camera_pose, labelled_scene_points, mask_labels, voxel_first
from graspfom.policy import Policy, PolicyOutput
from graspfom.validation import check_int, check_number
from sim import SimConfig
from sim.execute import attempts_can_start

#: The policy override that switches the filter, and the prefix of the overrides of its config fields.
SWITCH = "approach_filter"
DEPRECATED_SWITCH = "sweep_filter"
FIELD_PREFIX = SWITCH + "."
#: Grasps collision-tested per batch.
BATCH = 64
#: Steps of ``ApproachFilterConfig.deepen`` and ``widen`` [m].
DEEPEN_STEP = 0.01
WIDEN_STEP = 0.005
#: What :meth:`ApproachFilter.blocked` counts, in the order the no-grasp reason lists them.
BLOCK_REASONS = ("collide with the observed scene", "collide with the predicted meshes", "would close on two objects")
#: How the contact test's drops are counted in the no-grasp reason.
SLIDING = "need more friction than the pads have"
#: How step 5's drops are counted in the no-grasp reason.
CANNOT_START = "the arm cannot start"


#: The old fixed reach limit: the largest angle between an approach and world −z [deg] that the arm beside the
#: table was taken to reach. The oracle still uses it; the filter ranks by the reach model instead.
MAX_APPROACH_TILT_DEG = 50.0


@dataclass(frozen=True)
class ApproachFilterConfig:
    """Attributes:
    reach_weight: exponent of P(reachable) in the re-ranked score (0: no re-ranking; the hard limit stays).
    max_tilt_deg: largest angle between a grasp's approach and world −z [deg]; None keeps every angle.
    table_clearance: how far [m] the swept hand may dip below the table top before it counts as a collision.
    meshes: also test the policy's predicted meshes (completion-aware).
    mesh_tolerance: the hand is shrunk by this much [m] on each side for mesh points. 0 (the whole hand), 200 paired
        Clutter-v0 episodes each on seeds 0 / 1 (GraspFoM, wave 5, fit margin): cleared +0.5 points [−0.4, +1.6] /
        +0.5 [−0.1, +1.4], `collision` 38 → 30 / 18 → 16 but `slipped` 41 → 33 / 25 → 31; left at 2 mm.
    mesh_min_points: mesh surface points inside the swept hand that make a grasp collide (one voxel's, as for
        the observed points: ``min_points``).
    candidates: most grasps collision-tested (best first, in batches of :data:`BATCH`).
    max_grasps: length of the returned list (testing stops once this many survive).
    min_points: observed points inside the swept hand (and of a second object between the open fingers, for
        ``single_object``) that make a grasp collide. One voxel's point: a finger that grazes a neighbour's
        edge leaves only a point or two in the 4 mm cloud. 3 → 1 (with ``mesh_min_points``), 200 paired
        Clutter-v0 episodes: GraspFoM GSR 79.6 → 80.1 %, first grasps 0 vs 4 episodes lifted only with it;
        antipodal (with ``widen``) `collision` 66 → 38, GSR 74.6 → 75.6 %, first grasps 84.5 → 87.0 %.
    clearance: every box of the swept hand is grown by this much [m] on each side for observed points (the
        space a finger corner needs beside a surface the depth image samples only every few millimetres). 3 mm:
        GraspFoM's approach collisions 43 → 27 in 100 paired episodes of pile-seen-v2 (its fingertips had
        landed on surfaces just outside the swept boxes); 6 mm cut them to 22 but left worse grasps
        (empty, slipped and multiple lifts rose; GSR 80.7 vs 82.1 % at 3 mm). Tried and dropped with it: refusing
        grasps wider than the opening less 5 / 10 mm a side (the collisions left are mostly a fingertip's inner
        edge landing on a target wider than predicted) cleared 5.7 / 23.8 points less of each pile, with no
        fewer collisions.
    single_object: also drop grasps whose closing fingers would take in points of a second object (step 3). On
        200 paired episodes of Clutter-v0: GraspFoM's `multiple` lifts 48 → 36, GSR 78.5 → 79.6 %, cleared
        +1.5 points [+0.2, +3.1]; antipodal unchanged (cleared +0.4 [−0.7, +1.5]).
    deepen: how much deeper [m] each surviving grasp is tried (1 cm steps; 0: the depths stay as proposed). 3 cm,
        200 paired Clutter-v0 episodes: the shipped GraspFoM unchanged (cleared −0.1 [−2.1, +2.1], collisions
        70 → 80), a from-scratch 4000-view model that slips +3.0 [+0.3, +5.9] (slips 121 → 83); off by default.
        With wave 5, the seed budget and the fit margin: cleared +0.1 [−1.4, +1.9], AP 34.0 → 32.1.
    max_depth: the deepest a grasp is made by ``deepen`` [m] (GraspNet's deepest label, 4 cm).
    widen: how much wider [m] each surviving grasp is tried (5 mm steps, widest first; 0: widths as proposed),
        keeping the widest width that passes every test of steps 2–3, at most the opening less
        ``SimConfig.width_margin`` (beyond it the hand opens no further). The attempt opens the fingers only
        1 cm beyond the width on each side, and most of GraspFoM's approach collisions were a finger landing
        on the aimed object itself (49 of 70 on Clutter-v0). 2 cm, 200 paired Clutter-v0 episodes: GraspFoM
        GSR 79.6 → 81.8 %, cleared +3.1 points [+0.5, +5.8] (`slipped` 31 → 25, `empty` 29 → 24); antipodal,
        whose widths come from its contact pair, unchanged (74.6 → 74.7 %); 4 cm was no better than 2 (82.0 %,
        cleared +0.5 [−1.1, +2.3]).
    voxel: voxel size of the downsampled scene cloud and mesh points [m].
    stride: pixel stride of the back-projected depth image.
    repeat_distance, repeat_angle_deg: step 4, a grasp this close [m] and this aligned [deg] to one sent
        before on a scene that has not changed around it goes last (:mod:`benchmarks.policies.repeats`;
        ``repeat_distance=0`` turns it off).
    plan_checks: step 5, at most this many leading grasps that the arm cannot start are dropped (0: off).
    carriers_last: step 3's last part: grasps on an object that carries another go behind the others. On 200
        paired Clutter-v0 episodes (with ``plan_checks``): GraspFoM's `multiple` lifts 35 → 28, but the grasps
        taken instead failed otherwise (`collision` 58 → 61, `empty` 37 → 40, `slipped` 24 → 28): GSR 82.9 →
        82.5 %, cleared −0.0 points [−2.7, +2.5]; off by default. With wave 5, the seed budget and the fit margin:
        `multiple` 36 → 34, cleared −0.2 [−1.8, +1.3].
    carry_fraction: the share of an object's observed points inside another's xy hull that makes that one its
        carrier.
    lever_scale: step 1, scores are multiplied by exp(−lever / ``lever_scale``) [m], the lever taken about the
        centre of mass of the object's predicted mesh; None: off. 3 cm, 200 paired Clutter-v0 episodes (wave-4
        GraspFoM): `slipped` 38 → 31, first grasps 4 vs 0, cleared −0.9 points [−3.2, +1.3]; 1.5 cm: first grasps
        5 vs 0, cleared −0.7 [−3.2, +1.8]; off by default.
    contact_mu: step 3's contact test: grasps whose first contacts on their target's predicted mesh need more
        friction than this are dropped (None: off). At the pads' μ = 1, 200 paired Clutter-v0 episodes (seed 0,
        GraspFoM): `slipped` 25 → 16, GSR 88.6 → 89.6 %, but DR 89.7 → 88.2 % (cleared −1.5 points [−3.1,
        −0.2]): it passes on the upturned bowl (attempts 59 → 47) and on good grasps of thin objects too (the
        scissors' rounded mesh edges: 32 → 28 lifted). At the oracle's declutter rate (`graspfom-bench decline
        --at-declutter-of`) GSR 91.7 % against 92.3 % without: the trade a score floor (``min_score``) makes, not
        a better one — the model's scores already rank these grasps last. Off by default.
    contact_drop: drop those grasps (True) or move them behind the others, order and every grasp kept (False;
        with ``mesh_collision_level=-1``: GSR 88.5 %, cleared −0.7 points [−2.8, +1.2] — no change).
    min_score: step 6, no grasp is sent when the one that would be scores below this (in the policy's own score
        units, after step 1's re-ranking); 0: never declines. Trades attempts on hard leftovers for grasp
        success: see :mod:`benchmarks.analysis.decline`.
    """

    reach_weight: float = 1.0
    max_tilt_deg: float | None = None
    table_clearance: float = 0.0
    meshes: bool = True
    mesh_tolerance: float = 0.002
    mesh_min_points: int = 1
    candidates: int = 256
    max_grasps: int = 50
    min_points: int = 1
    clearance: float = 0.003
    single_object: bool = True
    deepen: float = 0.0
    max_depth: float = 0.04
    widen: float = 0.02
    voxel: float = 0.004
    stride: int = 2
    repeat_distance: float = 0.02
    repeat_angle_deg: float = 30.0
    plan_checks: int = 8
    carriers_last: bool = False
    carry_fraction: float = 0.5
    lever_scale: float | None = None
    contact_mu: float | None = None
    contact_drop: bool = True
    min_score: float = 0.0

    def __post_init__(self) -> None:
        for name in ("candidates", "max_grasps", "min_points", "mesh_min_points", "stride"):
            check_int("ApproachFilterConfig", name, getattr(self, name), minimum=1)
        check_int("ApproachFilterConfig", "plan_checks", self.plan_checks, minimum=0)
        if self.max_tilt_deg is not None:
            check_number("ApproachFilterConfig", "max_tilt_deg", self.max_tilt_deg, 0.0, 180.0, high_inclusive=True)
        check_number("ApproachFilterConfig", "voxel", self.voxel, 0.0, 0.05, high_inclusive=True)
        check_number("ApproachFilterConfig", "reach_weight", self.reach_weight, 0.0, 100.0, low_inclusive=True)
        check_number("ApproachFilterConfig", "table_clearance", self.table_clearance, -0.05, 0.05)
        check_number("ApproachFilterConfig", "clearance", self.clearance, 0.0, 0.02, low_inclusive=True,
                     high_inclusive=True)
        check_number("ApproachFilterConfig", "deepen", self.deepen, 0.0, 0.04, low_inclusive=True, high_inclusive=True)
        check_number("ApproachFilterConfig", "max_depth", self.max_depth, 0.0, 0.06, high_inclusive=True)
        check_number("ApproachFilterConfig", "widen", self.widen, 0.0, 0.04, low_inclusive=True, high_inclusive=True)
        check_number("ApproachFilterConfig", "mesh_tolerance", self.mesh_tolerance, 0.0, 0.004, low_inclusive=True,
                     high_inclusive=True)
        check_number("ApproachFilterConfig", "carry_fraction", self.carry_fraction, 0.0, 1.0, high_inclusive=True)
        if self.contact_mu is not None:
            check_number("ApproachFilterConfig", "contact_mu", self.contact_mu, 0.0, 100.0)
        if self.lever_scale is not None:
            check_number("ApproachFilterConfig", "lever_scale", self.lever_scale, 0.0, 1.0, high_inclusive=True)
        check_number("ApproachFilterConfig", "min_score", self.min_score, 0.0, None, low_inclusive=True)
        for name in ("meshes", "single_object", "carriers_last", "contact_drop"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"ApproachFilterConfig.{name} must be a bool, got {getattr(self, name)!r}")
        RepeatConfig(distance=self.repeat_distance, angle_deg=self.repeat_angle_deg)  # validates both


class ApproachFilter:
    """Wraps a policy: same name, meshes and reasons; its grasps re-ranked and filtered as this module describes.

    Args:
        inner: the policy whose ranked list is filtered.
        config: the filter's settings (default :class:`ApproachFilterConfig`).
        sim_config: the env's ``SimConfig`` (``env.unwrapped.sim_config``): the robot, the opening margin,
            the approach distance and the lift of its attempts. None: ``SimConfig()`` defaults (an env with
            other ``sim_options`` would then be tested against the wrong hand).
    """

    def __init__(self, inner: Policy, config: ApproachFilterConfig | None = None,
                 sim_config: SimConfig | None = None) -> None:
        self.inner = inner
        self.name = inner.name
        self.config = config or ApproachFilterConfig()
        self.sim_config = sim_config or SimConfig()
        sc = self.sim_config
        self.reach: ReachModel | None = (dataclasses.replace(PANDA_REACH, pregrasp=sc.pregrasp_distance,
                                                             lift=sc.lift_height) if sc.robot == "panda" else None)
        self.repeats = RepeatMemory(RepeatConfig(distance=self.config.repeat_distance,
                                                 angle_deg=self.config.repeat_angle_deg))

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
        self.repeats.reset()

    def rank(self, grasps: GraspGroup, T_world_cam: np.ndarray, meshes: Mapping[int, PredictedMesh] | None = None
             ) -> tuple[GraspGroup, dict[str, int]]:
        """Steps 1–2 of the module docstring: the re-scored, re-ranked grasps that pass the reach, tilt and
        table tests (camera frame), and how many each test dropped. ``meshes``: mask label → the policy's
        predicted mesh (camera frame), for ``lever_scale``."""
        cfg = self.config
        world = grasps.transformed(T_world_cam)
        keep = np.ones(len(grasps), dtype=bool)
        dropped = {}
        scores = grasps.scores.copy()
        if cfg.lever_scale is not None and meshes:
            lever = mesh_levers(world, meshes, T_world_cam)
            scores = scores * np.where(np.isnan(lever), 1.0, np.exp(-np.nan_to_num(lever) / cfg.lever_scale))
        if self.reach is not None:
            p = self.reach.probability(world)
            out_of_reach = self.reach.certainly_unreachable(world)
            dropped["beyond the arm's reach"] = int(out_of_reach.sum())
            keep &= ~out_of_reach
            if cfg.reach_weight > 0:
                scores = scores * p**cfg.reach_weight
        if cfg.max_tilt_deg is not None:
            steep = keep & (-world.approaches[:, 2] < np.cos(np.deg2rad(cfg.max_tilt_deg)))
            dropped[f"approach more than {cfg.max_tilt_deg}° from vertical"] = int(steep.sum())
            keep &= ~steep
        below = keep & self.below_table(world)
        dropped["below the table top"] = int(below.sum())
        keep &= ~below
        idx = np.nonzero(keep)[0]
        idx = idx[np.argsort(-scores[idx], kind="stable")]
        return grasps[idx].with_scores(scores[idx]), dropped

    def below_table(self, world: GraspGroup) -> np.ndarray:
        """(N,) bool: the swept hand of each grasp (world frame) dips below the table top by more than
        ``table_clearance`` (step 2)."""
        return approach_below_plane(world, self.open_margin, self.pregrasp_distance,
                                    clearance=-self.config.table_clearance)

    def blocked(self, grasps: GraspGroup, cloud: Obstacles, mesh_points: Obstacles,
                objects: Sequence[Obstacles] = ()) -> tuple[np.ndarray, dict[str, int]]:
        """(N,) bool: the grasp fails a test of step 3 (observed scene, predicted meshes, a second object between
        the fingers with ``single_object``), and how many each test caught (each grasp counts once, first test)."""
        cfg = self.config
        hit = approach_collides(cloud, grasps, self.open_margin, self.pregrasp_distance, min_points=cfg.min_points,
                                clearance=cfg.clearance)
        scene, meshes, two = BLOCK_REASONS
        counts = dict.fromkeys(BLOCK_REASONS, 0)
        counts[scene] = int(hit.sum())
        if len(mesh_points) and (~hit).any():
            rest = np.nonzero(~hit)[0]
            mesh_hit = approach_collides(mesh_points, grasps[rest], self.open_margin, self.pregrasp_distance,
                                         min_points=cfg.mesh_min_points, clearance=-cfg.mesh_tolerance)
            hit[rest[mesh_hit]] = True
            counts[meshes] = int(mesh_hit.sum())
        if cfg.single_object and (~hit).any():
            rest = np.nonzero(~hit)[0]
            held = holds_two_objects(objects, grasps[rest], self.open_margin, cfg.min_points)
            hit[rest[held]] = True
            counts[two] = int(held.sum())
        return hit, counts

    def collisions(self, grasps: GraspGroup, cloud: Obstacles, mesh_points: Obstacles,
                   objects: Sequence[Obstacles] = ()) -> tuple[np.ndarray, dict[str, int]]:
        """Step 3: indices of the free grasps (best first, at most ``max_grasps``) and the counts dropped.

        ``objects``: the observed points of each object, one :class:`Obstacles` per instance (``single_object``).
        """
        cfg = self.config
        free: list[np.ndarray] = []
        dropped = dict.fromkeys((*BLOCK_REASONS, "untested"), 0)
        n_free = 0
        for lo in range(0, len(grasps), BATCH):
            if lo >= cfg.candidates or n_free >= cfg.max_grasps:
                dropped["untested"] = len(grasps) - lo
                break
            idx = np.arange(lo, min(lo + BATCH, len(grasps), cfg.candidates))
            hit, counts = self.blocked(grasps[idx], cloud, mesh_points, objects)
            for what, n in counts.items():
                dropped[what] += n
            free.append(idx[~hit])
            n_free += int((~hit).sum())
        kept = np.concatenate(free)[: cfg.max_grasps] if free else np.zeros(0, dtype=np.int64)
        return kept, dropped

    def startable(self, grasps: GraspGroup, T_world_cam: np.ndarray) -> tuple[GraspGroup, int]:
        """Step 5: ``grasps`` (camera frame, best first) without the leading ones the arm cannot start — up to
        ``plan_checks`` of them, tested in order until one passes (:func:`sim.execute.attempts_can_start`) — and
        how many were dropped."""
        n = min(self.config.plan_checks, len(grasps))
        if n == 0:
            return grasps, 0
        for i in range(n):
            if attempts_can_start(grasps[i:i + 1], self.sim_config, T_world_cam)[0]:
                return grasps[i:], i
        return grasps[n:], n

    def deepened(self, grasps: GraspGroup, T_world_cam: np.ndarray, cloud: Obstacles, mesh_points: Obstacles,
                 objects: Sequence[Obstacles] = ()) -> GraspGroup:
        """Step 3's ``deepen``: each grasp at the deepest depth (its own + 1 cm steps up to ``deepen``, at most
        ``max_depth``) at which it passes the table test and :meth:`blocked`; rows otherwise unchanged."""
        depths = self._furthest_free(grasps, grasps.depths, self.config.deepen, DEEPEN_STEP, self.config.max_depth,
                                     GraspGroup.with_depths, T_world_cam, cloud, mesh_points, objects)
        return grasps.with_depths(depths)

    def widened(self, grasps: GraspGroup, T_world_cam: np.ndarray, cloud: Obstacles, mesh_points: Obstacles,
                objects: Sequence[Obstacles] = ()) -> GraspGroup:
        """Step 3's ``widen``: each grasp at the widest width (its own + 5 mm steps up to ``widen``, at most
        the opening less ``SimConfig.width_margin``) at which it passes the table test and :meth:`blocked`;
        rows otherwise unchanged."""
        widths = self._furthest_free(grasps, grasps.widths, self.config.widen, WIDEN_STEP,
                                     DEFAULT_GRIPPER.max_opening - self.open_margin, GraspGroup.with_widths,
                                     T_world_cam, cloud, mesh_points, objects)
        return grasps.with_widths(widths)

    def _furthest_free(self, grasps: GraspGroup, values: np.ndarray, most: float, step: float, limit: float,
                       with_values: Callable[[GraspGroup, np.ndarray], GraspGroup], T_world_cam: np.ndarray,
                       cloud: Obstacles, mesh_points: Obstacles, objects: Sequence[Obstacles]) -> np.ndarray:
        """(N,) ``values`` (a depth or width per grasp) each raised by the largest multiple of ``step`` up to
        ``most`` that keeps it ≤ ``limit`` and the grasp free (table test and :meth:`blocked`); 0 when none."""
        out = np.array(values, dtype=np.float64)
        done = np.zeros(len(grasps), dtype=bool)
        for extra in np.round(np.arange(round(most / step), 0, -1) * step, 6):
            todo = np.nonzero(~done & (out + extra <= limit + 1e-9))[0]
            if len(todo) == 0:
                continue
            trial = with_values(grasps[todo], out[todo] + extra)
            hit, _ = self.blocked(trial, cloud, mesh_points, objects)
            ok = ~(self.below_table(trial.transformed(T_world_cam)) | hit)
            out[todo[ok]] += extra
            done[todo[ok]] = True
        return out

    def __call__(self, obs: Mapping[str, np.ndarray]) -> PolicyOutput:
        out = self.inner(obs)
        if len(out.grasps) == 0:
            return out
        t0 = time.perf_counter()
        cfg = self.config
        T_world_cam = camera_pose(obs)
        ranked, dropped = self.rank(out.grasps, T_world_cam, out.meshes)
        kept = np.zeros(0, dtype=np.int64)
        if len(ranked):  # the clouds are only needed when some grasp passed the first tests
            cloud, labels = labelled_scene_points(obs, stride=cfg.stride)
            objects = object_obstacles(cloud, labels, cfg.voxel) if cfg.single_object or cfg.carriers_last else []
            cloud = cloud[voxel_first(cloud, cfg.voxel)]
            cloud = cloud[off_table(cloud, T_world_cam)]  # the table is tested exactly (rank)
            meshes = [surface_points(out.collision_meshes.get(label, m)) for label, m in out.meshes.items()
                      ] if cfg.meshes else []
            mesh_points = np.concatenate(meshes) if meshes else np.zeros((0, 3))
            mesh_points = mesh_points[voxel_first(mesh_points, cfg.voxel)]
            cloud, mesh_points = Obstacles(cloud), Obstacles(mesh_points)
            kept, hits = self.collisions(ranked, cloud, mesh_points, objects)
            dropped.update(hits)
        if len(kept):
            survivors = ranked[kept]
            if cfg.deepen > 0:
                survivors = self.deepened(survivors, T_world_cam, cloud, mesh_points, objects)
            if cfg.widen > 0:
                survivors = self.widened(survivors, T_world_cam, cloud, mesh_points, objects)
            if cfg.contact_mu is not None and out.meshes:
                sliding = needs_friction(survivors, out.meshes, self.open_margin) > cfg.contact_mu
                if cfg.contact_drop:
                    dropped[SLIDING] = int(sliding.sum())
                    survivors = survivors[~sliding]
                else:
                    survivors = demoted(survivors, sliding)
            if cfg.carriers_last:
                survivors = carriers_last(survivors, objects, T_world_cam, self.open_margin, cfg.carry_fraction)
            grasps, _ = self.repeats.reorder(obs, survivors)
            grasps, dropped[CANNOT_START] = self.startable(grasps, T_world_cam)
            if len(grasps) and grasps.scores[0] < cfg.min_score:
                return _no_grasp(out, t0, f"approach filter: declined, the best executable grasp scores "
                                          f"{grasps.scores[0]:.4g} < min_score {cfg.min_score:g}")
            if len(grasps):
                self.repeats.remember(obs, grasps)
                timings = dict(out.timings, approach_filter=time.perf_counter() - t0)
                return replace(out, grasps=grasps, timings=timings)
        why = ", ".join(f"{n} {what}" for what, n in dropped.items() if n)
        return _no_grasp(out, t0, f"approach filter: none of the {len(out.grasps)} proposed grasps is executable "
                                  f"({why})")


def _no_grasp(out: PolicyOutput, t0: float, reason: str) -> PolicyOutput:
    """``out`` without grasps, ``reason`` as its ``reasons[0]`` and the filter's time since ``t0``."""
    timings = dict(out.timings, approach_filter=time.perf_counter() - t0)
    return replace(out, grasps=GraspGroup(), reasons={**out.reasons, 0: reason}, timings=timings)


def _by_target(grasps: GraspGroup, meshes: Mapping[int, PredictedMesh]) -> Iterator[tuple[np.ndarray, PredictedMesh]]:
    """(the grasps' rows, their target's mesh) for each target object with a non-empty mesh (mask label = object
    id + 1)."""
    ids = grasps.object_ids.astype(np.int64)
    for oid in np.unique(ids):
        mesh = meshes.get(int(oid) + 1)
        if mesh is not None and not mesh.is_empty:
            yield np.nonzero(ids == oid)[0], mesh


def needs_friction(grasps: GraspGroup, meshes: Mapping[int, PredictedMesh], open_margin: float) -> np.ndarray:
    """(N,) the friction coefficient each grasp's first contacts on its target's mesh need (the larger of the two
    pads', :func:`graspfom.grasp.contacts.contact_friction` on the mesh's vertices and face centroids with their
    normals; meshes by mask label = object id + 1, the grasps' frame); 0 where the target has no mesh or too few
    mesh points between the fingers."""
    need = np.zeros(len(grasps))
    for rows, mesh in _by_target(grasps, meshes):
        points, normals = oriented_surface_points(mesh)
        mu = contact_friction(grasps[rows], points, normals, open_margin)
        need[rows] = np.nan_to_num(mu, nan=0.0).max(axis=1)
    return need


def mesh_levers(grasps: GraspGroup, meshes: Mapping[int, PredictedMesh], T_world_cam: np.ndarray) -> np.ndarray:
    """(N,) gravity lever [m] of each grasp (world frame) about the centre of mass of its object's predicted
    mesh (mask label = object id + 1; camera frame, uniform density); NaN where the object has no mesh."""
    lever = np.full(len(grasps), np.nan)
    for rows, mesh in _by_target(grasps, meshes):
        com = transform_points(T_world_cam, volume_centroid(mesh.vertices, mesh.faces)[None])[0]
        lever[rows] = gravity_lever(grasps[rows], com)
    return lever


def object_obstacles(points: np.ndarray, labels: np.ndarray, voxel: float) -> list[Obstacles]:
    """One :class:`Obstacles` per object of the instance mask: its observed points (``points`` with their mask
    ``labels``, :func:`graspfom.observation.labelled_scene_points`), one per ``voxel``."""
    out = []
    for label in mask_labels(labels[labels > 0]):
        pts = points[labels == label]
        out.append(Obstacles(pts[voxel_first(pts, voxel)]))
    return out


def carriers(objects: Sequence[np.ndarray], fraction: float = 0.5) -> np.ndarray:
    """(K,) bool: object k carries another — ``fraction`` or more of that one's points lie inside the convex hull
    of object k's points in the world xy plane (``objects``: each object's observed points, world frame [m])."""
    from scipy.spatial import Delaunay, QhullError

    out = np.zeros(len(objects), dtype=bool)
    for k, pts in enumerate(objects):
        try:
            hull = Delaunay(pts[:, :2])
        except (QhullError, ValueError):  # fewer than 3 points or all on a line: nothing lies inside
            continue
        for j, other in enumerate(objects):
            if j != k and len(other) and np.mean(hull.find_simplex(other[:, :2]) >= 0) >= fraction:
                out[k] = True
                break
    return out


def carriers_last(grasps: GraspGroup, objects: Sequence[Obstacles], T_world_cam: np.ndarray, open_margin: float,
                  fraction: float) -> GraspGroup:
    """``grasps`` (camera frame, best first) with those whose target (the object with most points between the
    open fingers) is one of the :func:`carriers` moved behind the others, order kept, their scores scaled below
    the others' lowest."""
    if len(grasps) == 0 or len(objects) < 2:
        return grasps
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    carrying = carriers([o.points @ R.T + t for o in objects], fraction)
    if not carrying.any():
        return grasps
    counts = closing_counts(objects, grasps, open_margin)
    return demoted(grasps, (counts.max(axis=1) > 0) & carrying[np.argmax(counts, axis=1)])


def holds_two_objects(objects: Sequence[Obstacles], grasps: GraspGroup, open_margin: float, min_points: int
                      ) -> np.ndarray:
    """(N,) bool: the closing box of a grasp holds ≥ ``min_points`` points of objects other than the one with
    most points in it (``objects``: one point set per object, the grasps' frame)."""
    if len(grasps) == 0 or len(objects) < 2:
        return np.zeros(len(grasps), dtype=bool)
    counts = closing_counts(objects, grasps, open_margin)
    return counts.sum(axis=1) - counts.max(axis=1) >= max(int(min_points), 1)


def closing_counts(objects: Sequence[Obstacles], grasps: GraspGroup, open_margin: float) -> np.ndarray:
    """(N, K) points of each of the K ``objects`` (the grasps' frame) between each grasp's open fingers
    (:func:`graspfom.grasp.approach_check.closing_box`); the column of a row's maximum is that grasp's target."""
    box = [closing_box(grasps, open_margin)]
    return np.stack([o.counts_in(grasps, box) for o in objects], axis=1)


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
