"""The standard results table of protocol runs (``graspfom-bench leaderboard DIR...``).

One row per run folder: the policy, the protocol (from ``protocol.json``; "(N of M episodes, unofficial)"
when it was shortened), GSR, DR and first-grasp success with Wilson 95 % intervals, the mean offline AP and
reconstruction metrics with bootstrap intervals, and attempts per minute of worker time (attempts over the
summed ``t_episode`` of its episodes: what one worker process delivers, whatever the worker count).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np

from benchmarks.analysis.report import format_interval, load_runs
from benchmarks.analysis.summary import summarize


def _protocol_cell(path: Path) -> str:
    stamp = path / "protocol.json"
    if not stamp.exists():
        return "–"
    p = json.loads(stamp.read_text())
    if p.get("official"):
        return p["protocol"]
    return f"{p['protocol']} ({p['episodes']} of {p['protocol_episodes']} episodes, unofficial)"


def leaderboard(paths: Sequence[str | Path]) -> str:
    """The markdown table of the run folders ``paths`` (module docstring)."""
    runs = load_runs(paths)
    head = ("| policy | protocol | episodes | attempts | GSR % | DR % | first grasp % | AP | CD mm | F1 | NC "
            "| attempts/min/worker |")
    lines = [head, "|---" * (head.count("|") - 1) + "|"]
    for path, run in zip(paths, runs):
        s = summarize(run.attempts, run.episodes, np.random.default_rng(0))
        busy = sum(e.t_episode or 0.0 for e in run.episodes)
        rate = f"{60.0 * s['attempts'] / busy:.1f}" if busy > 0 else "–"
        lines.append(
            f"| {run.config.get('policy', run.label)} | {_protocol_cell(Path(path))} | {s['episodes']} | "
            f"{s['attempts']} | {format_interval(s['grasp_success_rate'])} | {format_interval(s['declutter_rate'])} | "
            f"{format_interval(s['first_grasp_success'])} | {format_interval(s.get('ap'), 100, 1)} | {format_interval(s.get('cd_mm'), 1, 2)} | "
            f"{format_interval(s.get('f1'), 1, 1)} | {format_interval(s.get('nc'), 1, 1)} | {rate} |")
    return "\n".join(lines)
