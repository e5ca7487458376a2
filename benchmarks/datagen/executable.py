"""Which of an object's label grasps an attempt can carry out in a rendered scene (positives of sim views).

A label candidate (label point u, candidate c = one (view, angle, depth) of the annotator) is executable when

1. analytically valid: 0 < μ ≤ ``mu_valid`` and free of the object itself for the annotator's box hand, and
   not a grasp that failed when it was executed alone (physics-validated labels,
   :func:`benchmarks.calibration.labels.physical_labels` with ``build=False``: tried and never held);
2. the physical swept hand (:mod:`graspfom.grasp.approach_check`: fingers opened by the attempt's
   ``SimConfig.width_margin``, palm and wrist, along the whole ``pregrasp_distance`` approach) stays above
   the table top (exact plane test) ...
3. ... and the Panda reaches it (:data:`graspfom.grasp.reach.PANDA_REACH`, P ≥ ``MIN_REACH``);
4. that hand, grown by ``CLEARANCE``, holds no surface sample of any object on the table (the grasped one
   included; samples :data:`HAND_VOXEL` apart).

Tests 1–3 are vectorised over every candidate. Test 4 is the expensive one, so per label point it runs
on the ``pose_tests`` best candidates that pass 1–3 (by label quality, the deeper first among equals, as
:func:`graspfom.model.targets.targets_from_valid` picks; the best free one is the point's pose target) and
on ``fraction_tests`` more drawn at random, all in one query per label point
(:class:`graspfom.grasp.approach_check.Obstacles` shares it between candidates of one origin). The
point's executable fraction is estimated as (share of its C candidates passing 1–3) × (share of its tested
candidates passing 4). Frames: camera (OpenCV) unless named; metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from graspfom.grasp import GraspGroup
from graspfom.grasp.approach_check import Obstacles, approach_below_plane
from graspfom.grasp.reach import PANDA_REACH
from graspfom.model.targets import TargetConfig, candidate_quality
from sim import SimConfig

#: Surface-sample spacing [m] of the objects the swept hand is tested against.
HAND_VOXEL = 0.010
#: Distance [m] the swept hand keeps from the objects (the oracle's 3 mm).
CLEARANCE = 0.003
#: Distance [m] the swept hand keeps above the table top (the oracle's).
TABLE_CLEARANCE = 0.001
#: Smallest reach probability of an executable grasp.
MIN_REACH = 0.5


@dataclass(frozen=True)
class Candidates:
    """Analytically valid label candidates (test 1 passed), one row each: ``point`` (M,) label point index,
    ``cand`` (M,) candidate index c (flat view · angle · depth), ``mu`` (M,) friction, ``width`` (M,) [m]."""

    point: np.ndarray
    cand: np.ndarray
    mu: np.ndarray
    width: np.ndarray

    def at(self, used: np.ndarray) -> "Candidates":
        """The candidates of the sorted label points ``used``, their ``point`` renumbered 0..len(used)-1."""
        keep = np.isin(self.point, used)
        return Candidates(np.searchsorted(used, self.point[keep]), self.cand[keep], self.mu[keep], self.width[keep])


def analytic_candidates(labels: Mapping[str, np.ndarray], failed: np.ndarray | None = None) -> Candidates:
    """Test 1 of the module docstring over every label point of dense annotator ``labels``; ``failed``: (F, 4)
    (point, view, angle, depth) indices of physically failed labels, left out."""
    s, coll = labels["scores"], labels["collision"]
    ok = (s > 0) & (s <= TargetConfig().mu_valid) & ~coll
    if failed is not None and len(failed):
        ok[failed[:, 0], failed[:, 1], failed[:, 2], failed[:, 3]] = False
    p, v, a, d = np.nonzero(ok)
    cand = np.ravel_multi_index((v, a, d), s.shape[1:])
    return Candidates(p, cand, s[p, v, a, d].astype(np.float64), labels["offsets"][p, v, a, d, 2].astype(np.float64))


@dataclass(frozen=True)
class Executable:
    """Attributes:
    point, cand, mu: (K,) the candidates tested executable (every test passed), by label point then candidate,
        and their friction.
    fraction: (U,) estimated share of each label point's C candidates that are executable.
    tested: number of candidates that went through the hand-versus-objects test.
    """

    point: np.ndarray
    cand: np.ndarray
    mu: np.ndarray
    fraction: np.ndarray
    tested: int


def executable_candidates(valid: Candidates, num_points: int, num_candidates: int, points: np.ndarray,
                          rotations: np.ndarray, depths: np.ndarray, T_world_cam: np.ndarray, obstacles: Obstacles,
                          rng: np.random.Generator, pose_tests: int = 2, fraction_tests: int = 1,
                          sim_config: SimConfig | None = None, deeper_first: bool = True) -> Executable:
    """Tests 2–4 of the module docstring on the analytically valid candidates of ``num_points`` label points.

    Args:
        valid: their candidates (:meth:`Candidates.at`). num_candidates: C, candidates per label point.
        points: (U, 3) label points. rotations: (C, 3, 3) and depths: (C,) of the candidates.
        T_world_cam: the camera pose. obstacles: the objects' surface samples (camera frame).
        rng: draws the candidates of the fraction estimate.
        sim_config: the attempts' margins (``SimConfig()`` by default).
        deeper_first: among equally good candidates test the deeper first (else in random order).
    """
    sc = sim_config or SimConfig()
    u_idx, c_idx = valid.point, valid.cand
    none = np.zeros(0, dtype=np.int64)
    if u_idx.size == 0:
        return Executable(none, none, np.zeros(0), np.zeros(num_points), 0)
    cand = GraspGroup.from_poses(rotations[c_idx], points[u_idx], np.minimum(valid.width, 0.1), depths=depths[c_idx])
    world = cand.transformed(T_world_cam)
    passing = ~approach_below_plane(world, sc.width_margin, sc.pregrasp_distance, clearance=TABLE_CLEARANCE)
    if sc.robot == "panda":
        passing &= PANDA_REACH.probability(world) >= MIN_REACH
    n_pass = np.bincount(u_idx[passing], minlength=num_points)
    # rank the passing candidates of each label point by quality, the deeper first among equals (μ takes few
    # values, so ties are the rule); the best pose_tests, and fraction_tests at random
    q = candidate_quality(valid.mu, np.ones(u_idx.size, dtype=bool), TargetConfig())
    deep = -depths[c_idx] if deeper_first else np.zeros(u_idx.size)
    order = np.lexsort((rng.random(u_idx.size), deep, -q, ~passing, u_idx))  # by point, passing, best, deepest
    start = np.searchsorted(u_idx[order], np.arange(num_points))
    rank = np.empty(u_idx.size, dtype=np.int64)
    rank[order] = np.arange(u_idx.size) - np.repeat(start, np.bincount(u_idx, minlength=num_points))
    test = passing & (rank < pose_tests)
    extra = passing & ~test
    if fraction_tests > 0 and extra.any():
        pick = np.nonzero(extra)[0]
        pick = pick[np.lexsort((rng.random(pick.size), u_idx[pick]))]
        first = np.searchsorted(u_idx[pick], u_idx[pick], side="left")
        test[pick[np.arange(pick.size) - first < fraction_tests]] = True
    tested = np.nonzero(test)[0]
    hits = obstacles.counts(cand[tested], sc.width_margin, sc.pregrasp_distance, clearance=CLEARANCE) > 0
    good = tested[~hits]
    good = good[np.lexsort((c_idx[good], u_idx[good]))]
    n_tested = np.bincount(u_idx[tested], minlength=num_points)
    n_free = np.bincount(u_idx[good], minlength=num_points)
    share = np.divide(n_free, n_tested, out=np.zeros(num_points), where=n_tested > 0)
    return Executable(u_idx[good], c_idx[good], valid.mu[good], n_pass / num_candidates * share, int(tested.size))
