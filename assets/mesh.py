"""Mesh loading, validation and safe repair (trimesh).

Every mesh in this project enters through :func:`load_mesh`: it reads a ``.obj/.ply/.stl/.off/.glb`` file,
applies a scale (file units -> metres), repairs what is safe and validates the result. Problems raise
:class:`assets.errors.MeshError` naming the object and the file and saying what to do.

Safe repair (``REPAIR_VERSION`` is part of every cache key, bump it when this changes):
    1. merge duplicate vertices, drop degenerate / duplicate faces and unreferenced vertices;
    2. drop disconnected fragments holding < ``MIN_FRAGMENT_AREA_FRACTION`` of the surface area
       (scanner debris floating next to the object);
    3. make face winding consistent and normals point outward;
    4. fill holes that trimesh can close with a fan (small scan holes).
A mesh that is still open after this is accepted (``watertight=False`` in the report): its volume is
then approximate and mass properties come from the convex hulls instead (see ``assets.physics``).
Whatever was repaired, and a mesh that stays open or holds several separate bodies (kept as one rigid
object), is reported once per file and process with a warning naming the object (:func:`repair_warning`).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

import json
import warnings

import numpy as np

from assets.cache import cache_key, cache_root, load_npz, save_npz
from assets.errors import MeshError
from assets.types import MeshData
from graspfom.errors import CacheError

if TYPE_CHECKING:
    import trimesh

MESH_SUFFIXES: tuple[str, ...] = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")
#: Allowed largest extent of an object [m] (design.md: 5 mm .. 40 cm).
MIN_EXTENT_M = 0.005
MAX_EXTENT_M = 0.40
MIN_FRAGMENT_AREA_FRACTION = 0.01
REPAIR_VERSION = "repair-v1"


@dataclass(frozen=True)
class MeshReport:
    """What :func:`load_mesh` found and changed.

    Attributes:
        path: the file read.
        scale: factor applied to the file's coordinates to get metres.
        watertight: True when the repaired mesh is closed and consistently wound.
        volume: enclosed volume [m^3] (approximate when not watertight).
        extents: (3,) axis-aligned size [m] in the file frame.
        fragments_dropped: number of tiny disconnected pieces removed.
        faces_removed: faces dropped as degenerate or duplicate.
        holes_filled: True when ``fill_holes`` changed the mesh.
    """

    path: str
    scale: float
    watertight: bool
    volume: float
    extents: tuple[float, float, float]
    fragments_dropped: int
    faces_removed: int
    holes_filled: bool


def _check_file(path: Path, name: str) -> Path:
    if not path.is_file():
        raise MeshError(f"object {name!r}: mesh file {path} does not exist")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"object {name!r}: {path} has suffix {path.suffix!r}; readable suffixes: {list(MESH_SUFFIXES)}")
    return path


def read_trimesh(path: Path, name: str) -> trimesh.Trimesh:
    """Reads ``path`` into one triangle mesh (scenes are concatenated); raises MeshError naming it."""
    import trimesh  # here, not at the top: a process whose meshes all come from the cache never imports it

    path = _check_file(Path(path), name)
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for corrupt files
        raise MeshError(f"object {name!r}: cannot read mesh file {path} ({type(e).__name__}: {e}); "
                        "check the file opens in a mesh viewer or re-export it") from e
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"object {name!r}: {path} contains no triangles; export it as a triangle mesh")
    return loaded


def _drop_fragments(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int]:
    import trimesh

    parts = mesh.split(only_watertight=False)
    if len(parts) <= 1:
        return mesh, 0
    total = sum(p.area for p in parts)
    keep = [p for p in parts if p.area >= MIN_FRAGMENT_AREA_FRACTION * total]
    return trimesh.util.concatenate(keep), len(parts) - len(keep)


def repair_mesh(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, dict]:
    """Applies the safe repairs listed in the module docstring; returns (new mesh, what changed)."""
    import trimesh

    m = mesh.copy()
    m.merge_vertices()
    n0 = len(m.faces)
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    removed = n0 - len(m.faces)
    m, dropped = _drop_fragments(m)
    trimesh.repair.fix_winding(m)
    trimesh.repair.fix_normals(m)
    before = len(m.faces)
    trimesh.repair.fill_holes(m)
    return m, {"faces_removed": removed, "fragments_dropped": dropped, "holes_filled": len(m.faces) != before}


_WARNED: set[str] = set()


def repair_warning(name: str, path: Path, info: dict, watertight: bool, bodies: int) -> str | None:
    """The sentence saying what :func:`repair_mesh` did to ``name``'s mesh, or None when nothing needed saying."""
    done = []
    if info["faces_removed"]:
        done.append(f"removed {info['faces_removed']} degenerate or duplicate faces")
    if info["fragments_dropped"]:
        done.append(f"dropped {info['fragments_dropped']} disconnected fragments (each < "
                    f"{100 * MIN_FRAGMENT_AREA_FRACTION:g} % of the surface)")
    if info["holes_filled"]:
        done.append("filled holes")
    if not watertight:
        done.append("it is still open, so its mass properties come from its convex hulls")
    if bodies > 1:
        done.append(f"it holds {bodies} separate bodies, simulated as one rigid object")
    return f"object {name!r}: mesh {path}: " + "; ".join(done) if done else None


