"""Learner settings (kept apart from the model's :class:`~graspfom.model.ModelConfig`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Mapping

from graspfom.errors import ConfigError
from graspfom.model import MODEL_ALIASES, MODEL_PRESETS, ModelConfig
from graspfom.overrides import apply_overrides, parse_overrides

LR_SCHEDULES = ("constant", "cosine")


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        data: dataset folder (``python -m benchmarks.datagen --out ...``).
        out: run folder (``checkpoint.pt`` for resuming, ``model.pt`` to ship, ``log.jsonl``).
        preset: a key of :data:`graspfom.model.MODEL_PRESETS`.
        model: :class:`~graspfom.model.ModelConfig` fields set on top of the preset (``{"num_anchors": 4}``,
            ``{"t_max": 40}``): one trained model per ablation variant, everything else equal.
        steps: optimiser steps in total (a resumed run continues up to this number).
        batch_size: object samples per step and per process.
        lr: AdamW peak learning rate; weight_decay: AdamW decoupled weight decay.
        lr_schedule: "constant" or "cosine" (decay to ``min_lr_ratio`` · lr at ``steps``), after
            ``warmup_steps`` linear warm-up steps.
        grad_clip: max global gradient norm (0 = off).
        seed: the run's seed; step s of rank r draws its batch and noise from (seed, r, s), so a resumed
            run repeats the uninterrupted one exactly.
        val_fraction: share of the dataset's views (the last ones) held out for validation losses.
        val_every, ckpt_every, log_every: intervals in steps (0 = only at the end).
        val_samples: held-out samples scored per validation (fixed subset).
        anchor_max_targets: pose targets fed to K-means (random subset when there are more).
        threads: torch intra-op threads per process.
        init: warm start: a model checkpoint (``model.pt``) whose weights and anchor bank the run starts from
            (its model config must equal the run's); the optimiser and the schedule start fresh. "" = from
            scratch (anchors fitted by K-means on this data).
    """

    data: str
    out: str
    preset: str = "gfom-S"
    model: Mapping[str, Any] = field(default_factory=dict)
    steps: int = 1000
    batch_size: int = 8
    lr: float = 1e-4
    weight_decay: float = 0.01
    lr_schedule: str = "constant"
    warmup_steps: int = 0
    min_lr_ratio: float = 0.1
    grad_clip: float = 1.0
    seed: int = 0
    val_fraction: float = 0.1
    val_every: int = 200
    ckpt_every: int = 100
    log_every: int = 10
    val_samples: int = 64
    anchor_max_targets: int = 20000
    threads: int = 1
    init: str = ""

    def __post_init__(self) -> None:
        if self.preset not in MODEL_PRESETS:
            raise ConfigError(f"TrainConfig.preset {self.preset!r} is unknown; available: {sorted(MODEL_PRESETS)}")
        self.model_config()  # unknown or invalid model fields are named here
        if self.lr_schedule not in LR_SCHEDULES:
            raise ConfigError(f"TrainConfig.lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        for name in ("steps", "batch_size", "val_samples", "anchor_max_targets", "threads"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("warmup_steps", "val_every", "ckpt_every", "log_every"):
            if int(getattr(self, name)) < 0:
                raise ConfigError(f"TrainConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.lr > 0 or self.weight_decay < 0 or self.grad_clip < 0:
            raise ConfigError(f"TrainConfig needs lr > 0, weight_decay >= 0, grad_clip >= 0; got lr={self.lr}, "
                              f"weight_decay={self.weight_decay}, grad_clip={self.grad_clip}")
        if not 0.0 <= self.val_fraction < 1.0 or not 0.0 <= self.min_lr_ratio <= 1.0:
            raise ConfigError(f"TrainConfig.val_fraction must be in [0, 1) and min_lr_ratio in [0, 1], got "
                              f"{self.val_fraction}, {self.min_lr_ratio}")

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["model"] = dict(self.model)
        return out

    def model_config(self) -> ModelConfig:
        """The preset's :class:`~graspfom.model.ModelConfig` with :attr:`model` applied."""
        known = {f.name for f in fields(ModelConfig)}
        unknown = sorted(set(self.model) - known)
        if unknown:
            raise ConfigError(f"TrainConfig.model has unknown ModelConfig fields {unknown}; known: {sorted(known)}")
        try:
            return replace(MODEL_PRESETS[self.preset], **dict(self.model))
        except (TypeError, ValueError) as e:
            raise ConfigError(f"TrainConfig.model {dict(self.model)} on preset {self.preset!r}: {e}") from e

    def learning_rate(self, step: int) -> float:
        """The learning rate of optimiser step ``step`` (0-based)."""
        import math

        if step < self.warmup_steps:
            return self.lr * (step + 1) / self.warmup_steps
        if self.lr_schedule == "constant":
            return self.lr
        span = max(self.steps - self.warmup_steps, 1)
        frac = min(max(step - self.warmup_steps, 0) / span, 1.0)
        return self.lr * (self.min_lr_ratio + (1.0 - self.min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * frac)))


def parse_model_overrides(items: list[str], preset: str) -> dict[str, Any]:
    """``["K=4", "t_max=40", "updater=off"]`` → the typed :class:`~graspfom.model.ModelConfig` fields they set
    on ``preset`` (:data:`~graspfom.model.MODEL_ALIASES` spell the paper's names); raises naming a bad item."""
    parsed = parse_overrides(items)
    typed = apply_overrides(MODEL_PRESETS[preset], parsed, aliases=MODEL_ALIASES)
    names = [MODEL_ALIASES.get(k, k) for k in parsed]
    return {n: getattr(typed, n) for n in names}
