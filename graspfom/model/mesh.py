"""Decode latents into triangle meshes in the camera frame (marching cubes on H_surf logits).

The occupancy logits are evaluated on a ``resolution``³ grid of voxel-centre samples over the latent
cube p̄ ∈ [-1, 1]³, the zero level set is extracted with scikit-image's ``marching_cubes`` and the
vertices are mapped back with p = β + (γ / 2) R_cam_lat p̄. A model trained on the objects grown by δ
(``ModelConfig.occupancy_dilation``) has its vertices moved back inward by δ along their normals (``shrink``),
after a few Taubin smoothing iterations (``smooth``, :func:`taubin_smooth`) that take out the grid's stair steps.
3D Gaussian output is out of scope.

:func:`extract_meshes` does it for a batch of objects coarse-to-fine: the logits on every ``coarse``-th
grid point first (one batched query for all objects), then every grid point of the coarse cells whose
corner logits do not all lie more than ``margin`` from the level on one side — the cells the surface can
cross — one query per object at exactly its own points (objects differ several-fold in how many cells their
surface crosses: one padded batch spent ~45 % of these queries on padding). Elsewhere the grid takes the
trilinear interpolation of the coarse
logits, which keeps their (common) side of the level, so marching cubes sees the same surface as on the
dense grid wherever the field is smooth at the coarse spacing. ``coarse=1`` evaluates every grid point.
"""

from __future__ import annotations

import functools
from typing import Callable, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from graspfom.meshes import PredictedMesh, empty_mesh, vertex_normals  # noqa: F401  (re-exported)

PredictedSurface = Callable[[torch.Tensor], torch.Tensor]

#: ``query(p_bar, objects)``: occupancy logits (n, Q) at p̄ (n, Q, 3) of the objects ``objects`` (a slice of
#: length n of the batch passed to :func:`extract_meshes`).
BatchedSurface = Callable[[torch.Tensor, slice], torch.Tensor]


def _axis(resolution: int) -> np.ndarray:
    """Voxel-centre coordinates p̄ of the grid indices 0..resolution-1 (index j ↦ (j + 0.5) / res · 2 − 1)."""
    return (np.arange(resolution) + 0.5) / resolution * 2.0 - 1.0


#: Where an object may be: (M, 3) camera-frame points [m] → (M,) signed margin [m], ≥ 0 where it may (inf: no
#: constraint). A mesh cut to it is the predicted occupancy intersected with that space (:func:`above_plane`,
#: :func:`behind_depth`).
AllowedSpace = Callable[[np.ndarray], np.ndarray]


def above_plane(normal: np.ndarray, offset: float) -> AllowedSpace:
    """The camera-frame half space normal · x + offset ≥ 0 (e.g. above the table top: the camera pose's world-z row)."""
    n, c = np.asarray(normal, dtype=np.float64), float(offset)
    return lambda x: x @ n + c


def behind_depth(depth: np.ndarray, K: np.ndarray, margin: float, window: int = 5) -> AllowedSpace:
    """The space not seen empty by the camera: a point is allowed unless it lies more than ``margin`` [m] in front of
    the observed surface — the nearest valid depth [m] within ``window`` × ``window`` pixels of its projection (so
    a silhouette's neighbouring pixels never carve the object's own side). Pixels without depth, points outside
    the image or behind the camera: no constraint."""
    from scipy.ndimage import minimum_filter1d

    K = np.asarray(K, dtype=np.float64)
    raw = np.asarray(depth, dtype=np.float64)
    h, w = raw.shape

    @functools.lru_cache(maxsize=1)
    def nearest() -> np.ndarray:  # filtered on first use: a view whose meshes are not decoded never pays for it
        D = np.where(raw > 0, raw, np.inf)
        for axis in (0, 1):  # the window's minimum, separably
            D = minimum_filter1d(D, size=int(window), axis=axis, mode="nearest")
        return D

    def allowed(x: np.ndarray) -> np.ndarray:
        D = nearest()
        out = np.full(len(x), np.inf)
        z = x[:, 2]
        front = np.nonzero(z > 1e-6)[0]
        u = np.rint(K[0, 0] * x[front, 0] / z[front] + K[0, 2]).astype(np.int64)
        v = np.rint(K[1, 1] * x[front, 1] / z[front] + K[1, 2]).astype(np.int64)
        seen = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        idx = front[seen]
        out[idx] = z[idx] - (D[v[seen], u[seen]] - margin)  # inf where no pixel of the window has depth
        return out

    return allowed