def check_size(extents: np.ndarray, name: str, path: Path, scale: float) -> None:
    """Raises MeshError when the largest extent is outside [MIN_EXTENT_M, MAX_EXTENT_M]; suggests a scale."""
    size = float(np.max(extents))
    if MIN_EXTENT_M <= size <= MAX_EXTENT_M:
        return
    hints = []
    for unit, factor in (("millimetres", 1e-3), ("centimetres", 1e-2), ("inches", 0.0254)):
        if MIN_EXTENT_M <= size * factor <= MAX_EXTENT_M:
            hints.append(f"scale={scale * factor:g} if the file is in {unit}")
    hint = "; ".join(hints) or "check the file's units"
    raise MeshError(f"object {name!r}: mesh {path} is {size:.4g} m across after scale {scale:g}, outside the "
                    f"allowed [{MIN_EXTENT_M}, {MAX_EXTENT_M}] m. Try {hint}.")


#: Bump when the stored layout of a prepared mesh changes (entries under ``$GRASPFOM_CACHE/meshes``).
MESH_CACHE_VERSION = "prepared-mesh-v1"
MESH_KIND = "meshes"


def _prepare(raw: trimesh.Trimesh, path: Path, name: str, scale: float) -> tuple[MeshData, dict]:
    """Scales, repairs and validates ``raw``; returns the mesh and what :func:`load_mesh` reports about it."""
    raw.apply_scale(float(scale))
    mesh, info = repair_mesh(raw)
    if len(mesh.faces) < 4:
        raise MeshError(f"object {name!r}: {path} has fewer than 4 valid faces after repair "
                        f"({info['faces_removed']} degenerate/duplicate faces removed); the mesh is unusable")
    extents = mesh.extents
    check_size(extents, name, path, scale)
    facts = {**info, "watertight": bool(mesh.is_watertight), "volume": float(abs(mesh.volume)),
             "extents": [float(e) for e in extents], "bodies": len(mesh.split(only_watertight=False))}
    return MeshData(np.asarray(mesh.vertices), np.asarray(mesh.faces)), facts


def load_mesh(path: Path, name: str, scale: float = 1.0, cache: bool = True) -> tuple[MeshData, MeshReport]:
    """Reads, scales, repairs and validates one object mesh.

    Args:
        path: mesh file (see :data:`MESH_SUFFIXES`).
        name: object name, used in error messages.
        scale: multiplies the file coordinates to give metres (> 0).
        cache: reuse the prepared mesh stored under ``$GRASPFOM_CACHE/meshes``, keyed by the sha256 of the
            file's bytes, the scale, :data:`REPAIR_VERSION` and trimesh's version (repair costs ~80 ms
            per 16k-face scan, paid by every sweep worker for every object it meets; loading it ~2 ms).

    Returns:
        (mesh in metres in the file frame, report).

    Raises:
        MeshError: missing/unreadable file, non-finite vertices, nothing left after repair, or a size
            outside [5 mm, 40 cm] (the message suggests a scale).
    """
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"object {name!r}: scale must be a finite number > 0, got {scale!r}")
    path = _check_file(Path(path), name)
    key = entry = None
    if cache:
        key = cache_key(MESH_CACHE_VERSION, REPAIR_VERSION, metadata.version("trimesh"), repr(float(scale)), path.read_bytes())
        try:
            entry = load_npz(cache_root() / MESH_KIND / f"{key}.npz", key)
        except CacheError:
            entry = None
    if entry is not None:
        mesh = MeshData(entry["vertices"], entry["faces"])
        facts = json.loads(str(entry["facts"]))
    else:
        raw = read_trimesh(path, name)
        if not np.all(np.isfinite(raw.vertices)):
            bad = int(np.sum(~np.isfinite(raw.vertices).all(axis=1)))
            raise MeshError(f"object {name!r}: {path} has {bad} vertices with NaN/inf coordinates; re-export the mesh")
        mesh, facts = _prepare(raw, path, name, scale)
        if key is not None:
            save_npz(cache_root() / MESH_KIND / f"{key}.npz",
                     {"vertices": mesh.vertices, "faces": mesh.faces, "facts": np.array(json.dumps(facts))}, key)
    info = {k: facts[k] for k in ("faces_removed", "fragments_dropped", "holes_filled")}
    message = repair_warning(name, path, info, facts["watertight"], facts["bodies"])
    if message is not None and str(path) not in _WARNED:
        _WARNED.add(str(path))
        warnings.warn(message, stacklevel=2)
    report = MeshReport(path=str(path), scale=float(scale), watertight=facts["watertight"], volume=facts["volume"],
                        extents=tuple(facts["extents"]), **info)
    return mesh, report


def to_trimesh(mesh: MeshData) -> trimesh.Trimesh:
    """A trimesh view of ``mesh`` (no processing, so vertex order is kept)."""
    import trimesh

    return trimesh.Trimesh(vertices=np.array(mesh.vertices), faces=np.array(mesh.faces), process=False)
