"""CoACD convex decomposition of object meshes, cached by the sha256 of (mesh bytes, parameters).

CoACD costs seconds to minutes per mesh (mujoco-mink-notes.md §5), so it runs once per (source bytes,
scale, repair version, parameters, CoACD version) and the parts are stored under
``$GRASPFOM_CACHE/hulls/<key>.npz`` with an atomic write. It never runs at env reset: object sets
resolve hulls when an object is first loaded, from the shipped data (``assets/data/<set>/``) or the
cache, and ``graspfom-assets build SET`` precomputes a whole set.

npz layout of one entry: ``vertices`` (sum V, 3) float64 [m], ``faces`` (sum F, 3) int32 indices local
to each part, ``vert_counts`` / ``face_counts`` (P,) int64, ``time_s`` () CoACD wall time [s],
``params`` () JSON string of the parameters used.
"""

from __future__ import annotations

import json
import time
import logging
from dataclasses import asdict, dataclass, replace
from importlib import metadata
from pathlib import Path
from typing import Callable

import numpy as np

from assets.cache import cache_key, cache_root, cached_npz
from assets.errors import DecompositionError
from assets.mesh import REPAIR_VERSION
from assets.types import MeshData

HULL_KIND = "hulls"
log = logging.getLogger(__name__)
#: Parts smaller than this [m^3] (1 mm^3) are dropped: MuJoCo rejects degenerate hulls.
MIN_PART_VOLUME = 1e-9


@dataclass(frozen=True)
class CoacdParams:
    """Parameters passed to ``coacd.run_coacd`` (names as in CoACD 1.0.14).

    The defaults trade fidelity for speed (measured on 2 contended cores with benchmarks/asset_stats.py):
    a reduced tree search (``mcts_*``, ``resolution``) keeps the thin-walled YCB mug, bowl and cups near a
    minute each, and every part has at most ``max_ch_vertex`` vertices, which bounds MuJoCo's collision
    cost; the cap shrinks curved parts by up to ~1 mm (fruit volume ratio 0.91-0.93).
    ``preprocess_mode="auto"`` leaves the repaired (watertight) scans as they are: forcing CoACD's voxel
    remesh ("on", resolution 40, threshold 0.08) put the cracker box's hull surface 1.2 mm (mean) off the
    scan instead of 0.2 mm, and filled thin parts (knife volume ratio 2.21 -> 1.12, scissors 1.88 -> 1.12).

    Attributes:
        threshold: concavity stop criterion (0.01..1); higher gives fewer, coarser parts.
        max_convex_hull: cap on the number of parts after merging (-1 = no cap).
        preprocess_mode: "auto", "on" (always remesh to a manifold first) or "off".
        preprocess_resolution: voxel resolution of that remesh.
        resolution: surface samples per part for the concavity metric.
        mcts_nodes / mcts_iterations / mcts_max_depth: cutting-plane search budget.
        decimate: simplify each hull to ``max_ch_vertex`` vertices.
        max_ch_vertex: vertex cap per hull when ``decimate``.
        seed: CoACD's random seed (results are bit-identical for one seed).
        convex_solidity: a watertight mesh whose volume / convex-hull volume is at least this skips
            CoACD and gets its own convex hull (vertex-capped to ``max_ch_vertex``) as its one part.
            Near-convex scans (fruit, balls) cost CoACD 1-7 minutes (preprocess "on") for one part.
            Set it above 1 to always run CoACD. Not passed to CoACD.
        refine_volume_ratio: a watertight mesh whose parts hold more than this times its volume has
            concavities filled (a bowl's inside, a mug's cavity): it is decomposed again with
            ``refine_threshold`` and no cap on the parts (``assets.fidelity.FILL_VOLUME_RATIO``). None: never.
        refine_threshold: the concavity threshold of that second decomposition.

    The refinement exists because the hulls are what MuJoCo collides with while labels, AP and policies see
    the true mesh: with the first parameters the bowl's 16 parts held 5.3x its volume (hull surface up to
    10.7 mm off the scan), so a finger placed inside its rim hit solid hull; refined (88 parts, 131 s) they
    hold 2.0x with the hull surface within 2.4 mm of the scan.
    """

    threshold: float = 0.05
    max_convex_hull: int = 16
    preprocess_mode: str = "auto"
    preprocess_resolution: int = 40
    resolution: int = 1000
    mcts_nodes: int = 15
    mcts_iterations: int = 60
    mcts_max_depth: int = 2
    decimate: bool = True
    max_ch_vertex: int = 64
    seed: int = 0
    convex_solidity: float = 0.975
    refine_volume_ratio: float | None = 1.25
    refine_threshold: float = 0.03

    def __post_init__(self) -> None:
        if not 0.01 <= self.threshold <= 1.0:
            raise ValueError(f"CoacdParams.threshold must be in [0.01, 1], got {self.threshold}")
        if self.preprocess_mode not in ("auto", "on", "off"):
            raise ValueError(f"CoacdParams.preprocess_mode must be 'auto', 'on' or 'off', got {self.preprocess_mode!r}")
        if self.max_convex_hull == 0 or self.max_convex_hull < -1:
            raise ValueError(f"CoacdParams.max_convex_hull must be -1 or >= 1, got {self.max_convex_hull}")
        if self.max_ch_vertex < 4:
            raise ValueError(f"CoacdParams.max_ch_vertex must be >= 4, got {self.max_ch_vertex}")
        if self.seed < 0:
            raise ValueError(f"CoacdParams.seed must be >= 0, got {self.seed}")
        if self.refine_volume_ratio is not None and not self.refine_volume_ratio >= 1.0:
            raise ValueError(f"CoacdParams.refine_volume_ratio must be >= 1 or None, got {self.refine_volume_ratio}")
        if not 0.01 <= self.refine_threshold <= 1.0:
            raise ValueError(f"CoacdParams.refine_threshold must be in [0.01, 1], got {self.refine_threshold}")
        if not self.convex_solidity > 0:
            raise ValueError(f"CoacdParams.convex_solidity must be > 0, got {self.convex_solidity}")

    def coacd_kwargs(self) -> dict:
        """The keyword arguments for ``coacd.run_coacd``."""
        kwargs = asdict(self)
        for name in ("convex_solidity", "refine_volume_ratio", "refine_threshold"):
            kwargs.pop(name)
        return kwargs

    def refined(self) -> "CoacdParams":
        """The parameters of the second decomposition of a mesh whose parts fill its concavities."""
        return replace(self, threshold=self.refine_threshold, max_convex_hull=-1, refine_volume_ratio=None)