def _dilated6(mask: np.ndarray) -> np.ndarray:
    """``mask`` (3-D bool) or any of its 6 face neighbours: scipy's ``binary_dilation`` with the 6-connected cross
    and nothing outside the array, by shifted ORs (~10x faster on a 40³ grid)."""
    out = mask.copy()
    for axis in range(mask.ndim):
        lo, hi = [slice(None)] * mask.ndim, [slice(None)] * mask.ndim
        lo[axis], hi[axis] = slice(None, -1), slice(1, None)
        out[tuple(hi)] |= mask[tuple(lo)]
        out[tuple(lo)] |= mask[tuple(hi)]
    return out


def _cut(volume: np.ndarray, level: float, scale: float, shift: np.ndarray, R_cam_lat: np.ndarray,
         allowed: Sequence[AllowedSpace]) -> np.ndarray:
    """``volume`` intersected with every allowed space: min(logit − level, margin in voxels) + level at each voxel
    centre, so the level set is the predicted surface inside the allowed space and that space's boundary where
    the prediction crosses it."""
    resolution = volume.shape[0]
    # the voxels inside the prediction and their 6 neighbours: every edge the level set crosses has both ends
    # here, so evaluating the spaces nowhere else changes no vertex
    inside = np.nonzero(_dilated6(volume > level))
    a = _axis(resolution)
    centres = np.stack([a[i] for i in inside], axis=-1)
    x = 0.5 * scale * centres @ np.asarray(R_cam_lat).T + np.asarray(shift)  # camera frame [m]
    margin = np.min([g(x) for g in allowed], axis=0)
    voxel = scale / resolution  # [m] per grid step (p̄ spacing 2 / resolution, half of it scale)
    out = volume.copy()
    out[inside] = np.minimum(volume[inside] - level, margin / voxel) + level
    return out


#: Taubin's steps per iteration: a shrinking one λ and an inflating one μ, |μ| > λ (Taubin 1995; pass band k ≈ 0.1).
TAUBIN_LAMBDA, TAUBIN_MU = 0.5, -0.53


def taubin_smooth(vertices: np.ndarray, faces: np.ndarray, iterations: int) -> np.ndarray:
    """(V, 3) vertices after ``iterations`` Taubin λ|μ steps of the uniform (umbrella) Laplacian over the mesh's
    edges: marching cubes' voxel-scale stair steps go, the shape's size stays (no shrinking, unlike plain Laplacian
    smoothing). A vertex in no face stays where it is. Units and frame are the input's.

    Compiled (numba): each vertex's neighbours in increasing index order, summed in that order and times
    1 / degree — the arithmetic of a CSR adjacency matrix product (scipy's), so the same bits, ~2x faster."""
    v = np.asarray(vertices, dtype=np.float64)
    if iterations <= 0 or len(faces) == 0:
        return v
    adjacency, smooth = _taubin_loops()
    indptr, neighbours = adjacency(np.ascontiguousarray(faces, dtype=np.int64), len(v))
    return smooth(v.copy(), indptr, neighbours, int(iterations), TAUBIN_LAMBDA, TAUBIN_MU)


@functools.cache
def _taubin_loops():
    """The compiled loops of :func:`taubin_smooth` (numba, cached on disk; imported on first use)."""
    import numba

    jit = numba.njit(cache=True, nogil=True)

    @jit
    def adjacency(faces, n):  # CSR rows: each vertex's distinct edge neighbours, increasing
        count = np.zeros(n + 1, dtype=np.int64)
        for f in range(faces.shape[0]):
            for c in range(3):
                count[faces[f, c] + 1] += 2
        start = np.cumsum(count)
        fill = start[:-1].copy()
        cols = np.empty(6 * faces.shape[0], dtype=np.int64)
        for f in range(faces.shape[0]):
            for c in range(3):
                a, b = faces[f, c], faces[f, (c + 1) % 3]
                cols[fill[a]] = b
                fill[a] += 1
                cols[fill[b]] = a
                fill[b] += 1
        indptr = np.zeros(n + 1, dtype=np.int64)
        out = 0
        for r in range(n):
            lo = start[r]
            for i in range(lo + 1, start[r + 1]):  # insertion sort of the (few) entries of row r
                x, j = cols[i], i - 1
                while j >= lo and cols[j] > x:
                    cols[j + 1] = cols[j]
                    j -= 1
                cols[j + 1] = x
            row_start = out
            for i in range(lo, start[r + 1]):
                if out == row_start or cols[i] != cols[out - 1]:
                    cols[out] = cols[i]
                    out += 1
            indptr[r + 1] = out
        return indptr, cols[:out].copy()

    @jit
    def smooth(v, indptr, cols, iterations, lam, mu):
        n = v.shape[0]
        inverse = np.zeros(n)
        for r in range(n):
            if indptr[r + 1] > indptr[r]:
                inverse[r] = 1.0 / np.float64(indptr[r + 1] - indptr[r])
        out = np.empty_like(v)
        for _ in range(iterations):
            for step in (lam, mu):
                for r in range(n):
                    for a in range(3):
                        if indptr[r + 1] == indptr[r]:  # in no face: the umbrella is the vertex itself
                            out[r, a] = v[r, a] + step * (v[r, a] - v[r, a])
                            continue
                        total = 0.0
                        for jj in range(indptr[r], indptr[r + 1]):
                            total += v[cols[jj], a]
                        out[r, a] = v[r, a] + step * (total * inverse[r] - v[r, a])
                v, out = out, v
        return v

    return adjacency, smooth


