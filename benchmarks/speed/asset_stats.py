"""Asset pipeline figures for an object set (default ``ycb``).

    python -m benchmarks.speed.asset_stats [--set ycb] [--rebuild NAME ...] [--samples 3000]

Per object: CoACD wall time (as recorded when its hulls were built; ``--rebuild`` re-runs CoACD on the
named objects into a temporary cache and reports the fresh time), hull count, max vertices per hull,
volume ratio and surface distances (``assets.fidelity``), the concavity flag, mass and its source.
Then the time to build a 5-object MuJoCo scene from cache: loading the set and the five assets in a
fresh ``ObjectSet`` (cold), and MjSpec assembly + compile with assets in memory (warm), with the
full-resolution visual meshes and, for comparison, with collision geometry only. Speed is printed,
never asserted.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from assets.builder import build_asset  # noqa: E402
from assets.fidelity import hull_fidelity  # noqa: E402
from assets.sets import ObjectSet, load_object_set  # noqa: E402
from assets.types import ObjectAsset  # noqa: E402
from sim.objects import add_object  # noqa: E402

SCENE_OBJECTS = ("003_cracker_box", "011_banana", "025_mug", "035_power_drill", "013_apple")


def fresh_coacd_time(object_set: ObjectSet, name: str) -> float:
    """Re-runs CoACD on ``name`` into a throwaway cache; returns its wall time [s]."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = replace(object_set.config, cache_root=Path(tmp), shipped_dir=None)
        return float(build_asset(object_set.source(name), cfg).metadata["coacd_time_s"])


def object_table(object_set: ObjectSet, rebuild: set[str], samples: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    print(f"{'object':26s} {'id':>3s} {'coacd s':>8s} {'hulls':>5s} {'maxV':>4s} {'vol ratio':>9s} "
          f"{'hull->mesh mm':>14s} {'mesh->hull mm':>14s} {'mass kg':>7s} flag / mass source")
    ratios, times = [], []
    for name in object_set.names:
        a = object_set.get(name)
        secs = fresh_coacd_time(object_set, name) if name in rebuild else a.metadata["coacd_time_s"]
        f = hull_fidelity(name, a.visual, a.collision, rng, samples=samples)
        ratios.append(f.volume_ratio)
        times.append(secs)
        gid = "-" if a.graspnet_id is None else str(a.graspnet_id)
        flag = "FILLS-CONCAVITY " if f.fills_concavity else ""
        src = "measured" if a.metadata["mass_source"].startswith("measured") else a.metadata["mass_source"]
        mark = "*" if name in rebuild else " "
        print(f"{name:26s} {gid:>3s} {secs:7.1f}{mark} {f.num_parts:5d} {max(len(p.vertices) for p in a.collision):4d} "
              f"{f.volume_ratio:9.2f} {f.hull_to_mesh_mean_mm:6.1f}/{f.hull_to_mesh_p95_mm:<7.1f} "
              f"{f.mesh_to_hull_mean_mm:6.1f}/{f.mesh_to_hull_p95_mm:<7.1f} {a.mass:7.3f} {flag}{src}")
    print(f"total CoACD {sum(times):.0f} s over {len(times)} objects; median volume ratio {np.median(ratios):.2f}"
          f"  (* = re-run now; hull->mesh / mesh->hull: mean/p95)")


def _compile(assets: list[ObjectAsset], visual: bool) -> float:
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.05])
    t0 = time.perf_counter()
    for i, a in enumerate(assets):
        if not visual:
            a = replace(a, visual=a.collision[0])
        T = np.eye(4)
        T[:3, 3] = [0.25 * i, 0.0, 0.1]
        add_object(spec, a, f"obj{i}", T)
    spec.compile()
    return time.perf_counter() - t0


def scene_timing(spec_str: str, names: tuple[str, ...], repeats: int = 5) -> None:
    t0 = time.perf_counter()
    object_set = load_object_set(spec_str)
    t_set = time.perf_counter() - t0
    t0 = time.perf_counter()
    assets = [object_set.get(n) for n in names]
    t_assets = time.perf_counter() - t0
    origins = sorted({a.metadata["hull_origin"] for a in assets})
    full = min(_compile(assets, True) for _ in range(repeats))
    col = min(_compile(assets, False) for _ in range(repeats))
    faces = sum(len(a.visual.faces) for a in assets)
    print(f"\n5-object scene {list(names)} (hulls from {origins}):")
    print(f"  cold: load_object_set {t_set:.3f} s + 5 assets (mesh load, repair, key, hulls, mass) {t_assets:.3f} s")
    print(f"  warm: MjSpec assembly + compile {full:.3f} s with visual meshes ({faces} faces), "
          f"{col:.3f} s collision only (best of {repeats})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--set", default="ycb", help="object-set string (default ycb)")
    parser.add_argument("--rebuild", nargs="*", default=[], help="objects whose CoACD time is re-measured")
    parser.add_argument("--samples", type=int, default=3000, help="surface samples per distance direction")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-scene", action="store_true")
    args = parser.parse_args(argv)
    object_set = load_object_set(args.set)
    object_table(object_set, set(args.rebuild), args.samples, args.seed)
    names = tuple(n for n in SCENE_OBJECTS if n in object_set) or object_set.names[:5]
    if not args.skip_scene:
        scene_timing(args.set, names[:5])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
