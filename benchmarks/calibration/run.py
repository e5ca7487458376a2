"""One calibration run: singulated trials, hull fidelity, optional oracle piles, then the table.

    run_calibration(CalibrationConfig(robot="floating", poses=5), "runs/calib", piles=20)

Writes into ``out``: ``objects/<name>.jsonl`` (trial rows), ``fidelity.json`` (per object, from
:func:`assets.fidelity.hull_fidelity` with a fixed seed), ``piles/`` (an oracle sweep of
``GraspFoM-Clutter-v0`` with the same robot and sim options, when ``piles`` > 0) and
``calibration.md`` / ``.json`` / ``.png``. Everything resumes: finished objects, fidelity entries and pile
episodes are kept.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from benchmarks.calibration.singulated import CalibrationConfig, run_singulated
from benchmarks.calibration.table import write_calibration

FIDELITY_SEED = 0
FIDELITY_SAMPLES = 3000


def object_fidelity(cfg: CalibrationConfig, names: list[str], path: Path) -> dict[str, dict[str, float]]:
    """Hull-vs-mesh figures of ``names`` (cached in ``path``)."""
    from assets.fidelity import hull_fidelity
    from envs.objects import resolve_object_set

    known = json.loads(path.read_text()) if path.exists() else {}
    pool = resolve_object_set(cfg.object_set)
    for name in names:
        if name not in known:
            asset = pool.get(name)
            fid = hull_fidelity(name, asset.visual, asset.collision, np.random.default_rng(FIDELITY_SEED),
                                samples=FIDELITY_SAMPLES)
            known[name] = {k: v for k, v in dataclasses.asdict(fid).items() if k != "name"}
            path.write_text(json.dumps(known, indent=1, sort_keys=True))
    return {n: known[n] for n in names}


def run_calibration(cfg: CalibrationConfig, out: str | Path, piles: int = 0, workers: int = 2,
                    progress: Callable[[str], None] | None = None) -> Path:
    """Runs (or resumes) a calibration into ``out``; returns the markdown file."""
    out = Path(out)
    rows = run_singulated(cfg, out, workers=workers, progress=progress)
    names = list(dict.fromkeys(r["object"] for r in rows))
    fidelity = object_fidelity(cfg, names, out / "fidelity.json")
    pile_summaries: dict[str, Any] = {}
    if piles > 0:
        from benchmarks.run.sweep import SweepConfig, run_sweep

        env_kwargs = {"object_set": cfg.object_set, "robot": cfg.robot, "sim_options": dict(cfg.sim_options)}
        sweep = SweepConfig(env_id="GraspFoM-Clutter-v0", env_kwargs=env_kwargs, policy="oracle",
                            policy_overrides=dict(cfg.oracle), episodes=piles, seed=cfg.seed, metrics=False)
        pile_summaries[f"piles ({cfg.robot}, oracle, {piles} episodes of GraspFoM-Clutter-v0)"] = run_sweep(
            sweep, out / "piles", workers=workers)
    title = f"Calibration: {cfg.object_set}, {cfg.robot}, {cfg.poses} poses x {cfg.grasps} grasps"
    if cfg.sim_options:
        title += f", sim_options {json.dumps(cfg.sim_options, sort_keys=True)}"
    return write_calibration(out, rows, fidelity, pile_summaries, title=title)
