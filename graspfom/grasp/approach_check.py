"""Does the physical hand touch anything on its straight approach to a grasp? (points and the table plane)

The hand the simulator builds from :data:`graspfom.grasp.DEFAULT_GRIPPER`: two box fingers, the palm
behind them (as wide as the fully open hand) and the wrist cylinder behind the palm
(:data:`~graspfom.grasp.gripper.WRIST_RADIUS`, tested as its bounding box). The attempt opens the fingers
to the grasp width plus a margin and moves in along the approach axis x from ``pregrasp`` metres back,
so every part passes over x ∈ [−pregrasp, 0] of travel: the tests are against the volume the hand covers
on its way in — each part's box stretched back along x by ``pregrasp`` (grasp frame: x approach, y closing,
fingertips at x = depth, where the simulator places them). ``clearance`` [m] grows every box by that much
on each side: the distance the hand must keep from everything on its way in.

- :func:`approach_collides`: points (a scene cloud, object surface samples) inside the swept hand;
- :func:`approach_below_plane`: the swept hand reaching below a horizontal plane (the table top), exactly.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np
import numpy.typing as npt

from graspfom.grasp.group import GraspGroup
from graspfom.grasp.gripper import DEFAULT_GRIPPER, WRIST_LENGTH, WRIST_RADIUS, GripperGeometry


def swept_boxes(grasps: GraspGroup, open_margin: float, pregrasp: float, gripper: GripperGeometry = DEFAULT_GRIPPER,
                clearance: float = 0.0) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The swept hand's boxes in each grasp's frame: ``(lo, hi)`` pairs of (N, 3) corners, one pair per box
    (left finger, right finger, palm, wrist), each grown by ``clearance``."""
    L, f, h = gripper.finger_length, gripper.finger_thickness, gripper.finger_height
    d = grasps.depths
    n = len(d)
    half = np.minimum(grasps.widths + open_margin, gripper.max_opening) / 2  # as the attempt opens
    c = float(clearance)
    ones = np.ones(n)

    def box(x0, x1, y0, y1, z0, z1):
        lo = np.stack([x0 - c, y0 - c, z0 * ones - c], axis=1)
        hi = np.stack([x1 + c, y1 + c, z1 * ones + c], axis=1)
        return lo, hi

    palm_half, r = gripper.outer_width / 2, WRIST_RADIUS
    yield box(d - L - pregrasp, d, half, half + f, -h / 2, h / 2)
    yield box(d - L - pregrasp, d, -half - f, -half, -h / 2, h / 2)
    yield box(d - L - f - pregrasp, d - L, -palm_half * ones, palm_half * ones, -h / 2, h / 2)
    yield box(d - L - f - WRIST_LENGTH - pregrasp, d - L - f, -r * ones, r * ones, -r, r)


def approach_collides(points: npt.ArrayLike, grasps: GraspGroup, open_margin: float, pregrasp: float,
                      gripper: GripperGeometry = DEFAULT_GRIPPER, min_points: int = 1, chunk: int = 64,
                      clearance: float = 0.0) -> np.ndarray:
    """(N,) bool: at least ``min_points`` of ``points`` (same frame as ``grasps``) lie in the volume the hand
    covers on its approach (strictly inside a box of :func:`swept_boxes`).

    The fingers are open to min(width + ``open_margin``, max_opening).
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(grasps)
    counts = np.zeros(n, dtype=np.int64)
    if n == 0 or len(P) == 0:
        return counts > 0
    for s in range(0, n, chunk):
        g = grasps[s : s + chunk]
        local = np.einsum("npk,nkj->npj", P[None] - g.translations[:, None], g.rotations)
        inside = np.zeros(local.shape[:2], dtype=bool)
        for lo, hi in swept_boxes(g, open_margin, pregrasp, gripper, clearance):
            inside |= np.all((local > lo[:, None]) & (local < hi[:, None]), axis=-1)
        counts[s : s + chunk] = np.count_nonzero(inside, axis=1)
    return counts >= max(int(min_points), 1)


def swept_lowest_point(grasps: GraspGroup, open_margin: float, pregrasp: float,
                       gripper: GripperGeometry = DEFAULT_GRIPPER, clearance: float = 0.0) -> np.ndarray:
    """(N,) height [m] of the lowest point of the swept hand, in the frame of ``grasps`` (z of that frame).

    Exact for the boxes of :func:`swept_boxes`: the minimum of a linear function over a box is at a corner.
    """
    n = len(grasps)
    if n == 0:
        return np.zeros(0)
    row = grasps.rotations[:, 2, :]  # z of the frame per unit of each grasp axis
    lowest = np.full(n, np.inf)
    for lo, hi in swept_boxes(grasps, open_margin, pregrasp, gripper, clearance):
        lowest = np.minimum(lowest, np.minimum(row * lo, row * hi).sum(axis=1))
    return grasps.translations[:, 2] + lowest


def approach_below_plane(grasps: GraspGroup, open_margin: float, pregrasp: float, height: float = 0.0,
                         gripper: GripperGeometry = DEFAULT_GRIPPER, clearance: float = 0.0) -> np.ndarray:
    """(N,) bool: the swept hand (grown by ``clearance``) reaches below the plane z = ``height`` of the grasps'
    frame (e.g. the table top, z = 0 in world)."""
    return swept_lowest_point(grasps, open_margin, pregrasp, gripper, clearance) < height