def _mesh_from_volume(volume: np.ndarray, level: float, scale: float, shift: np.ndarray, R_cam_lat: np.ndarray,
                      allowed: Sequence[AllowedSpace] = (), shrink: float = 0.0, smooth: int = 0) -> PredictedMesh:
    from skimage.measure import marching_cubes  # optional dependency: scikit-image

    if allowed:
        volume = _cut(volume, level, scale, shift, R_cam_lat, allowed)
    resolution = volume.shape[0]
    padded = np.pad(volume, 1, constant_values=min(float(volume.min()), level) - 1.0)
    if not (padded.min() < level < padded.max()):
        return empty_mesh()
    verts, faces, _, _ = marching_cubes(padded, level=level, spacing=(2.0 / resolution,) * 3)
    p_bar = verts + (_axis(resolution)[0] - 2.0 / resolution)  # padded index j ↔ voxel centre axis[j − 1]
    vertices = 0.5 * scale * p_bar @ np.asarray(R_cam_lat).T + np.asarray(shift)
    faces = faces[:, ::-1].astype(np.int64).copy()
    vertices = taubin_smooth(vertices, faces, smooth)
    if shrink:
        vertices = vertices - shrink * vertex_normals(vertices, faces)
    return PredictedMesh(vertices=vertices, faces=faces)


@torch.no_grad()
def extract_mesh(logits_fn: PredictedSurface, scale: float, shift: np.ndarray, R_cam_lat: np.ndarray,
                 resolution: int = 48, level: float = 0.0, chunk: int = 32768,
                 allowed: Sequence[AllowedSpace] = (), shrink: float = 0.0, smooth: int = 0) -> PredictedMesh:
    """Mesh of {logit > level} on the dense grid; ``logits_fn`` maps (1, Q, 3) p̄ → (1, Q) logits (one object).
    ``smooth``: Taubin iterations on the vertices (:func:`taubin_smooth`), before ``shrink``.
    ``shrink`` [m]: the vertices are moved inward by it along their normals (a field of the object grown by it).

    Returns an empty mesh when the level set does not cross the grid (nothing or everything inside).
    """
    volume = _dense_volume(logits_fn, resolution, chunk)
    return _mesh_from_volume(volume, level, scale, shift, R_cam_lat, allowed, shrink, smooth)


def _dense_volume(logits_fn: PredictedSurface, resolution: int, chunk: int = 32768) -> np.ndarray:
    """(r, r, r) float64 logits of one object at every voxel centre, queried ``chunk`` points at a time."""
    axis = _axis(resolution)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    q = torch.as_tensor(grid, dtype=torch.float32)[None]
    values = torch.cat([logits_fn(q[:, s : s + chunk]) for s in range(0, q.shape[1], chunk)], dim=1)
    return values[0].reshape(resolution, resolution, resolution).double().numpy()


