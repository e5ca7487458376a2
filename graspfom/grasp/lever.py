"""Gravity lever of a grasp: how far off the closing axis the object's weight pulls.

A parallel-jaw grasp holds an object against rotation about its closing axis (the line through both contacts)
only by the friction torque of its two pads. The object's weight, acting at its centre of mass ``c``, turns it
about that axis with torque ``m g · lever``, where ``lever`` is the horizontal distance from ``c`` to the
axis as gravity sees it:

    lever = |((c − p) × ẑ) · y|,    p = t + depth · a   (the contact centre, the TCP; y = R[:, 1], closing)

with ``t``, ``R``, ``depth`` from the grasp row and ``ẑ`` world up. A grasp through the centre of mass (or one
whose closing axis is vertical) has lever 0; an off-centre grasp on a heavy box has several centimetres, and
slips (the pads' torque does not grow with the weight's).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from graspfom.grasp.group import GraspGroup

#: World up (the frame of the grasps and of the centre of mass passed in).
UP = np.array([0.0, 0.0, 1.0])


def gravity_lever(grasps: GraspGroup, com: npt.ArrayLike) -> np.ndarray:
    """(N,) lever [m] of the weight about each grasp's closing axis through its contact centre
    (:meth:`GraspGroup.tcp_positions`).

    ``grasps`` and ``com`` — one (3,) centre of mass for every grasp, or (N, 3) one per grasp — in the world
    frame (z up).
    """
    c = np.broadcast_to(np.asarray(com, dtype=np.float64), (len(grasps), 3))
    offset = c - grasps.tcp_positions()
    return np.abs(np.einsum("nj,nj->n", np.cross(offset, UP), grasps.rotations[:, :, 1]))
