"""How well an object's convex hulls stand in for its mesh.

Metrics (all in the object's file frame):
    volume_ratio: sum of hull volumes / mesh volume. 1 = exact; > 1 means the hulls fill space the object
        does not (a mug's cavity, a bowl's inside); overlaps between parts count twice.
    hull_to_mesh_mm (mean, p95): distance from points sampled on the hull surfaces (those not inside or
        within BURIED_TOL of another part) to the nearest point of the mesh surface (exact point-to-triangle
        distance), counted as 0 where the sample lies inside the object (winding number >= 0.5; tested for
        samples farther than NEAR_MM only): internal cut faces between parts are no collision surface.
        Large values mark collision surface where the object has none (filled concavities).
    mesh_to_hull_mm (mean, p95): the reverse, mesh samples to the nearest hull surface.
``fills_concavity`` flags objects whose hulls fill concavities that matter for grasping: volume ratio
above :data:`FILL_VOLUME_RATIO` or hull->mesh p95 above :data:`FILL_DISTANCE_MM`. Samples come from the
``rng`` passed in (area-weighted, barycentric), so a seed gives the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from assets.types import MeshData

FILL_VOLUME_RATIO = 1.25
FILL_DISTANCE_MM = 5.0
#: A hull sample inside another part, or within this distance outside it, is taken to be off the union's
#: surface [m]: CoACD parts meet along shared cut planes (and decimated parts leave ~mm gaps or overlaps),
#: and samples on those internal faces would otherwise count as collision surface far from the mesh.
BURIED_TOL = 1e-3
#: Hull samples closer than this to the mesh [mm] keep their distance without an inside/outside test.
NEAR_MM = 0.5


@dataclass(frozen=True)
class Fidelity:
    """Hull-vs-mesh comparison of one object (see module docstring for definitions)."""

    name: str
    num_parts: int
    mesh_volume: float
    hull_volume: float
    volume_ratio: float
    hull_to_mesh_mean_mm: float
    hull_to_mesh_p95_mm: float
    mesh_to_hull_mean_mm: float
    mesh_to_hull_p95_mm: float
    fills_concavity: bool
    hausdorff_mm: float = float("nan")


def sample_surface(mesh: MeshData, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 3) points uniformly distributed over the surface of ``mesh`` [m]."""
    tri = mesh.vertices[mesh.faces]  # (F, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    face = rng.choice(len(tri), size=count, p=area / area.sum())
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)  # (count, 3) barycentric
    return np.einsum("nk,nkd->nd", w, tri[face])


def _plane_equations(part: MeshData) -> tuple[np.ndarray, np.ndarray]:
    hull = trimesh.Trimesh(np.array(part.vertices), np.array(part.faces), process=False)
    normals = hull.face_normals
    offsets = np.einsum("fd,fd->f", normals, hull.triangles[:, 0])
    return normals, offsets


def _buried(points: np.ndarray, owner: np.ndarray, parts: tuple[MeshData, ...]) -> np.ndarray:
    """True for points inside, or within BURIED_TOL of, a part other than their own."""
    buried = np.zeros(len(points), dtype=bool)
    for i, part in enumerate(parts):
        normals, offsets = _plane_equations(part)
        depth = np.max(points @ normals.T - offsets, axis=1)  # < 0 inside
        buried |= (depth < BURIED_TOL) & (owner != i)
    return buried


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest points on triangles (a, b, c) to points p; all (..., 3), broadcast (Ericson, RTCD 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("...d,...d", ab, ap), np.einsum("...d,...d", ac, ap)
    bp, cp = p - b, p - c
    d3, d4 = np.einsum("...d,...d", ab, bp), np.einsum("...d,...d", ac, bp)
    d5, d6 = np.einsum("...d,...d", ab, cp), np.einsum("...d,...d", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v, w = vb / denom, vc / denom
        out = a + ab * v[..., None] + ac * w[..., None]  # interior
        t_ab, t_ac = d1 / (d1 - d3), d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    cases = [
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * np.nan_to_num(t_ab)[..., None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * np.nan_to_num(t_ac)[..., None]),
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), b + (c - b) * np.nan_to_num(t_bc)[..., None]),
        ((d6 >= 0) & (d5 <= d6), c),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d1 <= 0) & (d2 <= 0), a),
    ]
    for mask, value in cases:  # later cases (vertices) take precedence over edges
        out = np.where(mask[..., None], np.broadcast_to(value, out.shape), out)
    return out


