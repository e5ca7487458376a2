"""Every number of the GraspFoM model in one frozen dataclass, so ablations are configs.

Build variants with ``dataclasses.replace(ModelConfig(), num_anchors=4)``; named presets live in
:data:`MODEL_PRESETS`. Lengths in metres; latent coordinates are unitless.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from graspfom.errors import ConfigError
from graspfom.grasp.gripper import DEFAULT_GRIPPER

#: CLI spellings of model fields (the paper's names → ModelConfig fields): ``K=4``, ``T_max=40``, ``N_ref=2``.
MODEL_ALIASES = {"K": "num_anchors", "T_max": "t_max", "N_ref": "num_refine"}

PRIOR_KINDS = ("builtin", "external")
WIDTH_MODES = ("completed", "centred", "seed")
VIEW_TERMS = ("gravity", "camera")
COLLISION_HANDS = ("physical", "graspnet")


@dataclass(frozen=True)
class ModelConfig:
    """GraspFoM architecture, diffusion, ranking and loss settings.

    Attributes:
        latent_channels: channels C_z of the prior latent (SAM 3D stage 1: 8).
        latent_res: latent grid resolution G (SAM 3D stage 1: 16), grid (C_z, G, G, G), "ij" raster (x, y, z).
        prior: "builtin" (the CPU completion prior inside the model) or "external" (latents, scale and shift are
            supplied per object, e.g. from the SAM 3D latent cache).
        box_scale: latent cube side / largest extent of the observed points (room for the unseen back).
        max_object_extent: largest observed extent [m] the latent range accepts; larger objects are rejected.
        prior_hidden: width of the completion prior's point MLP and 3D conv net.
        free_samples: known-free samples per observed point along its camera ray, in front of the surface.
        free_spacing: spacing of the free samples, as a fraction of the cube side.
        decoder_hidden: width of the occupancy/surface decoder (H_surf).
        fourier_bands: Fourier frequency bands of the normalised point coordinates.
        shape_channels: channels C of the shape grid Z~ = E_shape(z).
        d_model: point-token width d.
        num_heads: attention heads of the shape-token cross-attention.
        token_pool: average-pool factor of Z~ before tokenisation (16³ / 2³ = 512 tokens).
        num_points: query points per object (after 5 mm voxel downsampling).
        voxel_size: voxel downsampling of the object cloud [m].
        min_points: fewest valid points an object may have; fewer gives an empty result.
        num_anchors: K, anchors in the normalised 7-D target space.
        num_train_timesteps: length of the full noise schedule (scaled-linear betas).
        beta_start, beta_end: scaled-linear schedule end points.
        t_max: T_max, training timesteps drawn from {0, ..., T_max - 1} (truncation).
        t_init: first DDIM timestep at inference (< T_max).
        num_refine: N_ref, DDIM steps from t_init down to the clean pose.
        depth_min, depth_max: grasp-depth range [m] mapped to [-1, 1].
        diffuser_layers: adaLN residual blocks of D_theta.
        num_seeds: seed points per object at inference (highest point score φ).
        seed_budget: seed points per observation at inference: each of its B objects gets
            max(``num_seeds``, ``seed_budget`` // B), so the objects left late in an episode (few, and often the
            hard ones) get more hypotheses at no more cost than a full pile's first view. None: ``num_seeds``
            each (checkpoints' behaviour before this field; pass ``seed_budget=none`` to reproduce their rows).
            160 (5 × 32), 200 paired Clutter-v0 episodes per seed, wave-5 GraspFoM: cleared +4.1 points [+1.4,
            +6.7] (seed 0) and +2.0 [−0.7, +4.7] (seed 1), pooled +3.0 [+1.2, +4.9], 1643 lifts against 1585;
            GSR 87.5 → 86.0 and 87.9 → 85.5 % (more attempts on the objects left). 64 seeds per object
            everywhere (``num_seeds=64``) instead: cleared +2.8 and −0.2 for twice the grasp decoding; a budget
            of 320 (64 each on a full pile): seed 0 cleared −1.8 [−4.4, +0.9] against 160. With the
            completion-aware NMS (``mesh_collision``), 320 is the default: seed 0 cleared +0.4 [−2.0, +2.9] against
            160, GSR 87.3 → 88.0 %, in-loop AP 34.3 → 36.9; held-out offline AP (``train_eval``, 24 views of seed
            1000) 50.5 → 55.5 (seen); with both, the grasp stage of a 5-object view 0.116 → 0.273 s (one thread).
        max_diffusion_points: positive points per batch used by the diffusion losses (random subset).
        updater: residual latent updater U_lat on/off (the paper's ablation).
        surf_delta: δ, offset along the normal for H_surf's "outside" sample, in normalised units [-1, 1].
        lambda_*: loss weights (grasp, qual, aff, diff, mode, rec_upd, prior reconstruction).
        lambda_aff_rank: λ_aff in φ = σ(s) q (1 + λ_aff σ(a)).
        lambda_view: λ_view in Score = φ (1 + λ_view ρ) softmax(π)_k. 1.0 and 3.0 (a stronger preference for
            approaches along gravity), wave 5 with the seed budget, 200 paired Clutter-v0 episodes against 0.3:
            cleared −0.6 points [−2.1, +0.9] and −0.0 [−2.1, +2.1].
        width_margin: added on each side of the local extent [m] before clipping to [0, max_opening].
        fit_margin: a hypothesis fits the hand when its local extent plus this on each side [m] is at most
            ``max_opening`` (None: ``width_margin``, the behaviour before this field); its width is still
            extent + 2 · ``width_margin``, clipped to the opening (the attempt opens the hand that far, at most).
            With ``width_margin`` (5 mm) a 9.4 cm side never fitted the 10 cm hand, so a sugar box lying flat got
            only grasps across its 4.9 cm thickness, tilted and shallow (the oracle lifts it top-down across the
            9.4 cm, 43 of 44). 2 mm, wave 5 with the seed budget, 200 paired Clutter-v0 episodes against None:
            the sugar box lifted in 39 of 43 attempts against 24 of 51, GSR 86.0 → 88.4 %, cleared +1.7 points
            [+0.1, +3.2].
        max_opening: the gripper's largest opening [m] (DEFAULT_GRIPPER).
        grasp_height: height field of predicted rows [m].
        collision_filter: drop grasps whose fingers or palm contain observed points.
        collision_points: fewest observed points inside the hand that count as a collision.
        nms_translation, nms_rotation: pose NMS thresholds [m], [rad].
        mesh_resolution: marching-cubes grid per axis over the latent cube. 40 (48 before this release): with the
            Taubin smoothing the coarser grid loses nothing measurable — 200 paired Clutter-v0 episodes (seed 0)
            against 48: cleared +0.6 points [−1.0, +2.3], in-loop CD 3.30 / 3.30 mm, F1 94.3 / 94.4, NC 86.9 / 86.7
            (intervals overlapping; the bowl's and the scissors' thin walls lose ~1 point, the compact objects gain a
            little); held-out offline AP 61.3 → 60.1, NC 87.7 / 87.7 (8 views, seed 1000) — and the mesh stage
            costs 0.65 of 48's (0.234 → 0.153 s; policy 0.586 → 0.481 s per 5-object first view, one thread). 32
            lost 1.1 points of in-loop NC (86.9 → 85.8, the bowl −4), 36 0.3 (16 first views).
        mesh_coarse: coarse-to-fine extraction: the surface is evaluated every ``mesh_coarse`` grid points first,
            then densely only in the coarse cells near the level set (1: every grid point).
        mesh_refine_margin: a coarse cell is refined unless all its corner logits lie farther than this from the
            level on the same side. ``mesh_resolution=40 mesh_refine_margin=1.0`` halves the mesh stage (policy
            0.370 → 0.291 s per 5-object view, one thread); on 200 paired episodes each of Clutter-v0, pile-seen-v2
            and pile-novel-v2 cleared −0.6, +0.3, −0.6 points (every interval across 0), in-loop CD 3.30 → 3.37,
            3.70 → 3.67, 2.34 → 2.32 mm, but NC 85.9 → 85.7, 85.0 → 84.5, 89.2 → 89.4: not the default.
        mesh_smooth: Taubin smoothing iterations on each decoded mesh (before ``occupancy_dilation``'s shrink;
            :func:`graspfom.model.mesh.taubin_smooth`): they take out the grid's stair steps, which tilt the face
            normals; 0: the marching-cubes vertices as they are.
        mesh_table_cut: decoded meshes are cut at the table top (world z = 0, from the camera pose; without one
            nothing is cut): the surface is the intersection of the predicted occupancy with the space above the
            table, closed by a flat face where the object stands on it. Nothing rests below the table, but the
            completion of a large object (the bowl, a box) can reach centimetres under it.
        mesh_free_space, mesh_free_margin: decoded meshes are also cut to the space the depth image does not
            show empty: nothing lies more than ``mesh_free_margin`` [m] in front of the observed surface
            (:func:`graspfom.model.mesh.behind_depth`; needs the depth image and intrinsics at inference) — a
            completion that fills a bowl's or a mug's visible cavity, or bulges towards the camera, is carved.
        occupancy_dilation: the occupancy the model is trained to predict is the object grown by this much [m]
            (its data's ``DatagenConfig.occupancy_dilation``, which the trainer checks): thin walls become thick
            enough for the latent. Decoded meshes are moved back inward by it along their vertex normals (and the
            table cut lowered by it, so that they still stand on the table). Set by the trainer from the data (a
            :data:`DATA_FIELDS` field, not a preset's or an inference one). 0: the object itself (checkpoints made
            before this field).
        width_mode: "completed" — the fingers centred on the extent between them of the observed points and of
            the object's decoded surface (its hidden back included), the width that extent plus margins,
            hypotheses wider than the hand dropped; "centred" — the same on the observed points only; "seed" —
            the origin at the seed point and the width twice the farthest observed point from it, clipped to the
            opening (the first release).
        view_term: ρ in the score: "gravity" — approach · world −z (needs the camera pose at inference);
            "camera" — approach · the camera ray to the seed (the first release).
        collision_hand: "physical" — the hand the attempt moves (fingers, palm, wrist) swept along its approach
            (:mod:`graspfom.grasp.approach_check`); "graspnet" — finger and palm boxes between −depth_base − thickness
            and depth (the first release).
        hand_open_margin, hand_pregrasp: the physical hand's opening margin and approach distance [m]
            (``SimConfig.width_margin`` / ``pregrasp_distance``).
        hand_clearance: the physical hand's boxes are grown by this much [m] on each side for the observed
            points inside pose NMS (e.g. the approach filter's 3 mm ``clearance``, so that NMS keeps, of each
            cluster, a grasp the filter will let through). 3 mm on 200 paired Clutter-v0 episodes (with the
            filter's defaults): GSR 82.2 → 82.2 %, first grasps 1 vs 2 episodes lifted only without / with
            it — no effect, so 0 by default.
        mesh_collision: completion-aware pose NMS (with ``collision_hand="physical"``): the swept hand must also
            be clear of the surface points of every object's decoded mesh (camera frame; the hidden backs and
            sides of the target and its neighbours, which the observed cloud lacks). Needs the meshes, which
            ``width_mode="completed"`` decodes anyway.
        mesh_collision_tolerance: the hand is shrunk by this much [m] on each side for mesh points (a completion a
            few millimetres too fat must not veto a tight grasp; the approach filter's ``mesh_tolerance``).
        mesh_collision_points: mesh surface points inside the shrunk hand that make a grasp collide.
        mesh_collision_level: the occupancy logit whose level set the completion-aware hand tests use (pose NMS,
            and the approach filter through ``PolicyOutput.collision_meshes``): 0 tests the decoded mesh itself; a
            negative level tests a wider surface, around all the space the model gives a probability of at least
            σ(level) of being inside — where a hidden side is uncertain (the far side of an upturned bowl sits at
            logits −0.4 to −0.9 where the fingers hit it) the hand keeps out of it. Cut and shrunk as the mesh;
            the meshes the metrics score stay at level 0. Must lie in (−``mesh_refine_margin``, 0]. −1 on 200
            paired Clutter-v0 episodes (seed 0): approach collisions 34 → 17 (the bowl's 16 → 3), but `slipped`
            25 → 42 (the grasps taken instead on the upturned bowl's dome), GSR 88.6 → 88.7 %, cleared −0.6 points
            [−2.4, +1.1], +0.03 s per 5-object view (a second level set); with the approach filter's
            ``contact_mu=1`` too: GSR 90.9 %, DR 87.3 % (cleared −2.3 [−4.5, −0.2]), 92.2 % at the oracle's
            declutter rate against 92.3 % without — fewer collisions, no more lifts. −1 by default (this
            release): over four 200-episode runs (Clutter-v0 seeds 0 and 1, pile-seen-v2, pile-novel-v2) approach
            collisions 108 → 49, `slipped` 134 → 160, 3456 lifts in 3813 attempts against 3443 in 3837 (GSR 89.7 →
            90.6 %), first grasps lifted by one only 10 vs 2 (McNemar p = 0.04), cleared −0.6 / +0.5 / +1.2 /
            +0.2 points; 0 gives the releases before.
    """

    latent_channels: int = 8
    latent_res: int = 16
    prior: str = "builtin"
    box_scale: float = 1.6
    max_object_extent: float = 0.30
    prior_hidden: int = 32
    free_samples: int = 3
    free_spacing: float = 0.08
    decoder_hidden: int = 32
    fourier_bands: int = 4
    shape_channels: int = 32
    d_model: int = 64
    num_heads: int = 4
    token_pool: int = 2
    num_points: int = 512
    voxel_size: float = 0.005
    min_points: int = 32
    num_anchors: int = 8
    num_train_timesteps: int = 1000
    beta_start: float = 0.00085
    beta_end: float = 0.012
    t_max: int = 50
    t_init: int = 16
    num_refine: int = 4
    depth_min: float = 0.01
    depth_max: float = 0.04
    diffuser_layers: int = 2
    num_seeds: int = 32
    seed_budget: int | None = 320
    max_diffusion_points: int = 1024
    updater: bool = True
    surf_delta: float = 0.06
    lambda_grasp: float = 1.0
    lambda_qual: float = 1.0
    lambda_aff: float = 0.5
    lambda_diff: float = 5.0
    lambda_mode: float = 0.5
    lambda_rec_upd: float = 0.5
    lambda_prior: float = 1.0
    lambda_aff_rank: float = 0.5
    lambda_view: float = 0.3
    width_margin: float = 0.005
    fit_margin: float | None = 0.002
    max_opening: float = DEFAULT_GRIPPER.max_opening
    grasp_height: float = 0.02
    collision_filter: bool = True
    collision_points: int = 3
    nms_translation: float = 0.03
    nms_rotation: float = 0.5235987755982988
    mesh_resolution: int = 40
    mesh_coarse: int = 3
    mesh_refine_margin: float = 2.0
    mesh_smooth: int = 5
    mesh_table_cut: bool = True
    mesh_free_space: bool = True
    mesh_free_margin: float = 0.01
    occupancy_dilation: float = 0.0
    width_mode: str = "completed"
    view_term: str = "gravity"
    collision_hand: str = "physical"
    hand_open_margin: float = 0.02
    hand_pregrasp: float = 0.10
    hand_clearance: float = 0.0
    mesh_collision: bool = True
    mesh_collision_tolerance: float = 0.002
    mesh_collision_points: int = 1
    mesh_collision_level: float = -1.0

    def __post_init__(self) -> None:
        for name, allowed in (("prior", PRIOR_KINDS), ("width_mode", WIDTH_MODES), ("view_term", VIEW_TERMS),
                              ("collision_hand", COLLISION_HANDS)):
            if getattr(self, name) not in allowed:
                raise ConfigError(f"ModelConfig.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        for name in ("latent_channels", "latent_res", "prior_hidden", "decoder_hidden", "shape_channels",
                     "d_model", "num_heads", "token_pool", "num_points", "min_points", "num_anchors",
                     "num_train_timesteps", "t_max", "num_refine", "diffuser_layers", "num_seeds",
                     "max_diffusion_points", "collision_points", "mesh_resolution", "mesh_coarse",
                     "mesh_collision_points"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"ModelConfig.{name} must be a positive integer, got {value!r}")
        if self.seed_budget is not None and (isinstance(self.seed_budget, bool) or not isinstance(self.seed_budget, int)
                                             or self.seed_budget < 1):
            raise ConfigError(f"ModelConfig.seed_budget must be a positive integer or None, got {self.seed_budget!r}")
        for name in ("box_scale", "max_object_extent", "free_spacing", "voxel_size", "beta_start", "beta_end",
                     "surf_delta", "max_opening", "grasp_height", "mesh_refine_margin", "hand_pregrasp"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not float(value) > 0.0:
                raise ConfigError(f"ModelConfig.{name} must be a positive number, got {value!r}")
        if self.fit_margin is not None and (isinstance(self.fit_margin, bool) or not isinstance(
                self.fit_margin, (int, float)) or not 0.0 <= float(self.fit_margin) < self.max_opening / 2):
            raise ConfigError(f"ModelConfig.fit_margin must be None or a number in [0, max_opening / 2 = "
                              f"{self.max_opening / 2:g}), got {self.fit_margin!r}")
        if self.d_model % self.num_heads:
            raise ConfigError(f"ModelConfig.d_model={self.d_model} must be divisible by num_heads={self.num_heads}")
        if self.latent_res % self.token_pool:
            raise ConfigError(f"ModelConfig.token_pool={self.token_pool} must divide latent_res={self.latent_res}")
        if not 0 <= self.t_init < self.t_max <= self.num_train_timesteps:
            raise ConfigError(
                f"ModelConfig needs 0 <= t_init < t_max <= num_train_timesteps, got t_init={self.t_init}, "
                f"t_max={self.t_max}, num_train_timesteps={self.num_train_timesteps}"
            )
        if self.num_refine > self.t_init + 1:
            raise ConfigError(f"ModelConfig.num_refine={self.num_refine} must be <= t_init + 1 = {self.t_init + 1}")
        if not 0.0 <= self.depth_min < self.depth_max:
            raise ConfigError(f"ModelConfig needs 0 <= depth_min < depth_max, got {self.depth_min}, {self.depth_max}")
        for name in ("mesh_table_cut", "mesh_free_space", "mesh_collision"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"ModelConfig.{name} must be a bool, got {getattr(self, name)!r}")
        for name in ("hand_open_margin", "hand_clearance", "mesh_free_margin", "occupancy_dilation",
                     "mesh_collision_tolerance"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not float(value) >= 0.0:
                raise ConfigError(f"ModelConfig.{name} must be a length >= 0, got {value!r}")
        if (isinstance(self.mesh_collision_level, bool) or not isinstance(self.mesh_collision_level, (int, float))
                or not -float(self.mesh_refine_margin) < float(self.mesh_collision_level) <= 0.0):
            raise ConfigError(f"ModelConfig.mesh_collision_level must be a logit in (-mesh_refine_margin = "
                              f"{-float(self.mesh_refine_margin):g}, 0], got {self.mesh_collision_level!r}")
        if isinstance(self.mesh_smooth, bool) or not isinstance(self.mesh_smooth, int) or self.mesh_smooth < 0:
            raise ConfigError(f"ModelConfig.mesh_smooth must be an integer >= 0 (Taubin iterations), "
                              f"got {self.mesh_smooth!r}")
        if self.free_samples < 0:
            raise ConfigError(f"ModelConfig.free_samples must be >= 0, got {self.free_samples}")
        if self.box_scale < 1.0:
            raise ConfigError(f"ModelConfig.box_scale must be >= 1 (the cube must hold the points), "
                              f"got {self.box_scale}")
        for f in fields(self):
            if f.name.startswith("lambda_") and not float(getattr(self, f.name)) >= 0.0:
                raise ConfigError(f"ModelConfig.{f.name} must be >= 0, got {getattr(self, f.name)!r}")

    @property
    def latent_shape(self) -> tuple[int, int, int, int]:
        """(C_z, G, G, G) of one object's latent."""
        return (self.latent_channels, self.latent_res, self.latent_res, self.latent_res)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form stored in checkpoints."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ModelConfig":
        """Inverse of :meth:`to_dict`; an unknown field raises ``ConfigError`` naming it."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"ModelConfig has no field(s) {unknown}; known fields: {sorted(known)}")
        return cls(**data)


#: Named presets (DiT-style registry); "gfom-tiny" trains in unit tests.
MODEL_PRESETS: dict[str, ModelConfig] = {
    "gfom-S": ModelConfig(),
    "gfom-tiny": ModelConfig(prior_hidden=16, decoder_hidden=16, shape_channels=16, d_model=32, num_heads=2,
                             num_points=256, num_seeds=16, seed_budget=80, diffuser_layers=1),
}


#: ModelConfig fields that may differ from training at inference time (everything else is baked into the
#: weights or the anchor bank); a checkpoint's stored values are its defaults, ``GraspFoMPredictor(overrides=...)``
#: changes them for one run, :func:`graspfom.model.checkpoint.with_inference_settings` for good.
INFERENCE_FIELDS = ("t_init", "num_refine", "num_seeds", "seed_budget", "updater", "lambda_aff_rank", "lambda_view",
                    "width_margin", "fit_margin",
                    "collision_filter", "collision_points", "nms_translation", "nms_rotation", "mesh_resolution",
                    "mesh_coarse", "mesh_refine_margin", "mesh_smooth", "mesh_table_cut", "mesh_free_space",
                    "mesh_free_margin", "width_mode", "view_term", "collision_hand", "hand_open_margin", "hand_pregrasp",
                    "hand_clearance", "mesh_collision", "mesh_collision_tolerance", "mesh_collision_points",
                    "mesh_collision_level")


#: ModelConfig fields that the training data decide, not a preset (the trainer takes them from the data set): a
#: checkpoint "has a preset" when it differs from it in these at most.
DATA_FIELDS = ("occupancy_dilation",)


def config_differences(a: ModelConfig, b: ModelConfig, ignore: tuple[str, ...] = ()) -> dict[str, tuple[Any, Any]]:
    """Fields whose values differ, ``{name: (a_value, b_value)}``, but those named in ``ignore``."""
    return {f.name: (getattr(a, f.name), getattr(b, f.name)) for f in fields(a)
            if f.name not in ignore and getattr(a, f.name) != getattr(b, f.name)}
