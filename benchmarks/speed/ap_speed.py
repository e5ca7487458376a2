"""Our GraspNet AP evaluator vs the official graspnetAPI on the same fake scene: identical AP, speed ratio.

graspnetAPI does not install into the project's environment (it pins numpy 1.20). Install it into a
separate venv (``graspnet-eval-spec.md`` §4) and pass that venv's python::

    python -m venv /tmp/gapi --system-site-packages
    /tmp/gapi/bin/pip install "numpy>=2" scipy "transforms3d>=0.4" open3d trimesh tqdm pillow opencv-python \\
        matplotlib scikit-image autolab_core cvxopt dill h5py scikit-learn grasp_nms pywavefront
    /tmp/gapi/bin/pip install --no-deps graspnetAPI==1.2.11
    # open3d needs libusb-1.0.so.0 (apt install libusb-1.0-0, or dpkg -x it and set LD_LIBRARY_PATH)
    python -m benchmarks.speed.ap_speed --official-python /tmp/gapi/bin/python --images 8

Two scenes: ``golden`` (§3.9, 5 predictions per image) and ``random`` (five spheres, seeded random
grasps around them: mostly real force-closure work). Prints per-scene times, the speed ratio and the
largest difference of the (images, 50, 6) precision tensors; exits 1 if they differ by more than 1e-6.
Both times include loading the scene's models (ours_model_load_s is ours alone); run with
OMP_NUM_THREADS=1 on an idle machine, the ratio moves with load.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from assets.graspnet_dataset import GraspNetRoot
from benchmarks.metrics.ap_graspnet import evaluate_scene, scene_objects
from benchmarks.metrics.golden import GOLDEN_SCENE, SPHERES, golden_predictions, write_golden_dump, write_golden_root
from graspfom.grasp import GraspGroup, look_rotation

RANDOM_SPHERES = (
    (0, 0.02, (0.0, 0.0, 0.48)), (1, 0.03, (0.1, 0.0, 0.47)), (2, 0.025, (-0.09, 0.04, 0.475)),
    (3, 0.035, (0.02, 0.11, 0.465)), (4, 0.015, (0.05, -0.09, 0.485)),
)

# Runs in the graspnetAPI venv. eval_scene loops over range(256); for fewer images we shadow `range`
# in that module only (the evaluation code itself runs unchanged).
_OFFICIAL = r"""
import builtins, json, sys, time, numpy as np
np.int = int  # graspnetAPI 1.2.11 on numpy >= 1.24 (spec section 4)
import graspnetAPI.graspnet_eval as ge
root, dump, scene, n, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
ge.range = lambda *a: builtins.range(n) if a == (256,) else builtins.range(*a)
ev = ge.GraspNetEval(root, 'realsense', split='custom')
t = time.perf_counter()
acc = np.array(ev.eval_scene(scene, dump))
np.save(out, acc)
print("\nRESULT " + json.dumps({"seconds": time.perf_counter() - t}))
"""


def random_predictions(rng: np.random.Generator, spheres: tuple[tuple[int, float, tuple[float, float, float]], ...],
                       per_object: int = 24) -> np.ndarray:
    """Seeded grasps around each sphere: contact lines near the centre, approach from the camera side."""
    groups = []
    for _, radius, centre in spheres:
        a = rng.normal(size=(per_object, 3)) * [0.5, 0.5, 0.0] + [0.0, 0.0, 1.0]
        R = np.stack([look_rotation(ai, rng.normal(size=3)) for ai in a])
        depth = rng.uniform(0.01, 0.04, per_object)
        offset = rng.normal(scale=0.4 * radius, size=(per_object, 3))
        t = np.asarray(centre) + offset - depth[:, None] * R[:, :, 0]
        width = rng.uniform(1.6 * radius, 0.1, per_object)
        groups.append(GraspGroup.from_poses(R, t, width, depths=depth, scores=rng.uniform(0, 1, per_object)))
    return GraspGroup.concatenate(groups).array


def _write_random_dump(dump: Path, n_images: int, seed: int) -> None:
    d = dump / f"scene_{GOLDEN_SCENE:04d}" / "realsense"
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    for ann in range(n_images):
        np.save(d / f"{ann:04d}.npy", random_predictions(rng, RANDOM_SPHERES))


def _run_case(name: str, work: Path, n_images: int, official_python: str | None) -> dict:
    root, dump = work / name / "root", work / name / "dump"
    if name == "golden":
        write_golden_root(root, n_images=256, spheres=SPHERES)
        write_golden_dump(dump, n_images=256, predictions=golden_predictions())
    else:
        write_golden_root(root, n_images=256, spheres=RANDOM_SPHERES)
        _write_random_dump(dump, 256, seed=0)
    t = time.perf_counter()
    ours = evaluate_scene(root, dump, GOLDEN_SCENE, "realsense", ann_ids=range(n_images))
    row = {"scene": name, "images": n_images, "ours_s": time.perf_counter() - t, "ours_ap": float(ours.mean())}
    t = time.perf_counter()
    gn = GraspNetRoot(root)
    scene_objects(gn, gn.scene(GOLDEN_SCENE))
    row["ours_model_load_s"] = time.perf_counter() - t  # included in ours_s (as in official_s)
    if official_python:
        out = work / name / "official.npy"
        proc = subprocess.run([official_python, "-c", _OFFICIAL, str(root), str(dump), str(GOLDEN_SCENE),
                               str(n_images), str(out)], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"official graspnetAPI failed:\n{proc.stderr[-3000:]}")
        official = np.load(out)
        result = proc.stdout.rsplit("RESULT ", 1)[-1]
        row.update(official_s=json.loads(result)["seconds"],
                   official_ap=float(official.mean()), max_abs_diff=float(np.abs(official - ours).max()))
        row["speedup"] = row["official_s"] / row["ours_s"]
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--official-python", default=None, help="python of a venv with graspnetAPI 1.2.11")
    parser.add_argument("--images", type=int, default=8, help="annIds evaluated per scene (official needs ~s each)")
    parser.add_argument("--scenes", default="golden,random", help="comma list of: golden, random")
    args = parser.parse_args(argv)
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenes.split(","):
            row = _run_case(name.strip(), Path(tmp), args.images, args.official_python)
            print(json.dumps(row))
            ok &= row.get("max_abs_diff", 0.0) <= 1e-6
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
