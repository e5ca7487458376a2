"""``report.md`` with tables and PNG plots for one or more run folders (reads rows only)."""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.run.records import read_jsonl  # noqa: E402
from benchmarks.run.rows import AttemptRow, EpisodeRow, attempt_rows, episode_rows  # noqa: E402
from benchmarks.analysis.ap_success import ap_success_section
from benchmarks.analysis.summary import (COLLISION_KINDS, collision_kind, memory_trend, per_object,  # noqa: E402
                                         summarize)

OUTCOME_ORDER = ("success", "multiple", "empty", "slipped", "collision", "unreachable", "invalid")


def run_labels(paths: Sequence[str | Path]) -> list[str]:
    """A short distinct label per run folder: its name, with as many parent folders as it takes to tell
    runs with the same name apart (``sleep_on/topdown`` vs ``sleep_off/topdown``)."""
    parts = [Path(p).resolve().parts for p in paths]
    depth = 1
    while depth < max(len(p) for p in parts):
        labels = ["/".join(p[-depth:]) for p in parts]
        if len(set(labels)) == len(labels):
            return labels
        depth += 1
    return ["/".join(p) for p in parts]


@dataclass(frozen=True)
class LoadedRun:
    """The rows of one run folder. Attributes: label (see :func:`run_labels`), attempts, episodes, config
    (the sweep's config as stored in ``config.json``)."""

    label: str
    attempts: list[AttemptRow]
    episodes: list[EpisodeRow]
    config: dict[str, Any]


def load_runs(paths: Sequence[str | Path]) -> list[LoadedRun]:
    """:func:`load_run` of each folder, labelled by :func:`run_labels`."""
    return [dataclasses.replace(load_run(p), label=label) for label, p in zip(run_labels(paths), paths)]


def load_run(path: str | Path) -> LoadedRun:
    """The rows of a run folder, labelled by its name; raises naming a folder that is not a run."""
    path = Path(path)
    cfg_path = path / "config.json"
    if not cfg_path.exists():
        raise FileNotFoundError(f"{path} is not a run folder (no config.json); run `graspfom-bench sweep` first")
    cfg = json.loads(cfg_path.read_text())["config"]
    return LoadedRun(path.name, attempt_rows(read_jsonl(path / "attempts.jsonl")),
                     episode_rows(read_jsonl(path / "episodes.jsonl")), cfg)


def format_interval(iv: dict | None, scale: float = 100.0, digits: int = 1) -> str:
    """``estimate [low, high]`` of an interval dict, each times ``scale``; ``–`` when there is none."""
    if not iv or iv.get("estimate") is None or not np.isfinite(iv["estimate"]):
        return "–"
    return f"{iv['estimate'] * scale:.{digits}f} [{iv['low'] * scale:.{digits}f}, {iv['high'] * scale:.{digits}f}]"


def summary_table(labels: Sequence[str], summaries: Sequence[dict]) -> str:
    """Markdown table: one row per run."""
    head = "| run | episodes | attempts | GSR % [95 % CI] | DR % [95 % CI] | first-grasp % | AP | CD mm | F1 | NC |"
    lines = [head, "|---" * (head.count("|") - 1) + "|"]
    for label, s in zip(labels, summaries):
        lines.append(
            f"| {label} | {s['episodes']} | {s['attempts']} | {format_interval(s['grasp_success_rate'])} | "
            f"{format_interval(s['declutter_rate'])} | {format_interval(s['first_grasp_success'])} | "
            f"{format_interval(s.get('ap'), 100, 1)} | {format_interval(s.get('cd_mm'), 1, 2)} | {format_interval(s.get('f1'), 1, 1)} | "
            f"{format_interval(s.get('nc'), 1, 1)} |"
        )
    return "\n".join(lines)


def _plot_success(labels, summaries, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(labels) + 2), 3.5))
    x = np.arange(len(labels))
    for off, key, name in ((-0.2, "grasp_success_rate", "GSR"), (0.2, "declutter_rate", "DR")):
        est = np.array([s[key]["estimate"] for s in summaries], dtype=float) * 100
        lo = np.array([s[key]["low"] for s in summaries]) * 100
        hi = np.array([s[key]["high"] for s in summaries]) * 100
        ax.bar(x + off, np.nan_to_num(est), width=0.4, label=name,
               yerr=[np.nan_to_num(est - lo), np.nan_to_num(hi - est)], capsize=3)
    ax.set_xticks(x, labels, rotation=20, ha="right")
    ax.set_ylabel("% (Wilson 95 % CI)")
    ax.set_ylim(0, 100)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_outcomes(labels, summaries, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(labels) + 2), 3.5))
    bottom = np.zeros(len(labels))
    for outcome in OUTCOME_ORDER:
        counts = np.array([s["outcomes"].get(outcome, 0) / max(s["attempts"], 1) * 100 for s in summaries])
        ax.bar(labels, counts, bottom=bottom, label=outcome)
        bottom += counts
    ax.set_ylabel("% of attempts")
    ax.tick_params(axis="x", rotation=20)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


