"""GraspNet AP of a dump folder against a GraspNet-1B root (graspnetAPI ``GraspNetEval`` equivalent).

Dump layout (official): ``<dump>/scene_%04d/<camera>/%04d.npy``, each an (N, 17) array in that image's
camera frame. Scene geometry comes from ground truth only: the object list and models from annotation 0,
per-image poses from ``annotations/%04d.xml`` (matched by position), the table from
``cam0_wrt_table @ camera_poses[ann]``. Results are (images, 50, 6) precision tensors; the means are AP.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from assets.graspnet_dataset import NUM_ANNOTATIONS, GraspNetRoot, GraspNetScene, split_of_scene
from benchmarks.metrics.ap import APResult, EvalObject, evaluate_images


def dump_file(dump: str | Path, scene_id: int, camera: str, ann_id: int) -> Path:
    """``<dump>/scene_%04d/<camera>/%04d.npy``."""
    return Path(dump) / f"scene_{int(scene_id):04d}" / camera / f"{int(ann_id):04d}.npy"


def load_dump(dump: str | Path, scene_id: int, camera: str, ann_id: int) -> np.ndarray:
    """Reads one prediction file; a missing file raises ``FileNotFoundError`` naming it."""
    path = dump_file(dump, scene_id, camera, ann_id)
    if not path.is_file():
        raise FileNotFoundError(f"prediction file missing for scene {scene_id} {camera} annId {ann_id}: {path}")
    return np.load(path, allow_pickle=False)


def scene_objects(root: GraspNetRoot, scene: GraspNetScene) -> tuple[tuple[int, ...], list[EvalObject]]:
    """Object ids (annotation 0 order) and their :class:`EvalObject` (downsampled model + SDF)."""
    ids = scene.annotation(0).object_ids
    return ids, [EvalObject.from_vertices(root.model_points(i), root.model_sdf(i), i) for i in ids]


def evaluate_scene(
    root: str | Path,
    dump: str | Path,
    scene_id: int,
    camera: str = "realsense",
    ann_ids: Iterable[int] = range(NUM_ANNOTATIONS),
) -> np.ndarray:
    """(len(ann_ids), 50, 6) precision matrices of one scene (graspnetAPI ``eval_scene``)."""
    gn = GraspNetRoot(root)
    scene = gn.scene(scene_id, camera)
    ids, objects = scene_objects(gn, scene)
    images, sources = [], []
    for ann in ann_ids:
        annotation = scene.annotation(ann)
        if annotation.object_ids != ids:
            raise ValueError(f"scene {scene_id} annId {ann}: objects {annotation.object_ids} differ from "
                             f"annId 0's {ids} (graspnetAPI matches poses by position)")
        rows = load_dump(dump, scene_id, camera, ann)
        images.append((rows, annotation.T_cam_obj, np.linalg.inv(annotation.T_table_cam)))
        sources.append(str(dump_file(dump, scene_id, camera, ann)))
    return np.stack([ev.precision for ev in evaluate_images(images, objects, sources=sources)])


def _scene_job(args: tuple) -> tuple[int, np.ndarray]:
    root, dump, scene_id, camera, ann_ids = args
    return scene_id, evaluate_scene(root, dump, scene_id, camera, ann_ids)


def evaluate_scenes(
    root: str | Path,
    dump: str | Path,
    scene_ids: Sequence[int],
    camera: str = "realsense",
    workers: int = 1,
    ann_ids: Sequence[int] = tuple(range(NUM_ANNOTATIONS)),
    on_scene_done: Callable[[int], None] | None = None,
) -> dict[int, np.ndarray]:
    """Evaluates scenes (in parallel processes when ``workers > 1``); ``{scene_id: (images, 50, 6)}``.

    Worker errors are re-raised in the caller with the scene named.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    jobs = [(str(root), str(dump), int(s), camera, tuple(ann_ids)) for s in scene_ids]
    results: dict[int, np.ndarray] = {}
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            sid, res = _scene_job(job)
            results[sid] = res
            if on_scene_done:
                on_scene_done(sid)
        return results
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(_scene_job, job): job[2] for job in jobs}
        for fut, sid in futures.items():
            try:
                results[sid] = fut.result()[1]
            except Exception as e:
                raise RuntimeError(f"evaluating scene {sid} failed: {type(e).__name__}: {e}") from e
            if on_scene_done:
                on_scene_done(sid)
    return results


def ap_of(results: dict[int, np.ndarray], scene_ids: Iterable[int] | None = None) -> APResult:
    """AP over the given scenes (all in ``results`` if None)."""
    ids = list(results) if scene_ids is None else [s for s in scene_ids if s in results]
    if not ids:
        raise ValueError("no evaluated scene to average")
    return APResult.from_precisions(np.concatenate([results[s] for s in ids]))


def split_table(results: dict[int, np.ndarray], scene_ids: Sequence[int]) -> str:
    """Text table of AP, AP_0.8, AP_0.4 (×100) per GraspNet-1B split of ``scene_ids``, plus "all" when the
    scenes span several splits."""
    rows = []
    groups: dict[str, list[int]] = {}
    for s in scene_ids:
        groups.setdefault(split_of_scene(s), []).append(s)
    for name, ids in list(groups.items()) + ([("all", list(scene_ids))] if len(groups) > 1 else []):
        pct = ap_of(results, ids).as_percent()
        rows.append(f"{name:<13} {len(ids):>6} {pct['AP']:>8.2f} {pct['AP0.8']:>8.2f} {pct['AP0.4']:>8.2f}")
    return "\n".join([f"{'split':<13} {'scenes':>6} {'AP':>8} {'AP0.8':>8} {'AP0.4':>8}"] + rows)
