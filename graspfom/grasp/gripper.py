"""The parallel-jaw gripper's geometry: the one source of truth for physics and offline AP.

Gripper frame (GraspNet-1B / graspnetAPI): x = approach (palm → fingertips), y = closing axis,
z = x × y. The origin lies midway between the fingers at the grasp point; the fingertips sit at
x = +depth and the palm's inner face at x = −depth_base. All lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

from graspfom.errors import ConfigError


@dataclass(frozen=True)
class GripperGeometry:
    """Box model of a parallel-jaw gripper.

    Attributes:
        finger_thickness: finger extent along the closing axis y [m]; also the palm's thickness along x
            (graspnetAPI's ``finger_width``).
        finger_height: finger and palm extent along z [m] (graspnetAPI's ``height``).
        depth_base: distance from the grasp origin back to the palm's inner face [m].
        max_opening: largest distance between the inner finger faces [m]; wider grasps are clipped.
        finger_length: finger length from the palm's inner face to the fingertip [m]. The physical
            fingers are this long; offline AP only models the part between x = −depth_base and +depth.
    """

    finger_thickness: float = 0.01
    finger_height: float = 0.02
    depth_base: float = 0.02
    max_opening: float = 0.10
    finger_length: float = 0.06

    def __post_init__(self) -> None:
        for name in ("finger_thickness", "finger_height", "depth_base", "max_opening", "finger_length"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 < float(value) < 1.0):
                raise ConfigError(f"GripperGeometry.{name} must be a length in (0, 1) m, got {value!r}")
        if self.finger_length < 0.06:
            raise ConfigError(f"GripperGeometry.finger_length must be >= 0.06 m, got {self.finger_length!r}")

    @property
    def max_depth(self) -> float:
        """Deepest grasp depth the physical fingers can realise [m]: finger_length − depth_base."""
        return self.finger_length - self.depth_base

    @property
    def outer_width(self) -> float:
        """Outer extent of the open hand along y [m]: max_opening + 2 · finger_thickness."""
        return self.max_opening + 2.0 * self.finger_thickness


#: The project's gripper. Physics (``sim``) and offline AP (``benchmarks.metrics``) both read this.
DEFAULT_GRIPPER = GripperGeometry()
#: The wrist cylinder between the arm's flange and the palm: radius and length along the approach [m]
#: (the simulator builds it; :func:`graspfom.grasp.approach_check.approach_collides` tests it).
WRIST_RADIUS, WRIST_LENGTH = 0.035, 0.05
#: Sliding friction coefficient of the finger pads (the simulator builds them with it, at a contact priority that
#: makes it the coefficient of every pad contact): a contact whose normal lies farther than atan(PAD_FRICTION)
#: from the closing axis cannot be held by squeezing (:mod:`graspfom.grasp.contacts`).
PAD_FRICTION = 1.0
