"""GraspFoM-Bench: closed-loop grasp evaluation around the GraspFoM model.

``import graspfom`` is cheap: it selects headless rendering when no display is present and registers
the Gymnasium ids with string entry points; MuJoCo, torch and the envs load on first use. Without
Gymnasium installed (a model's own environment that only runs :mod:`graspfom.serve`) nothing is
registered.

    import gymnasium, graspfom
    env = gymnasium.make("GraspFoM-Clutter-v0")
"""

from importlib.util import find_spec

from graspfom.registration import ENV_IDS, register_envs
from graspfom.runtime import default_mujoco_gl

default_mujoco_gl()
if find_spec("gymnasium") is not None:
    register_envs()

__version__ = "0.1.0"
__all__ = ["ENV_IDS", "register_envs"]
