"""Compiled loops over points in grasp frames (numba): the swept-hand test's point counts, the model's widths,
graspnetAPI's box test and the antipodal baseline's enclosed points.

Each moves points into grasp frames (columns of ``R``: approach x, closing y, z) one point at a time and never
builds the (grasps × points × 3) arrays numpy needs: a point is dropped at the first bound it fails.
:func:`box_counts` counts the points strictly inside any of a grasp's boxes
(:meth:`graspfom.grasp.approach_check.Obstacles.counts_in`); :func:`closing_extents` gives the extent along the
closing axis of the points inside each hand's closing region (the model's widths,
:func:`graspfom.model.infer.centred_widths_by_seed`); :func:`graspnet_hand_masks` is the GraspNet box hand's
collision and inner-point test (:func:`graspfom.grasp.analytic.gripper_point_masks`: AP, the antipodal baseline);
:func:`slab_sides` what an antipodal candidate encloses. Compiled on first use and cached on disk (``cache=True``:
a later process loads the machine code instead of compiling it); numba is imported only then, ~0.7 s once per
process with its own start-up, so a worker that never tests a hand never pays for it. Lengths in metres;
float64 throughout. Counts equal numpy's on 8.5k GraspFoM, antipodal and oracle calls of Clutter-v0 (a point
exactly on a box face could count differently); the extents agree with numpy to the last bit of a coordinate,
which sends 4 of 12 Clutter-v0 GraspFoM episodes down another path in physics (200 paired episodes: cleared
−0.1 points [−0.9, +0.7], first grasps 0 vs 0).
"""

from __future__ import annotations

import functools
from typing import Callable

import numpy as np


@functools.cache
def _loops() -> tuple[Callable[..., None], ...]:
    """The compiled loops of :func:`closing_extents`, :func:`box_counts`, :func:`graspnet_hand_masks` and
    :func:`slab_sides` (they write their outputs in place), built on first use."""
    import numba

    jit = numba.njit(cache=True, nogil=True)

    @jit
    def extents(points, R, t, depth, k, depth_base, half_height, max_opening, radius2, lo, hi):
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

    @jit
    def counts(points, index, begin, end, R, t, lo, hi, outer_lo, outer_hi, out):
        for g in range(t.shape[0]):
            count = 0
            for m in range(begin[g], end[g]):
                p = index[m] if index.shape[0] else m
                d0, d1, d2 = points[p, 0] - t[g, 0], points[p, 1] - t[g, 1], points[p, 2] - t[g, 2]
                y = d0 * R[g, 0, 1] + d1 * R[g, 1, 1] + d2 * R[g, 2, 1]
                if not (outer_lo[g, 1] < y < outer_hi[g, 1]):
                    continue
                z = d0 * R[g, 0, 2] + d1 * R[g, 1, 2] + d2 * R[g, 2, 2]
                if not (outer_lo[g, 2] < z < outer_hi[g, 2]):
                    continue
                x = d0 * R[g, 0, 0] + d1 * R[g, 1, 0] + d2 * R[g, 2, 0]
                if not (outer_lo[g, 0] < x < outer_hi[g, 0]):
                    continue
                for b in range(lo.shape[1]):
                    if (lo[g, b, 0] < x < hi[g, b, 0] and lo[g, b, 1] < y < hi[g, b, 1]
                            and lo[g, b, 2] < z < hi[g, b, 2]):
                        count += 1
                        break
            out[g] = count

    @jit
    def hand_masks(points, R, t, half, depth, half_height, thickness, depth_base, collides, inner):
        for g in range(t.shape[0]):
            hit = False
            count = 0
            outer = half[g] + thickness
            top = max(depth[g], -depth_base)
            for p in range(points.shape[0]):
                d0, d1, d2 = points[p, 0] - t[g, 0], points[p, 1] - t[g, 1], points[p, 2] - t[g, 2]
                x = d0 * R[g, 0, 0] + d1 * R[g, 1, 0] + d2 * R[g, 2, 0]
                if not (-(depth_base + thickness) < x < top):  # palm, fingers and the space between
                    continue
                z = d0 * R[g, 0, 2] + d1 * R[g, 1, 2] + d2 * R[g, 2, 2]
                if not (-half_height < z < half_height):
                    continue
                ay = abs(d0 * R[g, 0, 1] + d1 * R[g, 1, 1] + d2 * R[g, 2, 1])
                if x > -depth_base:
                    if ay <= half[g]:
                        count += 1
                    elif ay < outer:
                        hit = True
                elif x < -depth_base and ay < outer:
                    hit = True
            collides[g] = hit
            inner[g] = count

    @jit
    def sides(points, normals, R, t, half_height, depth_base, depth, side, lo, hi, count, cos_lo, cos_hi):
        n_points = points.shape[0]
        y = np.empty(n_points)
        inside = np.zeros(n_points, dtype=np.bool_)
        values = np.empty(n_points)
        for g in range(t.shape[0]):
            low, high, m = np.inf, -np.inf, 0
            for p in range(n_points):
                d0, d1, d2 = points[p, 0] - t[g, 0], points[p, 1] - t[g, 1], points[p, 2] - t[g, 2]
                x = d0 * R[g, 0, 0] + d1 * R[g, 1, 0] + d2 * R[g, 2, 0]
                z = d0 * R[g, 0, 2] + d1 * R[g, 1, 2] + d2 * R[g, 2, 2]
                inside[p] = abs(z) < half_height and x > -depth_base and x < depth
                if inside[p]:
                    y[p] = d0 * R[g, 0, 1] + d1 * R[g, 1, 1] + d2 * R[g, 2, 1]
                    low, high, m = min(low, y[p]), max(high, y[p]), m + 1
            lo[g], hi[g], count[g] = low, high, m
            for which in range(2):
                k = 0
                for p in range(n_points):
                    if inside[p] and ((which == 0 and y[p] < low + side) or (which == 1 and y[p] > high - side)):
                        values[k] = abs(normals[p, 0] * R[g, 0, 1] + normals[p, 1] * R[g, 1, 1]
                                        + normals[p, 2] * R[g, 2, 1])
                        k += 1
                median = np.median(values[:k]) if k else np.nan
                if which == 0:
                    cos_lo[g] = median
                else:
                    cos_hi[g] = median

    return extents, counts, hand_masks, sides


