"""Fitting and validating :class:`graspfom.grasp.reach.ReachModel` against the project's real IK.

    python -m benchmarks.calibration.reach_fit --samples 3000 --out runs/reach/ik.npz      # collect + fit
    python -m benchmarks.calibration.reach_fit --out runs/reach/ik.npz --fit-only

Grasps are drawn where objects lie (tcp within ``--half`` m of the workspace centre in x and y, 0–0.25 m
high), with approaches spread evenly in angle from straight down to ``--max-tilt-deg``, any azimuth and
roll, depths 1–4 cm; each is judged by :meth:`sim.Simulator.precheck` (an empty scene, the Panda, default
``SimConfig``: the IK of every waypoint, both gripper flips). Grasps the simulator refuses for the hand
below the table top are left out of the fit (the exact table-plane test covers them). The samples are saved
(resumable: a rerun adds samples up to ``--samples``); the fit is an L2-regularised logistic regression by
Newton's method on the even samples, validated on the odd ones. It prints the weights as
``REACH_MODEL`` source, the validation accuracy and AUC, how a 50° tilt cut does on the same samples, and
the hard limit: the largest wrist distance among reached samples plus ``--hard-margin``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from graspfom.grasp import GraspGroup, look_rotation
from graspfom.grasp.reach import FEATURES, ReachModel, reach_features

#: Reason codes stored per sample.
REACHED, IK_FAILED, BELOW_TABLE = 0, 1, 2


def sample_grasps(n: int, rng: np.random.Generator, half: float, max_tilt_deg: float) -> GraspGroup:
    """``n`` world-frame grasps as the module docstring describes."""
    tilt = np.deg2rad(rng.uniform(0.0, max_tilt_deg, n))
    az = rng.uniform(0.0, 2 * np.pi, n)
    a = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)], axis=1)
    R = np.stack([look_rotation(ai, rng.normal(size=3)) for ai in a])
    depth = rng.uniform(0.01, 0.04, n)
    tcp = np.stack([rng.uniform(-half, half, n), rng.uniform(-half, half, n), rng.uniform(0.0, 0.25, n)], axis=1)
    return GraspGroup.from_poses(R, tcp - depth[:, None] * a, np.full(n, 0.05), depths=depth)


def collect(path: Path, samples: int, seed: int, half: float, max_tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(rows (N, 17) world frame, codes (N,)) of the samples in ``path``, adding to them up to ``samples``."""
    from sim import Simulator, SimConfig

    rows, codes = np.zeros((0, 17)), np.zeros(0, dtype=np.int64)
    if path.exists():
        with np.load(path) as f:
            rows, codes = f["rows"], f["codes"]
    missing = samples - len(rows)
    if missing <= 0:
        return rows, codes
    grasps = sample_grasps(samples, np.random.default_rng(seed), half, max_tilt_deg)[len(rows):]
    sim = Simulator([], [], SimConfig())
    done, t0 = 0, time.perf_counter()
    try:
        for i in range(len(grasps)):
            res = sim.precheck(grasps.array[i], np.eye(4))
            code = REACHED if res is None else BELOW_TABLE if "below the table" in res.reason else IK_FAILED
            codes = np.append(codes, code)
            if (i + 1) % 200 == 0 or i + 1 == len(grasps):
                rows = np.concatenate([rows, grasps.array[done : i + 1]])
                done = i + 1
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_name(path.stem + ".tmp.npz")
                np.savez(tmp, rows=rows, codes=codes)
                tmp.replace(path)
                print(f"{len(rows)} samples, {(time.perf_counter() - t0) / (i + 1):.3f} s per IK check", flush=True)
    finally:
        sim.close()
    return rows, codes


