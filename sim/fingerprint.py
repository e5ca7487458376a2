"""A fingerprint of the grasp physics, for caches of physical outcomes (physics-validated labels).

Anything that can change what happens when the hand grasps an object goes in: the MuJoCo version, the
solver options, every robot and table geom's contact parameters and size, the hand's joints, actuators
and equalities, the object contact defaults, the execution constants of :mod:`sim.execute`, and the
``SimConfig`` fields of an attempt (not the cameras, depth noise or walls). Two configs with equal
fingerprints execute a grasp on the same object identically; a changed parameter changes the key and
so invalidates every cached outcome, never silently reusing it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict

import mujoco
import numpy as np

from sim import execute
from sim.config import SimConfig
from sim.objects import ObjectContact

#: The MuJoCo release the shipped physical labels and the protocols' fingerprints were made with; pyproject.toml
#: pins it (the fingerprint hashes the version, so another release re-keys every physical outcome).
PINNED_MUJOCO = "4.1.0"
#: SimConfig fields that do not affect an attempt's physics.
NOT_PHYSICS = ("camera", "extra_cameras", "depth_noise", "walls", "sleep", "settle_tol")
#: Module constants of :mod:`sim.execute` that shape an attempt.
EXECUTE_CONSTANTS = ("APPROACH_WAYPOINTS", "LIFT_WAYPOINTS", "ABOVE_HEIGHT", "ABOVE_POS_TOL", "ABOVE_ROT_TOL",
                     "CLOSE_TIME", "ARRIVE_POS_TOL", "ARRIVE_ROT_TOL", "TRANSIT_SPEED",
                     "APPROACH_SPEED", "LIFT_SPEED", "TUG_DIRECTIONS", "TUG_TIME", "TUG_ACCEL")


def version_hint() -> str:
    """Why a fingerprint may differ, when the installed MuJoCo is not :data:`PINNED_MUJOCO` ("" when it is)."""
    if mujoco.__version__ == PINNED_MUJOCO:
        return ""
    return (f"MuJoCo {mujoco.__version__} is installed but the shipped labels and protocols were made with "
            f"MuJoCo {PINNED_MUJOCO} (pip install mujoco=={PINNED_MUJOCO})")


def physics_fingerprint(config: SimConfig) -> str:
    """sha256 (hex) of everything that defines a grasp attempt's physics under ``config`` (see module doc)."""
    from sim.simulator import Simulator

    sim = Simulator([], [], config)
    m = sim.model
    h = hashlib.sha256()
    h.update(mujoco.__version__.encode())
    opt = m.opt
    for name in ("timestep", "integrator", "cone", "impratio", "noslip_iterations", "iterations", "tolerance",
                 "enableflags", "disableflags", "gravity"):
        h.update(np.asarray(getattr(opt, name), dtype=np.float64).tobytes())
    for name in ("geom_friction", "geom_solref", "geom_solimp", "geom_condim", "geom_priority", "geom_size",
                 "geom_type", "geom_margin", "geom_gap", "body_mass", "body_gravcomp", "jnt_range",
                 "dof_damping", "dof_armature", "actuator_gainprm", "actuator_biasprm", "actuator_forcerange",
                 "actuator_ctrlrange", "eq_solref", "eq_solimp", "eq_data"):
        h.update(np.ascontiguousarray(getattr(m, name), dtype=np.float64).tobytes())
    fields = {k: v for k, v in config.as_dict().items() if k not in NOT_PHYSICS}
    constants = {k: getattr(execute, k) for k in EXECUTE_CONSTANTS}
    h.update(json.dumps([fields, constants, asdict(ObjectContact())], sort_keys=True, default=str).encode())
    return h.hexdigest()
