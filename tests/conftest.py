"""Shared fixtures."""

import graspfom  # noqa: F401  (before any test module imports mujoco: selects headless EGL rendering)
import numpy as np
import pytest


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory) -> str:
    """Path of an untrained ``gfom-tiny`` checkpoint with a fixed anchor bank (wrapper tests, not quality)."""
    import torch

    from graspfom.grasp import look_rotation
    from graspfom.model import MODEL_PRESETS, GraspFoM, save_checkpoint
    from graspfom.model.anchors import encode_pose_targets

    torch.manual_seed(0)
    config = MODEL_PRESETS["gfom-tiny"]
    model = GraspFoM(config)
    R = np.stack([look_rotation([0.1 * i, 0.2, 1.0], [1.0, 0.1 * i, 0.0]) for i in range(config.num_anchors)])
    model.set_anchors(encode_pose_targets(R, np.linspace(0.01, 0.04, config.num_anchors), config))
    return str(save_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", model))