def fit_logistic(X: np.ndarray, y: np.ndarray, l2: float = 1e-3, iters: int = 50) -> np.ndarray:
    """Weights (bias first) of an L2-regularised logistic regression on standardised features (Newton)."""
    mu, sd = X.mean(0), X.std(0) + 1e-9
    Z = np.concatenate([np.ones((len(X), 1)), (X - mu) / sd], axis=1)
    w = np.zeros(Z.shape[1])
    reg = l2 * len(X) * np.eye(Z.shape[1])
    reg[0, 0] = 0.0
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-np.clip(Z @ w, -50, 50)))
        H = Z.T @ (Z * (p * (1 - p))[:, None]) + reg
        step = np.linalg.solve(H, Z.T @ (p - y) + reg @ w)
        w -= step
        if np.abs(step).max() < 1e-8:
            break
    weights = w[1:] / sd
    return np.concatenate([[w[0] - np.sum(weights * mu)], weights])


def auc(score: np.ndarray, y: np.ndarray) -> float:
    """Area under the ROC curve (rank statistic)."""
    order = np.argsort(score)
    ranks = np.empty(len(score))
    ranks[order] = np.arange(1, len(score) + 1)
    pos = y.astype(bool)
    n_pos, n_neg = pos.sum(), (~pos).sum()
    return float((ranks[pos].sum() - n_pos * (n_pos + 1) / 2) / max(n_pos * n_neg, 1))


def fit_and_report(rows: np.ndarray, codes: np.ndarray, hard_margin: float) -> ReachModel:
    keep = codes != BELOW_TABLE
    grasps = GraspGroup(rows[keep])
    y = (codes[keep] == REACHED).astype(np.float64)
    model0 = ReachModel(0.0, (0.0,) * len(FEATURES), np.inf)
    X = reach_features(grasps.tcp_poses(), model0.pregrasp, model0.lift)
    train, val = np.arange(len(y)) % 2 == 0, np.arange(len(y)) % 2 == 1
    w = fit_logistic(X[train], y[train])
    hard = float(X[y > 0, 0].max() + hard_margin)
    model = ReachModel(float(w[0]), tuple(float(v) for v in w[1:]), hard)
    p = model.probability(grasps)
    down = -grasps.approaches[:, 2]
    tilt_ok = down >= np.cos(np.deg2rad(50.0))
    print(f"{len(rows)} samples: {int(y.sum())} reached, {int((y == 0).sum())} IK failures, "
          f"{int((codes == BELOW_TABLE).sum())} below the table (left out)")
    print(f"validation ({int(val.sum())}): accuracy {np.mean((p[val] > 0.5) == (y[val] > 0)):.3f}, AUC "
          f"{auc(p[val], y[val]):.3f}; 50 deg tilt cut: accuracy {np.mean(tilt_ok[val] == (y[val] > 0)):.3f}, "
          f"keeps {tilt_ok[val & (y > 0)].mean():.3f} of the reachable, lets through "
          f"{tilt_ok[val & (y == 0)].mean():.3f} of the unreachable")
    cut = model.certainly_unreachable(grasps)
    print(f"hard limit {hard:.3f} m: cuts {int(cut.sum())} samples, {int((cut & (y > 0)).sum())} of them reached")
    for lo, hi in ((0.0, 0.1), (0.1, 0.5), (0.5, 0.9), (0.9, 1.01)):
        sel = val & (p >= lo) & (p < hi)
        if sel.any():
            print(f"  P in [{lo:.1f}, {hi:.1f}): {int(sel.sum())} samples, reached {y[sel].mean():.3f}")
    print("REACH_MODEL = ReachModel(bias=%r, weights=(%s), max_wrist_distance=%.3f)"
          % (round(model.bias, 4), ", ".join(repr(round(v, 4)) for v in model.weights), hard))
    return model


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.calibration.reach_fit",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, help="samples file (.npz); reused and extended")
    parser.add_argument("--samples", type=int, default=3000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--half", type=float, default=0.25, help="half side of the sampled square [m]")
    parser.add_argument("--max-tilt-deg", type=float, default=95.0)
    parser.add_argument("--hard-margin", type=float, default=0.03, help="added to the largest reached distance [m]")
    parser.add_argument("--fit-only", action="store_true")
    args = parser.parse_args(argv)
    path = Path(args.out)
    if args.fit_only:
        with np.load(path) as f:
            rows, codes = f["rows"], f["codes"]
    else:
        rows, codes = collect(path, args.samples, args.seed, args.half, args.max_tilt_deg)
    fit_and_report(rows, codes, args.hard_margin)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
