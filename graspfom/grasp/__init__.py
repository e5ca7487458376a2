"""The grasp vocabulary shared by every layer (numpy only; never MuJoCo or torch)."""

from graspfom.grasp.group import COLUMNS, DEFAULT_HEIGHT, R_GRASP_TCP, ROW_SIZE, GraspGroup, RotationCheck
from graspfom.grasp.gripper import DEFAULT_GRIPPER, WRIST_LENGTH, WRIST_RADIUS, GripperGeometry
from graspfom.grasp.rotations import (
    ORTHONORMAL_TOL,
    look_rotation,
    matrix_from_6d,
    matrix_to_6d,
    orthonormality_error,
    orthonormalize,
    rotation_about_axis,
    rotation_angle_between,
)
from graspfom.grasp.transforms import check_transform, invert_transform, make_transform, transform_points

__all__ = [
    "COLUMNS",
    "DEFAULT_GRIPPER",
    "DEFAULT_HEIGHT",
    "ORTHONORMAL_TOL",
    "R_GRASP_TCP",
    "ROW_SIZE",
    "GraspGroup",
    "GripperGeometry",
    "RotationCheck",
    "check_transform",
    "invert_transform",
    "look_rotation",
    "make_transform",
    "matrix_from_6d",
    "matrix_to_6d",
    "orthonormality_error",
    "orthonormalize",
    "rotation_about_axis",
    "rotation_angle_between",
    "transform_points",
    "WRIST_LENGTH",
    "WRIST_RADIUS",
]
