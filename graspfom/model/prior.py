"""The 3D prior interface (SAM 3D stage-1 contract) and the built-in CPU completion prior.

Contract (``model-notes.md`` §1): ``(rgb, mask, point_map) → (z, γ, β)`` with z (8, 16, 16, 16) in the
"ij" raster over (x, y, z) of the latent frame, and a scale-shift that aligns camera points with it:

    T_ssi(p; γ, β) = R_cam_latᵀ (p − β) / γ ∈ [-0.5, 0.5]³ inside the latent cube,
    p̄ = N(T_ssi(p)) = 2 · T_ssi(p) ∈ [-1, 1]³  (the sampling range of the grid).

``R_cam_lat`` is the identity for the built-in prior (a camera-aligned cube) and SAM 3D's predicted
object rotation for the adapter in :mod:`graspfom.model.sam3d`. Camera frame: OpenCV, metres.

The built-in prior (:class:`CompletionPrior`) pools the observed points and known-free samples along
their camera rays into the grid (ConvONet-style local pooling), then a small 3D U-Net predicts the
8-channel latent; :class:`OccupancyDecoder` turns any latent into occupancy logits at p̄ and is
trained on full-shape occupancy samples, so the latent completes the unseen side.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F
from torch import nn

from graspfom.model.config import ModelConfig


@dataclass(frozen=True)
class PriorOutput:
    """One object view's prior output.

    Attributes:
        latent: (C_z, G, G, G) float32 shape latent.
        scale: γ [m], the latent cube's side length (p̄ = ±1 at β ± γ/2 along the latent axes).
        shift: β (3,) [m], camera-frame centre of the latent cube.
        R_cam_lat: (3, 3) rotation of the latent frame in the camera frame.
    """

    latent: np.ndarray
    scale: float
    shift: np.ndarray
    R_cam_lat: np.ndarray


class Prior(Protocol):
    """Anything mapping one masked RGB-D view to a :class:`PriorOutput`.

    ``rgb`` (H, W, 3) uint8, ``mask`` (H, W) bool, ``point_map`` (H, W, 3) float camera-frame points [m]
    (OpenCV; NaN or z <= 0 where there is no depth).
    """

    def __call__(self, rgb: np.ndarray, mask: np.ndarray, point_map: np.ndarray) -> PriorOutput: ...


def normalization_from_points(points: npt.ArrayLike, config: ModelConfig) -> tuple[float, np.ndarray]:
    """(γ, β) of the camera-aligned latent cube for (N, 3) observed camera-frame points [m].

    γ = box_scale · e with e the largest bounding-box extent of the points; β is the box centre in x and
    y and ``z_front + e / 2`` in z, so the cube reaches behind the visible surface (the unseen back).
    """
    p = np.asarray(points, dtype=np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    extent = float(max((hi - lo).max(), 1e-3))
    shift = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2] + extent / 2])
    return config.box_scale * extent, shift


def to_latent_coords(points: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor, R_cam_lat: torch.Tensor
                     ) -> torch.Tensor:
    """p̄ = 2 R_cam_latᵀ (p − β) / γ for (B, N, 3) points, (B,) γ, (B, 3) β, (B, 3, 3) R → (B, N, 3)."""
    return 2.0 * torch.einsum("bni,bij->bnj", points - shift[:, None, :], R_cam_lat) / scale[:, None, None]


def from_latent_coords(p_bar: np.ndarray, scale: float, shift: np.ndarray, R_cam_lat: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_latent_coords` for one object: (N, 3) p̄ → (N, 3) camera points [m]."""
    return 0.5 * scale * np.asarray(p_bar, dtype=np.float64) @ np.asarray(R_cam_lat).T + np.asarray(shift)


