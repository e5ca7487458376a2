"""Physical properties of objects: mass, centre of mass, inertia, friction.

Mass: a known measured mass where one is listed (:data:`YCB_MASSES_KG`), else ``volume x density``
with :data:`DEFAULT_DENSITY` (kg/m^3), where the volume is the repaired mesh's when it is watertight
and the union of the convex hulls' otherwise. Inertia and centre of mass: trimesh mass properties of a
closed solid at uniform density, scaled to the mass: the watertight mesh when there is one, else the
convex hulls summed (they are what collides; CoACD parts barely overlap). Visual geoms carry no mass.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np

from assets.cache import cache_key, cached_npz
from assets.types import MeshData

#: Density used when no measured mass is known [kg/m^3] (water; a plastic/wood/food average).
DEFAULT_DENSITY = 1000.0
#: Sliding friction coefficient when a set does not override it (MuJoCo ``friction[0]``).
DEFAULT_FRICTION = 0.8

#: Source of :data:`YCB_MASSES_KG`.
YCB_MASS_SOURCE = ("B. Calli et al., 'Benchmarking in Manipulation Research: Using the Yale-CMU-Berkeley "
                   "Object and Model Set', IEEE Robotics & Automation Magazine 22(3), 2015, Table 1 (measured "
                   "masses of the physical objects)")
#: Measured masses [kg] of the YCB objects in the default set, from :data:`YCB_MASS_SOURCE`. The fruit
#: are the set's plastic replicas, hence light. The two cups (065-b, 065-d) are not listed here: the table
#: gives no per-cup figure we could check, so they use volume x density like any other object.
YCB_MASSES_KG: dict[str, float] = {
    "003_cracker_box": 0.411,
    "004_sugar_box": 0.514,
    "005_tomato_soup_can": 0.349,
    "006_mustard_bottle": 0.603,
    "010_potted_meat_can": 0.370,
    "011_banana": 0.066,
    "012_strawberry": 0.018,
    "013_apple": 0.068,
    "014_lemon": 0.029,
    "015_peach": 0.033,
    "016_pear": 0.049,
    "017_orange": 0.047,
    "018_plum": 0.025,
    "024_bowl": 0.147,
    "025_mug": 0.118,
    "032_knife": 0.031,
    "035_power_drill": 0.895,
    "037_scissors": 0.082,
    "043_phillips_screwdriver": 0.097,
    "044_flat_screwdriver": 0.0984,
    "057_racquetball": 0.041,
}


@dataclass(frozen=True)
class MassProperties:
    """Rigid-body properties in the object's file frame.

    Attributes:
        mass: [kg].
        com: (3,) centre of mass [m].
        inertia: (3, 3) inertia tensor about ``com``, file-frame axes [kg m^2].
        mass_source: "measured: <source>" or "density <rho> kg/m^3 x <which> volume".
        inertia_source: "watertight mesh" or "convex hulls".
        volume: the volume the inertia was integrated over [m^3].
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    mass_source: str
    inertia_source: str
    volume: float


def _solid(parts: list[MeshData]) -> tuple[float, np.ndarray, np.ndarray]:
    """(volume, com, inertia about com per unit density) of the union of closed parts (overlaps ignored)."""
    import trimesh

    vol, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
    for part in parts:
        m = trimesh.Trimesh(np.array(part.vertices), np.array(part.faces), process=False)
        props = m.mass_properties  # density 1
        v = float(props["volume"])
        c = np.asarray(props["center_mass"])
        vol += v
        first += v * c
        # parallel-axis: inertia about the origin per part, combined, moved to the joint com below
        second += np.asarray(props["inertia"]) + v * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    com = first / vol
    inertia = second - vol * (np.dot(com, com) * np.eye(3) - np.outer(com, com))
    return vol, com, inertia


def mass_properties(mesh: MeshData, watertight: bool, hulls: tuple[MeshData, ...],
                    mass: float | None = None, density: float = DEFAULT_DENSITY,
                    mass_source: str = "") -> MassProperties:
    """Mass, com and inertia of an object (see the module docstring for the rules).

    Args:
        mesh: repaired object mesh [m].
        watertight: whether ``mesh`` is closed (``MeshReport.watertight``).
        hulls: its convex parts [m].
        mass: a known mass [kg]; None to use ``density``.
        density: [kg/m^3], used when ``mass`` is None.
        mass_source: where ``mass`` comes from (recorded).
    """
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise ValueError(f"mass must be a finite number > 0 kg, got {mass!r}")
    if not (np.isfinite(density) and density > 0):
        raise ValueError(f"density must be a finite number > 0 kg/m^3, got {density!r}")
    import trimesh

    solid_vol = float(abs(trimesh.Trimesh(np.array(mesh.vertices), np.array(mesh.faces), process=False).volume))
    use_mesh = watertight and solid_vol > 0
    vol, com, inertia_unit = _solid([mesh] if use_mesh else list(hulls))
    if use_mesh and vol < 0:  # inward winding: trimesh gives negative volume and inertia
        vol, inertia_unit = -vol, -inertia_unit
    source_name = "watertight mesh" if use_mesh else "convex hulls"
    if mass is None:
        mass = density * vol
        mass_source = f"density {density:g} kg/m^3 x {source_name} volume"
    else:
        mass_source = f"measured: {mass_source}" if mass_source else "given"
    inertia = inertia_unit * (mass / vol)
    inertia = 0.5 * (inertia + inertia.T)
    return MassProperties(float(mass), com, inertia, mass_source, source_name, float(vol))


#: Cache kind and format version of :func:`cached_mass_properties` (bump it when the rules above change).
MASS_KIND = "mass"
MASS_CACHE_VERSION = 1


def cached_mass_properties(mesh: MeshData, watertight: bool, hulls: tuple[MeshData, ...],
                           mass: float | None = None, density: float = DEFAULT_DENSITY, mass_source: str = "",
                           root: Path | None = None) -> MassProperties:
    """:func:`mass_properties`, stored under ``$GRASPFOM_CACHE/mass/<key>.npz`` keyed by the sha256 of every
    argument's value (mesh and hull arrays included) and trimesh's version, so a process that meets an
    object again reads the same float64 values instead of integrating them (and importing trimesh).
    An unwritable cache computes them in place."""
    key = cache_key(MASS_KIND, str(MASS_CACHE_VERSION), metadata.version("trimesh"), mesh.vertices, mesh.faces,
                    *[a for h in hulls for a in (h.vertices, h.faces)],
                    {"watertight": bool(watertight), "mass": mass, "density": density, "source": mass_source,
                     "parts": len(hulls)})

    def build() -> dict[str, np.ndarray]:
        p = mass_properties(mesh, watertight, hulls, mass, density, mass_source)
        return {"mass": np.float64(p.mass), "com": p.com, "inertia": p.inertia, "volume": np.float64(p.volume),
                "mass_source": np.array(p.mass_source), "inertia_source": np.array(p.inertia_source)}

    try:
        data, _ = cached_npz(MASS_KIND, key, build, root)
    except OSError:
        data = build()
    return MassProperties(float(data["mass"]), np.array(data["com"], dtype=np.float64),
                          np.array(data["inertia"], dtype=np.float64), str(data["mass_source"]),
                          str(data["inertia_source"]), float(data["volume"]))
