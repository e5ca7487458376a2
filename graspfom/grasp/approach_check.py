"""Does the physical hand touch anything on its straight approach to a grasp? (points and the table plane)

The hand the simulator builds from :data:`graspfom.grasp.DEFAULT_GRIPPER`: two box fingers, the palm
behind them (as wide as the fully open hand) and the wrist cylinder behind the palm
(:data:`~graspfom.grasp.gripper.WRIST_RADIUS`, tested as its bounding box). The attempt opens the fingers
to the grasp width plus a margin and moves in along the approach axis x from ``pregrasp`` metres back,
so every part passes over x ∈ [−pregrasp, 0] of travel: the tests are against the volume the hand covers
on its way in — each part's box stretched back along x by ``pregrasp`` (grasp frame: x approach, y closing,
fingertips at x = depth, where the simulator places them). ``clearance`` [m] grows every box by that much
on each side: the distance the hand must keep from everything on its way in.

- :func:`approach_collides`: points (a scene cloud, object surface samples) inside the swept hand
  (:class:`Obstacles` indexes a cloud once for many tests);
- :func:`approach_below_plane`: the swept hand reaching below a horizontal plane (the table top), exactly;
- :func:`closing_box`: the space between the open fingers, which closing sweeps (what the hand would hold).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Iterator

import numpy as np
import numpy.typing as npt

from graspfom.grasp import kernels
from graspfom.grasp.group import GraspGroup
from graspfom.grasp.gripper import DEFAULT_GRIPPER, WRIST_LENGTH, WRIST_RADIUS, GripperGeometry

if TYPE_CHECKING:
    from scipy.spatial import cKDTree


def swept_box_corners(grasps: GraspGroup, open_margin: float, pregrasp: float,
                      gripper: GripperGeometry = DEFAULT_GRIPPER, clearance: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` (N, 4, 3): the corners of the swept hand's boxes in each grasp's frame (left finger, right
    finger, palm, wrist), each grown by ``clearance``."""
    L, f, h = gripper.finger_length, gripper.finger_thickness, gripper.finger_height
    d = grasps.depths
    half = np.minimum(grasps.widths + open_margin, gripper.max_opening) / 2  # as the attempt opens
    palm_half, r = gripper.outer_width / 2, WRIST_RADIUS
    lo, hi = np.empty((len(d), 4, 3)), np.empty((len(d), 4, 3))
    lo[:, 0, 0] = lo[:, 1, 0] = d - L - pregrasp  # the fingers
    hi[:, 0, 0] = hi[:, 1, 0] = d
    lo[:, 0, 1], hi[:, 0, 1] = half, half + f
    lo[:, 1, 1], hi[:, 1, 1] = -half - f, -half
    lo[:, 2, 0], hi[:, 2, 0] = d - L - f - pregrasp, d - L  # the palm
    lo[:, 2, 1], hi[:, 2, 1] = -palm_half, palm_half
    lo[:, 3, 0], hi[:, 3, 0] = d - L - f - WRIST_LENGTH - pregrasp, d - L - f  # the wrist
    lo[:, 3, 1:], hi[:, 3, 1:] = -r, r
    lo[:, :3, 2], hi[:, :3, 2] = -h / 2, h / 2
    c = float(clearance)
    return lo - c, hi + c


def swept_boxes(grasps: GraspGroup, open_margin: float, pregrasp: float, gripper: GripperGeometry = DEFAULT_GRIPPER,
                clearance: float = 0.0) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The swept hand's boxes in each grasp's frame: ``(lo, hi)`` pairs of (N, 3) corners, one pair per box
    (left finger, right finger, palm, wrist), each grown by ``clearance`` (:func:`swept_box_corners`)."""
    lo, hi = swept_box_corners(grasps, open_margin, pregrasp, gripper, clearance)
    for b in range(lo.shape[1]):
        yield lo[:, b], hi[:, b]


def closing_box(grasps: GraspGroup, open_margin: float, gripper: GripperGeometry = DEFAULT_GRIPPER
                ) -> tuple[np.ndarray, np.ndarray]:
    """The space between the fingers open to min(width + ``open_margin``, max_opening), over their length and
    height at the grasp (x ∈ [depth − finger_length, depth]): everything in it ends up in the closing hand.
    ``(lo, hi)`` (N, 3) corners in each grasp's frame."""
    L, h = gripper.finger_length, gripper.finger_height
    d = grasps.depths
    half = np.minimum(grasps.widths + open_margin, gripper.max_opening) / 2
    ones = np.ones(len(d))
    return (np.stack([d - L, -half, -h / 2 * ones], axis=1), np.stack([d, half, h / 2 * ones], axis=1))


