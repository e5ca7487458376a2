"""Physics-validated grasp labels: an object's analytic label grasps next to what happened when they ran.

As ACRONYM and GraspGen's data generator make their labels, each grasp of a selection of the object's
analytic labels (:func:`assets.sdf.object_grasp_labels`) is executed by the floating hand on the object
alone on the table, in several stable poses, and its physical outcomes are stored beside its analytic score.
The producer runs the simulator, so it lives above this layer
(:mod:`benchmarks.calibration.labels`); this module only defines the data, its key and where it is found.

Layout (one compressed npz per object, stamped with its key by :func:`assets.cache.save_npz`):

========= ============== ===================================================================
grasps    (N, 17) f8     graspnetAPI rows in the object's file frame; score = 1.1 − μ (analytic)
trials    (N,) i4        stable poses in which the grasp was executed (approach within the tilt
                         limit and the swept hand clear of the table)
held      (N,) i4        of those, strict successes (lifted and still held after the hold)
tugged    (N,) i4        of those, successes that also kept the object through the tug test
========= ============== ===================================================================

The key is the sha256 of :data:`PHYSICAL_LABEL_VERSION`, the asset's geometry and mass properties (where
its visual mesh came from, collision hulls, mass, centre of mass, inertia, friction), the selection
parameters and the physics fingerprint (:func:`sim.fingerprint.physics_fingerprint`): an entry made by
another version, for other hulls, parameters or physics is never used. A file-based object's visual mesh
enters as its hull key (the source file's bytes, scale, repair version and CoACD settings), not as its
vertices: meshes whose fragments the repair drops come out in another vertex order on another machine,
which would re-key their labels although nothing physical differs (the visual mesh has no contacts or mass). Entries are looked up in the set's shipped folder
(``<shipped_dir>/labels/<name>.npz``) first, then in the cache (kind ``physical_labels``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from assets.cache import cache_key, cache_root, load_npz, quantized, save_npz
from assets.types import ObjectAsset
from graspfom.errors import CacheError
from graspfom.grasp import GraspGroup

PHYSICAL_LABEL_VERSION = "physical-labels-v2"
KIND = "physical_labels"
SHIPPED_SUBDIR = "labels"


@dataclass(frozen=True)
class PhysicalLabels:
    """An object's validated grasps (file frame) and their physical outcome counts (module docstring)."""

    grasps: GraspGroup
    trials: np.ndarray
    held: np.ndarray
    tugged: np.ndarray
    key: str

    def __post_init__(self) -> None:
        n = len(self.grasps)
        for name in ("trials", "held", "tugged"):
            arr = np.asarray(getattr(self, name), dtype=np.int32).reshape(-1)
            if len(arr) != n:
                raise ValueError(f"PhysicalLabels.{name} must have {n} entries (one per grasp), got {len(arr)}")
            object.__setattr__(self, name, arr)
        if np.any(self.held > self.trials) or np.any(self.tugged > self.held):
            raise ValueError("PhysicalLabels counts must satisfy tugged <= held <= trials")

    def success_rate(self, tug: bool = True) -> np.ndarray:
        """(N,) Laplace-smoothed success probability (successes + 1) / (trials + 2); 0.5 when never tried."""
        wins = self.tugged if tug else self.held
        return (wins + 1.0) / (self.trials + 2.0)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"grasps": self.grasps.array, "trials": self.trials, "held": self.held, "tugged": self.tugged}

    @classmethod
    def from_arrays(cls, data: Mapping[str, np.ndarray], key: str) -> "PhysicalLabels":
        return cls(GraspGroup(np.asarray(data["grasps"], dtype=np.float64).reshape(-1, 17)), data["trials"],
                   data["held"], data["tugged"], key)


def physical_label_key(asset: ObjectAsset, params: Mapping[str, Any], physics: str) -> str:
    """The cache key of ``asset``'s physical labels for the selection ``params`` and physics fingerprint."""
    hulls = [np.concatenate([quantized(p.vertices).ravel(), p.faces.ravel().astype(np.float64)])
             for p in asset.collision]
    source = asset.metadata.get("hull_key")  # file-based objects: where the visual mesh came from (module doc)
    visual = (source,) if source else (quantized(asset.visual.vertices), asset.visual.faces)
    return cache_key(PHYSICAL_LABEL_VERSION, *visual, *hulls,
                     quantized([asset.mass, asset.friction]), quantized(asset.com), quantized(asset.inertia),
                     dict(params), physics)


def _shipped_path(asset: ObjectAsset) -> Path | None:
    shipped = asset.metadata.get("shipped_dir")
    return Path(shipped) / SHIPPED_SUBDIR / f"{asset.name}.npz" if shipped else None


def _cache_path(key: str, root: Path | None = None) -> Path:
    return (root or cache_root()) / KIND / f"{key}.npz"


def load_physical_labels(asset: ObjectAsset, key: str, root: Path | None = None) -> PhysicalLabels | None:
    """The labels stored for ``key`` (shipped first, then cached), or None.

    A shipped file made for another key is skipped with a warning naming the object (its hulls, mass,
    parameters or the physics changed); a corrupt cache file counts as absent.
    """
    shipped = _shipped_path(asset)
    if shipped is not None and shipped.exists():
        try:
            data = load_npz(shipped, key)
            if data is not None:
                return PhysicalLabels.from_arrays(data, key)
        except CacheError as e:
            warnings.warn(f"object {asset.name!r}: shipped physical labels not used ({e}); the object or the "
                          "physics changed, so they come from the cache or are rebuilt", stacklevel=2)
    try:
        data = load_npz(_cache_path(key, root), key)
    except CacheError:
        return None
    return None if data is None else PhysicalLabels.from_arrays(data, key)


def save_physical_labels(labels: PhysicalLabels, root: Path | None = None, path: Path | None = None) -> Path:
    """Stores ``labels`` in the cache (or at ``path``, e.g. a shipped folder); returns the file."""
    target = Path(path) if path is not None else _cache_path(labels.key, root)
    save_npz(target, labels.arrays(), labels.key)
    return target
