"""The calibration table: per-object outcome counts and what explains them, as markdown, JSON and a plot.

Per object (from the singulated rows): attempts, the count of each outcome in
:data:`benchmarks.calibration.singulated.OUTCOMES`, the success rate with a Wilson 95 % interval, the
executed labels' mean μ, gravity torque about the closing axis [N m] and contact-centre offset from the
centre of mass [mm], and how the collision hulls fit the mesh (:func:`assets.fidelity.hull_fidelity`:
hull / mesh volume ratio, sampled Hausdorff distance [mm]). A pile summary (an oracle sweep's
``summary.json``) may be added below it.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from benchmarks.calibration.singulated import OUTCOMES
from benchmarks.analysis.stats import wilson_interval


def _mean(rows: Sequence[Mapping[str, Any]], key: str) -> float:
    vals = [float(r[key]) for r in rows if r.get(key) is not None and np.isfinite(float(r[key]))]
    return float(np.mean(vals)) if vals else float("nan")


def object_table(rows: Iterable[Mapping[str, Any]], fidelity: Mapping[str, Mapping[str, float]] | None = None) -> list[dict]:
    """One dict per object (in first-seen order), plus a final ``"all"`` row pooling every attempt."""
    by_obj: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by_obj.setdefault(str(r["object"]), []).append(r)
    out = []
    groups = list(by_obj.items()) + [("all", [r for rs in by_obj.values() for r in rs])]
    for name, rs in groups:
        counts = Counter(r["outcome"] for r in rs)
        attempts = sum(counts[o] for o in OUTCOMES if o != "no_grasp")
        iv = wilson_interval(counts["success"], attempts) if attempts else None
        executed = [r for r in rs if r["outcome"] != "no_grasp"]
        row = {"object": name, "attempts": attempts, **{o: counts[o] for o in OUTCOMES},
               "success_rate": counts["success"] / attempts if attempts else float("nan"),
               "success_low": iv.low if iv else float("nan"), "success_high": iv.high if iv else float("nan"),
               "tug_success_rate": (sum(r.get("tug_outcome") == "success" for r in executed) / attempts
                                    if attempts and any("tug_outcome" in r for r in executed) else float("nan")),
               "mu": _mean(executed, "mu"), "torque_nm": _mean(executed, "torque_nm"),
               "com_offset_mm": _mean(executed, "com_offset_mm"), "mass": _mean(rs, "mass")}
        fid = (fidelity or {}).get(name)
        row["volume_ratio"] = float(fid["volume_ratio"]) if fid else float("nan")
        row["hausdorff_mm"] = float(fid["hausdorff_mm"]) if fid else float("nan")
        out.append(row)
    return out


def _f(v: float, digits: int = 1) -> str:
    return "–" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def markdown_table(table: Sequence[Mapping[str, Any]]) -> str:
    """The per-object table as GitHub markdown."""
    tug = any(np.isfinite(r["tug_success_rate"]) for r in table)
    head = ["object", "attempts", "success % [95 % CI]", *(["with tug %"] if tug else []), *OUTCOMES[1:], "μ",
            "torque N·m", "COM offset mm", "hull/mesh vol", "Hausdorff mm"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table:
        name = f"**{r['object']}**" if r["object"] == "all" else r["object"]
        sr = (f"{100 * r['success_rate']:.0f} [{100 * r['success_low']:.0f}, {100 * r['success_high']:.0f}]"
              if r["attempts"] else "–")
        tug_cell = [_f(100 * r["tug_success_rate"], 0)] if tug else []
        cells = [name, str(r["attempts"]), sr, *tug_cell, *(str(r[o]) for o in OUTCOMES[1:]), _f(r["mu"], 2),
                 _f(r["torque_nm"], 3), _f(r["com_offset_mm"]), _f(r["volume_ratio"], 2), _f(r["hausdorff_mm"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def pile_markdown(summary: Mapping[str, Any], label: str) -> str:
    """One line summarising an oracle pile sweep."""
    g, d, f = summary["grasp_success_rate"], summary["declutter_rate"], summary["first_grasp_success"]
    return (f"{label}: {summary['episodes']} episodes, {summary['attempts']} attempts — GSR "
            f"{100 * g['estimate']:.1f} % [{100 * g['low']:.1f}, {100 * g['high']:.1f}], DR {100 * d['estimate']:.1f} % "
            f"[{100 * d['low']:.1f}, {100 * d['high']:.1f}], first grasp {100 * f['estimate']:.1f} %; "
            f"outcomes {summary['outcomes']}")


def plot_table(table: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Stacked bars of each object's outcomes (fractions of its attempts)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in table if r["object"] != "all" and r["attempts"]]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(rows) + 2), 4.2))
    x = np.arange(len(rows))
    bottom = np.zeros(len(rows))
    colours = ("#2e7d32", "#f9a825", "#90a4ae", "#8e24aa", "#c62828", "#1565c0", "#000000")
    for outcome, colour in zip(OUTCOMES[:-1], colours):
        frac = np.array([r[outcome] / r["attempts"] for r in rows])
        if frac.any():
            ax.bar(x, frac, bottom=bottom, color=colour, label=outcome, width=0.8)
        bottom += frac
    ax.set_xticks(x, [r["object"] for r in rows], rotation=70, ha="right", fontsize=8)
    ax.set_ylabel("fraction of attempts")
    ax.set_ylim(0, 1)
    ax.axhline(0.85, color="k", lw=0.8, ls="--")
    ax.legend(fontsize=7, ncol=4, loc="lower left")
    ax.set_title("oracle, singulated objects")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_calibration(out: str | Path, rows: Sequence[Mapping[str, Any]],
                      fidelity: Mapping[str, Mapping[str, float]] | None = None,
                      piles: Mapping[str, Mapping[str, Any]] | None = None, title: str = "Calibration") -> Path:
    """Writes ``calibration.md``, ``calibration.json`` and ``calibration.png`` into ``out``; returns the md path."""
    out = Path(out)
    table = object_table(rows, fidelity)
    plot_table(table, out / "calibration.png")
    doc = {"objects": table, "piles": dict(piles or {})}
    (out / "calibration.json").write_text(json.dumps(doc, indent=2, default=float))
    parts = [f"# {title}", "", "How far a perfect policy (the oracle) gets here, object by object.", "",
             markdown_table(table), "", "![outcomes](calibration.png)"]
    for label, summary in (piles or {}).items():
        parts += ["", pile_markdown(summary, label)]
    md = out / "calibration.md"
    md.write_text("\n".join(parts) + "\n")
    return md
