"""Shared object latent (paper §3.2): E_shape, E_pt, E_loc, E_tok and E_fuse.

Shapes: B objects, N query points, G latent resolution, C shape channels, d token width,
M = (G / token_pool)³ shape tokens. Points enter as p̄ ∈ [-1, 1]³ (latent-aligned, see
:mod:`graspfom.model.prior`) with unit normals n and view rays v in the camera frame.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from graspfom.model.config import ModelConfig
from graspfom.model.prior import PointwiseConv3d, fourier_features, sample_grid


class ShapeEncoder(nn.Module):
    """E_shape: (B, C_z, G, G, G) latent → (B, C, G, G, G) shape grid Z~."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        c = config.shape_channels
        self.net = nn.Sequential(nn.Conv3d(config.latent_channels, c, 3, padding=1), nn.SiLU(),
                                 PointwiseConv3d(c, c))

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return self.net(latent)


class PointEncoder(nn.Module):
    """E_pt: [Fourier(p̄), n, v] → (B, N, d)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.bands = config.fourier_bands
        in_dim = 3 + 6 * config.fourier_bands + 6
        d = config.d_model
        self.mlp = nn.Sequential(nn.Linear(in_dim, d), nn.SiLU(), nn.Linear(d, d))

    def forward(self, p_bar: torch.Tensor, normals: torch.Tensor, view_dirs: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat([fourier_features(p_bar, self.bands), normals, view_dirs], dim=-1))


class LocalSampler(nn.Module):
    """E_loc(S(Z~, p̄)): trilinear sample of the shape grid, then an MLP → (B, N, d)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(config.shape_channels, config.d_model), nn.SiLU(),
                                 nn.Linear(config.d_model, config.d_model))

    def forward(self, shape_grid: torch.Tensor, p_bar: torch.Tensor) -> torch.Tensor:
        return self.mlp(sample_grid(shape_grid, p_bar))


def sincos_position_3d(res: int, dim: int) -> torch.Tensor:
    """(res³, dim) fixed sin-cos embedding of voxel centres in "ij" order (dim split over x, y, z)."""
    axis = (torch.arange(res, dtype=torch.float32) + 0.5) / res * 2.0 - 1.0
    grid = torch.stack(torch.meshgrid(axis, axis, axis, indexing="ij"), dim=-1).reshape(-1, 3)  # (res³, 3)
    per_axis = dim // 6
    freqs = torch.exp(torch.arange(per_axis, dtype=torch.float32) * (-math.log(100.0) / max(per_axis, 1))) * math.pi
    angles = grid[:, :, None] * freqs  # (res³, 3, per_axis)
    emb = torch.cat([angles.sin(), angles.cos()], dim=-1).reshape(grid.shape[0], -1)  # (res³, 6·per_axis)
    return torch.nn.functional.pad(emb, (0, dim - emb.shape[1]))


class ShapeTokenizer(nn.Module):
    """E_tok: average-pool Z~ by ``token_pool``, Linear(C → d) + 3-D sin-cos position → (B, M, d)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.pool = nn.AvgPool3d(config.token_pool)
        self.proj = nn.Linear(config.shape_channels, config.d_model)
        self.norm = nn.LayerNorm(config.d_model)
        res = config.latent_res // config.token_pool
        self.register_buffer("pos", sincos_position_3d(res, config.d_model), persistent=False)

    def forward(self, shape_grid: torch.Tensor) -> torch.Tensor:
        pooled = self.pool(shape_grid).flatten(2).transpose(1, 2)  # (B, M, C)
        return self.norm(self.proj(pooled) + self.pos)  # (B, M, d)


class PointFusion(nn.Module):
    """MHA(f_pt + f_loc, T_shape, T_shape) and E_fuse[f_pt; f_loc; attn] → fused tokens f (B, N, d)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        d = config.d_model
        self.query_norm = nn.LayerNorm(d)
        self.attn = nn.MultiheadAttention(d, config.num_heads, batch_first=True)
        self.fuse = nn.Sequential(nn.Linear(3 * d, 2 * d), nn.SiLU(), nn.Linear(2 * d, d), nn.LayerNorm(d))

    def forward(self, f_pt: torch.Tensor, f_loc: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        query = self.query_norm(f_pt + f_loc)  # (B, N, d)
        ctx, _ = self.attn(query, tokens, tokens, need_weights=False)  # (B, N, d)
        return self.fuse(torch.cat([f_pt, f_loc, ctx], dim=-1))  # (B, N, d)
