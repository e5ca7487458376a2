"""GraspFoM as one ``nn.Module`` composing the blocks (DiT-style: modules only, no sampling here).

Data flow for B objects with N query points each (camera frame, OpenCV, metres)::

    points, normals ──T_ssi──► p̄ ∈ [-1, 1]³
    prior (built-in) or external latent ──► z (B, 8, 16, 16, 16)
    z ─E_shape─► Z~ ─E_tok─► T_shape ; p̄ ─E_pt, E_loc─► f_pt, f_loc ─MHA, E_fuse─► f (B, N, d)
    f ─H_grasp/H_qual/H_aff─► ŝ, q̂, â ; f ─E_pose─► h ─E_mode─► π (B, N, K) ; D_θ(h, x_t, t) → x̂0
    ω, f̄ ─U_lat─► ΔZ ; Z' = z + ΔZ ─H_surf─► occupancy logits / mesh
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from graspfom.model.anchors import POSE_DIM
from graspfom.model.config import ModelConfig
from graspfom.model.diffuser import ModeHead, PoseDenoiser, PoseEncoder
from graspfom.model.latent import LocalSampler, PointEncoder, PointFusion, ShapeEncoder, ShapeTokenizer
from graspfom.model.prior import CompletionPrior, to_latent_coords
from graspfom.model.scorer import LatentUpdater, PointScorer, SurfaceHead, confidence_weights, weighted_summary


@dataclass(frozen=True)
class ObjectBatch:
    """Model input for B objects, padded to N points.

    Attributes:
        points: (B, N, 3) float32 camera-frame points [m].
        normals: (B, N, 3) float32 unit normals, oriented towards the camera (outward on visible surfaces).
        valid: (B, N) bool, False on padding.
        scale: (B,) γ [m]; shift: (B, 3) β [m]; R_cam_lat: (B, 3, 3) (see :mod:`graspfom.model.prior`).
        latent: (B, C_z, G, G, G) external prior latents, or None to run the built-in prior.
    """

    points: torch.Tensor
    normals: torch.Tensor
    valid: torch.Tensor
    scale: torch.Tensor
    shift: torch.Tensor
    R_cam_lat: torch.Tensor
    latent: torch.Tensor | None = None


@dataclass(frozen=True)
class Encoded:
    """Everything :meth:`GraspFoM.encode` computes; shapes as in the module docstring."""

    latent: torch.Tensor  # (B, C_z, G, G, G) z
    latent_updated: torch.Tensor  # (B, C_z, G, G, G) Z' (= z when the updater is off)
    p_bar: torch.Tensor  # (B, N, 3)
    tokens: torch.Tensor  # (B, N, d) fused f
    pose_features: torch.Tensor  # (B, N, d) h
    grasp_logits: torch.Tensor  # (B, N) ŝ
    quality: torch.Tensor  # (B, N) q̂
    affordance_logits: torch.Tensor  # (B, N) â
    mode_logits: torch.Tensor  # (B, N, K) π
    omega: torch.Tensor  # (B, N) ω


class GraspFoM(nn.Module):
    """The GraspFoM network.

    Args:
        config: architecture; ``ModelConfig()`` when None.

    The anchor bank (K, 7) is a buffer (saved in the state dict); set it with :meth:`set_anchors`.
    """

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config if config is not None else ModelConfig()
        self.prior = CompletionPrior(cfg) if cfg.prior == "builtin" else None
        self.e_shape = ShapeEncoder(cfg)
        self.e_pt = PointEncoder(cfg)
        self.e_loc = LocalSampler(cfg)
        self.e_tok = ShapeTokenizer(cfg)
        self.fusion = PointFusion(cfg)
        self.scorer = PointScorer(cfg)
        self.e_pose = PoseEncoder(cfg)
        self.e_mode = ModeHead(cfg)
        self.denoiser = PoseDenoiser(cfg)
        self.updater = LatentUpdater(cfg) if cfg.updater else None
        self.h_surf = SurfaceHead(cfg)
        self.register_buffer("anchors", torch.zeros(cfg.num_anchors, POSE_DIM))

    def set_anchors(self, anchors: npt.ArrayLike) -> None:
        """Stores a (K, 7) anchor bank (e.g. from :func:`~graspfom.model.anchors.fit_anchor_bank`)."""
        a = torch.as_tensor(np.asarray(anchors, dtype=np.float32))
        if a.shape != self.anchors.shape:
            raise ValueError(f"anchors must have shape {tuple(self.anchors.shape)}, got {tuple(a.shape)}")
        self.anchors.copy_(a)

    @property
    def has_anchors(self) -> bool:
        """False until :meth:`set_anchors` (or a checkpoint) filled the anchor bank."""
        return bool(self.anchors.abs().sum() > 0)

    def prior_latent(self, batch: ObjectBatch) -> torch.Tensor:
        """z from the batch (external) or the built-in prior: (B, C_z, G, G, G)."""
        if batch.latent is not None:
            if tuple(batch.latent.shape[1:]) != self.config.latent_shape:
                raise ValueError(f"batch.latent must have shape (B, {self.config.latent_shape}), "
                                 f"got {tuple(batch.latent.shape)}")
            return batch.latent
        if self.prior is None:
            raise ValueError("ModelConfig.prior='external' needs batch.latent (e.g. from a LatentCache)")
        return self.prior(batch.points, batch.valid, batch.scale, batch.shift, batch.R_cam_lat)

    def encode(self, batch: ObjectBatch) -> Encoded:
        """Latent, fused point tokens, point scores, anchor logits and the updated latent."""
        z = self.prior_latent(batch)  # (B, C_z, G, G, G)
        p_bar = to_latent_coords(batch.points, batch.scale, batch.shift, batch.R_cam_lat)  # (B, N, 3)
        view = nn.functional.normalize(batch.points, dim=-1)  # (B, N, 3) camera ray directions
        shape_grid = self.e_shape(z)  # (B, C, G, G, G)
        f_pt = self.e_pt(p_bar, batch.normals, view)  # (B, N, d)
        f_loc = self.e_loc(shape_grid, p_bar)  # (B, N, d)
        f = self.fusion(f_pt, f_loc, self.e_tok(shape_grid))  # (B, N, d)
        s, q, a = self.scorer(f)  # 3 × (B, N)
        h = self.e_pose(f)  # (B, N, d)
        omega = confidence_weights(s, q, a, batch.valid)  # (B, N)
        z_upd = z + self.updater(weighted_summary(f, omega), z) if self.updater is not None else z
        return Encoded(latent=z, latent_updated=z_upd, p_bar=p_bar, tokens=f, pose_features=h, grasp_logits=s,
                       quality=q, affordance_logits=a, mode_logits=self.e_mode(h), omega=omega)

    def denoise(self, h: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """D_θ for (S, d) pose features, (M, 7) noisy targets and (M,) timesteps → (M, 7) x̂0; S divides M and
        targets m·K … m·K + K − 1 (K = M / S) read feature m (:class:`~graspfom.model.diffuser.PoseDenoiser`)."""
        return self.denoiser(h, x_t, t)

    def surface_logits(self, latent: torch.Tensor, p_bar: torch.Tensor) -> torch.Tensor:
        """H_surf occupancy logits (B, Q) of a latent at (B, Q, 3) p̄."""
        return self.h_surf(latent, p_bar)

    def forward(self, batch: ObjectBatch) -> Encoded:
        return self.encode(batch)