def sample_grid(grid: torch.Tensor, p_bar: torch.Tensor) -> torch.Tensor:
    """Trilinear sampling of a (B, C, G, G, G) "ij"-raster grid at (B, N, 3) p̄ → (B, N, C).

    Voxel i of an axis has its centre at p̄ = −1 + (2i + 1)/G (``align_corners=False``); outside the
    cube the border value is used. ``grid_sample`` reads (x, y, z) as (W, H, D), hence the flip.
    """
    coords = p_bar.flip(-1)[:, :, None, None, :].to(grid.dtype)  # (B, N, 1, 1, 3) as (z, y, x)
    out = F.grid_sample(grid, coords, mode="bilinear", padding_mode="border", align_corners=False)
    return out[:, :, :, 0, 0].transpose(1, 2)  # (B, N, C)


def fourier_features(p_bar: torch.Tensor, bands: int) -> torch.Tensor:
    """[p̄, sin(2^k π p̄), cos(2^k π p̄)] for k < bands: (..., 3) → (..., 3 + 6·bands)."""
    freqs = (2.0 ** torch.arange(bands, dtype=p_bar.dtype, device=p_bar.device)) * torch.pi
    angles = (p_bar[..., None] * freqs).flatten(-2)  # (..., 3·bands), axis-major
    return torch.cat([p_bar, angles.sin(), angles.cos()], dim=-1)


