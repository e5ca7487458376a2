"""Compiled trilinear sampling of a channels-last latent grid at p̄ (numba), for inference.

:func:`sample_channels_last` computes what :func:`graspfom.model.prior.sample_grid` computes with
``F.grid_sample`` (voxel centres at p̄ = −1 + (2i + 1)/G, ``align_corners=False``, the border value outside
the cube), one point at a time over a (G, G, G, C) grid whose channels lie next to each other: on one CPU
thread ~5× faster than ``grid_sample`` for the occupancy decoder's 32 channels (which reads the
(C, G, G, G) layout channel by channel). Weights in float64, sums in float32 like ``grid_sample``'s; the two
agree to float32 rounding (~1e-7 relative), not bit for bit. No gradient: training keeps ``sample_grid``.

Compiled on first use and cached on disk (``cache=True``); numba is imported only then.
"""

from __future__ import annotations

import functools
from typing import Callable

import numpy as np


@functools.cache
def _kernel() -> Callable[..., None]:
    import numba

    @numba.njit(cache=True, nogil=True)
    def trilinear(grid, p_bar, out):
        g = grid.shape[0]
        top = g - 1.0
        c_dim = grid.shape[3]
        for q in range(p_bar.shape[0]):
            idx = np.empty(6, dtype=np.int64)
            frac = np.empty(3)
            for a in range(3):
                x = ((p_bar[q, a] + 1.0) * g - 1.0) * 0.5  # voxel units, centre of voxel i at x = i
                x = min(max(x, 0.0), top)  # border padding: clamp the coordinate
                i0 = int(np.floor(x))
                idx[2 * a] = i0
                idx[2 * a + 1] = min(i0 + 1, g - 1)
                frac[a] = x - i0
            fx, fy, fz = frac[0], frac[1], frac[2]
            for c in range(c_dim):
                out[q, c] = 0.0
            for corner in range(8):
                bx, by, bz = corner >> 2, (corner >> 1) & 1, corner & 1
                w = ((fx if bx else 1.0 - fx) * (fy if by else 1.0 - fy) * (fz if bz else 1.0 - fz))
                if w == 0.0:
                    continue
                i, j, k = idx[bx], idx[2 + by], idx[4 + bz]
                wf = np.float32(w)
                for c in range(c_dim):
                    out[q, c] += wf * grid[i, j, k, c]

    return trilinear


def sample_channels_last(grid: np.ndarray, p_bar: np.ndarray) -> np.ndarray:
    """(Q, C) float32 trilinear samples of a (G, G, G, C) "ij"-raster grid (x, y, z, channel) at (Q, 3) p̄.

    Raises:
        ValueError: ``grid`` is not (G, G, G, C) or ``p_bar`` not (Q, 3).
    """
    grid = np.ascontiguousarray(grid, dtype=np.float32)
    p = np.ascontiguousarray(p_bar, dtype=np.float64)
    if grid.ndim != 4 or not (grid.shape[0] == grid.shape[1] == grid.shape[2]):
        raise ValueError(f"grid must be (G, G, G, C), got {grid.shape}")
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"p_bar must be (Q, 3), got {p.shape}")
    out = np.empty((len(p), grid.shape[3]), dtype=np.float32)
    if len(p):
        _kernel()(grid, p, out)
    return out
