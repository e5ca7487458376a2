"""Does the physical hand touch anything on its straight approach to a grasp? (point-cloud test)

The hand the simulator builds from :data:`graspfom.grasp.DEFAULT_GRIPPER`: two box fingers, the palm
behind them (as wide as the fully open hand) and the wrist cylinder behind the palm
(:data:`~graspfom.grasp.gripper.WRIST_RADIUS`, tested as its bounding box). The attempt opens the fingers
to the grasp width plus a margin and moves in along the approach axis x from ``pregrasp`` metres back,
so every part passes over x ∈ [−pregrasp, 0] of travel: the test is against the volume the hand covers
on its way in.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from graspfom.grasp.group import GraspGroup
from graspfom.grasp.gripper import DEFAULT_GRIPPER, WRIST_LENGTH, WRIST_RADIUS, GripperGeometry


def approach_collides(points: npt.ArrayLike, grasps: GraspGroup, open_margin: float, pregrasp: float,
                      gripper: GripperGeometry = DEFAULT_GRIPPER, min_points: int = 1, chunk: int = 64) -> np.ndarray:
    """(N,) bool: at least ``min_points`` of ``points`` (same frame as ``grasps``) lie in the volume the hand
    covers on its approach.

    Grasp frame: x approach, y closing, fingertips at x = depth (where the simulator places them);
    the fingers are open to min(width + ``open_margin``, max_opening).
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(grasps)
    counts = np.zeros(n, dtype=np.int64)
    if n == 0 or len(P) == 0:
        return counts > 0
    L, f, h = gripper.finger_length, gripper.finger_thickness, gripper.finger_height
    palm_half = gripper.outer_width / 2
    for s in range(0, n, chunk):
        g = grasps[s : s + chunk]
        local = np.einsum("npk,nkj->npj", P[None] - g.translations[:, None], g.rotations)
        x, y, z = local[..., 0], np.abs(local[..., 1]), np.abs(local[..., 2])
        d = g.depths[:, None]
        half = np.minimum(g.widths[:, None] + open_margin, gripper.max_opening) / 2  # as the attempt opens
        thin = z < h / 2
        fingers = thin & (x > d - L - pregrasp) & (x < d) & (y > half) & (y < half + f)
        palm = thin & (x > d - L - f - pregrasp) & (x < d - L) & (y < palm_half)
        wrist = (x > d - L - f - WRIST_LENGTH - pregrasp) & (x < d - L - f) & (y < WRIST_RADIUS) & (z < WRIST_RADIUS)
        counts[s : s + chunk] = np.count_nonzero(fingers | palm | wrist, axis=1)
    return counts >= max(int(min_points), 1)
