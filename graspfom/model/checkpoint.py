"""Checkpoint format: a plain-data dict that loads with ``torch.load(..., weights_only=True)``.

    {"format_version": 1, "model": state_dict, "config": ModelConfig.to_dict(),
     "anchors": (K, 7) float32 tensor, "step": int, "metrics": {str: float}, "data_hash": str}

``opt`` (an optimizer state dict) may be present for resuming. Loading checks every field and names
the one that is missing or does not match.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from graspfom.errors import CacheError
from graspfom.model.config import INFERENCE_FIELDS, ModelConfig, config_differences
from graspfom.model.net import GraspFoM

FORMAT_VERSION = 1
REQUIRED_FIELDS = ("format_version", "model", "config", "anchors")


class CheckpointError(CacheError):
    """A checkpoint is corrupt, from another format version, or does not match the expected config."""


def checkpoint_dict(model: GraspFoM, step: int = 0, metrics: dict[str, float] | None = None, data_hash: str = "",
                    optimizer_state: dict[str, Any] | None = None) -> dict[str, Any]:
    """The plain-data checkpoint of ``model`` (tensors, numbers, strings, lists and dicts only)."""
    ckpt: dict[str, Any] = {
        "format_version": FORMAT_VERSION, "model": model.state_dict(), "config": model.config.to_dict(),
        "anchors": model.anchors.detach().clone(), "step": int(step),
        "metrics": {k: float(v) for k, v in (metrics or {}).items()}, "data_hash": str(data_hash),
    }
    if optimizer_state is not None:
        ckpt["opt"] = optimizer_state
    return ckpt


def save_checkpoint(path: str | os.PathLike[str], model: GraspFoM, **kwargs: Any) -> Path:
    """Writes :func:`checkpoint_dict` atomically (temp file + rename); kwargs as there."""
    return _write(path, checkpoint_dict(model, **kwargs))


def with_inference_settings(path: str | os.PathLike[str], out: str | os.PathLike[str],
                            settings: dict[str, Any]) -> Path:
    """Writes the checkpoint at ``path`` to ``out`` with new stored values of :data:`INFERENCE_FIELDS` (the
    defaults it is read with); weights, anchors and every other field unchanged (a field it does not store keeps
    taking :class:`ModelConfig`'s default). E.g. the shipped checkpoint's
    mesh resolution: ``with_inference_settings(p, p, {"mesh_resolution": 40})``.

    Raises:
        ValueError: a field that is not an inference field (weights depend on it: train instead) or a value
            :class:`ModelConfig` refuses (the message names it).
        CheckpointError: as :func:`load_checkpoint`.
    """
    fixed = sorted(set(settings) - set(INFERENCE_FIELDS))
    if fixed:
        raise ValueError(f"{fixed} are fixed by training, not inference settings; inference fields: "
                         f"{list(INFERENCE_FIELDS)}")
    _, ckpt = load_checkpoint(path)  # every field checked; the raw dict it read
    config = ModelConfig.from_dict({**ckpt["config"], **settings})  # validates the values
    ckpt["config"] = {**ckpt["config"], **{name: getattr(config, name) for name in settings}}
    return _write(out, ckpt)


def _write(path: str | os.PathLike[str], ckpt: dict[str, Any]) -> Path:
    """``torch.save`` atomically (temp file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    os.close(fd)
    try:
        torch.save(ckpt, tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def read_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The raw dict, validated for format; raises :class:`CheckpointError` naming the problem."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError as err:
        raise CheckpointError(f"checkpoint {path} does not exist") from err
    except Exception as err:  # torch raises many types for truncated/garbage files
        raise CheckpointError(f"checkpoint {path} is corrupt or not a GraspFoM checkpoint: {err}") from err
    if not isinstance(ckpt, dict):
        raise CheckpointError(f"checkpoint {path} holds a {type(ckpt).__name__}, expected a dict")
    missing = [k for k in REQUIRED_FIELDS if k not in ckpt]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks field(s) {missing}; required: {list(REQUIRED_FIELDS)}")
    if ckpt["format_version"] != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path} field `format_version` is {ckpt['format_version']!r}; this code "
                              f"reads {FORMAT_VERSION}")
    return ckpt


def load_checkpoint(path: str | os.PathLike[str], expected_config: ModelConfig | None = None,
                    ignore: tuple[str, ...] = ()) -> tuple[GraspFoM, dict[str, Any]]:
    """Builds the model from a checkpoint; returns it (eval mode) and the checkpoint dict.

    Raises:
        CheckpointError: missing/corrupt file or field, a config that differs from ``expected_config`` in a
            field not named in ``ignore`` (the message lists each differing field), or weights that do not fit
            the config.
    """
    ckpt = read_checkpoint(path)
    try:
        config = ModelConfig.from_dict(dict(ckpt["config"]))
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {path} field `config` is invalid: {err}") from err
    if expected_config is not None:
        diff = config_differences(expected_config, config, ignore)
        if diff:
            text = ", ".join(f"{k}: expected {a!r}, checkpoint has {b!r}" for k, (a, b) in diff.items())
            raise CheckpointError(f"checkpoint {path} was trained with another config ({text})")
    model = GraspFoM(config)
    state = ckpt["model"]
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if missing or unexpected:
        raise CheckpointError(f"checkpoint {path} field `model` does not fit its config: missing {missing[:5]}, "
                              f"unexpected {unexpected[:5]}")
    for name, tensor in own.items():
        if tuple(state[name].shape) != tuple(tensor.shape):
            raise CheckpointError(f"checkpoint {path} parameter `model.{name}` has shape {tuple(state[name].shape)}, "
                                  f"the config needs {tuple(tensor.shape)}")
    model.load_state_dict(state)
    anchors = ckpt["anchors"]
    if tuple(anchors.shape) != tuple(model.anchors.shape) or not torch.equal(anchors.float(), model.anchors):
        raise CheckpointError(f"checkpoint {path} field `anchors` {tuple(anchors.shape)} disagrees with the model's "
                              f"anchor buffer {tuple(model.anchors.shape)}")
    return model.eval(), ckpt
