"""Where an env's objects come from: an object-set string, explicit assets, and per-episode choice.

``resolve_object_set`` turns the ``object_set`` option into an :class:`ObjectPool` once (at env
construction); assets are built only for the objects a scene uses (memoised), never re-built at reset. ``choose_objects`` picks one episode's objects with the *layout*
Generator. ``convex_asset`` wraps any closed trimesh (a primitive, a scan) as a one-hull asset, for
custom scenes and fast tests.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from assets.types import MeshData, ObjectAsset
from graspfom.errors import ConfigError

if TYPE_CHECKING:
    import trimesh


class ObjectPool:
    """The objects an env may use: names first, assets built on demand (and memoised by the set).

    Wraps an ``assets.sets.ObjectSet`` (lazy: hulls load only for objects a scene uses) or a plain
    sequence of ``ObjectAsset``.
    """

    def __init__(self, names: Sequence[str], get: Callable[[str], ObjectAsset], label: str,
                 graspnet_ids: dict[int, str] | None = None) -> None:
        self.names = tuple(names)
        self._graspnet_ids = graspnet_ids
        self._get = get
        self.label = label
        if len(set(self.names)) != len(self.names):
            dupes = sorted({n for n in self.names if self.names.count(n) > 1})
            raise ConfigError(f"object_set {label} has duplicate object names {dupes}")
        if not self.names:
            raise ConfigError(f"object_set {label} holds no objects")

    def __len__(self) -> int:
        return len(self.names)

    def get(self, name: str) -> ObjectAsset:
        if name not in self.names:
            raise ConfigError(f"object {name!r} is not in object_set {self.label}; available: {sorted(self.names)}")
        asset = self._get(name)
        if not isinstance(asset, ObjectAsset):
            raise ConfigError(f"object_set {self.label}: {name!r} is a {type(asset).__name__}, not an ObjectAsset")
        return asset

    def subset(self, names: Sequence[str]) -> "ObjectPool":
        """The pool of exactly ``names`` (in that order); an unknown name lists the available ones."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise ConfigError(f"objects {missing} are not in object_set {self.label}; available: {sorted(self.names)}")
        return ObjectPool(names, self._get, f"{self.label}[{','.join(names)}]", self._graspnet_ids)

    def graspnet_ids(self) -> dict[int, str]:
        """graspnet_id → name (object sets answer from their sources, without building meshes)."""
        if self._graspnet_ids is not None:
            return {i: n for i, n in self._graspnet_ids.items() if n in self.names}
        return {a.graspnet_id: a.name for a in map(self.get, self.names) if a.graspnet_id is not None}


def _load_set(spec: str) -> ObjectPool:
    try:
        from assets.sets import load_object_set
    except ImportError as e:  # the asset pipeline is a separate issue; say what is missing
        raise ConfigError(
            f"object_set={spec!r} needs `assets.sets.load_object_set`, which is not available ({e}); "
            "pass object_set=[ObjectAsset, ...] instead"
        ) from e
    loaded = load_object_set(spec)
    ids = {s.graspnet_id: s.name for s in loaded.sources if s.graspnet_id is not None}
    return ObjectPool(loaded.names, loaded.get, repr(spec), ids)


def resolve_object_set(object_set: str | Sequence[ObjectAsset]) -> ObjectPool:
    """The pool of ``object_set``: a set string for ``assets.sets.load_object_set`` or ObjectAssets."""
    if isinstance(object_set, str):
        return _load_set(object_set)
    objects = tuple(object_set)
    for i, obj in enumerate(objects):
        if not isinstance(obj, ObjectAsset):
            raise ConfigError(f"object_set[{i}] must be an assets.types.ObjectAsset, got {type(obj).__name__}")
    by_name = {o.name: o for o in objects}
    return ObjectPool([o.name for o in objects], by_name.__getitem__, f"<{len(objects)} assets>")


def choose_objects(pool: ObjectPool, count: int, rng: np.random.Generator) -> tuple[ObjectAsset, ...]:
    """``count`` assets drawn from ``pool`` with the layout Generator.

    Without replacement when the pool is large enough (distinct objects, as a real pile), with
    replacement otherwise.
    """
    index = rng.choice(len(pool), size=count, replace=count > len(pool))
    return tuple(pool.get(pool.names[int(i)]) for i in index)


def convex_asset(mesh: trimesh.Trimesh, name: str, density: float = 500.0, friction: float = 0.8,
                 graspnet_id: int | None = None,
                 rgba: tuple[float, float, float, float] = (0.8, 0.4, 0.2, 1.0)) -> ObjectAsset:
    """An ``ObjectAsset`` whose collision shape is the convex hull of ``mesh`` (file frame = mesh frame).

    Mass and inertia come from the hull at ``density`` [kg/m³]; friction is the sliding coefficient.
    """
    import trimesh

    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ConfigError(f"convex_asset({name!r}) needs a non-empty trimesh.Trimesh, got {type(mesh).__name__}")
    hull = mesh.convex_hull
    hull.density = float(density)
    visual = MeshData(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    collision = MeshData(np.asarray(hull.vertices), np.asarray(hull.faces))
    return ObjectAsset(
        name=name,
        graspnet_id=graspnet_id,
        visual=visual,
        collision=(collision,),
        mass=float(hull.mass),
        com=np.asarray(hull.center_mass),
        inertia=np.asarray(hull.moment_inertia),
        friction=friction,
        rgba=rgba,
        source=f"convex_asset({name})",
    )
