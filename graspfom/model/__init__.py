"""GraspFoM in PyTorch (CPU-first): pluggable 3D prior, shared latent, anchored truncated diffusion,
reconstruction-aware scorer, residual latent updater and mesh output. Never imports MuJoCo or the
simulator layers."""

from graspfom.model.anchors import (
    POSE_DIM,
    assign_anchors,
    assign_anchors_symmetric,
    canonicalize_rotations,
    decode_pose_targets,
    encode_pose_targets,
    fit_anchor_bank,
    twin_targets,
)
from graspfom.model.batching import PreparedObject, collate_objects, normals_from_point_map, prepare_object
from graspfom.model.checkpoint import (FORMAT_VERSION, CheckpointError, load_checkpoint, save_checkpoint,
                                       with_inference_settings)
from graspfom.model.config import DATA_FIELDS, INFERENCE_FIELDS, MODEL_ALIASES, MODEL_PRESETS, ModelConfig
from graspfom.model.diffusion import AnchoredDiffusion
from graspfom.model.infer import GraspFoMPredictor, ObjectObservation, ObjectPrediction
from graspfom.model.losses import LOSS_NAMES, LossTerms, TargetBatch, collate_targets, graspfom_losses
from graspfom.model.mesh import PredictedMesh, extract_mesh
from graspfom.model.net import Encoded, GraspFoM, ObjectBatch
from graspfom.model.prior import (
    BuiltinPrior,
    CompletionPrior,
    OccupancyDecoder,
    Prior,
    PriorOutput,
    normalization_from_points,
)
from graspfom.model.sam3d import LatentCache, PriorUnavailable, Sam3dPrior
from graspfom.model.targets import PointTargets, TargetConfig, targets_from_candidates

__all__ = [
    "DATA_FIELDS", "FORMAT_VERSION", "INFERENCE_FIELDS", "LOSS_NAMES", "MODEL_ALIASES", "MODEL_PRESETS", "POSE_DIM",
    "AnchoredDiffusion", "BuiltinPrior", "CheckpointError",
    "CompletionPrior", "Encoded", "GraspFoM", "GraspFoMPredictor", "LatentCache", "LossTerms", "ModelConfig",
    "ObjectBatch", "ObjectObservation", "ObjectPrediction", "OccupancyDecoder", "PointTargets", "PredictedMesh",
    "PreparedObject", "Prior", "PriorOutput", "PriorUnavailable", "Sam3dPrior", "TargetBatch", "TargetConfig",
    "assign_anchors", "canonicalize_rotations", "collate_objects", "collate_targets", "decode_pose_targets",
    "encode_pose_targets", "extract_mesh", "fit_anchor_bank", "graspfom_losses", "load_checkpoint",
    "normals_from_point_map", "assign_anchors_symmetric", "twin_targets", "with_inference_settings",
    "normalization_from_points", "prepare_object", "save_checkpoint", "targets_from_candidates",
]