def coacd_version() -> str:
    """The installed CoACD version (part of every hull cache key)."""
    return metadata.version("coacd")


def hull_key(source: bytes, scale: float, params: CoacdParams) -> str:
    """Cache key of the hulls of a mesh whose file bytes (or array bytes) are ``source``."""
    return cache_key(HULL_KIND, source, {"scale": float(scale), "repair": REPAIR_VERSION,
                                         "coacd": coacd_version(), "params": asdict(params)})


def _closed_hull(vertices: np.ndarray) -> MeshData | None:
    import trimesh  # only when hulls are built: loading shipped or cached ones needs no trimesh

    try:
        hull = trimesh.convex.convex_hull(np.asarray(vertices, dtype=np.float64))
    except Exception:  # qhull fails on coplanar/degenerate point sets
        return None
    if len(hull.faces) < 4 or hull.volume < MIN_PART_VOLUME:
        return None
    return MeshData(hull.vertices, hull.faces)


def farthest_points(points: np.ndarray, count: int) -> np.ndarray:
    """Indices of ``count`` points picked by farthest-point sampling, starting from the point farthest
    from the centroid (deterministic)."""
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    while len(chosen) < min(count, len(points)):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return np.array(chosen)


def convex_shortcut(mesh: MeshData, params: CoacdParams) -> MeshData | None:
    """The vertex-capped convex hull of ``mesh`` if it is closed and convex enough (see
    ``CoacdParams.convex_solidity``), else None."""
    import trimesh

    tm = trimesh.Trimesh(np.array(mesh.vertices), np.array(mesh.faces), process=False)
    if not tm.is_watertight:
        return None
    hull = tm.convex_hull
    if abs(tm.volume) < params.convex_solidity * hull.volume:
        return None
    vertices = np.asarray(hull.vertices)
    if len(vertices) > params.max_ch_vertex:
        vertices = vertices[farthest_points(vertices, params.max_ch_vertex)]
    return _closed_hull(vertices)


def run_coacd(mesh: MeshData, params: CoacdParams, name: str, source: str) -> list[MeshData]:
    """Decomposes ``mesh`` with CoACD; each part is returned as a closed convex hull in the mesh frame.

    Near-convex closed meshes take :func:`convex_shortcut` instead (one part, no CoACD).

    Raises:
        DecompositionError: CoACD raised or produced no part above ``MIN_PART_VOLUME`` (names object/file).
    """
    import trimesh

    shortcut = convex_shortcut(mesh, params)
    if shortcut is not None:
        return [shortcut]
    parts = _decompose(mesh, params, name, source)
    if params.refine_volume_ratio is not None:
        tm = trimesh.Trimesh(np.array(mesh.vertices), np.array(mesh.faces), process=False)
        hull_volume = sum(abs(trimesh.Trimesh(p.vertices, p.faces, process=False).volume) for p in parts)
        if tm.is_watertight and hull_volume > params.refine_volume_ratio * abs(tm.volume):
            log.info("object %r: %d parts hold %.2fx the mesh volume; decomposing again at threshold %.3g",
                     name, len(parts), hull_volume / abs(tm.volume), params.refine_threshold)
            parts = _decompose(mesh, params.refined(), name, source)
    return parts


