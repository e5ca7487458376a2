"""The model's compiled loop: the closing-region extents behind its grasp widths (numba).

:func:`closing_extents` moves camera-frame points into grasp frames (columns of ``R``: approach x, closing y,
z) one point at a time and never builds the (hands × points × 3) array numpy needs: a point is dropped at the
first bound it fails (the ball around the origin, then z, x, y). Compiled on first use and cached on disk
(``cache=True``: a later process loads the machine code, ~0.5 s with numba's own start-up, instead of
compiling it, ~1 s); numba is imported only then, so only a worker that runs the model pays for it. Lengths in
metres; float64 throughout. Agrees with the numpy formulation (:func:`graspfom.model.infer.centred_widths`)
up to the last bit of a coordinate: 4 of 12 Clutter-v0 episodes took another path in physics from it.
"""

from __future__ import annotations

import functools
from typing import Callable

import numpy as np


@functools.cache
def _extents_loop() -> Callable[..., None]:
    """The compiled loop of :func:`closing_extents` (writes ``lo`` and ``hi`` in place), built on first use."""
    import numba

    @numba.njit(cache=True, nogil=True)
    def loop(points, R, t, depth, k, depth_base, half_height, max_opening, radius2, lo, hi):
        for s in range(t.shape[0] // k):
            o0, o1, o2 = t[s * k, 0], t[s * k, 1], t[s * k, 2]
            for p in range(points.shape[0]):
                d0, d1, d2 = points[p, 0] - o0, points[p, 1] - o1, points[p, 2] - o2
                if d0 * d0 + d1 * d1 + d2 * d2 > radius2:
                    continue
                for j in range(s * k, s * k + k):
                    z = d0 * R[j, 0, 2] + d1 * R[j, 1, 2] + d2 * R[j, 2, 2]
                    if z > half_height or z < -half_height:
                        continue
                    x = d0 * R[j, 0, 0] + d1 * R[j, 1, 0] + d2 * R[j, 2, 0]
                    if x < -depth_base or x > depth[j]:
                        continue
                    y = d0 * R[j, 0, 1] + d1 * R[j, 1, 1] + d2 * R[j, 2, 1]
                    if y > max_opening or y < -max_opening:
                        continue
                    lo[j] = min(lo[j], y)
                    hi[j] = max(hi[j], y)

    return loop


def closing_extents(points: np.ndarray, R: np.ndarray, t: np.ndarray, depth: np.ndarray, k: int, depth_base: float,
                    half_height: float, max_opening: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (H,): the smallest and largest closing coordinate y of the (P, 3) ``points`` inside each of H hands'
    closing region (x ∈ [−depth_base, depth], |z| ≤ half_height, |y| ≤ max_opening; grasp frame ``R``, origin ``t``),
    +inf / −inf where none is. The hands come in runs of ``k`` with one origin (``t[s·k]``); only points within
    ``radius`` of it are looked at (a ball that must hold the region)."""
    h = len(t)
    lo, hi = np.full(h, np.inf), np.full(h, -np.inf)
    if h and len(points):
        _extents_loop()(_f64(points), _f64(R), _f64(t), _f64(depth), int(k), float(depth_base), float(half_height),
                        float(max_opening), float(radius) ** 2, lo, hi)
    return lo, hi


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)
