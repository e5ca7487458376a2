"""Initial object poses of the scene types, drawn from the episode's *layout* Generator only.

World frame: z up, table top at z = 0, the workspace square centred on the origin. Every sampler
returns ``T_world_obj`` (4, 4) float64 poses of each object's file frame; physics (walls + settling
in the sim) turns them into a resting scene. Geometry comes from the objects' convex collision parts,
the shapes that collide.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from assets.types import ObjectAsset
from graspfom.grasp import make_transform, rotation_about_axis


def collision_vertices(asset: ObjectAsset) -> np.ndarray:
    """(V, 3) vertices of all convex collision parts, file frame [m]."""
    return np.concatenate([part.vertices for part in asset.collision], axis=0)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform random rotation (3, 3) from a normalised Gaussian quaternion."""
    w, x, y, z = rng.normal(size=4)
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@dataclass(frozen=True)
class PileParams:
    """Pile (VGN/GIGA "pile") drop parameters.

    Attributes:
        xy_range: object centres are drawn from U[-xy_range, xy_range]² [m] (VGN: the central third of
            the 0.30 m workspace, i.e. ±0.05).
        bottom: lowest point of the first object above the table [m].
        gap: clearance between the bounding spheres of stacked objects [m].
        wall_half: half side of the temporary box around the drop [m].
        wall_height: height of that box [m].
    """

    xy_range: float = 0.05
    bottom: float = 0.01
    gap: float = 0.005
    wall_half: float = 0.12
    wall_height: float = 0.20


def pile_layout(assets: Sequence[ObjectAsset], rng: np.random.Generator,
                params: PileParams = PileParams()) -> list[np.ndarray]:
    """Random SO(3) orientations over the workspace centre, stacked so no bounding spheres overlap.

    Objects are placed in order; each starts as low as it can (lowest point at ``bottom``) and is
    raised until its bounding sphere clears every sphere placed before it. Falling into the walls
    and settling then makes the pile.
    """
    poses: list[np.ndarray] = []
    centres: list[np.ndarray] = []
    radii: list[float] = []
    for asset in assets:
        R = random_rotation(rng)
        V = collision_vertices(asset) @ R.T
        c = 0.5 * (V.min(axis=0) + V.max(axis=0))
        r = float(np.linalg.norm(V - c, axis=1).max())
        xy = rng.uniform(-params.xy_range, params.xy_range, size=2)
        z = params.bottom + (c[2] - V[:, 2].min())
        for _ in range(len(centres) + 1):  # each pass clears at least one more sphere
            raised = z
            for cj, rj in zip(centres, radii):
                need = r + rj + params.gap
                dxy = float(np.linalg.norm(xy - cj[:2]))
                if dxy < need and abs(z - cj[2]) < np.sqrt(need**2 - dxy**2):
                    raised = max(raised, cj[2] + np.sqrt(need**2 - dxy**2))
            if raised == z:
                break
            z = raised
        centre = np.array([xy[0], xy[1], z])
        poses.append(make_transform(R, centre - c))
        centres.append(centre)
        radii.append(r)
    return poses


def _footprint(V_xy: np.ndarray) -> np.ndarray:
    """(K, 2) convex hull polygon (counter-clockwise) of points in the plane."""
    from scipy.spatial import ConvexHull

    return V_xy[ConvexHull(V_xy).vertices]


def polygons_overlap(a: np.ndarray, b: np.ndarray, gap: float = 0.0) -> bool:
    """Separating-axis test of two convex polygons (K, 2); True when closer than ``gap`` [m]."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        pa, pb = a @ normals.T, b @ normals.T  # (Ka, E), (Kb, E)
        separated = (pa.max(axis=0) + gap <= pb.min(axis=0)) | (pb.max(axis=0) + gap <= pa.min(axis=0))
        if separated.any():
            return False
    return True


@dataclass(frozen=True)
class PackedParams:
    """Packed (VGN/GIGA "packed") placement parameters.

    Attributes:
        xy_range: footprint centres from U[-xy_range, xy_range]² [m] (VGN: [0.08, 0.22] of 0.30 → ±0.07).
        gap: least clearance between footprints [m]; closer placements are rejected.
        lift: lowest point above the table at placement [m] (VGN: 2 mm).
        tries: placement draws per object before it is left out of the scene.
    """

    xy_range: float = 0.07
    gap: float = 0.003
    lift: float = 0.002
    tries: int = 30


def packed_layout(assets: Sequence[ObjectAsset], rng: np.random.Generator,
                  params: PackedParams = PackedParams()) -> tuple[list[np.ndarray], list[int]]:
    """Upright (file-frame z up), random yaw, close together, no overlapping footprints.

    Rejection sampling: an object whose ``tries`` draws all overlap an earlier footprint is left out.
    Returns the poses of the placed objects and the indices (into ``assets``) that were placed.
    """
    poses: list[np.ndarray] = []
    placed: list[int] = []
    footprints: list[np.ndarray] = []
    for index, asset in enumerate(assets):
        verts = collision_vertices(asset)
        for _ in range(params.tries):
            R = rotation_about_axis([0.0, 0.0, 1.0], rng.uniform(0.0, 2.0 * np.pi))
            V = verts @ R.T
            poly = _footprint(V[:, :2])
            offset = rng.uniform(-params.xy_range, params.xy_range, size=2) - poly.mean(axis=0)
            poly = poly + offset
            if any(polygons_overlap(poly, other, params.gap) for other in footprints):
                continue
            p = np.array([offset[0], offset[1], params.lift - V[:, 2].min()])
            poses.append(make_transform(R, p))
            placed.append(index)
            footprints.append(poly)
            break
    return poses, placed


def single_layout(asset: ObjectAsset, rng: np.random.Generator, xy_range: float = 0.05,
                  lift: float = 0.005) -> np.ndarray:
    """One object, uniform random orientation, lowest point ``lift`` [m] above the table.

    Settling turns it into a random *stable* pose, with the distribution physics gives (the
    probability of each resting face grows with its basin of attraction, as for a real drop).
    """
    R = random_rotation(rng)
    V = collision_vertices(asset) @ R.T
    c = 0.5 * (V.min(axis=0) + V.max(axis=0))
    xy = rng.uniform(-xy_range, xy_range, size=2)
    return make_transform(R, np.array([xy[0] - c[0], xy[1] - c[1], lift - V[:, 2].min()]))
