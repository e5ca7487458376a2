"""The analytic Panda reach model: its constants are the simulator's, it agrees with the real IK
(sim.Simulator.precheck) on fresh samples, and its hard limit never cuts a grasp the IK reaches."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.calibration.reach_fit import IK_FAILED, REACHED, auc, fit_and_report, fit_logistic, sample_grasps
from graspfom.grasp import GraspGroup
from graspfom.grasp.reach import FEATURES, PANDA_BASE, PANDA_REACH, SHOULDER_HEIGHT, WRIST_OFFSET, ReachModel


def test_constants_are_the_simulators():
    from sim.robot import PANDA_DH, PANDA_FLANGE_D, hand_layout
    from sim.scene import PANDA_BASE as SIM_BASE

    assert SIM_BASE == PANDA_BASE
    assert SHOULDER_HEIGHT == PANDA_DH[0][1]
    assert np.isclose(WRIST_OFFSET, hand_layout().tcp_z + PANDA_FLANGE_D)


def test_model_checks_its_weights_and_handles_empty_groups():
    with pytest.raises(ValueError, match=f"needs {len(FEATURES)} values"):
        ReachModel(0.0, (1.0,), 0.8)
    assert PANDA_REACH.probability(GraspGroup()).shape == (0,)
    assert PANDA_REACH.certainly_unreachable(GraspGroup()).shape == (0,)


def test_agrees_with_the_real_ik_on_fresh_samples():
    from sim import SimConfig, Simulator

    grasps = sample_grasps(40, np.random.default_rng(7), half=0.25, max_tilt_deg=95.0)
    sim = Simulator([], [], SimConfig())
    try:
        results = [sim.precheck(grasps.array[i], np.eye(4)) for i in range(len(grasps))]
    finally:
        sim.close()
    keep = np.array([r is None or "below the table" not in r.reason for r in results])
    reached = np.array([r is None for r in results])[keep]
    p = PANDA_REACH.probability(grasps[keep])
    assert np.mean((p > 0.5) == reached) >= 0.85  # 0.95 on the 1499 validation samples of the fit
    assert not np.any(PANDA_REACH.certainly_unreachable(grasps[keep]) & reached)


def test_fit_recovers_a_separable_rule_and_auc_ranks():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, 2))
    y = (X[:, 0] - 0.5 * X[:, 1] > 0).astype(float)
    w = fit_logistic(X, y)
    assert w[1] > 0 and w[2] < 0
    assert auc(X[:, 0] - 0.5 * X[:, 1], y) == 1.0 and abs(auc(rng.random(400), y) - 0.5) < 0.1


def test_fit_and_report_prints_a_model(capsys):
    grasps = sample_grasps(40, np.random.default_rng(5), half=0.25, max_tilt_deg=95.0)
    codes = np.where(PANDA_REACH.probability(grasps) > 0.5, REACHED, IK_FAILED)
    model = fit_and_report(grasps.array, codes, hard_margin=0.03)
    assert isinstance(model, ReachModel) and "REACH_MODEL = ReachModel(" in capsys.readouterr().out
