"""Pose-reasoning diffuser (paper §3.3): E_pose, E_mode and the denoiser D_θ(h, x_t, t).

D_θ predicts the clean target x0 (7-D) as ``x_t + Δ`` with a zero-initialised output layer, so an
untrained denoiser returns its input. Conditioning: h (pose feature of the seed point) and a
sinusoidal embedding of t drive adaLN scale/shift in each residual MLP block (DiT-style).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from graspfom.model.anchors import POSE_DIM
from graspfom.model.config import ModelConfig


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 1000.0) -> torch.Tensor:
    """Sinusoidal embedding of (M,) timesteps → (M, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32) / half)
    args = t.float()[:, None] * freqs[None]  # (M, half)
    emb = torch.cat([args.cos(), args.sin()], dim=-1)
    return torch.nn.functional.pad(emb, (0, dim - emb.shape[1]))


class PoseEncoder(nn.Module):
    """E_pose: fused point token f (…, d) → pose-reasoning feature h (…, d)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        d = config.d_model
        self.mlp = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return self.mlp(f)


class ModeHead(nn.Module):
    """E_mode: h (…, d) → anchor logits π (…, K)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.linear = nn.Linear(config.d_model, config.num_anchors)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return self.linear(h)


class AdaLNBlock(nn.Module):
    """x + gate · MLP(LN(x) · (1 + scale) + shift) with (shift, scale, gate) from the condition."""

    def __init__(self, d: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(d, elementwise_affine=False)
        self.mlp = nn.Sequential(nn.Linear(d, 2 * d), nn.SiLU(), nn.Linear(2 * d, d))
        self.modulation = nn.Sequential(nn.SiLU(), nn.Linear(d, 3 * d))

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        shift, scale, gate = self.modulation(cond).chunk(3, dim=-1)  # 3 × (M, d)
        return x + gate * self.mlp(self.norm(x) * (1.0 + scale) + shift)


class PoseDenoiser(nn.Module):
    """D_θ(h, x_t, t): (S, d), (M, 7), (M,) int → x0_hat (M, 7), S dividing M.

    Row m of x_t is conditioned on h[m // K], K = M / S: the K hypotheses of one seed point (one per anchor)
    share its pose feature, so the condition and each block's adaLN modulation are computed once per seed and
    broadcast over its K rows (the same function as repeating h K times; S = M is one feature per row). The K
    rows of a seed must share their timestep.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        d = config.d_model
        self.d = d
        self.x_embed = nn.Sequential(nn.Linear(POSE_DIM, d), nn.SiLU(), nn.Linear(d, d))
        self.t_embed = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        self.h_proj = nn.Linear(d, d)
        self.blocks = nn.ModuleList([AdaLNBlock(d) for _ in range(config.diffuser_layers)])
        self.out_norm = nn.LayerNorm(d)
        self.out = nn.Linear(d, POSE_DIM)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """Zero-init adaLN gates and the output layer: D_θ starts as the identity x0_hat = x_t."""
        for block in self.blocks:
            nn.init.zeros_(block.modulation[-1].weight)
            nn.init.zeros_(block.modulation[-1].bias)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, h: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        m, s = x_t.shape[0], h.shape[0]
        if s == 0 or m % s:
            raise ValueError(f"PoseDenoiser: {s} pose features must divide {m} noisy targets (K per feature)")
        k = m // s
        t_seed = t.reshape(s, k)[:, 0]  # (S,)
        if k > 1 and not bool((t.reshape(s, k) == t_seed[:, None]).all()):
            raise ValueError("PoseDenoiser: the K targets of one pose feature must share their timestep")
        cond = (self.t_embed(timestep_embedding(t_seed, self.d)) + self.h_proj(h))[:, None]  # (S, 1, d)
        x = self.x_embed(x_t).reshape(s, k, self.d) + cond  # (S, K, d)
        for block in self.blocks:
            x = block(x, cond)  # (S, K, d); the modulation once per seed
        return x_t + self.out(self.out_norm(x)).reshape(m, POSE_DIM)  # (M, 7)
