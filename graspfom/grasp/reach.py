"""Can the Panda at its base beside the table carry out a grasp? A cheap analytic reach score (numpy).

An attempt (``sim``) solves the arm's IK for the grasp, the pre-grasp ``pregrasp`` m back along the
approach and the lift ``lift`` m straight up; the grasp is unreachable when any of them fails. What
decides it is where the wrist must be: its centre lies :data:`WRIST_OFFSET` m behind the tcp (fingertip
centre) along the approach, and must stay within the arm's reach of the shoulder
(:data:`SHOULDER_HEIGHT` above :data:`PANDA_BASE`), with an approach the forearm can follow (down and
away from the base is easy, back towards the base is not).

:func:`reach_features` computes, in the world frame (z up, metres), for the three waypoints of each
grasp: the wrist centre's largest and smallest distance from the shoulder, and the approach direction
split into down / away from the base / sideways. :class:`ReachModel` maps them to a probability of
reaching by a logistic model whose weights were fitted to the project's IK
(``python -m benchmarks.calibration.reach_fit``, which prints them and their validation), and names a
hard limit: a wrist farther than ``max_wrist_distance`` from the shoulder, beyond which no sample the
IK solved ever lay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from graspfom.grasp.group import GraspGroup

#: The Panda's base in world [m] (the simulator stands the arm here; ``sim.scene`` uses this constant).
PANDA_BASE = (-0.50, 0.0, 0.0)
#: Height of the shoulder (joint 2 axis) above the base [m] (Panda DH d1).
SHOULDER_HEIGHT = 0.333
#: Distance from the tcp back to the wrist centre along the approach [m]: the hand's tcp behind the flange
#: (wrist 0.05 + palm 0.01 + fingers 0.06) plus the flange behind the last joints (Panda d_F 0.107).
WRIST_OFFSET = 0.227
#: Feature names, in the order of :attr:`ReachModel.weights` (after the constant).
FEATURES = ("r_max", "r_max^2", "r_min", "down", "down^2", "out", "out^2", "side^2", "out*down", "r_max*out",
            "height")


def reach_features(T_world_tcp: npt.ArrayLike, pregrasp: float, lift: float,
                   base: tuple[float, float, float] = PANDA_BASE) -> np.ndarray:
    """(N, len(FEATURES)) features of (N, 4, 4) world tcp poses (z = approach) [m].

    r_max / r_min: largest / smallest wrist-centre distance from the shoulder over the grasp, pre-grasp
    and lift waypoints; down = −approach_z; out = approach · (horizontal unit from the base to the tcp);
    side = approach along the horizontal normal of that; height = tcp z.
    """
    T = np.asarray(T_world_tcp, dtype=np.float64).reshape(-1, 4, 4)
    a, p = T[:, :3, 2], T[:, :3, 3]
    shoulder = np.asarray(base, dtype=np.float64) + [0.0, 0.0, SHOULDER_HEIGHT]
    lift_v = np.array([0.0, 0.0, lift])
    waypoints = np.stack([p, p - pregrasp * a, p + lift_v])  # (3, N, 3)
    r = np.linalg.norm(waypoints - WRIST_OFFSET * a[None] - shoulder, axis=-1)  # (3, N)
    r_max, r_min = r.max(axis=0), r.min(axis=0)
    radial = p[:, :2] - shoulder[:2]
    e = radial / np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
    down = -a[:, 2]
    out = np.einsum("ni,ni->n", a[:, :2], e)
    side = a[:, 1] * e[:, 0] - a[:, 0] * e[:, 1]
    return np.stack([r_max, r_max**2, r_min, down, down**2, out, out**2, side**2, out * down, r_max * out, p[:, 2]],
                    axis=1)


@dataclass(frozen=True)
class ReachModel:
    """Logistic reach model: P(reachable) = σ(bias + weights · :func:`reach_features`).

    Attributes:
        bias, weights: fitted parameters (``python -m benchmarks.calibration.reach_fit``), weights in
            :data:`FEATURES` order.
        max_wrist_distance: the hard limit [m]: a grasp whose wrist centre lies farther from the shoulder
            at any waypoint is certainly out of reach.
        pregrasp, lift: the attempt's approach distance and lift height [m] (``SimConfig``).
        base: the arm's base in world [m].
    """

    bias: float
    weights: tuple[float, ...]
    max_wrist_distance: float
    pregrasp: float = 0.10
    lift: float = 0.15
    base: tuple[float, float, float] = PANDA_BASE

    def __post_init__(self) -> None:
        if len(self.weights) != len(FEATURES):
            raise ValueError(f"ReachModel.weights needs {len(FEATURES)} values ({FEATURES}), got {len(self.weights)}")

    def features(self, grasps_world: GraspGroup) -> np.ndarray:
        return reach_features(grasps_world.tcp_poses(), self.pregrasp, self.lift, self.base)

    def probability(self, grasps_world: GraspGroup) -> np.ndarray:
        """(N,) P(the arm reaches each world-frame grasp) in (0, 1); 0 beyond the hard limit."""
        if len(grasps_world) == 0:
            return np.zeros(0)
        phi = self.features(grasps_world)
        logit = self.bias + phi @ np.asarray(self.weights)
        p = 1.0 / (1.0 + np.exp(-np.clip(logit, -50.0, 50.0)))
        return np.where(phi[:, 0] > self.max_wrist_distance, 0.0, p)

    def certainly_unreachable(self, grasps_world: GraspGroup) -> np.ndarray:
        """(N,) bool: beyond the hard limit (the wrist farther than ``max_wrist_distance`` from the shoulder)."""
        if len(grasps_world) == 0:
            return np.zeros(0, dtype=bool)
        return self.features(grasps_world)[:, 0] > self.max_wrist_distance


#: The Panda at :data:`PANDA_BASE` with the default attempt (``SimConfig()``: 0.10 m pre-grasp, 0.15 m lift),
#: fitted by ``python -m benchmarks.calibration.reach_fit --samples 3000`` (its output documents the fit).
#: Validation (1499 held-out samples): accuracy 0.951, AUC 0.974 (a 50° tilt cut: accuracy 0.636, keeping 61 % of
#: the reachable grasps and 27 % of the unreachable); the hard limit cut 336 of 2998 samples, none reached.
PANDA_REACH = ReachModel(bias=0.8645, weights=(5.2747, -25.245, 12.8784, 2.1151, -0.4418, -6.7398, -0.0423, 0.7294,
                                               0.0688, 8.9593, 4.0186), max_wrist_distance=0.834)