class Obstacles:
    """Points (a scene cloud, mesh surface samples; one frame) indexed once for many swept-hand tests.

    Args:
        points: (P, 3) [m], in the frame of the grasps tested against them.
    """

    def __init__(self, points: npt.ArrayLike) -> None:
        self.points = np.asarray(points, dtype=np.float64).reshape(-1, 3)

    @functools.cached_property
    def tree(self) -> cKDTree | None:
        """KD-tree of the points (built on first use: only grasps that share origins query it); None if empty."""
        from scipy.spatial import cKDTree  # on use: a worker that never tests shared origins skips scipy.spatial

        return cKDTree(self.points) if len(self.points) else None

    def __len__(self) -> int:
        return len(self.points)

    def counts(self, grasps: GraspGroup, open_margin: float, pregrasp: float,
               gripper: GripperGeometry = DEFAULT_GRIPPER, clearance: float = 0.0) -> np.ndarray:
        """(N,) number of points strictly inside a box of :func:`swept_boxes` of each grasp.

        Grasps that share their origin (the candidates of one label point) share one KD-tree query of the
        points within reach; grasps with distinct origins look at every point (on piles a KD-tree query per grasp
        costs more than it saves). Each point is tested against the boxes' bounding box first
        (:func:`graspfom.grasp.kernels.box_counts`).
        """
        return self._counts(grasps, *swept_box_corners(grasps, open_margin, pregrasp, gripper, clearance))

    def counts_in(self, grasps: GraspGroup, boxes: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """(N,) number of points strictly inside any of ``boxes`` (``(lo, hi)`` (N, 3) corners in each grasp's
        frame, as :func:`swept_boxes` and :func:`closing_box` give them)."""
        return self._counts(grasps, np.stack([b[0] for b in boxes], axis=1), np.stack([b[1] for b in boxes], axis=1))

    def _counts(self, grasps: GraspGroup, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """:meth:`counts_in` of the boxes ``lo``..``hi`` (N, boxes, 3)."""
        n = len(grasps)
        if n == 0 or len(self.points) == 0:
            return np.zeros(n, dtype=np.int64)
        t, R = grasps.translations, grasps.rotations
        order = np.lexsort(t.T[::-1])  # equal origins side by side
        starts = np.r_[True, np.any(np.diff(t[order], axis=0) != 0, axis=1)]
        if np.count_nonzero(starts) * 2 > n:  # mostly distinct origins: every grasp looks at every point
            return kernels.box_counts(self.points, R, t, lo, hi)
        inverse = np.empty(n, dtype=np.int64)
        inverse[order] = np.cumsum(starts) - 1  # each grasp's origin, numbered in sorted order
        first = order[starts]
        centres, radii = _bounds(grasps, lo, hi)
        reach = np.zeros(len(first))
        np.maximum.at(reach, inverse, np.linalg.norm(centres - t, axis=1) + radii)
        near = self.tree.query_ball_point(t[first], reach, return_sorted=False)  # one query per origin
        sizes = np.fromiter((len(x) for x in near), dtype=np.int64, count=len(near))
        index = np.concatenate([np.asarray(x, dtype=np.int64) for x in near]) if sizes.sum() else np.zeros(0, np.int64)
        end = np.cumsum(sizes)
        return kernels.box_counts(self.points, R, t, lo, hi, index, (end - sizes)[inverse], end[inverse])


def _bounds(grasps: GraspGroup, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The centre (camera frame) and radius of a sphere around each grasp's boxes ``lo``..``hi`` (N, boxes, 3; its frame)."""
    lo, hi = lo.min(axis=1), hi.max(axis=1)  # (N, 3) the boxes' bounding box, grasp frame
    centres = grasps.translations + np.einsum("nij,nj->ni", grasps.rotations, (lo + hi) / 2)
    return centres, np.linalg.norm(hi - lo, axis=1) / 2


def approach_collides(points: npt.ArrayLike | Obstacles, grasps: GraspGroup, open_margin: float, pregrasp: float,
                      gripper: GripperGeometry = DEFAULT_GRIPPER, min_points: int = 1,
                      clearance: float = 0.0) -> np.ndarray:
    """(N,) bool: at least ``min_points`` of ``points`` (same frame as ``grasps``; an array or prebuilt
    :class:`Obstacles`) lie in the volume the hand covers on its approach (strictly inside a box of
    :func:`swept_boxes`).

    The fingers are open to min(width + ``open_margin``, max_opening).
    """
    obstacles = points if isinstance(points, Obstacles) else Obstacles(points)
    counts = obstacles.counts(grasps, open_margin, pregrasp, gripper, clearance)
    return counts >= max(int(min_points), 1)


def swept_lowest_point(grasps: GraspGroup, open_margin: float, pregrasp: float,
                       gripper: GripperGeometry = DEFAULT_GRIPPER, clearance: float = 0.0) -> np.ndarray:
    """(N,) height [m] of the lowest point of the swept hand, in the frame of ``grasps`` (z of that frame).

    Exact for the boxes of :func:`swept_boxes`: the minimum of a linear function over a box is at a corner.
    """
    n = len(grasps)
    if n == 0:
        return np.zeros(0)
    row = grasps.rotations[:, None, 2, :]  # z of the frame per unit of each grasp axis
    lo, hi = swept_box_corners(grasps, open_margin, pregrasp, gripper, clearance)
    return grasps.translations[:, 2] + np.minimum(row * lo, row * hi).sum(axis=2).min(axis=1)


def approach_below_plane(grasps: GraspGroup, open_margin: float, pregrasp: float, height: float = 0.0,
                         gripper: GripperGeometry = DEFAULT_GRIPPER, clearance: float = 0.0) -> np.ndarray:
    """(N,) bool: the swept hand (grown by ``clearance``) reaches below the plane z = ``height`` of the grasps'
    frame (e.g. the table top, z = 0 in world)."""
    return swept_lowest_point(grasps, open_margin, pregrasp, gripper, clearance) < height


#: Cloud points less than this above the table top [m] are taken for the table itself (depth noise
#: included); the exact plane test covers the table, so they can be left out of the point test.
TABLE_BAND = 0.005


def off_table(points: npt.ArrayLike, T_world_frame: npt.ArrayLike, band: float = TABLE_BAND) -> np.ndarray:
    """(P,) bool: points (in the frame ``T_world_frame`` places in world) higher than ``band`` above z = 0."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    T = np.asarray(T_world_frame, dtype=np.float64)
    return P @ T[2, :3] + T[2, 3] > band