def closing_extents(points: np.ndarray, R: np.ndarray, t: np.ndarray, depth: np.ndarray, k: int, depth_base: float,
                    half_height: float, max_opening: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (H,): the smallest and largest closing coordinate y of the (P, 3) ``points`` inside each of H hands'
    closing region (x ∈ [−depth_base, depth], |z| ≤ half_height, |y| ≤ max_opening; grasp frame ``R``, origin ``t``),
    +inf / −inf where none is. The hands come in runs of ``k`` with one origin (``t[s·k]``); only points within
    ``radius`` of it are looked at (a ball that must hold the region)."""
    h = len(t)
    lo, hi = np.full(h, np.inf), np.full(h, -np.inf)
    if h and len(points):
        _loops()[0](_f64(points), _f64(R), _f64(t), _f64(depth), int(k), float(depth_base), float(half_height),
                    float(max_opening), float(radius) ** 2, lo, hi)
    return lo, hi


def box_counts(points: np.ndarray, R: np.ndarray, t: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               index: np.ndarray | None = None, begin: np.ndarray | None = None, end: np.ndarray | None = None
               ) -> np.ndarray:
    """(N,) number of the (P, 3) ``points`` strictly inside any of the (N, B, 3) boxes ``lo``..``hi`` of each of N
    grasps (grasp frame ``R`` (N, 3, 3), origin ``t`` (N, 3)); each point is tested against the boxes' bounding box
    first. With ``index``, grasp g looks only at the points ``index[begin[g]:end[g]]`` (its neighbours); without,
    at every point."""
    n = len(t)
    out = np.zeros(n, dtype=np.int64)
    if n == 0 or len(points) == 0:
        return out
    if index is None:
        index, begin, end = np.zeros(0, dtype=np.int64), np.zeros(n, dtype=np.int64), np.full(n, len(points))
    lo, hi = _f64(lo), _f64(hi)
    _loops()[1](_f64(points), _i64(index), _i64(begin), _i64(end), _f64(R), _f64(t), lo, hi,
                np.ascontiguousarray(lo.min(axis=1)), np.ascontiguousarray(hi.max(axis=1)), out)
    return out


def graspnet_hand_masks(points: np.ndarray, R: np.ndarray, t: np.ndarray, widths: np.ndarray, depths: np.ndarray,
                        half_height: float, thickness: float, depth_base: float) -> tuple[np.ndarray, np.ndarray]:
    """graspnetAPI's box test of N hands against P points: ``(collides, inner)`` (N,) bool and int64 — a point
    strictly inside a finger (−b < x < d, w/2 < |y| < w/2 + f) or the palm (−(b + f) < x < −b, |y| < w/2 + f), with
    |z| < ``half_height``; and how many points lie between the fingers (−b < x < d, |y| ≤ w/2, |z| < ``half_height``).
    Grasp frame ``R`` (N, 3, 3), origin ``t`` (N, 3), widths w and depths d (N,); the tests and bounds of
    :func:`graspfom.grasp.analytic.gripper_point_masks`."""
    n = len(t)
    collides, inner = np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.int64)
    if n and len(points):
        _loops()[2](_f64(points), _f64(R), _f64(t), _f64(widths) / 2.0, _f64(depths), float(half_height),
                    float(thickness), float(depth_base), collides, inner)
    return collides, inner


def slab_sides(points: np.ndarray, normals: np.ndarray, R: np.ndarray, t: np.ndarray, half_height: float,
               depth_base: float, depth: float, side: float) -> tuple[np.ndarray, ...]:
    """What N hands enclose of one object's (P, 3) ``points`` with unit ``normals``: ``(lo, hi, count, cos_lo,
    cos_hi)`` (N,) — the smallest and largest closing coordinate y of the points in the finger slab (|z| <
    ``half_height``, −``depth_base`` < x < ``depth``; +inf / −inf when none is), how many there are, and the median
    |cos| between the closing axis and the normals of the slab points within ``side`` of each end (y < lo + side,
    y > hi − side; NaN when none). Grasp frame ``R`` (N, 3, 3), origin ``t`` (N, 3); metres. The antipodal
    baseline's candidate widths and scores (:mod:`benchmarks.policies.antipodal`)."""
    n = len(t)
    lo, hi = np.full(n, np.inf), np.full(n, -np.inf)
    count, cos_lo, cos_hi = np.zeros(n, dtype=np.int64), np.full(n, np.nan), np.full(n, np.nan)
    if n and len(points):
        _loops()[3](_f64(points), _f64(normals), _f64(R), _f64(t), float(half_height), float(depth_base),
                    float(depth), float(side), lo, hi, count, cos_lo, cos_hi)
    return lo, hi, count, cos_lo, cos_hi


def _i64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int64)


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)
