"""GraspNet-1B offline AP, reproducing graspnetAPI 1.2.11's ``eval_grasp`` exactly, vectorised.

One image (``graspnet-eval-spec.md`` §3.3): clip widths to [0, 0.10] m → pose NMS (0.03 m and 30°) →
assign each grasp to the object of the nearest voxel-downsampled model point → per-object top 10 →
scene top 50 (ties at the cut are all kept) → gripper-box collision/empty test against all objects and
a synthetic table slab → antipodal force-closure score μ on the object SDF (−1 if colliding or empty) →
rank by predicted score → precision@k (k = 1..50, denominator k) for each μ in 0.2..1.2.

Tie rules: NMS keeps the input order among equal scores (graspnetAPI's C++ ``std::sort`` leaves it
unspecified); the per-object and scene rankings call the same numpy sorts as graspnetAPI.

Inputs are plain arrays, so the same code scores a GraspNet-1B dump (:mod:`benchmarks.metrics.ap_graspnet`)
and a simulated observation (object points/SDFs + ``T_cam_obj`` + ``T_cam_table``). Frames: grasps and
poses in the camera frame (OpenCV), model points and SDFs in each object's frame; metres.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Sequence

import numpy as np
import numpy.typing as npt

from graspfom.grasp import COLUMNS, ORTHONORMAL_TOL, ROW_SIZE, GraspGroup, orthonormality_error, orthonormalize
from benchmarks.metrics.ap_steps import MODEL_VOXEL, TOP_K, PreparedImage, prepare_image
from graspfom.grasp.analytic import FRICTION_COEFFICIENTS, grasp_quality, voxel_downsample
from graspfom.grasp.sdf import SdfGrid

if TYPE_CHECKING:
    from assets.types import ObjectAsset

#: Rotations closer than this to SO(3) are used as given (dex-net accepts axis norms within 1e-5).
REPAIR_ABOVE = 1e-6
#: Version of the cached downsampled model points of :meth:`EvalObject.from_asset`.
MODEL_POINTS_VERSION = "model-points-v1"
#: Index of μ = 0.8 and μ = 0.4 in :data:`FRICTION_COEFFICIENTS` (AP_0.8, AP_0.4).
MU_08, MU_04 = FRICTION_COEFFICIENTS.index(0.8), FRICTION_COEFFICIENTS.index(0.4)


class APInputWarning(UserWarning):
    """Some prediction rows were repaired or dropped before evaluation."""


@dataclass(frozen=True)
class EvalObject:
    """An object as the evaluator sees it (object frame).

    Attributes:
        points: (M, 3) model points [m], already voxel-downsampled at :data:`MODEL_VOXEL` (use :meth:`from_vertices`).
        sdf: signed distance field for the force-closure test.
        object_id: GraspNet id or any label (reporting only).
    """

    points: np.ndarray
    sdf: SdfGrid
    object_id: int = -1

    @classmethod
    def from_vertices(cls, vertices: npt.ArrayLike, sdf: SdfGrid, object_id: int = -1) -> "EvalObject":
        """Downsamples raw model vertices (``nontextured.ply``) as graspnetAPI does."""
        return cls(voxel_downsample(vertices, MODEL_VOXEL), sdf, int(object_id))

    @classmethod
    def from_asset(cls, asset: "ObjectAsset", resolution: float | None = None) -> "EvalObject":
        """From a simulated object: its visual mesh vertices and its cached SDF (:func:`assets.sdf.object_sdf`).

        Poses for this object are ``T_cam_obj = T_cam_world @ T_world_obj`` (the asset's file frame). The
        downsampled model points are cached too (``model_points/``, keyed by the vertices and the voxel): a worker
        meets each object once and spent ~15 ms per object on the downsampling.
        """
        from assets.cache import cache_key, cached_npz
        from assets.sdf import DEFAULT_RESOLUTION, object_sdf

        sdf = object_sdf(asset, resolution or DEFAULT_RESOLUTION)
        gid = -1 if asset.graspnet_id is None else int(asset.graspnet_id)
        vertices = np.asarray(asset.visual.vertices, dtype=np.float64)
        key = cache_key(MODEL_POINTS_VERSION, vertices, {"voxel": MODEL_VOXEL})
        points, _ = cached_npz("model_points", key, lambda: {"points": cls.from_vertices(vertices, sdf).points})
        return cls(points["points"], sdf, gid)


@dataclass(frozen=True)
class ImageEval:
    """Evaluation of one image's predictions.

    Attributes:
        precision: (50, 6) precision@k for k = 1..50 (rows) and μ in 0.2..1.2 (columns).
        grasps: the evaluated grasps (after NMS and top-k), ranked as scored.
        scores: (n,) force-closure μ of each, or −1 (collision, empty, or no force closure).
        object_index: (n,) index into the objects list of the object each grasp was assigned to.
        collision: (n,) bool, finger/palm collision or empty (fewer than 10 points between the fingers).
        dropped: number of input rows rejected (NaN/inf, or rotation farther than 1e-3 from SO(3)).
    """

    precision: np.ndarray
    grasps: GraspGroup
    scores: np.ndarray
    object_index: np.ndarray
    collision: np.ndarray
    dropped: int = 0


@dataclass(frozen=True)
class APResult:
    """AP over images: means of the (images, 50, 6) precision tensor (fractions; ×100 for papers).

    Attributes:
        ap: mean over k and μ. ap08 / ap04: means at μ = 0.8 / 0.4.
        precision: (50, 6) mean precision@k per μ.
        n_images: number of images averaged.
    """

    ap: float
    ap08: float
    ap04: float
    precision: np.ndarray
    n_images: int
    mus: tuple[float, ...] = field(default=FRICTION_COEFFICIENTS)

    @classmethod
    def from_precisions(cls, precisions: npt.ArrayLike) -> "APResult":
        """From an (..., 50, 6) stack of per-image precision matrices."""
        p = np.asarray(precisions, dtype=np.float64).reshape(-1, TOP_K, len(FRICTION_COEFFICIENTS))
        if p.shape[0] == 0:
            raise ValueError("APResult needs at least one image's precision matrix")
        return cls(float(p.mean()), float(p[..., MU_08].mean()), float(p[..., MU_04].mean()), p.mean(axis=0), p.shape[0])

    def as_percent(self) -> dict[str, float]:
        """``{"AP": …, "AP0.8": …, "AP0.4": …}`` ×100, as papers report."""
        return {"AP": 100.0 * self.ap, "AP0.8": 100.0 * self.ap08, "AP0.4": 100.0 * self.ap04}


def sanitize_predictions(rows: npt.ArrayLike, source: str = "predictions") -> tuple[GraspGroup, int]:
    """Turns an (N, 17) array into a clean :class:`GraspGroup` and the number of rejected rows.

    Raises ``ValueError`` when the array is not (N, 17). Rows with NaN/inf and rotations farther than
    ``ORTHONORMAL_TOL`` from SO(3) are dropped; rotations between ``REPAIR_ABOVE`` and it are
    re-orthonormalised (closer ones are used as given, like graspnetAPI). Both emit an
    :class:`APInputWarning` naming ``source``. An empty array is valid (it scores 0).
    """
    arr = np.asarray(rows, dtype=np.float64)
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, ROW_SIZE)
    if arr.ndim != 2 or arr.shape[1] != ROW_SIZE:
        raise ValueError(f"{source}: grasp array must have shape (N, {ROW_SIZE}) (graspnetAPI rows), got {arr.shape}")
    finite = np.all(np.isfinite(arr), axis=1)
    if not finite.all():
        warnings.warn(f"{source}: dropped {int((~finite).sum())} row(s) with NaN/inf", APInputWarning, stacklevel=2)
    group = GraspGroup(arr[finite])
    err = orthonormality_error(group.rotations) if len(group) else np.zeros(0)
    bad = err > ORTHONORMAL_TOL
    repair = ~bad & (err > REPAIR_ABOVE)
    if bad.any():
        warnings.warn(
            f"{source}: dropped {int(bad.sum())} row(s) whose rotation is {err[bad].max():.3g} from SO(3) "
            f"(allowed {ORTHONORMAL_TOL})", APInputWarning, stacklevel=2)
    if repair.any():
        warnings.warn(f"{source}: re-orthonormalised {int(repair.sum())} rotation(s) (error <= {ORTHONORMAL_TOL})",
                      APInputWarning, stacklevel=2)
        fixed = group.array.copy()
        fixed[repair, COLUMNS["rotation"]] = orthonormalize(group.rotations[repair]).reshape(-1, 9)
        group = GraspGroup(fixed)
    return group[np.nonzero(~bad)[0]], int((~finite).sum() + bad.sum())


def precision_at_k(ranked_scores: npt.ArrayLike, top_k: int = TOP_K,
                   mus: Sequence[float] = FRICTION_COEFFICIENTS) -> np.ndarray:
    """(top_k, len(mus)): #{i ≤ min(k, n) : 0 < s_i ≤ μ} / k for k = 1..top_k (missing grasps count as failures)."""
    s = np.asarray(ranked_scores, dtype=np.float64).reshape(-1)[:top_k]
    ok = (s[:, None] > 0) & (s[:, None] <= np.asarray(mus)[None, :])  # (n, M)
    hits = np.zeros((top_k, len(mus)))
    if s.size:
        hits[: s.size] = np.cumsum(ok, axis=0)
        hits[s.size :] = hits[s.size - 1]
    return hits / np.arange(1, top_k + 1)[:, None]


def _finish(prep: PreparedImage, quality: list[np.ndarray], top_k: int, dropped: int) -> ImageEval:
    scores = []
    for bad, q in zip(prep.bad, quality):
        s = np.full(bad.shape[0], -1.0)
        s[~bad] = q
        scores.append(s)
    flat = np.concatenate(prep.chosen)
    obj_index = np.concatenate([np.full(len(idx), j, dtype=np.int64) for j, idx in enumerate(prep.chosen)])
    score, coll = np.concatenate(scores), np.concatenate(prep.bad)
    order = np.argsort(-prep.group.scores[flat])  # graspnetAPI's scene-level sort
    return ImageEval(precision_at_k(score[order], top_k), prep.group[flat[order]], score[order], obj_index[order],
                     coll[order], dropped)


def evaluate_images(
    images: Sequence[tuple[npt.ArrayLike | GraspGroup, npt.ArrayLike, npt.ArrayLike | None]],
    objects: Sequence[EvalObject],
    top_k: int = TOP_K,
    sources: Sequence[str] | None = None,
) -> list[ImageEval]:
    """Scores several images of one scene; the force-closure tests of each object run as one batch.

    Args:
        images: per image ``(predictions (N, 17) camera frame, T_cam_obj (n_obj, 4, 4), T_cam_table (4, 4) or None)``.
        objects: the scene's objects (model points + SDF), in the order of ``T_cam_obj``.
        top_k: precision@k depth (50).
        sources: per-image names for warnings and errors (e.g. the dump file).
    """
    n_obj = len(objects)
    preps: list[tuple[PreparedImage | None, int]] = []
    for i, (predictions, T_cam_obj, T_cam_table) in enumerate(images):
        source = sources[i] if sources is not None else f"image {i}"
        rows = predictions.array if isinstance(predictions, GraspGroup) else predictions
        group, dropped = sanitize_predictions(rows, source)
        poses = np.asarray(T_cam_obj, dtype=np.float64).reshape(-1, 4, 4)
        if poses.shape[0] != n_obj or n_obj == 0:
            raise ValueError(f"{source}: need one T_cam_obj per object and at least one object, "
                             f"got {poses.shape[0]} poses for {n_obj} objects")
        T_table = None if T_cam_table is None else np.asarray(T_cam_table, dtype=np.float64)
        preps.append((prepare_image(group, objects, poses, T_table, top_k) if len(group) else None, dropped))
    quality: list[list[np.ndarray]] = [[] for _ in preps]
    for j, obj in enumerate(objects):
        live = [p for p, _ in preps if p is not None]
        cat = [np.concatenate([p.queries[j][k] for p in live]) for k in range(3)] if live else []
        scores = grasp_quality(obj.sdf, *cat) if live and len(cat[2]) else np.zeros(0)
        splits = np.cumsum([len(p.queries[j][2]) for p in live])[:-1] if live else []
        parts = iter(np.split(scores, splits)) if live else iter(())
        for i, (p, _) in enumerate(preps):
            if p is not None:
                quality[i].append(next(parts))
    out = []
    for (p, dropped), q in zip(preps, quality):
        if p is None:
            out.append(ImageEval(np.zeros((top_k, len(FRICTION_COEFFICIENTS))), GraspGroup(), np.zeros(0),
                                 np.zeros(0, np.int64), np.zeros(0, bool), dropped))
        else:
            out.append(_finish(p, q, top_k, dropped))
    return out


def evaluate_grasps(
    predictions: npt.ArrayLike | GraspGroup,
    objects: Sequence[EvalObject],
    T_cam_obj: npt.ArrayLike,
    T_cam_table: npt.ArrayLike | None,
    top_k: int = TOP_K,
    source: str = "predictions",
) -> ImageEval:
    """Scores one image's (N, 17) camera-frame predictions against its objects (graspnetAPI ``eval_grasp``).

    Args:
        predictions: (N, 17) rows or a :class:`GraspGroup`, camera frame.
        objects: the scene's objects (model points + SDF), in a fixed order.
        T_cam_obj: (n_obj, 4, 4) object poses in the camera frame.
        T_cam_table: (4, 4) table frame (top face z = 0) in the camera frame, or None for no table.
        top_k: precision@k depth (50).
        source: name used in warnings/errors.
    """
    return evaluate_images([(predictions, T_cam_obj, T_cam_table)], objects, top_k, [source])[0]
