"""Adding an :class:`assets.types.ObjectAsset` to a ``mujoco.MjSpec`` as a free body.

The body frame **is** the object's file frame, so the body pose equals ``T_world_obj``. The render mesh
goes in geom group 2 (visible, no collision, no mass); each convex part goes in group 3 (hidden from
RGB and masks, collides). Mass properties are explicit (from the asset), so no geom density counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from assets.types import MeshData, ObjectAsset
from sim.mesh_files import mesh_file

VISUAL_GROUP = 2
COLLISION_GROUP = 3


@dataclass(frozen=True)
class ObjectContact:
    """Contact parameters of object collision geoms.

    Attributes:
        condim: contact dimensionality (4 = sliding + torsional friction).
        torsional: torsional friction coefficient [m].
        rolling: rolling friction coefficient [m] (only used with condim 6).
        solref: MuJoCo (timeconst [s], dampratio); timeconst must stay ≥ 2 · timestep.
        solimp: MuJoCo impedance (dmin, dmax, width [m], midpoint, power).
    """

    condim: int = 4
    torsional: float = 0.01
    rolling: float = 1e-4
    solref: tuple[float, float] = (0.01, 1.0)
    solimp: tuple[float, ...] = (0.95, 0.99, 0.001, 0.5, 2.0)


def quat_wxyz_from_matrix(R: npt.ArrayLike) -> np.ndarray:
    """(3, 3) rotation → unit quaternion [w, x, y, z] (MuJoCo order)."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(np.asarray(R, dtype=np.float64)).reshape(9))
    return q


def _add_mesh(spec: mujoco.MjSpec, name: str, mesh: MeshData, **kwargs) -> None:
    """Adds ``mesh`` by its ``.msh`` file (reused processed by MuJoCo's mesh cache), else by its arrays."""
    path = mesh_file(mesh)
    if path is not None:
        spec.add_mesh(name=name, file=str(path), **kwargs)
    else:
        spec.add_mesh(name=name, uservert=mesh.vertices.ravel(), userface=mesh.faces.ravel(), **kwargs)


def add_object(
    spec: mujoco.MjSpec,
    asset: ObjectAsset,
    body_name: str,
    T_world_obj: npt.ArrayLike,
    contact: ObjectContact | None = None,
) -> mujoco.MjsBody:
    """Adds ``asset`` as a free body named ``body_name`` posed at ``T_world_obj``; returns the body.

    Mesh assets are named ``{body_name}/visual`` and ``{body_name}/col{i}``; geoms likewise. Delete
    them together with the body (``spec.delete`` leaves meshes behind).
    """
    contact = contact or ObjectContact()
    T = np.asarray(T_world_obj, dtype=np.float64)
    body = spec.worldbody.add_body(name=body_name, pos=T[:3, 3], quat=quat_wxyz_from_matrix(T[:3, :3]))
    body.add_freejoint(name=f"{body_name}/free")
    body.explicitinertial = True
    body.mass = float(asset.mass)
    body.ipos = asset.com
    I = asset.inertia
    body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]

    _add_mesh(spec, f"{body_name}/visual", asset.visual)
    body.add_geom(name=f"{body_name}/visual", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"{body_name}/visual",
                  contype=0, conaffinity=0, group=VISUAL_GROUP, density=0.0, mass=0.0, rgba=list(asset.rgba))
    for i, part in enumerate(asset.collision):
        mesh_name = f"{body_name}/col{i}"
        _add_mesh(spec, mesh_name, part, inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX)
        body.add_geom(
            name=mesh_name,
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh_name,
            group=COLLISION_GROUP,
            density=0.0,
            mass=0.0,
            condim=contact.condim,
            friction=[asset.friction, contact.torsional, contact.rolling],
            solref=list(contact.solref),
            solimp=list(contact.solimp),
            rgba=list(asset.rgba),
        )
    return body


def remove_object(spec: mujoco.MjSpec, body_name: str, num_parts: int) -> None:
    """Deletes the body added by :func:`add_object` and its mesh assets."""
    spec.delete(spec.body(body_name))
    spec.delete(spec.mesh(f"{body_name}/visual"))
    for i in range(num_parts):
        spec.delete(spec.mesh(f"{body_name}/col{i}"))