#: Short outcome names for the per-object table.
_SHORT = {"multiple": "mult", "empty": "empty", "slipped": "slip", "collision": "coll", "unreachable": "unreach",
          "invalid": "inval"}


def per_object_section(labels: Sequence[str], tables: Sequence[dict[str, dict[str, Any]]]) -> list[str]:
    """The report's per-object lines: for each object (the first run's most failed first), each run's lifted /
    attempts aimed at it and its failures by outcome; none when no run names its objects."""
    if not any(tables):
        return []
    names = list(dict.fromkeys(name for t in tables for name in t))
    lines = ["", "## Per object", "",
             "Attempts by the object each grasp aimed at (the one nearest the grasp centre before the hand moved): "
             "lifted / attempts, then the failures by outcome.", "",
             "| object | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
    for name in names:
        cells = []
        for t in tables:
            row = t.get(name)
            if row is None:
                cells.append("–")
                continue
            fails = ", ".join(f"{_SHORT.get(o, o)} {n}" for o, n in row["outcomes"].items() if o != "success")
            cells.append(f"{row['successes']}/{row['attempts']}" + (f" ({fails})" if fails else ""))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def write_report(run_dirs: Sequence[str | Path], out: str | Path, videos: Sequence[Path] = ()) -> Path:
    """Writes ``out/report.md`` and its PNGs; returns the report path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    loaded = load_runs(run_dirs)
    labels = [run.label for run in loaded]
    summaries = [summarize(run.attempts, run.episodes, np.random.default_rng(0)) for run in loaded]
    _plot_success(labels, summaries, out / "success.png")
    _plot_outcomes(labels, summaries, out / "outcomes.png")
    ap_lines = ap_success_section(labels, [run.attempts for run in loaded], out / "ap_vs_success.png",
                                  np.random.default_rng(0))
    lines = ["# GraspFoM-Bench report", "", summary_table(labels, summaries), "",
             "GSR = successful attempts / attempts; DR = objects cleared / objects (pooled, VGN/GIGA);",
             "intervals are Wilson 95 % (rates) and bootstrap 95 % (means).", "",
             "![success](success.png)", "", "## Failure reasons", "", "![outcomes](outcomes.png)", ""]
    lines += ["| run | " + " | ".join(OUTCOME_ORDER) + " |", "|---" * (len(OUTCOME_ORDER) + 1) + "|"]
    for label, s in zip(labels, summaries):
        lines.append(f"| {label} | " + " | ".join(str(s["outcomes"].get(o, 0)) for o in OUTCOME_ORDER) + " |")
    kinds = [Counter(collision_kind(a.reason) for a in run.attempts if a.outcome == "collision") for run in loaded]
    if any(kinds):
        lines += ["", "What the robot pressed on in each `collision` (its largest contact, from the reasons):", "",
                  "| run | " + " | ".join(COLLISION_KINDS) + " |", "|---" * (len(COLLISION_KINDS) + 1) + "|"]
        lines += [f"| {label} | " + " | ".join(str(k.get(c, 0)) for c in COLLISION_KINDS) + " |"
                  for label, k in zip(labels, kinds)]
    lines += per_object_section(labels, [per_object(run.attempts) for run in loaded])
    if ap_lines:
        lines += ["", "## Does offline AP predict a lift?", "",
                  "Each attempt's observation: the AP of the policy's ranked list against whether its top grasp "
                  "lifted (logistic fit, Spearman's ρ with a bootstrap interval; benchmarks.analysis.ap_success).",
                  ""] + ap_lines
    lines += ["", "## Time per attempt stage (s, mean)", ""]
    stages = sorted({k for s in summaries for k in s["time_s"]})
    if stages:
        lines += ["| run | " + " | ".join(stages) + " |", "|---" * (len(stages) + 1) + "|"]
        for label, s in zip(labels, summaries):
            lines.append(f"| {label} | " + " | ".join(f"{s['time_s'].get(k, float('nan')):.3f}" for k in stages) + " |")
    mem = [(run.label, m) for run in loaded for m in memory_trend(run.episodes)]
    if mem:
        lines += ["", "## Worker memory (resident, MiB)", "",
                  "Growth is fitted over each worker's second half of episodes (the first half fills the "
                  "per-object caches).", "",
                  "| run | pid | episodes | first | half-way | last | max | growth per 100 episodes |",
                  "|---" * 8 + "|"]
        lines += [f"| {label} | {m['pid']} | {m['episodes']} | {m['first_mb']:.0f} | {m['half_mb']:.0f} | "
                  f"{m['last_mb']:.0f} | {m['max_mb']:.0f} | {m['slope_mb_per_100']:+.1f} |" for label, m in mem]
    if videos:
        lines += ["", "## Videos", ""] + [f"- [{Path(v).name}]({Path(v).relative_to(out)})" for v in videos]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
