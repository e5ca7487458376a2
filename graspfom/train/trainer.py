"""The GraspFoM training loop (flat, DiT-style), unchanged under ``torchrun`` (DDP on gloo).

Sections: setup (threads, process group) → data (train/val split by view) → model + anchor bank
(K-means over the training pose targets, once; stored in every checkpoint) → optional resume →
steps (batch and noise drawn from (seed, rank, step); AdamW; clip) → periodic validation losses,
logs and checkpoints on rank 0.

Files in ``out``: ``checkpoint.pt`` (model + optimiser, for ``--resume``), ``model.pt`` (the
shippable checkpoint, no optimiser state), ``log.jsonl`` (one line per log/validation event) and,
under DDP, ``ranks/rank-<r>.json`` (each rank's final parameter digest and first batch).
"""

from __future__ import annotations

import hashlib
import json
import resource
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from graspfom.errors import ConfigError
from graspfom.model import (
    DATA_FIELDS,
    AnchoredDiffusion,
    GraspFoM,
    ObjectBatch,
    TargetBatch,
    fit_anchor_bank,
    graspfom_losses,
)
from graspfom.model.checkpoint import checkpoint_dict, load_checkpoint, read_checkpoint
from graspfom.train import distributed
from graspfom.train.batching import make_batch
from graspfom.train.config import TrainConfig
from graspfom.train.dataset import ObjectViewDataset

CHECKPOINT = "checkpoint.pt"
MODEL_FILE = "model.pt"
LOG_FILE = "log.jsonl"


class LossModule(nn.Module):
    """Wraps the model so DDP sees one ``forward`` per step: (batch, targets, generator) → (total, terms)."""

    def __init__(self, model: GraspFoM) -> None:
        super().__init__()
        self.model = model
        self.diffusion = AnchoredDiffusion(model.config)

    def forward(self, batch: ObjectBatch, targets: TargetBatch,
                generator: torch.Generator) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        terms = graspfom_losses(self.model, self.diffusion, batch, targets, generator)
        return terms.total, terms.terms


@dataclass(frozen=True)
class TrainResult:
    """Attributes: out folder, final step, metrics (last train/val losses, timings, memory), data_hash."""

    out: Path
    step: int
    metrics: dict[str, float]
    data_hash: str


def peak_memory_mb() -> float:
    """Peak resident memory of this process [MiB] (Linux ``ru_maxrss`` is in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def split_views(dataset: ObjectViewDataset, val_fraction: float) -> tuple[list[int], list[int]]:
    """(train, val) sample indices; the last ``ceil(val_fraction · views)`` views are held out."""
    views = dataset.view_ids
    unique = np.unique(views)
    n_val = int(np.ceil(val_fraction * len(unique))) if val_fraction > 0 and len(unique) > 1 else 0
    held = set(unique[len(unique) - n_val:].tolist()) if n_val else set()
    train = [i for i, v in enumerate(views) if v not in held]
    val = [i for i, v in enumerate(views) if v in held]
    return train, val


def _step_streams(cfg: TrainConfig, rank: int, step: int) -> tuple[np.random.Generator, torch.Generator]:
    rng = np.random.default_rng([cfg.seed, rank, step])
    gen = torch.Generator().manual_seed(int(rng.integers(0, 2**62)))
    return rng, gen


def _fit_anchors(dataset: ObjectViewDataset, train_idx: list[int], cfg: TrainConfig, model_cfg) -> np.ndarray:
    rows = [dataset[i].anchor_poses for i in train_idx]
    targets = np.concatenate(rows).astype(np.float64) if rows else np.zeros((0, 7))
    rng = np.random.default_rng([cfg.seed, 7])
    if len(targets) > cfg.anchor_max_targets:
        targets = targets[rng.choice(len(targets), cfg.anchor_max_targets, replace=False)]
    return fit_anchor_bank(targets, model_cfg, rng)


def param_digest(model: nn.Module) -> str:
    """sha256 of every parameter's bytes in state-dict order (equal digests = identical weights)."""
    h = hashlib.sha256()
    for name, t in model.state_dict().items():
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


