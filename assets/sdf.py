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

Both results are cached under ``$GRASPFOM_CACHE`` (``sdf/`` and ``grasp_labels/``), keyed by the sha256
of the mesh arrays and every parameter.
"""

from __future__ import annotations

from dataclasses import asdict

from typing import TYPE_CHECKING

import numpy as np

from assets.cache import cache_key, cached_npz
from assets.types import MeshData, ObjectAsset
from graspfom.grasp.annotate import AnnotatorConfig, annotate_object
from graspfom.grasp.sdf import SdfGrid

if TYPE_CHECKING:  # trimesh and scipy are imported where a field is built: loading a cached one needs neither
    import trimesh
    from scipy.spatial import cKDTree

SDF_VERSION = "sdf-v1"
LABEL_VERSION = "labels-v1"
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
    """(count, 3) area-uniform surface samples [m] with a fixed seed."""
    import trimesh

    return trimesh.sample.sample_surface(_mesh_of(obj), int(count), seed=SAMPLE_SEED)[0]


def object_grasp_labels(obj: ObjectAsset | MeshData | trimesh.Trimesh, config: AnnotatorConfig | None = None,
                        resolution: float = DEFAULT_RESOLUTION, progress: bool = True) -> dict[str, np.ndarray]:
    """Cached GraspNet-style labels (``points``, ``offsets``, ``collision``, ``scores``) of an object.

    See :func:`graspfom.grasp.annotate.annotate_object`; the SDF is :func:`object_sdf` at ``resolution``.
    """
    cfg = config or AnnotatorConfig()
    mesh = _mesh_of(obj)
    key = cache_key(LABEL_VERSION, np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64),
                    {"config": asdict(cfg), "resolution": float(resolution), "samples": LABEL_SURFACE_SAMPLES})
    name = obj.name if isinstance(obj, ObjectAsset) else "object"

    def build() -> dict[str, np.ndarray]:
        sdf = object_sdf(mesh, resolution)
        return annotate_object(surface_samples(mesh), sdf, cfg, progress=progress, desc=f"labels {name}")

    data, _ = cached_npz("grasp_labels", key, build)
    return data
