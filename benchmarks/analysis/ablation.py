"""The ablation table: variants of one policy judged by physical success against its default, on paired
protocol runs (``graspfom-bench ablation-table ROOT``; ``graspfom-bench ablate --protocol ...`` writes ROOT).

ROOT holds one folder per protocol and in it one run folder per variant, the default named ``base``
(``ROOT/pile-seen-v2/base``, ``ROOT/pile-seen-v2/N_ref=2``, ...; variant names as
:func:`benchmarks.cli.variant_name` gives them). Per protocol and variant the table gives first-grasp success
and its paired difference from the base over the episodes both ran (paired bootstrap 95 % interval, McNemar's
exact p), the paired difference of the per-episode cleared fraction (bootstrap 95 %), GSR with its Wilson
interval, and the offline metrics on the loop's own observations (mean AP of the ranked lists, Chamfer-L1,
F1@10 mm, normal consistency). A variant is "better" or "worse" on a measure only where that paired interval
excludes zero — for first grasps also McNemar's p < 0.05 — over at least :data:`MIN_PAIRED` episodes; otherwise
"no difference shown". For the GraspFoM policy the paper's numbers for the same setting (its Table
"Ablation study", GraspNet-1B offline, not physics) stand beside them for reference.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from benchmarks.analysis.report import format_interval, load_run
from benchmarks.analysis.summary import compare_runs, summarize

#: The default variant's folder name (the run with no override).
BASE = "base"
_NUMBER = re.compile(r"(\d+(?:\.\d+)?)")
#: Fewest paired episodes for a verdict (a bootstrap of a handful of episodes is degenerate).
MIN_PAIRED = 30
#: McNemar's exact p below which a first-grasp difference counts.
ALPHA = 0.05

#: The paper's ablation table (seen / similar / novel GraspNet-1B AP; for the reconstruction update CD mm /
#: F1 / NC), keyed by the variant's override as this project spells it; a checkpoint variant is looked up by
#: its folder (``checkpoint=K=4`` for ``runs/train/K=4/model.pt``). Reference values, not measurements.
PAPER = {
    BASE: "AP 78.87 / 73.34 / 54.32; CD 2.74, F1 96.08, NC 87.18",
    "K=4": "AP 75.12 / 68.45 / 48.60",
    "K=12": "AP 77.05 / 71.12 / 51.95",
    "T_max=40": "AP 74.58 / 67.90 / 47.85",
    "T_max=60": "AP 77.40 / 71.85 / 52.10",
    "N_ref=2": "AP 73.20 / 65.50 / 45.10",
    "N_ref=6": "AP 77.65 / 72.05 / 52.80",
    "updater=off": "CD 3.58, F1 91.25, NC 80.45",
}


@dataclass(frozen=True)
class VariantResult:
    """One variant on one protocol, against the base on the episodes both ran.

    Attributes:
        protocol, variant: the folder names.
        policy: the run's policy name.
        summary: :func:`benchmarks.analysis.summary.summarize` of the variant's run.
        comparison: :func:`benchmarks.analysis.summary.compare_runs` (base = A, variant = B), None for the base.
    """

    protocol: str
    variant: str
    policy: str
    summary: dict
    comparison: dict | None

    @property
    def verdict(self) -> str:
        """"better" / "worse" per measure that differs (module docstring), else "no difference shown"."""
        if self.comparison is None:
            return "default"
        n = self.comparison["paired_episodes"]
        if n < MIN_PAIRED:
            return f"too few paired episodes ({n} < {MIN_PAIRED})"
        words = []
        first = self.comparison["first_grasp"]
        measures = [("cleared", self.comparison["declutter_difference"])]
        if first["p_value_mcnemar"] < ALPHA:
            measures.insert(0, ("first grasp", first["difference"]))
        # compare_runs gives A − B = base − variant: a positive interval means the variant is worse.
        for name, iv in measures:
            if iv["low"] > 0:
                words.append(f"worse ({name})")
            elif iv["high"] < 0:
                words.append(f"better ({name})")
        return ", ".join(words) or "no difference shown"


def _natural_key(name: str) -> tuple:
    """Sort key reading the numbers in a name as numbers: ``K=4`` before ``K=12``, ``N_ref=2`` before ``N_ref=6``."""
    return tuple((0, float(part), "") if _NUMBER.fullmatch(part) else (1, 0.0, part)
                 for part in _NUMBER.split(name) if part)


def _variant_dirs(protocol_dir: Path) -> list[Path]:
    """The run folders of one protocol: the base first, then the variants in natural order."""
    runs = [p for p in protocol_dir.iterdir() if (p / "episodes.jsonl").exists()]
    return sorted(runs, key=lambda p: (p.name != BASE, _natural_key(p.name)))


def ablation_results(root: str | Path) -> list[VariantResult]:
    """Every variant of every protocol under ``root`` (module docstring): protocols in their defined order, the
    base first in each.

    Raises:
        FileNotFoundError: ``root`` holds no protocol folder with run folders, or one lacks ``base``.
    """
    from benchmarks.run.protocols import PROTOCOLS

    root = Path(root)
    order = {name: i for i, name in enumerate(PROTOCOLS)}  # the protocols' own order, then any other name
    found = {p: _variant_dirs(p) for p in root.iterdir() if p.is_dir()} if root.is_dir() else {}
    protocols = sorted((p for p, dirs in found.items() if dirs), key=lambda p: (order.get(p.name, len(order)), p.name))
    if not protocols:
        raise FileNotFoundError(f"{root}: no <protocol>/<variant>/ run folders (write them with "
                                "graspfom-bench ablate --protocol NAME ...)")
    results = []
    for proto in protocols:
        dirs = found[proto]
        if dirs[0].name != BASE:
            raise FileNotFoundError(f"{proto}: no default run {BASE!r} to compare against "
                                    f"(found {[d.name for d in dirs]})")
        ref = load_run(dirs[0])
        for d in dirs:
            run = ref if d == dirs[0] else load_run(d)
            s = summarize(run.attempts, run.episodes, np.random.default_rng(0))
            c = None if run is ref else compare_runs(ref.attempts, ref.episodes, run.attempts, run.episodes,
                                                     np.random.default_rng(0))
            results.append(VariantResult(proto.name, d.name, str(run.config.get("policy", "")), s, c))
    return results


def paper_value(variant: str) -> str:
    """The paper's figures for ``variant`` (:data:`PAPER`), "–" when it has none."""
    return PAPER.get(variant.removeprefix("checkpoint="), "–")