def distances_to_mesh(points: np.ndarray, target: MeshData, candidates: int = 48) -> np.ndarray:
    """(N,) exact distance [m] from points (N, 3) to the surface of ``target``.

    Small meshes are searched exhaustively; large ones through the ``candidates`` triangles whose
    centroids are nearest (exact for the fine, uniform triangles of scans).
    """
    tri = target.vertices[target.faces]  # (F, 3, 3)
    out = np.empty(len(points))
    if len(tri) <= 4096:
        for lo in range(0, len(points), 256):
            p = points[lo:lo + 256, None, :]
            q = closest_on_triangles(p, tri[None, :, 0], tri[None, :, 1], tri[None, :, 2])
            out[lo:lo + 256] = np.linalg.norm(q - p, axis=-1).min(axis=1)
        return out
    _, idx = cKDTree(tri.mean(axis=1)).query(points, k=min(candidates, len(tri)))
    cand = tri[idx]  # (N, k, 3, 3)
    q = closest_on_triangles(points[:, None, :], cand[:, :, 0], cand[:, :, 1], cand[:, :, 2])
    return np.linalg.norm(q - points[:, None, :], axis=-1).min(axis=1)


def winding_numbers(points: np.ndarray, mesh: MeshData, chunk: int = 64) -> np.ndarray:
    """(N,) generalised winding number of ``mesh`` at each point: ~1 inside, ~0 outside (robust to small
    holes). Sum of signed triangle solid angles / 4 pi (Van Oosterom & Strackee)."""
    tri = mesh.vertices[mesh.faces]  # (F, 3, 3)
    out = np.empty(len(points))
    for lo in range(0, len(points), chunk):
        d = tri[None] - points[lo:lo + chunk, None, None, :]  # (n, F, 3, 3)
        a, b, c = d[..., 0, :], d[..., 1, :], d[..., 2, :]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = np.einsum("...d,...d", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("...d,...d", a, b) * lc + np.einsum("...d,...d", b, c) * la
               + np.einsum("...d,...d", c, a) * lb)
        out[lo:lo + chunk] = np.arctan2(num, den).sum(axis=1) / (2 * np.pi)
    return out


def hull_fidelity(name: str, mesh: MeshData, parts: tuple[MeshData, ...], rng: np.random.Generator,
                  samples: int = 3000) -> Fidelity:
    """Compares ``parts`` (convex hulls) with ``mesh``; ``samples`` points per direction."""
    tm_mesh = trimesh.Trimesh(np.array(mesh.vertices), np.array(mesh.faces), process=False)
    tm_parts = [trimesh.Trimesh(np.array(p.vertices), np.array(p.faces), process=False) for p in parts]
    mesh_volume = float(abs(tm_mesh.volume))
    hull_volume = float(sum(abs(p.volume) for p in tm_parts))
    areas = np.array([p.area for p in tm_parts])
    counts = np.maximum(1, np.round(samples * areas / areas.sum()).astype(int))
    pts, owner = [], []
    for i, (part, k) in enumerate(zip(parts, counts)):
        pts.append(sample_surface(part, int(k), rng))
        owner.append(np.full(int(k), i))
    hull_pts, owner_arr = np.concatenate(pts), np.concatenate(owner)
    hull_pts = hull_pts[~_buried(hull_pts, owner_arr, parts)]
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts])[:-1]
    all_parts = MeshData(np.concatenate([p.vertices for p in parts]),
                         np.concatenate([p.faces + off for p, off in zip(parts, offsets)]))
    h2m = 1000.0 * distances_to_mesh(hull_pts, mesh)
    far = h2m > NEAR_MM  # only those can change the statistics much; the winding number is costly
    h2m[far] = np.where(winding_numbers(hull_pts[far], mesh) < 0.5, h2m[far], 0.0)
    m2h = 1000.0 * distances_to_mesh(sample_surface(mesh, samples, rng), all_parts)
    ratio = hull_volume / mesh_volume if mesh_volume > 0 else float("inf")
    p95 = float(np.percentile(h2m, 95))
    return Fidelity(
        name=name, num_parts=len(parts), mesh_volume=mesh_volume, hull_volume=hull_volume, volume_ratio=ratio,
        hull_to_mesh_mean_mm=float(h2m.mean()), hull_to_mesh_p95_mm=p95,
        mesh_to_hull_mean_mm=float(m2h.mean()), mesh_to_hull_p95_mm=float(np.percentile(m2h, 95)),
        fills_concavity=bool(ratio > FILL_VOLUME_RATIO or p95 > FILL_DISTANCE_MM),
        hausdorff_mm=float(max(h2m.max(initial=0.0), m2h.max(initial=0.0))),
    )
