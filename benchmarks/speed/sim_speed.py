"""Speed and fidelity figures of the simulation core (prints a table; not a test).

    python -m benchmarks.speed.sim_speed [--attempts 10] [--robot panda]

Measures: raw ``mj_step`` rate of a 5-object scene with the arm, render time per RGB / depth / mask
frame at 640×360 and 1280×720, scene build and first-render cost, wall time of one grasp attempt by
stage, and the slip of a held 0.3 kg box over the 1 s hold. Single-threaded (OMP_NUM_THREADS=1).

``--calibration`` adds the cost of the calibrated physics in one run: a settled pile of the YCB objects
whose hulls the concavity refinement changed (bowl, mug, both cups) plus a can, stepped at rest and through
one attempt, with the previous physics (hulls without the refinement, 20 N grip) and the current one. The
previous hulls are CoACD-built into the cache the first time (a few minutes).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from graspfom.grasp import GraspGroup, invert_transform  # noqa: E402
from sim import CameraConfig, Outcome, SimConfig, Simulator  # noqa: E402
from sim.primitives import box_asset, cylinder_asset, resting_pose, ycb_asset  # noqa: E402

R_TOP = np.stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], axis=1)


def five_object_scene(robot: str = "panda", camera: CameraConfig | None = None, sleep: bool = True) -> Simulator:
    assets = [box_asset(name="box_a"), box_asset((0.04, 0.06, 0.03), 0.15, name="box_b"), cylinder_asset(),
              ycb_asset("061_foam_brick"), cylinder_asset(0.025, 0.1, 0.15, name="can")]
    xy = [(0.0, 0.0), (0.12, 0.1), (-0.1, 0.12), (0.1, -0.12), (-0.12, -0.1)]
    poses = [resting_pose(a, p, 0.3 * i) for i, (a, p) in enumerate(zip(assets, xy))]
    cfg = SimConfig(robot=robot, sleep=sleep) if camera is None else SimConfig(robot=robot, camera=camera, sleep=sleep)
    return Simulator(assets, poses, cfg)


def top_grasp_row(sim: Simulator, slot: int, width: float) -> np.ndarray:
    T = sim.object_pose(slot)
    v = sim.objects[slot].visual.vertices
    c = T[:3, :3] @ ((v.max(0) + v.min(0)) / 2) + T[:3, 3]
    top = (v @ T[:3, :3].T + T[:3, 3])[:, 2].max()
    R = T[:3, :3] @ R_TOP
    g = GraspGroup.from_poses(R[None], [[c[0], c[1], top]], [width], depths=[0.03])
    return g.transformed(invert_transform(sim.config.camera.T_world_cam)).array[0]


def bench_step(robot: str, noslip: int, sleep: bool) -> float:
    sim = five_object_scene(robot, sleep=sleep)
    sim.settle(1.0)
    sim.model.opt.noslip_iterations = noslip
    n = 5000
    t0 = time.perf_counter()
    sim.step(n)
    return n / (time.perf_counter() - t0)


def bench_render(width: int, height: int, reps: int = 20) -> dict[str, float]:
    cam = CameraConfig().scaled(width, height)
    sim = five_object_scene("panda", cam)
    t0 = time.perf_counter()
    sim.observe()
    first = time.perf_counter() - t0
    out = {"first_observe": first}
    r = sim.renderer
    cid = sim.index.cam_ids["main"]
    for name, flags in (("rgb", (True, False, False)), ("depth", (False, True, False)),
                        ("mask", (False, False, True)), ("depth+mask", (False, True, True)),
                        ("rgb+depth+mask", (True, True, True))):
        t0 = time.perf_counter()
        for _ in range(reps):
            r.render(sim.data, cid, width, height, *flags)
        out[name] = (time.perf_counter() - t0) / reps
    sim.close()
    return out


def bench_attempts(robot: str, n: int) -> tuple[dict[str, float], list[str], float, float]:
    stages: dict[str, list[float]] = {}
    outcomes, builds = [], []
    slip = float("nan")
    for i in range(n):
        t0 = time.perf_counter()
        sim = five_object_scene(robot)
        sim.settle(0.5)
        builds.append(time.perf_counter() - t0)
        r = sim.execute(top_grasp_row(sim, 0, 0.05), sim.config.camera.T_world_cam)
        outcomes.append(r.outcome.value)
        if r.outcome is Outcome.SUCCESS:
            slip = r.details.get("hold_slip_m", slip)
        for k, v in r.timings.items():
            stages.setdefault(k, []).append(v)
    return {k: float(np.mean(v)) for k, v in stages.items()}, outcomes, float(np.mean(builds)), slip


REFINED = ("024_bowl", "025_mug", "065-b_cups", "065-d_cups", "005_tomato_soup_can")


def calibration_pile(previous: bool, seed: int):
    """A settled Clutter-v0 pile of :data:`REFINED` with the previous or the current physics."""
    import gymnasium

    import graspfom  # noqa: F401
    from assets.builder import BuildConfig
    from assets.hulls import CoacdParams
    from assets.sets import load_object_set

    kwargs = {"objects": list(REFINED), "scene_cache": False}
    if previous:
        config = BuildConfig(coacd=CoacdParams(refine_volume_ratio=None))
        kwargs["object_set"] = list(load_object_set("ycb", config).subset(list(REFINED)).objects)
        kwargs["sim_options"] = {"grip_force": 20.0}
    env = gymnasium.make("GraspFoM-Clutter-v0", **kwargs)
    env.reset(seed=seed)
    return env


def bench_calibration(seeds: int) -> None:
    from benchmarks.policies import make_policy

    print(f"== calibrated physics vs previous: pile of {', '.join(REFINED)} ({seeds} seeds) ==")
    for previous in (True, False):
        rates, attempts, parts = [], [], 0
        for seed in range(seeds):
            env = calibration_pile(previous, seed)
            sim = env.unwrapped.sim
            parts = sum(len(a.collision) for a in env.unwrapped.scene_assets)
            t0 = time.perf_counter()
            sim.step(2000)
            rates.append(2000 / (time.perf_counter() - t0))
            policy = make_policy("topdown")
            policy.reset(np.random.default_rng(seed))
            obs = env.unwrapped._observe()
            t0 = time.perf_counter()
            env.step(policy(obs).grasps.array[0])
            attempts.append(time.perf_counter() - t0)
            env.close()
        label = "previous (no refinement, 20 N)" if previous else "calibrated (refined hulls, 70 N)"
        print(f"  {label:34s} {parts:4d} hull parts  at rest {np.mean(rates):8.0f} steps/s  "
              f"one attempt {np.mean(attempts) * 1e3:7.1f} ms (execute + settle + observe)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--attempts", type=int, default=10)
    ap.add_argument("--calibration", type=int, default=0, metavar="SEEDS",
                    help="also compare the calibrated physics with the previous one over SEEDS piles")
    args = ap.parse_args()
    if args.calibration:
        bench_calibration(args.calibration)
    print("== mj_step rate, 5 objects at rest, dt 2 ms (noslip 0: transit/approach; 2: close..hold) ==")
    for robot in ("panda", "floating"):
        for noslip in (0, 2):
            for sleep in (True, False):
                rate = bench_step(robot, noslip, sleep)
                print(f"  {robot:9s} noslip {noslip} sleep {'on ' if sleep else 'off'} {rate:8.0f} steps/s  "
                      f"({1e6 / rate:6.1f} us/step, {rate * 0.002:5.1f}x real time)")
    print("== render time per frame [ms] (5-object scene, one reused context) ==")
    for w, h in ((640, 360), (1280, 720)):
        res = bench_render(w, h)
        cols = "  ".join(f"{k} {v * 1e3:6.1f}" for k, v in res.items())
        print(f"  {w}x{h}: {cols}")
    print(f"== one grasp attempt by stage [ms], mean of {args.attempts} (box in a 5-object scene) ==")
    for robot in ("panda", "floating"):
        stages, outcomes, build, slip = bench_attempts(robot, args.attempts)
        order = ["check", "ik", "pregrasp", "approach", "close", "lift", "hold", "shake", "park", "total"]
        cols = "  ".join(f"{k} {stages[k] * 1e3:6.1f}" for k in order if k in stages)
        print(f"  {robot:9s} {cols}")
        print(f"  {robot:9s} scene build+settle {build * 1e3:6.1f} ms; outcomes {sorted(set(outcomes))}; "
              f"held-box slip over 1 s hold {slip * 1e3:.4f} mm")
        per_attempt = stages["total"]
        print(f"  {robot:9s} => {60.0 / per_attempt:6.0f} attempts/min/core (execute only, no render)")


if __name__ == "__main__":
    main()
