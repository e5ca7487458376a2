"""Reconstruction-aware scorer and residual latent updater (paper §3.4).

- H_grasp, H_qual, H_aff: fused tokens f (B, N, d) → logits ŝ, q̂, â (B, N) (q̂ regresses quality in
  [0, 1] directly, as L_qual is a squared error on it).
- ω_i = σ(ŝ_i) σ(q̂_i) σ(â_i) and the summary f̄ = Σ ω_i f_i / (Σ ω_i + ε) over each object's valid points.
- U_lat(f̄, Z): 1×1 conv on [Z ; broadcast proj(f̄)], then a 3×3×3 conv → ΔZ; the last conv is
  zero-initialised so Z' = Z at the start.
- H_surf: the occupancy decoder of :mod:`graspfom.model.prior`, applied to Z' at p̄ (and p̄ + δ n).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from graspfom.model.config import ModelConfig
from graspfom.model.prior import OccupancyDecoder, PointwiseConv3d

SUMMARY_EPS = 1e-6


class PointHead(nn.Module):
    """(…, d) → (…,) one logit per point."""

    def __init__(self, d: int) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, 1))

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return self.mlp(f)[..., 0]


class PointScorer(nn.Module):
    """H_grasp, H_qual, H_aff over fused tokens → (ŝ, q̂, â), each (B, N)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.h_grasp = PointHead(config.d_model)
        self.h_qual = PointHead(config.d_model)
        self.h_aff = PointHead(config.d_model)

    def forward(self, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return self.h_grasp(f), self.h_qual(f), self.h_aff(f)


def confidence_weights(s: torch.Tensor, q: torch.Tensor, a: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """ω = σ(ŝ) σ(q̂) σ(â), zero on padding: (B, N)."""
    return torch.sigmoid(s) * torch.sigmoid(q) * torch.sigmoid(a) * valid.to(s.dtype)


def weighted_summary(f: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
    """f̄ = Σ ω f / (Σ ω + ε): (B, N, d), (B, N) → (B, d)."""
    return (omega[..., None] * f).sum(1) / (omega.sum(1, keepdim=True) + SUMMARY_EPS)


class LatentUpdater(nn.Module):
    """U_lat(f̄, Z) → ΔZ with Z (B, C_z, G, G, G), f̄ (B, d); zero at initialisation."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        h, c = config.prior_hidden, config.latent_channels
        self.summary_proj = nn.Linear(config.d_model, h)
        self.net = nn.Sequential(PointwiseConv3d(c + h, h), nn.SiLU())
        self.out = nn.Conv3d(h, c, 3, padding=1)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, summary: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
        # net[0] on [latent; g] with g the same at every voxel: W_z z per voxel plus (W_g g + b) once per object
        pointwise, c = self.net[0], latent.shape[1]
        per_object = F.linear(self.summary_proj(summary), pointwise.weight.flatten(1)[:, c:], pointwise.bias)  # (B, h)
        x = F.linear(latent.movedim(1, -1), pointwise.weight.flatten(1)[:, :c]) + per_object[:, None, None, None]
        return self.out(self.net[1](x).movedim(-1, 1))  # (B, C_z, G, G, G)


class SurfaceHead(OccupancyDecoder):
    """H_surf: occupancy logits of a (possibly updated) latent at p̄; > 0 means inside the object."""