@torch.no_grad()
def validate(model: GraspFoM, dataset: ObjectViewDataset, val_idx: list[int], cfg: TrainConfig) -> dict[str, float]:
    """Mean unweighted loss terms (and total) over a fixed subset of held-out samples."""
    if not val_idx:
        return {}
    rng = np.random.default_rng([cfg.seed, 99])
    pick = sorted(rng.choice(len(val_idx), min(cfg.val_samples, len(val_idx)), replace=False).tolist())
    module, sums, count = LossModule(model), {}, 0
    model.eval()
    for start in range(0, len(pick), cfg.batch_size):
        chunk = [dataset[val_idx[j]] for j in pick[start : start + cfg.batch_size]]
        tb = make_batch(chunk, model.config, rng)
        if tb is None:
            continue
        total, terms = module(tb.batch, tb.targets, torch.Generator().manual_seed(start))
        for k, v in {"total": total, **terms}.items():
            sums[k] = sums.get(k, 0.0) + float(v) * tb.used
        count += tb.used
    model.train()
    return {f"val_{k}": v / count for k, v in sums.items()} if count else {}


def _save(path: Path, model: GraspFoM, step: int, metrics: dict[str, float], data_hash: str,
          cfg: TrainConfig, opt: torch.optim.Optimizer | None) -> None:
    ckpt: dict[str, Any] = checkpoint_dict(model, step=step, metrics=metrics, data_hash=data_hash,
                                           optimizer_state=None if opt is None else opt.state_dict())
    ckpt["train"] = cfg.to_dict()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(ckpt, tmp)
    tmp.replace(path)


def _log(out: Path, record: dict[str, Any]) -> None:
    line = json.dumps(record, sort_keys=True)
    print(line, flush=True)
    with open(out / LOG_FILE, "a") as f:
        f.write(line + "\n")


def data_occupancy_dilation(manifest: dict[str, Any]) -> float:
    """How much [m] a data set's occupancy labels grow the objects (``DatagenConfig.occupancy_dilation``; a GraspNet
    set's ``sample`` settings; 0 when its parameters do not name it: made before the field)."""
    params = dict(manifest.get("params", {}))
    return float(params.get("occupancy_dilation", dict(params.get("sample", {})).get("occupancy_dilation", 0.0)))


