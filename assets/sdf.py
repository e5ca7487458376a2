"""Object SDFs (GraspNet ``textured.sdf`` conventions) and dense grasp labels, built from meshes and cached.

SDF conventions (as GraspNet-1B's dex-net files): a regular grid in the object's file frame, metres,
negative inside, ``values[i, j, k]`` at ``origin + resolution · (i, j, k)``, origin at the mesh's
bounding-box minimum minus ``padding``; :meth:`graspfom.grasp.sdf.SdfGrid.write_dexnet` writes the text
format. Defaults: ``resolution`` 2 mm (GraspNet's files use ~1–2 mm) and ``padding`` 20 mm, so no contact
search on an in-grid surface ever reads outside the grid.

How values are computed (vectorised): the mesh surface is sampled densely (spacing ≈ resolution / 3,
fixed seed); each cell takes its nearest sample. Within two cells of the surface the value is the
point-to-plane distance to that sample's face (never below the sample distance minus the sample
spacing) with the sign of the face normal; farther out the magnitude is the sample distance and the sign
comes from a flood fill of the outside from the grid border. Watertight meshes (as ``assets.mesh``
produces) give correct signs; open meshes may read as outside where the fill leaks in.

Both results, and the surface samples behind them, are cached under ``$GRASPFOM_CACHE`` (``sdf/``,
``grasp_labels/`` and ``surface_samples/``), keyed by the sha256
of the mesh arrays and every parameter.
"""

from __future__ import annotations

import functools
from dataclasses import asdict

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from assets.cache import cache_key, cached_npz
from assets.types import MeshData, ObjectAsset
from graspfom.grasp.annotate import AnnotatorConfig, annotate_object
from graspfom.grasp.sdf import SdfGrid

if TYPE_CHECKING:  # trimesh and scipy are imported where a field is built: loading a cached one needs neither
    import trimesh
    from scipy.spatial import cKDTree

SDF_VERSION = "sdf-v1"
LABEL_VERSION = "labels-v1"
SAMPLES_VERSION = "surface-samples-v1"
DEFAULT_RESOLUTION = 0.002  # [m]
DEFAULT_PADDING = 0.02  # [m]
SAMPLE_SEED = 0
MAX_SAMPLES = 600_000
LABEL_SURFACE_SAMPLES = 30_000


def _arrays_of(obj: ObjectAsset | MeshData | trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float64, faces int64) of an object's visual mesh, a MeshData or a trimesh."""
    if isinstance(obj, ObjectAsset):
        obj = obj.visual
    if isinstance(obj, MeshData) or type(obj).__name__ == "Trimesh":
        return np.asarray(obj.vertices, dtype=np.float64), np.asarray(obj.faces, dtype=np.int64)
    raise TypeError(f"expected an ObjectAsset, MeshData or trimesh.Trimesh, got {type(obj).__name__}")


def _mesh_of(obj: ObjectAsset | MeshData | trimesh.Trimesh) -> trimesh.Trimesh:
    import trimesh

    if isinstance(obj, trimesh.Trimesh):
        return obj
    return trimesh.Trimesh(*_arrays_of(obj), process=False)


def _check_params(resolution: float, padding: float) -> None:
    if not 1e-4 <= resolution <= 0.02:
        raise ValueError(f"SDF resolution must be in [0.0001, 0.02] m, got {resolution!r}")
    if padding < 2 * resolution:
        raise ValueError(f"SDF padding must be >= 2 * resolution ({2 * resolution} m), got {padding!r}")


