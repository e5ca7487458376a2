"""MuJoCo simulation: scenes, the robot and gripper, rendering, IK execution, strict outcomes.

Public API::

    from sim import (SimConfig, CameraConfig, DepthNoise, Simulator, SceneIndex, Observation, CameraView,
                     AttemptResult, Outcome, ObjectState)

Modules: ``config`` (frozen configs), ``types`` (results, :class:`Outcome` definitions), ``robot``
(Panda DH arm + GripperGeometry hand specs), ``scene`` (table, lights, cameras, walls), ``camera``
(OpenCV↔MuJoCo cameras, RGB/depth/mask rendering, depth noise, ``deproject``), ``ik`` (mink IK),
``index`` (the scene's ids, resolved once), ``drivers`` (arm servos / floating mocap), ``execute``
(attempt stages), ``outcome`` (monitors and the verdict), ``simulator`` (the facade), ``primitives``
(box/cylinder/YCB test assets).
"""

from graspfom.runtime import default_mujoco_gl

default_mujoco_gl()

from sim.config import CameraConfig, DepthNoise, SimConfig, look_at_camera  # noqa: E402
from sim.exceptions import SceneError, SimError  # noqa: E402
from sim.index import SceneIndex  # noqa: E402
from sim.simulator import Simulator  # noqa: E402
from sim.types import AttemptResult, CameraView, ObjectState, Observation, Outcome  # noqa: E402

__all__ = [
    "AttemptResult",
    "CameraConfig",
    "CameraView",
    "DepthNoise",
    "ObjectState",
    "Observation",
    "Outcome",
    "SceneError",
    "SceneIndex",
    "SimConfig",
    "SimError",
    "Simulator",
    "look_at_camera",
]