def _decompose(mesh: MeshData, params: CoacdParams, name: str, source: str) -> list[MeshData]:
    import coacd

    coacd.set_log_level("error")
    try:
        raw = coacd.run_coacd(coacd.Mesh(np.array(mesh.vertices), np.array(mesh.faces, dtype=np.int32)),
                              **params.coacd_kwargs())
    except Exception as e:
        raise DecompositionError(f"object {name!r}: CoACD failed on {source} ({type(e).__name__}: {e}); try "
                                 "CoacdParams(preprocess_mode='on', preprocess_resolution=60) or repair the "
                                 "mesh") from e
    parts = [p for p in (_closed_hull(v) for v, _ in raw) if p is not None]
    if not parts:
        raise DecompositionError(f"object {name!r}: CoACD returned no usable convex part for {source}; "
                                 "check the mesh is a closed surface or raise CoacdParams.preprocess_resolution")
    return parts


def pack_parts(parts: list[MeshData]) -> dict[str, np.ndarray]:
    """Parts -> the npz arrays described in the module docstring (without time/params)."""
    return {
        "vertices": np.concatenate([p.vertices for p in parts]),
        "faces": np.concatenate([p.faces for p in parts]).astype(np.int32),
        "vert_counts": np.array([len(p.vertices) for p in parts], dtype=np.int64),
        "face_counts": np.array([len(p.faces) for p in parts], dtype=np.int64),
    }


def unpack_parts(data: dict[str, np.ndarray]) -> tuple[MeshData, ...]:
    """Inverse of :func:`pack_parts`; raises DecompositionError if the arrays are inconsistent."""
    vc, fc = np.asarray(data["vert_counts"]), np.asarray(data["face_counts"])
    if vc.sum() != len(data["vertices"]) or fc.sum() != len(data["faces"]) or len(vc) != len(fc) or len(vc) == 0:
        raise DecompositionError("hull arrays are inconsistent (counts do not match the vertex/face arrays)")
    v_split = np.split(np.asarray(data["vertices"]), np.cumsum(vc)[:-1])
    f_split = np.split(np.asarray(data["faces"]), np.cumsum(fc)[:-1])
    return tuple(MeshData(v, f) for v, f in zip(v_split, f_split))


@dataclass(frozen=True)
class HullResult:
    """Hulls of one object and where they came from.

    Attributes:
        parts: closed convex parts in the object's file frame [m].
        key: the cache key they were built for.
        origin: "shipped", "cache" or "built".
        coacd_time_s: CoACD wall time when they were built [s].
    """

    parts: tuple[MeshData, ...]
    key: str
    origin: str
    coacd_time_s: float


def cached_hulls(mesh: MeshData, key: str, params: CoacdParams, name: str, source: str,
                 root: Path | None = None, on_build: Callable[[str], None] | None = None) -> HullResult:
    """Hulls of ``mesh`` from ``$GRASPFOM_CACHE/hulls/<key>.npz``, running CoACD on a miss.

    A corrupt or mismatched cache file counts as a miss and is rebuilt. ``on_build(name)`` is called
    before CoACD runs (used by tests and progress reporting).
    """

    def build() -> dict[str, np.ndarray]:
        if on_build is not None:
            on_build(name)
        t0 = time.perf_counter()
        parts = run_coacd(mesh, params, name, source)
        arrays = pack_parts(parts)
        arrays["time_s"] = np.array(time.perf_counter() - t0)
        arrays["params"] = np.array(json.dumps(asdict(params), sort_keys=True))
        return arrays

    data, hit = cached_npz(HULL_KIND, key, build, root=root)
    try:
        parts = unpack_parts(data)
    except (DecompositionError, KeyError):  # readable npz with wrong content: drop it and rebuild
        ((root or cache_root()) / HULL_KIND / f"{key}.npz").unlink(missing_ok=True)
        data, hit = cached_npz(HULL_KIND, key, build, root=root)
        parts = unpack_parts(data)
    return HullResult(parts, key, "cache" if hit else "built", float(data.get("time_s", np.nan)))
