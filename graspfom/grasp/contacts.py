"""Where the closing fingers first touch a surface, and how much friction those contacts need.

A parallel-jaw grasp (grasp frame: x approach, y closing, fingers at y = ±half of the opening) holds an object by
squeezing it between two pads. Closing, the left pad (at +y) moves towards −y and first meets the surface point of
largest y inside its footprint (x ∈ [depth − finger_length, depth], |z| ≤ finger_height / 2, |y| < half), the right
pad the point of smallest y. Squeezing presses along y; the contact holds by friction only if its surface normal
lies within atan(μ) of the closing axis, so a contact whose outward normal makes the angle θ with ±y needs
μ ≥ tan θ. A surface that slopes away from the pads (a dome, a chamfer, the rounded rim of an upturned bowl)
needs more friction than the pads have and slides out when the hand lifts.

:func:`contact_friction` estimates that need from surface samples with outward normals (a predicted mesh's vertices
and vertex normals): the points within ``band`` of each pad's first contact, their mean normal.
"""

from __future__ import annotations

import numpy as np

from graspfom.grasp.group import GraspGroup
from graspfom.grasp.gripper import DEFAULT_GRIPPER, GripperGeometry

#: Surface points within this distance [m] of a pad's first contact (along the closing axis) form its contact patch.
CONTACT_BAND = 0.002
#: Fewer surface points than this between the open fingers: no estimate (NaN).
MIN_CONTACT_POINTS = 3
#: Grasps transformed at once (bounds the (chunk, points, 3) temporaries).
_CHUNK = 64


def contact_friction(grasps: GraspGroup, points: np.ndarray, normals: np.ndarray, open_margin: float,
                     gripper: GripperGeometry = DEFAULT_GRIPPER, band: float = CONTACT_BAND) -> np.ndarray:
    """(N, 2) friction coefficient the left and right pad's first contacts need (module docstring): tan of the
    angle between the contact patch's mean outward normal and the direction towards that pad; inf where the
    patch faces away from it; NaN where fewer than :data:`MIN_CONTACT_POINTS` of the points lie between the
    fingers open to min(width + ``open_margin``, max_opening).

    Args:
        grasps: N grasps (any frame). points, normals: (M, 3) surface samples and their outward normals in that
            frame (normals of any length).
        open_margin: the opening beyond each grasp's width as the hand approaches [m].
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    Nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    if P.shape != Nrm.shape:
        raise ValueError(f"points {P.shape} and normals {Nrm.shape} must have the same shape")
    n = len(grasps)
    out = np.full((n, 2), np.nan)
    if n == 0 or len(P) < MIN_CONTACT_POINTS:
        return out
    Nrm = Nrm / np.maximum(np.linalg.norm(Nrm, axis=1, keepdims=True), 1e-12)
    L, h = gripper.finger_length, gripper.finger_height
    half_all = np.minimum(grasps.widths + open_margin, gripper.max_opening) / 2
    for lo in range(0, n, _CHUNK):
        sl = slice(lo, min(lo + _CHUNK, n))
        R, t, d, half = grasps.rotations[sl], grasps.translations[sl], grasps.depths[sl], half_all[sl]
        local = np.einsum("mj,gjk->gmk", P, R) - np.einsum("gj,gjk->gk", t, R)[:, None]  # (g, M, 3) grasp frame
        inside = ((local[..., 0] > (d - L)[:, None]) & (local[..., 0] < d[:, None]) & (np.abs(local[..., 2]) <= h / 2)
                  & (np.abs(local[..., 1]) < half[:, None]))
        enough = inside.sum(axis=1) >= MIN_CONTACT_POINTS
        y = local[..., 1]
        ny = Nrm @ R[:, :, 1].T  # (M, g): each normal's component along each grasp's closing axis
        for k, side in enumerate((1.0, -1.0)):  # left pad at +y, right pad at −y
            s = np.where(inside, side * y, -np.inf)
            first = s.max(axis=1, keepdims=True)
            patch = inside & (s >= first - band)
            count = np.maximum(patch.sum(axis=1), 1)
            mean = np.einsum("gm,mk->gk", patch.astype(np.float64), Nrm) / count[:, None]  # (g, 3)
            c = side * np.einsum("gm,gm->g", patch.astype(np.float64), ny.T) / count
            c = c / np.maximum(np.linalg.norm(mean, axis=1), 1e-12)  # cosine to the pad direction
            mu = np.where(c > 1e-12, np.sqrt(np.clip(1.0 - c * c, 0.0, None)) / np.maximum(c, 1e-12), np.inf)
            out[sl, k] = np.where(enough, mu, np.nan)
    return out