def train(cfg: TrainConfig, resume: bool = False) -> TrainResult:
    """Runs (or resumes) a training run; see the module docstring."""
    # -- setup
    torch.set_num_threads(cfg.threads)
    info = distributed.setup()
    out = Path(cfg.out)
    ckpt_path = out / CHECKPOINT
    if info.is_main:
        out.mkdir(parents=True, exist_ok=True)
    if ckpt_path.exists() and not resume:
        raise ConfigError(f"{ckpt_path} exists; pass --resume to continue that run or choose another --out")
    # -- data
    dataset = ObjectViewDataset(cfg.data)
    train_idx, val_idx = split_views(dataset, cfg.val_fraction)
    if len(train_idx) < 1:
        raise ConfigError(f"dataset {cfg.data} has no training samples after holding out val_fraction="
                          f"{cfg.val_fraction} of its views")
    # -- model, anchors, optimiser
    model_cfg = cfg.model_config()
    grown = data_occupancy_dilation(dataset.manifest)  # the data decide what the occupancy field stands for
    if "occupancy_dilation" in cfg.model and float(cfg.model["occupancy_dilation"]) != grown:
        raise ConfigError(f"TrainConfig.model occupancy_dilation={cfg.model['occupancy_dilation']} but dataset "
                          f"{cfg.data} labels its occupancy samples against the objects grown by {grown} m "
                          "(its DatagenConfig.occupancy_dilation); leave the field out to take the data's")
    model_cfg = replace(model_cfg, occupancy_dilation=grown)
    start, metrics = 0, {}
    opt_state = None
    if resume and ckpt_path.exists():
        raw = read_checkpoint(ckpt_path)
        if raw.get("data_hash") != dataset.data_hash:
            raise ConfigError(f"{ckpt_path} was trained on data {raw.get('data_hash')!r}; {cfg.data} has hash "
                              f"{dataset.data_hash!r}")
        model, raw = load_checkpoint(ckpt_path, expected_config=model_cfg)
        start, metrics, opt_state = int(raw["step"]), dict(raw.get("metrics", {})), raw.get("opt")
    elif cfg.init:
        torch.manual_seed(cfg.seed)
        # a fine-tune may change what the occupancy field stands for (the data's fields), not the network
        model, _ = load_checkpoint(cfg.init, expected_config=model_cfg, ignore=DATA_FIELDS)  # names what differs
        model.config = model_cfg
    else:
        torch.manual_seed(cfg.seed)
        model = GraspFoM(model_cfg)
        model.set_anchors(_fit_anchors(dataset, train_idx, cfg, model_cfg))
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    if opt_state is not None:
        opt.load_state_dict(opt_state)
    module: nn.Module = LossModule(model)
    if info.enabled:
        module = DistributedDataParallel(module, find_unused_parameters=True)
    if info.is_main:
        n_params = sum(p.numel() for p in model.parameters())
        _log(out, {"event": "start", "step": start, "samples_train": len(train_idx), "samples_val": len(val_idx),
                   "params": n_params, "world_size": info.world_size, "data_hash": dataset.data_hash,
                   "init": cfg.init})
    # -- steps
    window: dict[str, list[float]] = {}
    first_batch: list[int] = []
    step_times: list[float] = []
    step = start
    for step in range(start, cfg.steps):
        t0 = time.perf_counter()
        rng, gen = _step_streams(cfg, info.rank, step)
        pick = rng.choice(len(train_idx), min(cfg.batch_size, len(train_idx)), replace=False)
        if not first_batch:
            first_batch = [int(train_idx[j]) for j in pick]
        tb = make_batch([dataset[train_idx[j]] for j in pick], model_cfg, rng)
        if tb is None:
            raise ConfigError(f"step {step}: every sample of the batch was rejected by prepare_object")
        for group in opt.param_groups:
            group["lr"] = cfg.learning_rate(step)
        total, terms = module(tb.batch, tb.targets, gen)
        opt.zero_grad(set_to_none=True)
        total.backward()
        grad_norm = (torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip) if cfg.grad_clip > 0
                     else torch.tensor(float("nan")))
        opt.step()
        step_times.append(time.perf_counter() - t0)
        for k, v in {"total": total, **terms}.items():
            window.setdefault(k, []).append(float(v.detach()))
        done = step + 1
        if info.is_main and (done == cfg.steps or (cfg.log_every and done % cfg.log_every == 0)):
            metrics.update({f"train_{k}": float(np.mean(v)) for k, v in window.items()})
            _log(out, {"event": "train", "step": done, "lr": cfg.learning_rate(step), "grad_norm": float(grad_norm),
                       "step_s": float(np.mean(step_times[-max(len(window["total"]), 1):])),
                       "peak_mem_mb": peak_memory_mb(), **{f"loss_{k}": float(np.mean(v)) for k, v in window.items()}})
            window = {}
        if info.is_main and (done == cfg.steps or (cfg.val_every and done % cfg.val_every == 0)):
            val = validate(model, dataset, val_idx, cfg)
            metrics.update(val)
            _log(out, {"event": "val", "step": done, **val})
        if info.is_main and (done == cfg.steps or (cfg.ckpt_every and done % cfg.ckpt_every == 0)):
            metrics.update({"step_s_mean": float(np.mean(step_times)), "peak_mem_mb": peak_memory_mb()})
            _save(ckpt_path, model, done, metrics, dataset.data_hash, cfg, opt)
    final = max(step + 1, start) if cfg.steps > start else start
    if info.is_main:
        _save(out / MODEL_FILE, model, final, metrics, dataset.data_hash, cfg, None)
    if info.enabled:
        ranks = out / "ranks"
        ranks.mkdir(parents=True, exist_ok=True)
        (ranks / f"rank-{info.rank}.json").write_text(json.dumps(
            {"rank": info.rank, "param_sha256": param_digest(model), "first_batch": first_batch}))
    distributed.teardown(info)
    return TrainResult(out, final, {k: float(v) for k, v in metrics.items()}, dataset.data_hash)
