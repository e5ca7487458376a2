"""Vectorised analytic grasp checks shared by the GraspNet AP evaluator and the grasp annotator.

Everything here reproduces graspnetAPI 1.2.11 / dex-net (see ``graspnet-eval-spec.md`` §3.3–3.4):

* :func:`gripper_point_masks` — the gripper-box point test (finger/palm collision and the points
  between the fingers), with the boxes of :data:`graspfom.grasp.DEFAULT_GRIPPER`;
* :func:`find_contacts` — dex-net's ``close_fingers``: march each jaw inwards along the closing axis on
  the object SDF, quadratic zero crossing, SVD surface normal;
* :func:`friction_scores` — the antipodal friction-cone test, read off the cone angle once per grasp
  (``s`` = the smallest μ in :data:`FRICTION_COEFFICIENTS` with force closure, −1 if none);
* :func:`voxel_downsample` — Open3D's ``voxel_down_sample`` (voxel centroids).

Numpy, but for the box test's loop over points (numba, :mod:`graspfom.grasp.kernels`). Frames: the caller
passes points and grasp poses in one frame (camera frame for the box test, object frame for the SDF); lengths
in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from graspfom.grasp.gripper import DEFAULT_GRIPPER, GripperGeometry
from graspfom.grasp.sdf import SdfGrid

#: Friction coefficients of graspnetAPI's evaluation (AP is the mean over these); ascending.
FRICTION_COEFFICIENTS: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)
#: dex-net: line-of-action samples per grid cell (``Grasp.samples_per_grid``).
SAMPLES_PER_GRID = 2
#: dex-net: the zero crossing must lie within this many grid cells of the first fitted sample.
ZERO_CROSSING_EPS = 1.0
#: dex-net: radius [grid cells] of the 27-sample neighbourhood used for the SVD normal.
NORMAL_DELTA = 1.5
#: graspnetAPI: a grasp with fewer points than this between the fingers is "empty".
EMPTY_THRESHOLD = 10


def _normal_offsets() -> np.ndarray:
    d = np.array([-NORMAL_DELTA, 0.0, NORMAL_DELTA])
    grid = np.stack(np.meshgrid(d, d, d, indexing="ij"), axis=-1).reshape(-1, 3)  # dx outer, dz inner
    norm = np.linalg.norm(grid, axis=1, keepdims=True)
    return np.where(norm > 0, NORMAL_DELTA * grid / np.where(norm > 0, norm, 1.0), 0.0)


_OFFSETS = _normal_offsets()  # (27, 3)


def gripper_point_masks(
    points: npt.ArrayLike,
    rotations: npt.ArrayLike,
    translations: npt.ArrayLike,
    widths: npt.ArrayLike,
    depths: npt.ArrayLike,
    gripper: GripperGeometry = DEFAULT_GRIPPER,
) -> tuple[np.ndarray, np.ndarray]:
    """Box test of graspnetAPI's ``collision_detection`` for N grasps against P points (one frame).

    Points p go into each gripper frame as ``p' = Rᵀ(p − t)``. With h = finger_height,
    f = finger_thickness, b = depth_base, w = width, d = depth (strict inequalities as upstream):
    fingers ``−b < x' < d``, ``w/2 < |y'| < w/2 + f``; palm ``−(b+f) < x' < −b``, ``|y'| < w/2 + f``;
    all boxes ``|z'| < h/2``; inner ``−b < x' < d``, ``|y'| ≤ w/2``. A compiled loop over the points of each
    grasp (:func:`graspfom.grasp.kernels.graspnet_hand_masks`): the same masks as the (N, P, 3) numpy test on
    every one of 6,004 antipodal, top-down and GraspFoM hands of Clutter-v0 (policy and AP calls), 20× faster.

    Args:
        points: (P, 3) scene points [m].
        rotations: (N, 3, 3) gripper rotations (columns x approach, y closing, z).
        translations: (N, 3) gripper origins [m]. widths, depths: (N,) [m].

    Returns:
        ``(collides, inner_count)``: (N,) bool (a finger or the palm contains a point) and (N,) int64.
    """
    from graspfom.grasp.kernels import graspnet_hand_masks

    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    R = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    t = np.asarray(translations, dtype=np.float64).reshape(-1, 3)
    n = R.shape[0]
    w = np.broadcast_to(np.asarray(widths, dtype=np.float64), (n,))
    d = np.broadcast_to(np.asarray(depths, dtype=np.float64), (n,))
    return graspnet_hand_masks(P, R, t, w, d, gripper.finger_height / 2, gripper.finger_thickness, gripper.depth_base)


def voxel_downsample(points: npt.ArrayLike, voxel_size: float) -> np.ndarray:
    """Open3D ``voxel_down_sample``: the centroid of the points in each voxel. (M, 3), sorted by voxel.

    Voxels are anchored at ``min(points) − voxel_size / 2``; sums accumulate in input order, as Open3D's.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not voxel_size > 0:
        raise ValueError(f"voxel_size must be > 0 m, got {voxel_size!r}")
    if p.shape[0] == 0:
        return np.zeros((0, 3))
    lo = p.min(axis=0) - voxel_size * 0.5
    idx = np.floor((p - lo) / voxel_size).astype(np.int64)
    _, inverse = np.unique(idx, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    m = int(inverse.max()) + 1
    sums = np.zeros((m, 3))
    np.add.at(sums, inverse, p)
    counts = np.bincount(inverse, minlength=m).astype(np.float64)
    return sums / counts[:, None]


@dataclass(frozen=True)
class Contacts:
    """Jaw contacts found on an SDF for N grasps (object frame).

    Attributes:
        found: (N,) bool, both jaws found a surface contact with a valid normal.
        points: (N, 2, 3) contact points [m] (NaN where not found).
        normals: (N, 2, 3) unit surface normals (sign arbitrary; NaN where not found).
    """

    found: np.ndarray
    points: np.ndarray
    normals: np.ndarray


def _zero_crossings(x1: np.ndarray, y: np.ndarray, x2: np.ndarray, x3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dex-net ``find_zero_crossing_quadratic`` for M triples (grid coords). Returns (ok (M,), x_zc (M,3))."""
    m = x1.shape[0]
    v = x2 - x1
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    k = np.argmax(v != 0, axis=1)
    rows = np.arange(m)
    t2 = (x2 - x1)[rows, k] / v[rows, k]
    t3 = (x3 - x1)[rows, k] / v[rows, k]
    X = np.zeros((m, 3, 3))
    X[:, 0, 2] = 1.0
    X[:, 1] = np.stack([t2**2, t2, np.ones(m)], axis=1)
    X[:, 2] = np.stack([t3**2, t3, np.ones(m)], axis=1)
    ok = np.abs(np.linalg.det(X)) > 0
    coef = np.zeros((m, 3))
    if ok.any():
        coef[ok] = np.linalg.solve(X[ok], y[ok][..., None])[..., 0]
    a, b, c = coef[:, 0], coef[:, 1], coef[:, 2]
    ok &= np.abs(a) >= 1e-10
    t = np.full(m, np.nan)
    gen = ok & (c != 0)
    if gen.any():
        comp = np.zeros((int(gen.sum()), 2, 2))
        comp[:, 0, 0] = -b[gen] / a[gen]
        comp[:, 0, 1] = -c[gen] / a[gen]
        comp[:, 1, 0] = 1.0
        roots = np.linalg.eigvals(comp).astype(np.complex128)  # np.roots' order
        valid = (roots.imag == 0) & (roots.real >= 0) & (roots.real <= 10)
        pick = np.where(valid[:, 1], roots[:, 1].real, np.where(valid[:, 0], roots[:, 0].real, np.nan))
        t[gen] = pick
    t[ok & (c == 0)] = 0.0  # np.roots appends the root 0 last
    vertex = ok & np.isnan(t)
    t[vertex] = -b[vertex] / (2.0 * a[vertex])
    ok &= (t >= -ZERO_CROSSING_EPS) & (t <= ZERO_CROSSING_EPS)
    return ok, x1 + np.where(ok, t, 0.0)[:, None] * v


def _jaw_contacts(sdf: SdfGrid, starts: np.ndarray, axes: np.ndarray, widths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One jaw per grasp: march from ``starts`` along ``axes`` for width/2. Returns (found, u_zc grid coords)."""
    n = starts.shape[0]
    counts = np.maximum((SAMPLES_PER_GRID * (sdf.inverse_resolution * widths) / 2).astype(np.int64), 3)
    s_max = int(counts.max())
    i = np.arange(s_max)[None, :]
    half = widths / 2.0
    tt = i * (half / (counts - 1))[:, None]
    tt = np.where(i == (counts - 1)[:, None], half[:, None], tt)
    valid = i < counts[:, None]
    pts = starts[:, None, :] + tt[..., None] * axes[:, None, :]  # (n, S, 3) object frame
    u = sdf.to_grid(pts.astype(np.float32).astype(np.float64))  # dex-net casts to float32
    vals = np.where(valid, sdf.query_grid(np.where(valid[..., None], u, 0.0)), np.inf)
    on_surface = valid & (np.abs(vals) < sdf.surface_threshold)
    gi, si = np.nonzero(on_surface)
    last = counts[gi] - 1
    first_idx = np.where(si == 0, 0, np.where(si == last, last - 2, si - 1))
    rows = np.stack([first_idx, first_idx + 1, first_idx + 2], axis=1)
    ok, zc = _zero_crossings(u[gi, rows[:, 0]], vals[gi[:, None], rows], u[gi, rows[:, 1]], u[gi, rows[:, 2]])
    nxt = np.minimum(si + 1, s_max - 1)
    ok &= (si == last) | ~(np.abs(vals[gi, nxt]) < np.abs(vals[gi, si]))
    found = np.zeros(n, dtype=bool)
    u_zc = np.full((n, 3), np.nan)
    order = np.nonzero(ok)[0]  # nonzero is row-major: first hit per grasp comes first
    g_hit, first = np.unique(gi[order], return_index=True)
    found[g_hit] = True
    u_zc[g_hit] = zc[order[first]]
    return found, u_zc


def _surface_normals(sdf: SdfGrid, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dex-net ``surface_normal`` at M grid points. Returns (ok (M,), unit normals (M,3), grid frame)."""
    m = u.shape[0]
    tau = sdf.surface_threshold
    ok = np.abs(sdf.query_grid(u)) < tau
    samples = u[:, None, :] + _OFFSETS[None, :, :]  # (M, 27, 3)
    keep = np.abs(sdf.query_grid(samples)) < tau
    cnt = keep.sum(axis=1)
    mean = (samples * keep[..., None]).sum(axis=1) / np.maximum(cnt, 1)[:, None]
    A = np.where(keep[..., None], samples - mean[:, None, :], 0.0)
    normals = np.full((m, 3), np.nan)
    if m:
        U, _, _ = np.linalg.svd(np.swapaxes(A, 1, 2))
        normals = U[:, :, 2]
    return ok & (cnt > 0), normals


def find_contacts(sdf: SdfGrid, centers: npt.ArrayLike, axes: npt.ArrayLike, widths: npt.ArrayLike) -> Contacts:
    """dex-net ``ParallelJawPtGrasp3D.close_fingers`` (no approach check) for N grasps, object frame.

    Args:
        sdf: the object's SDF.
        centers: (N, 3) contact-line centres [m] (graspnetAPI: the fingertip point t + depth · approach).
        axes: (N, 3) unit closing axes.
        widths: (N,) opening widths [m]; jaws start at ``center ∓ width/2 · axis`` and march inwards.
    """
    c = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
    w = np.broadcast_to(np.asarray(widths, dtype=np.float64), (c.shape[0],)).copy()
    n = c.shape[0]
    points = np.full((n, 2, 3), np.nan)
    normals = np.full((n, 2, 3), np.nan)
    found = w > 0
    if n == 0 or not found.any():
        return Contacts(np.zeros(n, dtype=bool), points, normals)
    idx = np.nonzero(found)[0]
    m = idx.size
    half = (w[idx] / 2.0)[:, None]
    starts = np.concatenate([c[idx] - half * b[idx], c[idx] + half * b[idx]])  # jaw 1 then jaw 2
    dirs = np.concatenate([b[idx], -b[idx]])
    ok, u_zc = _jaw_contacts(sdf, starts, dirs, np.concatenate([w[idx], w[idx]]))
    p = sdf.to_object(np.where(ok[:, None], u_zc, 0.0).astype(np.float32).astype(np.float64))
    u_c = sdf.to_grid(p.astype(np.float32).astype(np.float64))
    ok_n, nrm = _surface_normals(sdf, u_c)
    ok &= ok_n
    for jaw in range(2):
        sl = slice(jaw * m, (jaw + 1) * m)
        okj = ok[sl]
        points[idx[okj], jaw] = p[sl][okj]
        normals[idx[okj], jaw] = nrm[sl][okj]
        found[idx[~okj]] = False
    return Contacts(found, points, normals)


def cone_angles(contacts: Contacts) -> np.ndarray:
    """(N, 2) angle [rad] between each contact's normal line and the contact-to-contact line.

    NaN where no contacts exist; 0 where round-off puts the cosine above 1 (dex-net's NaN passes every μ).
    """
    p1, p2 = contacts.points[:, 0], contacts.points[:, 1]
    diff = p2 - p1
    dist = np.linalg.norm(diff, axis=1)
    out = np.full((p1.shape[0], 2), np.nan)
    for j, nrm in enumerate((contacts.normals[:, 0], contacts.normals[:, 1])):
        proj = np.abs(np.einsum("ij,ij->i", nrm, diff)) / np.linalg.norm(nrm, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[:, j] = np.arccos(proj / dist)
    ok = contacts.found & (dist > 0)
    out[ok] = np.nan_to_num(out[ok], nan=0.0)
    out[~ok] = np.nan
    return out


def friction_scores(angles: npt.ArrayLike, mus: tuple[float, ...] = FRICTION_COEFFICIENTS) -> np.ndarray:
    """(N,) smallest μ in ``mus`` whose friction cone holds both contacts (α ≤ atan μ), else −1.

    ``angles`` is (N, 2) from :func:`cone_angles`; a NaN row (no contacts) scores −1.
    """
    a = np.asarray(angles, dtype=np.float64).reshape(-1, 2)
    score = np.full(a.shape[0], -1.0)
    have = ~np.isnan(a).any(axis=1)
    worst = np.where(have, a.max(axis=1), np.inf)
    for mu in sorted(mus, reverse=True):
        score[have & ~(worst > np.arctan(mu))] = mu
    return score


def grasp_quality(sdf: SdfGrid, centers: npt.ArrayLike, axes: npt.ArrayLike, widths: npt.ArrayLike,
                  mus: tuple[float, ...] = FRICTION_COEFFICIENTS) -> np.ndarray:
    """graspnetAPI ``get_grasp_score`` for N grasps in the object frame: (N,) μ score or −1."""
    return friction_scores(cone_angles(find_contacts(sdf, centers, axes, widths)), mus)
