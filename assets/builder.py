"""From an object's source description to a ready :class:`assets.types.ObjectAsset`.

``build_asset`` is the one path every object set uses: load + repair + validate the mesh
(``assets.mesh``), find its convex hulls (shipped data, then ``$GRASPFOM_CACHE``, then CoACD), and compute
its mass properties (``assets.physics``). The hull cache key is the sha256 of the mesh file's bytes,
the scale, the repair version, the CoACD parameters and CoACD's version (``assets.hulls.hull_key``).
"""

from __future__ import annotations

import hashlib
import logging
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from assets.cache import load_npz
from assets.errors import DecompositionError, MeshError
from assets.hulls import CoacdParams, HullResult, cached_hulls, hull_key, unpack_parts
from assets.mesh import load_mesh
from assets.physics import DEFAULT_DENSITY, DEFAULT_FRICTION, cached_mass_properties
from assets.types import MeshData, ObjectAsset
from graspfom.errors import CacheError

log = logging.getLogger(__name__)

#: Muted colours assigned by name hash (deterministic, no RNG).
PALETTE: tuple[tuple[float, float, float, float], ...] = (
    (0.80, 0.30, 0.25, 1.0), (0.25, 0.55, 0.80, 1.0), (0.35, 0.70, 0.35, 1.0), (0.90, 0.70, 0.20, 1.0),
    (0.60, 0.40, 0.75, 1.0), (0.90, 0.50, 0.15, 1.0), (0.30, 0.70, 0.70, 1.0), (0.75, 0.75, 0.70, 1.0),
)


def palette_rgba(name: str) -> tuple[float, float, float, float]:
    """A colour for ``name``, the same on every machine."""
    return PALETTE[int(hashlib.sha256(name.encode()).hexdigest(), 16) % len(PALETTE)]


@dataclass(frozen=True)
class ObjectSource:
    """Where one object's mesh is and how to interpret it.

    Attributes:
        name: unique name within its set.
        path: mesh file (metres after ``scale``).
        graspnet_id: GraspNet-1B id 0..87 or None.
        scale: file units -> metres.
        mass: known mass [kg], or None for volume x density.
        mass_source: where ``mass`` comes from.
        density: [kg/m^3] when ``mass`` is None.
        friction: sliding friction coefficient.
        rgba: render colour; None picks :func:`palette_rgba`.
    """

    name: str
    path: Path
    graspnet_id: int | None = None
    scale: float = 1.0
    mass: float | None = None
    mass_source: str = ""
    density: float = DEFAULT_DENSITY
    friction: float = DEFAULT_FRICTION
    rgba: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.friction) and self.friction > 0):
            raise ValueError(f"object {self.name!r}: friction must be > 0, got {self.friction!r}")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"object {self.name!r}: scale must be > 0, got {self.scale!r}")


@dataclass(frozen=True)
class BuildConfig:
    """How hulls are produced and found.

    Attributes:
        coacd: CoACD parameters (part of the cache key).
        cache_root: hull cache folder; None means ``$GRASPFOM_CACHE`` / ``~/.cache/graspfom``.
        shipped_dir: folder of shipped ``<name>.npz`` hulls checked before the cache (None: none).
        allow_build: when False, a missing hull raises instead of running CoACD.
    """

    coacd: CoacdParams = field(default_factory=CoacdParams)
    cache_root: Path | None = None
    shipped_dir: Path | None = None
    allow_build: bool = True


def source_key(source: ObjectSource, config: BuildConfig) -> str:
    """The hull cache key of ``source`` (reads the file's bytes; no mesh processing)."""
    try:
        data = Path(source.path).read_bytes()
    except OSError as e:
        raise MeshError(f"object {source.name!r}: cannot read mesh file {source.path} ({e})") from e
    return hull_key(data, source.scale, config.coacd)


def shipped_hulls(source: ObjectSource, key: str, config: BuildConfig) -> HullResult | None:
    """Hulls from ``config.shipped_dir/<name>.npz`` if that file was built for ``key``; else None."""
    if config.shipped_dir is None:
        return None
    path = Path(config.shipped_dir) / f"{source.name}.npz"
    try:
        data = load_npz(path, key)
    except CacheError as e:
        warnings.warn(f"object {source.name!r}: shipped hulls not used ({e}); the mesh or CoACD parameters "
                      "changed, so the hulls come from the cache or are rebuilt", stacklevel=3)
        return None
    if data is None:
        return None
    try:
        parts = unpack_parts(data)
    except (DecompositionError, KeyError):
        warnings.warn(f"object {source.name!r}: shipped hull file {path} is malformed; rebuilding", stacklevel=3)
        return None
    return HullResult(parts, key, "shipped", float(data.get("time_s", np.nan)))


def find_hulls(source: ObjectSource, mesh: MeshData, config: BuildConfig,
               on_build: Callable[[str], None] | None = None) -> HullResult:
    """Hulls of ``source``: shipped, else cached, else CoACD (unless ``config.allow_build`` is False)."""
    key = source_key(source, config)
    result = shipped_hulls(source, key, config)
    if result is not None:
        return result

    def announce(name: str) -> None:
        if not config.allow_build:
            raise CacheError(f"object {name!r}: no hulls cached for {source.path} and building is disabled; "
                             "run `graspfom-assets build SET` first")
        log.warning("object %r: building convex hulls of %s (CoACD; cached afterwards)", name, source.path)
        if on_build is not None:
            on_build(name)

    return cached_hulls(mesh, key, config.coacd, source.name, str(source.path), root=config.cache_root,
                        on_build=announce)


def build_asset(source: ObjectSource, config: BuildConfig | None = None,
                on_build: Callable[[str], None] | None = None) -> ObjectAsset:
    """Loads, validates and completes one object (see module docstring).

    Raises:
        MeshError: the mesh file is missing, unreadable or fails validation.
        DecompositionError: CoACD failed on it.
        CacheError: hulls are missing and ``config.allow_build`` is False.
    """
    config = config or BuildConfig()
    mesh, report = load_mesh(source.path, source.name, source.scale)
    hulls = find_hulls(source, mesh, config, on_build)
    props = cached_mass_properties(mesh, report.watertight, hulls.parts, source.mass, source.density,
                                   source.mass_source, root=config.cache_root)
    metadata = {
        "mesh_report": report,
        "hull_key": hulls.key,
        "hull_origin": hulls.origin,
        "coacd_time_s": hulls.coacd_time_s,
        "mass_source": props.mass_source,
        "inertia_source": props.inertia_source,
        "shipped_dir": str(config.shipped_dir) if config.shipped_dir is not None else None,
    }
    return ObjectAsset(
        name=source.name, graspnet_id=source.graspnet_id, visual=mesh, collision=hulls.parts,
        mass=props.mass, com=props.com, inertia=props.inertia, friction=source.friction,
        rgba=source.rgba or palette_rgba(source.name), source=str(source.path), metadata=metadata,
    )