def _refine_indices(coarse_values: np.ndarray, stride: int, resolution: int, level: float, margin: float
                    ) -> np.ndarray:
    """(M, 3) grid indices of every point of the coarse cells the surface may cross (see the module docstring)."""
    c = coarse_values
    corners = np.stack([c[i : i + c.shape[0] - 1, j : j + c.shape[1] - 1, k : k + c.shape[2] - 1]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    active = ~((corners.min(axis=0) > level + margin) | (corners.max(axis=0) < level - margin))
    # grid index j lies in coarse cell j // stride and, on a cell boundary (j % stride == 0), in the cell
    # before it too: a point is refined when a cell it lies in is active (the dilation, one axis at a time)
    j = np.arange(resolution)
    own, before = j // stride, j // stride - 1
    n_cells = active.shape[0]
    own_ok, before_ok = own < n_cells, (j % stride == 0) & (before >= 0)
    mark = active
    for axis in range(3):
        a = np.take(mark, np.minimum(own, n_cells - 1), axis=axis)
        b = np.take(mark, np.maximum(before, 0), axis=axis)
        shape = [1, 1, 1]
        shape[axis] = resolution
        mark = (a & own_ok.reshape(shape)) | (b & before_ok.reshape(shape))
    return np.argwhere(mark)


@torch.no_grad()
def extract_meshes(query: BatchedSurface, scales: Sequence[float], shifts: Sequence[np.ndarray],
                   rotations: Sequence[np.ndarray], resolution: int = 48, coarse: int = 3, margin: float = 2.0,
                   level: float = 0.0, allowed: Sequence[AllowedSpace] = (), shrink: float = 0.0, smooth: int = 0
                   ) -> list[PredictedMesh]:
    """Meshes of B objects coarse-to-fine (module docstring); ``query`` gives the logits of a slice of them
    (:data:`BatchedSurface`): all B at once on the coarse lattice, then one object at a time.

    ``scales`` (γ), ``shifts`` (β) and ``rotations`` (R_cam_lat) place each object's cube in the camera frame.
    ``allowed``: every mesh is cut to these spaces (:data:`AllowedSpace`: above the table, not seen empty).
    ``shrink`` [m]: vertices moved inward by it along their normals (a field of the objects grown by it).
    ``smooth``: Taubin iterations on each mesh's vertices before the shrink (:func:`taubin_smooth`).
    """
    return extract_mesh_levels(query, scales, shifts, rotations, (level,), resolution, coarse, margin, allowed,
                               shrink, smooth)[0]


@torch.no_grad()
def extract_mesh_levels(query: BatchedSurface, scales: Sequence[float], shifts: Sequence[np.ndarray],
                        rotations: Sequence[np.ndarray], levels: Sequence[float], resolution: int = 48,
                        coarse: int = 3, margin: float = 2.0, allowed: Sequence[AllowedSpace] = (),
                        shrink: float = 0.0, smooth: int = 0) -> list[list[PredictedMesh]]:
    """:func:`extract_meshes` at several logit ``levels`` from one evaluation of the field: ``out[j][i]`` is
    object i's mesh of {logit > levels[j]}. The grid is refined around ``levels[0]``; every other level must lie
    within ``margin`` of it, where the refined grid holds the exact logits too (so each mesh is the one
    :func:`extract_meshes` gives at its level alone, to the refinement's cells)."""
    levels = [float(v) for v in levels]
    if not levels:
        raise ValueError("extract_mesh_levels needs at least one level")
    far = [v for v in levels[1:] if abs(v - levels[0]) >= margin]
    if coarse > 1 and far:
        raise ValueError(f"levels {far} lie {margin} or more from levels[0] = {levels[0]}: the coarse-to-fine grid is "
                         f"exact only within margin = {margin} of it (use a larger margin or coarse=1)")
    volumes = _volumes(query, len(scales), resolution, coarse, margin, levels[0])
    return [[_mesh_from_volume(volumes[i], lv, scales[i], shifts[i], rotations[i], allowed, shrink, smooth)
             for i in range(len(scales))] for lv in levels]


def _volumes(query: BatchedSurface, b: int, resolution: int, coarse: int, margin: float, level: float) -> np.ndarray:
    """(B, r, r, r) float64 logits of B objects on the voxel-centre grid: every point (``coarse`` ≤ 1), or the
    coarse lattice interpolated and the cells within ``margin`` of ``level`` evaluated exactly."""
    axis = _axis(resolution)
    if b == 0:
        return np.zeros((0, resolution, resolution, resolution))
    if coarse <= 1:
        return np.stack([_dense_volume(lambda q, i=i: query(q, slice(i, i + 1)), resolution) for i in range(b)])
    n_coarse = -(-(resolution - 1) // coarse) + 1  # coarse lattice reaches (or passes) the last grid index
    axis_c = (np.arange(n_coarse) * coarse + 0.5) / resolution * 2.0 - 1.0
    lattice = np.stack(np.meshgrid(axis_c, axis_c, axis_c, indexing="ij"), -1).reshape(-1, 3)
    q = torch.as_tensor(lattice, dtype=torch.float32)[None].expand(b, -1, -1)
    coarse_vals = query(q, slice(0, b)).reshape(b, n_coarse, n_coarse, n_coarse)
    size = (n_coarse - 1) * coarse + 1
    dense = F.interpolate(coarse_vals[:, None], size=(size,) * 3, mode="trilinear", align_corners=True)
    volumes = dense[:, 0, :resolution, :resolution, :resolution].double().numpy().copy()
    coarse_np = coarse_vals.double().numpy()
    for i in range(b):
        r = _refine_indices(coarse_np[i], coarse, resolution, level, margin)
        if len(r):
            fine = query(torch.as_tensor(axis[r], dtype=torch.float32)[None], slice(i, i + 1))
            volumes[i][r[:, 0], r[:, 1], r[:, 2]] = fine[0].double().numpy()
    return volumes
