"""Signed distance grids with dex-net's (graspnetAPI's) lookup rules, vectorised.

A :class:`SdfGrid` is the content of a GraspNet-1B ``textured.sdf`` file: a regular grid of signed
distances [m] (negative inside) in the object frame. Cell ``(i, j, k)`` sits at
``origin + resolution · (i, j, k)``; grid coordinates of an object point p are ``u = (p − origin) / resolution``.

Lookup rules (dex-net ``Sdf3D._signed_distance``), per query in grid coordinates u:

* **inside** ``0 ≤ u < dims`` on every axis: u is clamped to ``[0, dims − 1]`` and the value is the
  trilinear blend of the 8 surrounding cells; a corner outside the grid contributes 0.
* **outside**: the distance [m] to the grid box plus |value| at the nearest in-grid point — an upper
  bound of the distance to the surface, like dex-net's rule (distance to one of 1000 surface cells drawn
  with the global RNG when the SDF is built, plus that cell's value), but reproducible and cheap. With a
  padding of two cells or more neither rule can put an outside point on the surface (|sdf| < τ), so
  contacts, and therefore AP, do not depend on the choice.

The surface threshold is ``τ = resolution · √2 / 2``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

# dex-net's corner order: (x, y, z) offsets of interpolant i; the sum runs in this order.
_CORNERS = np.array(
    [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 1, 1], [1, 0, 1], [1, 1, 1]], dtype=np.int64
)


@dataclass(frozen=True)
class SdfGrid:
    """A signed distance field sampled on a regular grid (object frame).

    Attributes:
        values: (nx, ny, nz) float64 signed distances [m], negative inside; ``values[i, j, k]`` is the
            distance at ``origin + resolution · (i, j, k)`` (the ``textured.sdf`` file stores x fastest).
        origin: (3,) object-frame position of cell (0, 0, 0) [m].
        resolution: cell size [m], > 0.
    """

    values: np.ndarray
    origin: np.ndarray
    resolution: float

    def __post_init__(self) -> None:
        values = np.array(self.values, dtype=np.float64, copy=True)
        if values.ndim != 3 or min(values.shape) < 2:
            raise ValueError(f"SdfGrid.values must have shape (nx, ny, nz) with every n >= 2, got {values.shape}")
        if not np.all(np.isfinite(values)):
            raise ValueError("SdfGrid.values contain NaN or inf")
        origin = np.array(self.origin, dtype=np.float64, copy=True).reshape(-1)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"SdfGrid.origin must be a finite 3-vector, got {self.origin!r}")
        resolution = float(self.resolution)
        if not (np.isfinite(resolution) and resolution > 0.0):
            raise ValueError(f"SdfGrid.resolution must be > 0 m, got {self.resolution!r}")
        values.setflags(write=False)
        origin.setflags(write=False)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "resolution", resolution)
        if not np.any(np.abs(values) < self.surface_threshold):
            raise ValueError(
                f"SdfGrid has no surface cell (|value| < {self.surface_threshold:.3g} m); "
                f"value range [{values.min():.3g}, {values.max():.3g}] m"
            )

    # ------------------------------------------------------------------ geometry
    @property
    def dims(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in self.values.shape)  # type: ignore[return-value]

    @property
    def surface_threshold(self) -> float:
        """τ = resolution · √2 / 2 [m]: a point is on the surface when |sdf| < τ."""
        return self.resolution * np.sqrt(2.0) / 2.0

    @property
    def inverse_resolution(self) -> float:
        """1 / resolution [1/m], the scale dex-net applies to lengths (e.g. a grasp width)."""
        return 1.0 / self.resolution

    def to_grid(self, points_obj: npt.ArrayLike) -> np.ndarray:
        """(N, 3) object-frame points [m] → grid coordinates."""
        p = np.asarray(points_obj, dtype=np.float64)
        return (p - self.origin) / self.resolution

    def to_object(self, points_grid: npt.ArrayLike) -> np.ndarray:
        """(N, 3) grid coordinates → object-frame points [m]."""
        u = np.asarray(points_grid, dtype=np.float64)
        return u * self.resolution + self.origin

    # ------------------------------------------------------------------ lookup
    def query_grid(self, points_grid: npt.ArrayLike) -> np.ndarray:
        """Signed distance [m] at grid coordinates, dex-net rules. Shape (...,) for input (..., 3)."""
        u = np.asarray(points_grid, dtype=np.float64)
        if u.shape[-1] != 3:
            raise ValueError(f"grid points must have a last dimension of 3, got shape {u.shape}")
        flat = u.reshape(-1, 3)
        dims = np.asarray(self.values.shape)
        inside = np.all((flat >= 0.0) & (flat < dims), axis=1)
        out = np.empty(flat.shape[0])
        if inside.any():
            out[inside] = self._trilinear(flat[inside])
        if (~inside).any():
            out[~inside] = self._outside(flat[~inside])
        return out.reshape(u.shape[:-1])

    def query(self, points_obj: npt.ArrayLike) -> np.ndarray:
        """Signed distance [m] at object-frame points (..., 3)."""
        return self.query_grid(self.to_grid(points_obj))

    def query_within(self, points_obj: npt.ArrayLike) -> np.ndarray:
        """(N,) signed distance [m] at (N, 3) object-frame points inside the grid's extent, +inf outside it (where
        :meth:`query` extrapolates by dex-net's rules): e.g. inside = ``query_within(p) < 0``."""
        u = self.to_grid(np.asarray(points_obj, dtype=np.float64).reshape(-1, 3))
        within = np.all((u >= 0) & (u <= np.asarray(self.dims) - 1), axis=1)
        out = np.full(len(u), np.inf)
        out[within] = self.query_grid(u[within])
        return out

    def _padded(self) -> np.ndarray:
        """Values with one extra zero layer on the high side of every axis (dex-net: outside corners = 0)."""
        cached = self.__dict__.get("_padded_values")
        if cached is None:
            cached = np.pad(self.values, ((0, 1), (0, 1), (0, 1))).reshape(-1)
            object.__setattr__(self, "_padded_values", cached)
        return cached

    def _trilinear(self, u: np.ndarray) -> np.ndarray:
        nx, ny, nz = self.values.shape
        c = np.minimum(u, np.array([nx - 1, ny - 1, nz - 1], dtype=np.float64))  # already >= 0
        lo = np.floor(c)
        base = lo.astype(np.int64)
        flat0 = (base[:, 0] * (ny + 1) + base[:, 1]) * (nz + 1) + base[:, 2]
        padded = self._padded()
        total = np.zeros(c.shape[0])
        for ox, oy, oz in _CORNERS:  # dex-net's corner and summation order
            w = (1.0 - np.abs(lo[:, 0] + ox - c[:, 0])) * (1.0 - np.abs(lo[:, 1] + oy - c[:, 1]))
            w = w * (1.0 - np.abs(lo[:, 2] + oz - c[:, 2]))
            total = total + w * padded[flat0 + (ox * (ny + 1) + oy) * (nz + 1) + oz]
        return total

    def _outside(self, u: np.ndarray) -> np.ndarray:
        dims = np.asarray(self.values.shape, dtype=np.float64)
        clamped = np.clip(u, 0.0, dims - 1.0)
        gap = np.linalg.norm(u - clamped, axis=1) * self.resolution
        return gap + np.abs(self._trilinear(clamped))

    # ------------------------------------------------------------------ files
    @classmethod
    def read_dexnet(cls, path: str | Path) -> "SdfGrid":
        """Reads a GraspNet-1B/dex-net ``textured.sdf`` text file.

        Format: ``nx ny nz`` / ``ox oy oz`` / ``resolution`` / nx·ny·nz values, x fastest, then y, then z.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"SDF file not found: {path}")
        with open(path, "r") as f:
            header = [f.readline().split() for _ in range(3)]
            body = np.loadtxt(f, dtype=np.float64, ndmin=1)
        try:
            dims = tuple(int(x) for x in header[0])
            origin = np.array([float(x) for x in header[1]])
            resolution = float(header[2][0])
        except (ValueError, IndexError) as e:
            raise ValueError(f"{path}: bad SDF header {header!r} (expected 'nx ny nz' / 'ox oy oz' / 'res')") from e
        if len(dims) != 3 or body.size != int(np.prod(dims)):
            raise ValueError(f"{path}: header dims {dims} need {int(np.prod(dims))} values, file has {body.size}")
        values = body.reshape(dims[2], dims[1], dims[0]).transpose(2, 1, 0)
        return cls(values=values, origin=origin, resolution=resolution)

    def write_dexnet(self, path: str | Path) -> None:
        """Writes the ``textured.sdf`` text format read by :meth:`read_dexnet` (and by graspnetAPI)."""
        nx, ny, nz = self.dims
        lines = [f"{nx} {ny} {nz}", " ".join(repr(float(v)) for v in self.origin), repr(self.resolution)]
        body = "\n".join(repr(float(v)) for v in self.values.transpose(2, 1, 0).reshape(-1))
        Path(path).write_text("\n".join(lines) + "\n" + body + "\n")