class PointwiseConv3d(nn.Conv3d):
    """A 1×1×1 ``Conv3d`` (the same parameters and state-dict entries) computed as a linear map over the channels
    of each voxel: on a channels-last grid that is one matrix product with no layout change (oneDNN takes no 1×1
    3D convolution: the generic loop ran 2× slower and returned a channels-first grid)."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__(in_channels, out_channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.linear(x.movedim(1, -1), self.weight.flatten(1), self.bias).movedim(-1, 1)


class ResBlock3d(nn.Module):
    """x + conv(SiLU(GN(conv(SiLU(GN(x)))))), channels preserved."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        groups = 4 if channels % 4 == 0 else 1
        self.block = nn.Sequential(
            nn.GroupNorm(groups, channels), nn.SiLU(), nn.Conv3d(channels, channels, 3, padding=1),
            nn.GroupNorm(groups, channels), nn.SiLU(), nn.Conv3d(channels, channels, 3, padding=1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.block(x)


def scatter_mean_to_grid(features: torch.Tensor, p_bar: torch.Tensor, weight: torch.Tensor, res: int
                         ) -> torch.Tensor:
    """Mean of (B, N, C) point features per voxel of a res³ grid → (B, C, res, res, res).

    ``weight`` (B, N) is 1 for points that count, 0 for padding; points outside [-1, 1]³ are dropped.
    """
    b, n, c = features.shape
    idx3 = ((p_bar + 1.0) * 0.5 * res).floor().long()  # (B, N, 3)
    inside = ((idx3 >= 0) & (idx3 < res)).all(-1)
    w = weight * inside.to(weight.dtype)  # (B, N)
    idx3 = idx3.clamp(0, res - 1)
    flat = (idx3[..., 0] * res + idx3[..., 1]) * res + idx3[..., 2]  # (B, N) "ij" raster
    sums = features.new_zeros(b, res**3, c).scatter_add_(1, flat[..., None].expand(b, n, c), features * w[..., None])
    # (B, res³, C) sums of weighted features
    counts = features.new_zeros(b, res**3).scatter_add_(1, flat, w)  # (B, res³)
    mean = sums / counts.clamp_min(1.0)[..., None]
    return mean.reshape(b, res, res, res, c).movedim(-1, 1)  # a channels-last view: what the 3D convs want


class CompletionPrior(nn.Module):
    """Built-in prior: observed points + known-free ray samples → (B, C_z, G, G, G) latent.

    Forward args: ``points`` (B, N, 3) camera frame [m], ``valid`` (B, N) bool, ``scale`` (B,),
    ``shift`` (B, 3), ``R_cam_lat`` (B, 3, 3). Free samples sit at p · (1 − k · free_spacing · γ / |p|),
    k = 1..free_samples: in front of the surface along the camera ray, hence empty. The 3D net is a
    two-level U-Net whose residual blocks run at G/2 (cheap on CPU), with one skip at G.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        h, self.config = config.prior_hidden, config
        in_dim = 3 + 6 * config.fourier_bands + 1
        self.point_mlp = nn.Sequential(nn.Linear(in_dim, h), nn.SiLU(), nn.Linear(h, h), nn.SiLU(), nn.Linear(h, h))
        self.stem = nn.Conv3d(h + 1, h, 3, padding=1)
        self.down = nn.Conv3d(h, h, 3, stride=2, padding=1)
        self.mid = nn.Sequential(ResBlock3d(h), ResBlock3d(h))
        self.up = nn.ConvTranspose3d(h, h, 2, stride=2)
        self.out = nn.Sequential(nn.SiLU(), nn.Conv3d(2 * h, config.latent_channels, 3, padding=1))

    def forward(self, points: torch.Tensor, valid: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor,
                R_cam_lat: torch.Tensor) -> torch.Tensor:
        cfg = self.config
        b, n, _ = points.shape
        ray_len = points.norm(dim=-1, keepdim=True).clamp_min(1e-6)  # (B, N, 1)
        steps = torch.arange(1, cfg.free_samples + 1, dtype=points.dtype) * cfg.free_spacing  # (F,)
        frac = steps[None, None, :, None] * scale[:, None, None, None] / ray_len[:, :, None, :]  # (B, N, F, 1)
        free = (points[:, :, None, :] * (1.0 - frac)).reshape(b, -1, 3)  # (B, N·F, 3)
        all_pts = torch.cat([points, free], dim=1)  # (B, N(1+F), 3)
        flags = torch.cat([torch.ones(b, n), torch.zeros(b, n * cfg.free_samples)], dim=1).to(points.dtype)
        w = valid.to(points.dtype)
        weight = torch.cat([w, w.repeat_interleave(cfg.free_samples, dim=1)], dim=1)  # (B, N(1+F)), point-major
        p_bar = to_latent_coords(all_pts, scale, shift, R_cam_lat)  # (B, N(1+F), 3)
        feats = self.point_mlp(torch.cat([fourier_features(p_bar, cfg.fourier_bands), flags[..., None]], -1))
        grid = scatter_mean_to_grid(feats, p_bar, weight, cfg.latent_res)  # (B, h, G, G, G)
        surf = scatter_mean_to_grid(flags[..., None], p_bar, weight, cfg.latent_res)  # (B, 1, G, G, G)
        x = self.stem(torch.cat([grid, surf], dim=1))  # (B, h, G, G, G)
        y = self.up(self.mid(self.down(x)))  # (B, h, G, G, G) via (B, h, G/2, G/2, G/2)
        return self.out(torch.cat([x, y], dim=1))  # (B, C_z, G, G, G)


class OccupancyDecoder(nn.Module):
    """Latent (B, C_z, G, G, G) + query p̄ (B, Q, 3) → (B, Q) occupancy logits (inside > 0)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        h, self.bands = config.decoder_hidden, config.fourier_bands
        self.grid_net = nn.Sequential(nn.Conv3d(config.latent_channels, h, 3, padding=1), nn.SiLU(),
                                      PointwiseConv3d(h, h))
        self.inp = nn.Linear(h + 3 + 6 * self.bands, h)
        self.blocks = nn.ModuleList([nn.Sequential(nn.SiLU(), nn.Linear(h, h), nn.SiLU(), nn.Linear(h, h))
                                     for _ in range(2)])
        self.head = nn.Sequential(nn.SiLU(), nn.Linear(h, 1))

    def feature_grid(self, latent: torch.Tensor) -> torch.Tensor:
        """(B, C_z, G, G, G) → (B, h, G, G, G); reuse it for many queries of one latent."""
        return self.grid_net(latent)

    def query(self, grid: torch.Tensor, p_bar: torch.Tensor) -> torch.Tensor:
        """Logits (B, Q) at p̄ from a :meth:`feature_grid` output."""
        x = self.inp(torch.cat([sample_grid(grid, p_bar), fourier_features(p_bar, self.bands)], -1))  # (B, Q, h)
        for block in self.blocks:
            x = x + block(x)
        return self.head(x)[..., 0]

    def forward(self, latent: torch.Tensor, p_bar: torch.Tensor) -> torch.Tensor:
        return self.query(self.feature_grid(latent), p_bar)

    @torch.no_grad()
    def inference_grid(self, latent: torch.Tensor) -> torch.Tensor:
        """(B, G, G, G, h) channels-last grid for :meth:`query_inference`: the feature grid with the input layer's
        grid columns already applied at every voxel (W_g f; trilinear sampling is linear, so sampling W_g f equals
        W_g times the sampled f)."""
        features = self.feature_grid(latent)  # (B, h, G, G, G)
        w_grid = self.inp.weight[:, : features.shape[1]]  # (h, h): the columns that read the sampled features
        return torch.einsum("bcxyz,oc->bxyzo", features, w_grid).contiguous()

    @torch.no_grad()
    def query_inference(self, grid: torch.Tensor, p_bar: torch.Tensor) -> torch.Tensor:
        """Logits (B, Q) at p̄ (B, Q, 3) from an :meth:`inference_grid` output: :meth:`query`'s function to float32
        rounding, with the compiled channels-last sampler (:mod:`graspfom.model.trilinear`); no gradient."""
        from graspfom.model.trilinear import sample_channels_last

        h = grid.shape[-1]
        sampled = torch.from_numpy(np.stack([sample_channels_last(grid[i].numpy(), p_bar[i].numpy())
                                             for i in range(p_bar.shape[0])]))  # (B, Q, h) = W_g f(p̄)
        w_fourier = self.inp.weight[:, h:]  # (h, 3 + 6 bands)
        x = torch.addmm(self.inp.bias, fourier_features(p_bar, self.bands).reshape(-1, w_fourier.shape[1]),
                        w_fourier.T).reshape(sampled.shape) + sampled
        for block in self.blocks:  # x + Linear(SiLU(Linear(SiLU(x)))), the inner activation and the sum in place
            _, first, _, second = block
            x += second(F.silu(first(F.silu(x)), inplace=True))
        return F.linear(F.silu(x, inplace=True), self.head[1].weight, self.head[1].bias)[..., 0]


class BuiltinPrior:
    """The :class:`Prior` protocol over a (trained) :class:`CompletionPrior`, e.g. to fill a latent cache.

    Uses the masked, finite, z > 0 pixels of the point map; colour is not used by this prior.

    Raises (on call):
        ValueError: shapes disagree or the mask holds no valid point.
    """

    def __init__(self, prior: CompletionPrior) -> None:
        self.prior = prior

    @torch.no_grad()
    def __call__(self, rgb: np.ndarray, mask: np.ndarray, point_map: np.ndarray) -> PriorOutput:
        mask, point_map = np.asarray(mask, dtype=bool), np.asarray(point_map, dtype=np.float64)
        if point_map.shape != mask.shape + (3,) or np.shape(rgb) != point_map.shape:
            raise ValueError(f"rgb {np.shape(rgb)}, mask {mask.shape} and point_map {point_map.shape} must be "
                             f"(H, W, 3), (H, W), (H, W, 3)")
        pts = point_map[mask]
        pts = pts[np.isfinite(pts).all(axis=1) & (pts[:, 2] > 0)]
        if len(pts) == 0:
            raise ValueError("the mask holds no finite point with z > 0")
        scale, shift = normalization_from_points(pts, self.prior.config)
        points = torch.as_tensor(pts, dtype=torch.float32)[None]  # (1, P, 3)
        latent = self.prior(points, torch.ones(1, len(pts), dtype=torch.bool), torch.tensor([scale], dtype=torch.float32),
                            torch.as_tensor(shift, dtype=torch.float32)[None], torch.eye(3)[None])
        return PriorOutput(latent=latent[0].numpy(), scale=scale, shift=shift, R_cam_lat=np.eye(3))
