"""The gravity lever of a grasp, against hand-worked geometry."""

from __future__ import annotations

import numpy as np

from benchmarks.policies.oracle import GRAVITY, gravity_torque
from graspfom.grasp import GraspGroup, rotation_about_axis
from graspfom.grasp.lever import gravity_lever

#: Approach straight down (world −z), closing along world x.
R_DOWN = np.stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], axis=1)


def _down(t, depth=0.02):
    return GraspGroup.from_poses(np.repeat(R_DOWN[None], len(t), 0), np.asarray(t, float), [0.05] * len(t),
                                 depths=[depth] * len(t))


def test_the_lever_is_the_horizontal_offset_across_the_closing_axis():
    com = np.array([0.1, 0.2, 0.05])
    g = _down([com + [0, 0, 0.02],            # contact centre on the CoM
               com + [0.03, 0, 0.02],         # offset along the closing axis: no torque about it
               com + [0, 0.04, 0.02],         # 4 cm across it
               com + [0.01, -0.025, 0.10]])   # height does not matter
    np.testing.assert_allclose(g.tcp_positions()[0], com)
    np.testing.assert_allclose(gravity_lever(g, com), [0.0, 0.0, 0.04, 0.025], atol=1e-12)


def test_a_vertical_closing_axis_has_no_lever_and_torque_scales_with_the_weight():
    R_side = np.stack([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]], axis=1)  # closing along world z
    g = GraspGroup.from_poses(R_side[None], [[0.3, 0.1, 0.2]], [0.05], depths=[0.02])
    assert gravity_lever(g, [0.0, 0.0, 0.0])[0] < 1e-12
    tilted = _down([[0.0, 0.05, 0.1]]).transformed(
        np.block([[rotation_about_axis([1.0, 0.0, 0.0], 0.3), np.zeros((3, 1))], [np.zeros((1, 3)), 1.0]]))
    lever = gravity_lever(tilted, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(gravity_torque(tilted, np.zeros(3), 0.4), lever * 0.4 * GRAVITY)
    # one centre of mass per grasp broadcasts the same as a single one
    np.testing.assert_allclose(gravity_lever(_down([[0, 0, 0], [0, 0.01, 0]]), [[0, 0.02, 0], [0, 0.02, 0]]),
                               [0.02, 0.01])