def _exact_band(mesh: trimesh.Trimesh, points: np.ndarray, tree: cKDTree, face_idx: np.ndarray,
                k: int = 8, chunk: int = 65536) -> np.ndarray:
    """Signed exact distance to the nearest of the faces under the k nearest surface samples.

    The sign comes from the candidate face whose normal is most aligned with the offset (a pseudo-normal
    rule that is right on edges and corners of closed meshes).
    """
    import trimesh

    out = np.empty(len(points))
    tris, fn = mesh.triangles, mesh.face_normals
    for s in range(0, len(points), chunk):
        q = points[s : s + chunk]
        _, nn = tree.query(q, k=k, workers=1)
        faces = face_idx[nn]  # (m, k)
        qk = np.repeat(q, k, axis=0)
        closest = trimesh.triangles.closest_point(tris[faces.reshape(-1)], qk)
        off = (qk - closest).reshape(-1, k, 3)
        d = np.linalg.norm(off, axis=-1)
        cos = np.einsum("mkj,mkj->mk", off, fn[faces]) / np.maximum(d, 1e-15)
        best = d.min(axis=1)
        tie = d <= best[:, None] + 1e-9
        pick = np.argmax(np.where(tie, np.abs(cos), -1.0), axis=1)
        sign = np.sign(cos[np.arange(len(q)), pick])
        out[s : s + chunk] = np.where(sign == 0, 1.0, sign) * best
    return out


def compute_sdf(mesh: trimesh.Trimesh, resolution: float = DEFAULT_RESOLUTION,
                padding: float = DEFAULT_PADDING) -> SdfGrid:
    """Builds the SDF of a (watertight) triangle mesh, uncached. See the module docstring."""
    import trimesh
    from scipy import ndimage
    from scipy.spatial import cKDTree

    _check_params(resolution, padding)
    if len(mesh.faces) == 0:
        raise ValueError("cannot build an SDF of a mesh without faces")
    lo = mesh.vertices.min(axis=0) - padding
    dims = np.ceil((mesh.vertices.max(axis=0) + padding - lo) / resolution).astype(int) + 1
    spacing = resolution / 3.0
    count = int(np.clip(mesh.area / spacing**2, 20_000, MAX_SAMPLES))
    samples, face_idx = trimesh.sample.sample_surface(mesh, count, seed=SAMPLE_SEED)
    axes = [lo[i] + resolution * np.arange(dims[i]) for i in range(3)]
    cells = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    dist, nearest = cKDTree(samples).query(cells, workers=1)
    band = dist < 2.0 * resolution
    values = dist.copy()
    values[band] = _exact_band(mesh, cells[band], cKDTree(samples), face_idx)
    free = (~band).reshape(tuple(dims))
    labels, _ = ndimage.label(free)
    border = np.unique(np.concatenate([labels[[0, -1]].ravel(), labels[:, [0, -1]].ravel(),
                                       labels[:, :, [0, -1]].ravel()]))
    outside = np.isin(labels, border[border > 0]).reshape(-1)
    far = ~band
    values[far] = np.where(outside[far], dist[far], -dist[far])
    return SdfGrid(values.reshape(tuple(dims)), lo, resolution)


#: Most triangles kept per vertex in :class:`MeshInside`'s one-ring (a CAD cap's centre may have hundreds).
RING_CAP = 32


def _vertex_faces(faces: np.ndarray, n_vertices: int, cap: int) -> np.ndarray:
    """(V, ≤cap) the triangles at each vertex, rows padded by repeating one of them (a repeat changes no minimum)."""
    flat = faces.reshape(-1)
    order = np.argsort(flat, kind="stable")
    owner = order // 3
    counts = np.bincount(flat, minlength=n_vertices)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    width = int(min(max(int(counts.max(initial=1)), 1), cap))
    slot = np.minimum(np.arange(width)[None, :], np.maximum(counts[:, None] - 1, 0))
    ring = owner[np.minimum(start[:, None] + slot, len(owner) - 1)]
    return ring