def _signed(iv: dict) -> str:
    """−(base − variant) as variant − base, in points: ``+2.0 [−1.0, +5.0]``."""
    return f"{-100 * iv['estimate']:+.1f} [{-100 * iv['high']:+.1f}, {-100 * iv['low']:+.1f}]"


def ablation_table(results: Sequence[VariantResult]) -> str:
    """The markdown table of :func:`ablation_results` (one row per protocol and variant)."""
    head = ("| protocol | variant | episodes | first grasp % | Δ first grasp (pts) | McNemar p | Δ cleared (pts) "
            "| GSR % | AP | CD mm | F1 | NC | verdict | paper (GraspNet-1B, offline) |")
    lines = [head, "|---" * (head.count("|") - 1) + "|"]
    for r in results:
        s, c = r.summary, r.comparison
        if c is None:
            delta = p = cleared = "–"
        else:
            fg = c["first_grasp"]
            delta = f"{_signed(fg['difference'])} ({fg['b_only']} vs {fg['a_only']})"
            p = f"{fg['p_value_mcnemar']:.3f}"
            cleared = _signed(c["declutter_difference"])
        lines.append(
            f"| {r.protocol} | {r.variant} | {s['episodes']} | {format_interval(s['first_grasp_success'])} | {delta} "
            f"| {p} | {cleared} | {format_interval(s['grasp_success_rate'])} | {format_interval(s.get('ap'), 100, 1)} "
            f"| {format_interval(s.get('cd_mm'), 1, 2)} | {format_interval(s.get('f1'), 1, 1)} "
            f"| {format_interval(s.get('nc'), 1, 1)} | {r.verdict} "
            f"| {paper_value(r.variant) if r.policy == 'graspfom' else '–'} |")
    return "\n".join(lines)


def write_ablation_table(root: str | Path, out: str | Path | None = None) -> Path:
    """Writes :func:`ablation_table` of ``root`` to ``out`` (default ``ROOT/ablation.md``); returns the path."""
    text = ablation_table(ablation_results(root))
    path = Path(out) if out is not None else Path(root) / "ablation.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text + "\n")
    return path