class MeshInside:
    """Inside test of a watertight mesh (object frame [m]), exact near its surface, its search index built once.

    ``sdf`` (the mesh's :func:`object_sdf`) decides where it reads two cells or more from the surface. Closer in,
    the grid cannot: a wall thinner than a cell (a bowl's, a mug's, 2–3 mm on a 2 mm grid) holds no cell centre,
    so the interpolated field stays positive through it and reads its inside as outside. There the closest point
    q on the mesh decides: inside when p lies behind the plane of the closest triangle (for q on an edge or a
    vertex, of the triangle through q whose plane p lies farthest from). The closest triangle is searched among
    the triangles of the ``neighbours`` surface samples nearest to p (area-uniform, as dense as
    :func:`compute_sdf`'s, fixed seed: long, thin CAD triangles are found) and the ``neighbours`` triangles with
    the nearest centroids (a scan's small ones). Points
    outside the grid are outside (it pads the mesh's bounding box).
    """

    def __init__(self, mesh: MeshData, sdf: SdfGrid, neighbours: int = 16) -> None:
        self.mesh, self.sdf, self.neighbours = mesh, sdf, int(neighbours)

    @functools.cached_property
    def _index(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, "cKDTree", "cKDTree"]:
        """(triangles, unit normals, faces, one-ring, sample tree with each sample's triangle, centroid tree),
        built on first use (a data set labelled by the SDF never needs them)."""
        import trimesh
        from scipy.spatial import cKDTree

        faces = np.asarray(self.mesh.faces, dtype=np.int64)
        tri = np.asarray(self.mesh.vertices, dtype=np.float64)[faces]  # (F, 3, 3)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        tm = trimesh.Trimesh(np.asarray(self.mesh.vertices), faces, process=False)
        spacing = self.sdf.resolution / 3.0
        count = int(np.clip(tm.area / spacing**2, 20_000, MAX_SAMPLES))
        samples, sample_face = trimesh.sample.sample_surface(tm, count, seed=SAMPLE_SEED)
        ring = _vertex_faces(faces, len(self.mesh.vertices), RING_CAP)
        return tri, normals, faces, ring, (cKDTree(samples), np.asarray(sample_face)), cKDTree(tri.mean(axis=1))

    def _planes(self, points: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances (n, k) from each point to its candidate triangles ``faces`` (n, k) and signed distances
        from their planes (n, k)."""
        from assets.fidelity import closest_on_triangles

        tri, normals = self._index[:2]
        p = points[:, None, :]
        t = tri[faces]
        q = closest_on_triangles(p, t[..., 0, :], t[..., 1, :], t[..., 2, :])
        return np.linalg.norm(q - p, axis=-1), np.einsum("nkd,nkd->nk", p - q, normals[faces])

    def __call__(self, points: npt.ArrayLike) -> np.ndarray:
        """(N,) bool for (N, 3) object-frame points [m]."""
        return self._classify(points)[0]

    def grown(self, points: npt.ArrayLike, by: float) -> np.ndarray:
        """(N,) bool: inside the mesh grown by ``by`` [m] — inside it, or closer than ``by`` to its surface (exact,
        the closest triangle's distance; ``by`` below two SDF cells, where that distance is computed)."""
        if not 0.0 <= by < 2.0 * self.sdf.resolution:
            raise ValueError(f"MeshInside.grown: by must be in [0, {2.0 * self.sdf.resolution}) m (two SDF cells), "
                             f"got {by!r}")
        inside, distance = self._classify(points)
        return inside | (distance < by)

    def _classify(self, points: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(N,) inside and (N,) distance [m] to the surface: exact within two SDF cells of it, the SDF's magnitude
        (≥ about two cells) farther out, +inf outside the grid."""
        P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        values = self.sdf.query_within(P)
        inside, distance = values < 0, np.abs(values)
        near = np.nonzero(distance < 2.0 * self.sdf.resolution)[0]
        if len(near) == 0:
            return inside, distance
        tri, _, mesh_faces, ring, (samples, sample_face), centroids = self._index
        x, rows = P[near], np.arange(len(near))
        _, nn = samples.query(x, k=self.neighbours)
        _, nc = centroids.query(x, k=min(self.neighbours, len(tri)))
        faces = np.concatenate([sample_face[np.asarray(nn).reshape(len(near), -1)],
                                np.asarray(nc).reshape(len(near), -1)], axis=1)  # (n, 2k) candidate triangles
        d, _ = self._planes(x, faces)
        best = faces[rows, np.argmin(d, axis=1)]
        faces = np.concatenate([faces, ring[mesh_faces[best]].reshape(len(near), -1)], axis=1)
        d, side = self._planes(x, faces)  # with every triangle at the best one's corners (its edges, vertices)
        closest = d.min(axis=1, keepdims=True)
        through = d <= closest + 1e-12  # the closest triangle, or all through its edge/vertex
        pick = np.argmax(np.where(through, np.abs(side), -1.0), axis=1)
        inside[near] = side[rows, pick] < 0
        distance[near] = closest[:, 0]
        return inside, distance


def inside_mesh(points: npt.ArrayLike, mesh: MeshData, sdf: SdfGrid) -> np.ndarray:
    """(N,) bool: object-frame points [m] inside the watertight ``mesh`` (:class:`MeshInside`, built for this call)."""
    return MeshInside(mesh, sdf)(points)


def object_sdf(obj: ObjectAsset | MeshData | trimesh.Trimesh, resolution: float = DEFAULT_RESOLUTION,
               padding: float = DEFAULT_PADDING) -> SdfGrid:
    """Cached :func:`compute_sdf` of an object's visual mesh (or of a mesh) in its file frame.

    Args:
        obj: an :class:`ObjectAsset` (its ``visual`` mesh is used), a :class:`MeshData` or a trimesh.
        resolution: grid cell size [m] (default 2 mm).
        padding: margin around the bounding box [m] (default 20 mm, at least 2 cells).
    """
    _check_params(resolution, padding)
    vertices, faces = _arrays_of(obj)
    key = cache_key(SDF_VERSION, vertices, faces,
                    {"resolution": float(resolution), "padding": float(padding), "seed": SAMPLE_SEED})

    def build() -> dict[str, np.ndarray]:
        grid = compute_sdf(_mesh_of(obj), resolution, padding)
        return {"values": grid.values, "origin": grid.origin, "resolution": np.array(grid.resolution)}

    data, _ = cached_npz("sdf", key, build)
    return SdfGrid(data["values"], data["origin"], float(data["resolution"]))


def surface_samples(obj: ObjectAsset | MeshData | trimesh.Trimesh, count: int = LABEL_SURFACE_SAMPLES) -> np.ndarray:
    """(count, 3) area-uniform surface samples [m] with a fixed seed, cached (``surface_samples/``, keyed by the
    mesh arrays, the count and the seed): a process that reads them from the cache never imports trimesh."""
    vertices, faces = _arrays_of(obj)
    key = cache_key(SAMPLES_VERSION, vertices, faces, {"count": int(count), "seed": SAMPLE_SEED})

    def build() -> dict[str, np.ndarray]:
        import trimesh

        return {"points": trimesh.sample.sample_surface(_mesh_of(obj), int(count), seed=SAMPLE_SEED)[0]}

    data, _ = cached_npz("surface_samples", key, build)
    return data["points"]


def object_grasp_labels(obj: ObjectAsset | MeshData | trimesh.Trimesh, config: AnnotatorConfig | None = None,
                        resolution: float = DEFAULT_RESOLUTION, progress: bool = True) -> dict[str, np.ndarray]:
    """Cached GraspNet-style labels (``points``, ``offsets``, ``collision``, ``scores``) of an object.

    See :func:`graspfom.grasp.annotate.annotate_object`; the SDF is :func:`object_sdf` at ``resolution``.
    """
    cfg = config or AnnotatorConfig()
    vertices, faces = _arrays_of(obj)
    key = cache_key(LABEL_VERSION, vertices, faces,
                    {"config": asdict(cfg), "resolution": float(resolution), "samples": LABEL_SURFACE_SAMPLES})
    name = obj.name if isinstance(obj, ObjectAsset) else "object"

    def build() -> dict[str, np.ndarray]:
        mesh = _mesh_of(obj)
        sdf = object_sdf(mesh, resolution)
        return annotate_object(surface_samples(mesh), sdf, cfg, progress=progress, desc=f"labels {name}")

    data, _ = cached_npz("grasp_labels", key, build)
    return data
