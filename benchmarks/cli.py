"""``graspfom-bench``: sweep, ablate, compare, report, export scenes, and GraspNet-1B AP of a dump folder.

    graspfom-bench sweep --env GraspFoM-Clutter-v0 --policy topdown --episodes 20 --workers 2 --out runs/td
    graspfom-bench ablate --policy graspfom --grid K=4,8,12 updater=on,off --episodes 50 --out runs/abl
    graspfom-bench ablate --policy graspfom --protocol pile-seen-v2 --variant N_ref=2 --variant updater=off --out runs/abl
    graspfom-bench ablation-table runs/abl
    graspfom-bench compare runs/A runs/B
    graspfom-bench report runs/A runs/B --out runs/report
    graspfom-bench eval-graspnet --root /data/graspnet --dump dump/ --camera realsense --split test_seen
    graspfom-bench calibrate --object-set ycb --robot floating --poses 5 --grasps 3 --piles 20 --out runs/calib
    graspfom-bench export --env GraspFoM-Clutter-v0 --episodes 20 --seed 0 --out runs/export

``eval-graspnet`` (also installed as ``graspfom-eval-graspnet``) prints AP, AP_0.8 and AP_0.4 (×100, as
papers report) per split of the evaluated scenes and over all of them; ``--json`` prints one JSON object
``{"AP": …, "AP0.8": …, "AP0.4": …}`` (×100) for the scenes evaluated, on stdout. Its progress bar goes
to stderr. ``export`` writes the first observation of episodes 0..N−1 of a seed as a GraspNet-1B-layout
dataset (:mod:`benchmarks.export`) that ``eval-graspnet --root OUT --scenes 0-<N-1> --images 1`` scores.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspfom.overrides import parse_overrides

DEFAULT_ENV = "GraspFoM-Clutter-v0"


def _env_kwargs(items: list[str]) -> dict[str, Any]:
    """``--env-kwarg num_objects=3`` values parsed as JSON when possible (numbers, lists, null)."""
    out = {}
    for key, value in parse_overrides(items).items():
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", default=None, help=f"registered env id (default {DEFAULT_ENV})")
    p.add_argument("--preset", default=None, help="protocol preset (benchmarks.run.presets): vgn-pile, vgn-packed")
    p.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE", help="gymnasium.make kwarg")
    p.add_argument("--policy", default="graspfom", help="policy name (see benchmarks.policies.POLICIES)")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--backend", choices=["local", "ray"], default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (with --backend ray), e.g. auto")
    p.add_argument("--attempt-timeout", type=float, default=300.0, help="seconds before a silent worker is killed")
    p.add_argument("--no-metrics", action="store_true", help="skip offline AP / reconstruction metrics")
    p.add_argument("--report", action="store_true", help="also write report.md into the run folder")
    p.add_argument("--no-scene-cache", action="store_true",
                   help="settle every scene instead of restoring settled scenes from the cache (same rows)")


def _sweep(args: argparse.Namespace, overrides: dict[str, str], out: Path) -> dict[str, Any]:
    from benchmarks.run.sweep import SweepConfig, run_sweep

    env_id, env_kwargs = args.env or DEFAULT_ENV, {}
    if args.preset:
        from benchmarks.run.presets import preset

        p = preset(args.preset)
        if args.env and args.env != p["env_id"]:
            raise ValueError(f"--env {args.env} contradicts --preset {args.preset} (which uses {p['env_id']})")
        env_id, env_kwargs = p["env_id"], p["env_kwargs"]
    env_kwargs.update(_env_kwargs(args.env_kwarg))
    if args.no_scene_cache:
        env_kwargs["scene_cache"] = False
    cfg = SweepConfig(env_id=env_id, env_kwargs=env_kwargs, policy=args.policy,
                      policy_overrides=overrides, episodes=args.episodes, seed=args.seed,
                      metrics=not args.no_metrics)
    summary = run_sweep(cfg, out, workers=args.workers, backend=args.backend, address=args.address,
                        attempt_timeout_s=args.attempt_timeout)
    if args.report:
        from benchmarks.analysis.report import write_report

        write_report([out], out)
    return summary


def _print_summary(name: str, s: dict[str, Any]) -> None:
    g, d = s["grasp_success_rate"], s["declutter_rate"]
    print(f"{name}: {s['episodes']} episodes, {s['attempts']} attempts | "
          f"GSR {100 * g['estimate']:.1f}% [{100 * g['low']:.1f}, {100 * g['high']:.1f}] | "
          f"DR {100 * d['estimate']:.1f}% [{100 * d['low']:.1f}, {100 * d['high']:.1f}] | outcomes {s['outcomes']}")


def cmd_sweep(args: argparse.Namespace) -> int:
    summary = _sweep(args, parse_overrides(args.override), Path(args.out))
    _print_summary(Path(args.out).name, summary)
    return 0


def variant_name(values: dict[str, str]) -> str:
    """The run folder of one ablation variant: ``N_ref=2_updater=off``; a checkpoint is named after its
    folder (``checkpoint=runs/K4/model.pt`` → ``checkpoint=K4``); no override → ``base``."""
    parts = [f"{k}={Path(v).parent.name or v}" if k == "checkpoint" else f"{k}={v}" for k, v in values.items()]
    return "_".join(parts) or "base"


def _ablation_variants(args: argparse.Namespace) -> list[dict[str, str]]:
    """The variants' own overrides: the ``--grid`` product, or the default (no override) then each ``--variant``."""
    if args.grid and args.variant:
        raise ValueError("ablate takes --grid (every combination) or --variant (one change at a time), not both")
    if args.grid:
        grid = {k: v.split(",") for k, v in parse_overrides(args.grid).items()}
        return [dict(zip(grid, values)) for values in itertools.product(*grid.values())]
    if not args.variant:
        raise ValueError("ablate needs --grid KEY=V1,V2 ... or --variant KEY=VALUE [KEY=VALUE ...] (repeatable)")
    return [{}] + [parse_overrides(items) for items in args.variant]


def cmd_ablate(args: argparse.Namespace) -> int:
    """Paired runs of policy variants: sweeps into ``OUT/<variant>`` (then report.md), or with ``--protocol``
    the named protocols into ``OUT/<protocol>/<variant>`` (then the ablation table, ``OUT/ablation.md``)."""
    base = parse_overrides(args.override)
    variants = _ablation_variants(args)
    if args.protocol:
        from benchmarks.analysis.ablation import write_ablation_table
        from benchmarks.run.protocols import protocol, run_protocol

        # a protocol fixes env, seed and metrics: options that would change them are refused, not ignored
        clash = [f for f in ("env", "preset", "env_kwarg", "no_metrics", "no_scene_cache") if getattr(args, f)]
        clash += ["seed"] if args.seed != 0 else []
        if clash:
            raise ValueError(f"--protocol fixes the env, seed and metrics; drop --{clash[0].replace('_', '-')}")
        for name in args.protocol:
            protocol(name)  # an unknown or retired name fails before anything runs
        for values in variants:
            for name in args.protocol:
                out = Path(args.out) / name / variant_name(values)
                summary = run_protocol(name, args.policy, out, dict(base, **values), episodes=args.episodes,
                                       workers=args.workers, backend=args.backend, address=args.address,
                                       attempt_timeout_s=args.attempt_timeout)
                _print_summary(f"{name}/{out.name}", summary)
                if args.report:
                    from benchmarks.analysis.report import write_report

                    write_report([out], out)
        print(write_ablation_table(args.out).read_text(), end="")
        return 0
    if args.episodes is None:
        args.episodes = 10
    runs = []
    for values in variants:
        out = Path(args.out) / variant_name(values)
        _print_summary(out.name, _sweep(args, dict(base, **values), out))
        runs.append(out)
    from benchmarks.analysis.report import write_report

    print(f"report: {write_report(runs, args.out)}")
    return 0


def cmd_ablation_table(args: argparse.Namespace) -> int:
    from benchmarks.analysis.ablation import write_ablation_table

    path = write_ablation_table(args.root, args.out)
    print(path.read_text(), end="")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from benchmarks.analysis.report import load_runs, summary_table
    from benchmarks.analysis.summary import compare_runs, summarize

    runs = load_runs(args.runs)
    lines = [summary_table([r.label for r in runs],
                           [summarize(r.attempts, r.episodes, np.random.default_rng(0)) for r in runs])]
    ref = runs[0]
    for other in runs[1:]:
        c = compare_runs(ref.attempts, ref.episodes, other.attempts, other.episodes, np.random.default_rng(0))
        fg, dd = c["first_grasp"], c["declutter_difference"]
        verdict = "a real difference" if fg["significant"] else "no significant difference"
        lines.append(f"\n{ref.label} vs {other.label} over {c['paired_episodes']} paired episodes:\n"
              f"  first-grasp success: {ref.label} only {fg['a_only']}, {other.label} only {fg['b_only']}, "
              f"difference {100 * fg['difference']['estimate']:+.1f} pts "
              f"[{100 * fg['difference']['low']:+.1f}, {100 * fg['difference']['high']:+.1f}], "
              f"McNemar exact p = {fg['p_value_mcnemar']:.4f} → {verdict}\n"
              f"  cleared fraction per episode: {100 * dd['estimate']:+.1f} pts "
              f"[{100 * dd['low']:+.1f}, {100 * dd['high']:+.1f}] (paired bootstrap 95 %)")
    _print_and_keep(args, "\n".join(lines), "compare.md")
    return 0


def _print_and_keep(args: argparse.Namespace, text: str, name: str) -> None:
    """Prints ``text`` and writes it to ``name`` in :func:`_report_dir` when there is one (``--out``, or one run)."""
    print(text)
    if args.out is not None or len(args.runs) == 1:
        out = _report_dir(args)
        out.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text + "\n")


def _report_dir(args: argparse.Namespace) -> Path:
    """``--out``, or the run itself when one run is given without it."""
    if args.out is not None:
        return Path(args.out)
    if len(args.runs) == 1:
        return Path(args.runs[0])
    raise ValueError(f"--out is required with {len(args.runs)} runs (it may be left out for one run, "
                     "whose folder then receives the report)")


def cmd_report(args: argparse.Namespace) -> int:
    from benchmarks.analysis.report import write_report

    out = _report_dir(args)
    videos = []
    if args.video:
        from benchmarks.analysis.videos import record_run_videos

        for run in args.runs:
            videos += record_run_videos(run, out / "videos", args.video)
    print(write_report(args.runs, out, videos=videos))
    return 0


def _parse_scenes(text: str) -> tuple[int, ...]:
    """``"100,101"`` or ranges ``"0-19,30"`` → scene ids."""
    try:
        ids: list[int] = []
        for part in (p.strip() for p in text.split(",") if p.strip()):
            first, sep, last = part.partition("-")
            ids += list(range(int(first), int(last) + 1)) if sep else [int(part)]
        ids = tuple(ids)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"--scenes must be comma-separated integers or ranges a-b, got {text!r}") from e
    if not ids or any(not 0 <= s < 190 for s in ids):
        raise argparse.ArgumentTypeError(f"--scenes must list scene ids in 0..189, got {text!r}")
    return ids


def _add_eval_graspnet_args(p: argparse.ArgumentParser) -> None:
    from assets.graspnet_dataset import CAMERAS, NUM_ANNOTATIONS, SPLITS

    p.add_argument("--root", required=True, help="GraspNet-1B root (models/, scenes/)")
    p.add_argument("--dump", required=True, help="folder with scene_%%04d/<camera>/%%04d.npy predictions")
    p.add_argument("--camera", default="realsense", choices=CAMERAS)
    p.add_argument("--split", default="test", choices=sorted(SPLITS), help="scenes to evaluate (default: test)")
    p.add_argument("--scenes", type=_parse_scenes, default=None,
                   help="scene ids, e.g. 100,101 or 0-19 (overrides --split)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (one scene each)")
    p.add_argument("--images", type=int, default=NUM_ANNOTATIONS, help="annIds 0..N-1 per scene (default 256)")
    p.add_argument("--json", action="store_true", help="print one JSON object with AP, AP0.8, AP0.4 (x100)")


def cmd_eval_graspnet(args: argparse.Namespace) -> int:
    """GraspNet-1B AP of a dump folder (exit 2: bad arguments, 1: the evaluation failed)."""
    from tqdm import tqdm

    from assets.graspnet_dataset import NUM_ANNOTATIONS, split_scene_ids
    from benchmarks.metrics.ap_graspnet import ap_of, evaluate_scenes, split_table

    if args.workers < 1:
        print(f"{args.prog}: --workers must be >= 1, got {args.workers}", file=sys.stderr)
        return 2
    if not 1 <= args.images <= NUM_ANNOTATIONS:
        print(f"{args.prog}: --images must be in 1..{NUM_ANNOTATIONS}, got {args.images}", file=sys.stderr)
        return 2
    scene_ids = args.scenes if args.scenes is not None else split_scene_ids(args.split)
    with tqdm(total=len(scene_ids), desc=f"AP {args.camera}", unit="scene", file=sys.stderr) as bar:
        try:
            results = evaluate_scenes(args.root, args.dump, scene_ids, args.camera, args.workers,
                                      tuple(range(args.images)), on_scene_done=lambda _: bar.update(1))
        except (FileNotFoundError, ValueError, RuntimeError) as e:
            bar.close()
            print(f"{args.prog}: {e}", file=sys.stderr)
            return 1
    print(json.dumps(ap_of(results, scene_ids).as_percent()) if args.json else split_table(results, scene_ids))
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """How far the oracle gets here, object by object (benchmarks.calibration)."""
    from benchmarks.calibration.run import run_calibration
    from benchmarks.calibration.singulated import CalibrationConfig

    sim_options = _env_kwargs(args.sim_option)
    if args.tug:
        sim_options["tug"] = True
    cfg = CalibrationConfig(object_set=args.object_set, objects=tuple(args.objects) if args.objects else None,
                            robot=args.robot, poses=args.poses, grasps=args.grasps, seed=args.seed,
                            sim_options=sim_options, oracle=parse_overrides(args.override))
    md = run_calibration(cfg, args.out, piles=args.piles, workers=args.workers,
                         progress=lambda name: print(f"calibrated {name}", file=sys.stderr))
    print(md.read_text())
    return 0


def cmd_physical_labels(args: argparse.Namespace) -> int:
    """Physics-validated labels of an object set (benchmarks.calibration.labels): build, then optionally ship."""
    from benchmarks.calibration.labels import build_set, ship_set

    build_set(args.object_set, args.objects, workers=args.workers,
              progress=lambda n, g, t: print(f"{n}: {g} validated grasps, {t} lifted through the tug", flush=True))
    if args.ship:
        for path in ship_set(args.object_set, args.ship):
            print(f"shipped {path}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from benchmarks.export import ExportConfig, export_scenes

    cfg = ExportConfig(env_id=args.env or DEFAULT_ENV, env_kwargs=_env_kwargs(args.env_kwarg),
                       episodes=args.episodes, seed=args.seed, camera=args.camera)
    with tqdm(total=cfg.episodes, desc="export", unit="scene", file=sys.stderr) as bar:
        manifest = export_scenes(cfg, args.out, on_scene=lambda _: bar.update(1))
    print(f"{args.out}: {cfg.episodes} scenes (GraspNet-1B layout, 1 image each), objects "
          f"{sorted(int(i) for i in manifest['objects'])}\nscore a dump with: {manifest['evaluate']}")
    return 0


def cmd_protocol(args: argparse.Namespace) -> int:
    """``protocol list`` prints the named protocols; ``protocol run NAME`` runs one."""
    from benchmarks.run.protocols import PROTOCOLS, RETIRED, describe, run_protocol

    if args.action == "list":
        print("\n".join(describe(p) for p in PROTOCOLS.values()))
        if RETIRED:
            print("retired: " + ", ".join(RETIRED))
        return 0
    if not args.name or not args.policy or not args.out:
        raise ValueError("protocol run needs NAME, --policy and --out")
    summary = run_protocol(args.name, args.policy, args.out, parse_overrides(args.override), episodes=args.episodes,
                           workers=args.workers, backend=args.backend, address=args.address,
                           attempt_timeout_s=args.attempt_timeout)
    _print_summary(args.name, summary)
    return 0


def cmd_decline(args: argparse.Namespace) -> int:
    from benchmarks.analysis.decline import DEFAULT_FLOORS, decline_curve, decline_table
    from benchmarks.analysis.report import load_runs

    floors = DEFAULT_FLOORS if args.min_score is None else args.min_score
    runs = load_runs(args.runs)
    tables = [decline_table(r.label, decline_curve(r.attempts, r.episodes, floors)) for r in runs]
    if args.at_declutter_of is not None:
        from benchmarks.analysis.decline import as_run, floor_at_declutter, matched_table

        (ref,) = load_runs([args.at_declutter_of])
        ref_row = as_run(ref.attempts, ref.episodes)
        target = ref_row["declutter_rate"]["estimate"]
        tables += [matched_table(r.label, floor_at_declutter(r.attempts, r.episodes, target), ref.label, ref_row)
                   for r in runs]
    _print_and_keep(args, "\n\n".join(tables), "decline.md")
    return 0


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from benchmarks.analysis.leaderboard import leaderboard

    print(leaderboard(args.runs))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="graspfom-bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("sweep", help="run (or resume) a success-rate sweep")
    _add_run_args(p)
    p.add_argument("--out", required=True)
    p.add_argument("override", nargs="*", metavar="KEY=VALUE", help="policy config overrides")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("ablate", help="policy variants as paired runs: a grid of overrides, or one change at a time "
                                      "against the default on named protocols")
    _add_run_args(p)
    p.set_defaults(episodes=None)  # sweeps: 10; protocols: the protocol's own count
    p.add_argument("--grid", nargs="+", default=None, metavar="KEY=V1,V2", help="every combination of the values")
    p.add_argument("--variant", nargs="+", action="append", default=None, metavar="KEY=VALUE",
                   help="one variant (repeatable); the default (no override) runs first as 'base'")
    p.add_argument("--protocol", action="append", default=None, metavar="NAME",
                   help="run each variant on this protocol into OUT/NAME/<variant> (repeatable)")
    p.add_argument("--out", required=True)
    p.add_argument("--override", nargs="*", default=[], metavar="KEY=VALUE", help="applied to every variant")
    p.set_defaults(func=cmd_ablate)
    p = sub.add_parser("ablation-table", help="the ablation table of protocol runs ROOT/<protocol>/<variant> "
                                              "against ROOT/<protocol>/base, as markdown")
    p.add_argument("root")
    p.add_argument("--out", default=None, help="markdown file (default ROOT/ablation.md)")
    p.set_defaults(func=cmd_ablation_table)
    p = sub.add_parser("compare", help="side-by-side table and paired tests (first run is the reference)")
    p.add_argument("runs", nargs="+")
    p.add_argument("--out", default=None, help="also write compare.md there (default with one run: the run folder)")
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("decline", help="a run's grasp success and declutter rate had its policy declined the grasps "
                                       "it scored below a floor (exact, from the rows; no re-run)")
    p.add_argument("runs", nargs="+")
    p.add_argument("--min-score", type=float, nargs="+", default=None, metavar="TAU",
                   help="score floors (default: 0 0.002 0.005 0.01 0.02 0.05 0.1)")
    p.add_argument("--at-declutter-of", default=None, metavar="REF",
                   help="also each run at the declutter rate of run REF: the highest floor that clears as much, and "
                        "the grasp success there")
    p.add_argument("--out", default=None, help="also write decline.md there (default with one run: the run folder)")
    p.set_defaults(func=cmd_decline)
    p = sub.add_parser("report", help="write report.md with tables and PNG plots")
    p.add_argument("runs", nargs="+")
    p.add_argument("--out", default=None, help="report folder (default with one run: the run folder)")
    p.add_argument("--video", type=int, default=0, metavar="N", help="also record videos of the first N episodes")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("calibrate", help="how far the oracle gets here, object by object (singulated + piles)")
    p.add_argument("--object-set", default="ycb")
    p.add_argument("--objects", nargs="+", default=None, help="names to calibrate (default: the whole set)")
    p.add_argument("--robot", choices=["floating", "panda"], default="floating")
    p.add_argument("--poses", type=int, default=5, help="stable poses per object")
    p.add_argument("--grasps", type=int, default=3, help="best oracle grasps executed per pose")
    p.add_argument("--piles", type=int, default=0, help="also run the oracle on this many Clutter-v0 episodes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tug", action="store_true", help="also run the tug test (both verdicts are reported)")
    p.add_argument("--sim-option", action="append", default=[], metavar="KEY=VALUE", help="SimConfig field")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", required=True)
    p.add_argument("override", nargs="*", metavar="KEY=VALUE", help="oracle config overrides")
    p.set_defaults(func=cmd_calibrate)
    p = sub.add_parser("physical-labels", help="build (and ship) physics-validated grasp labels of an object set")
    p.add_argument("--object-set", default="ycb")
    p.add_argument("--objects", nargs="+", default=None)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--ship", default=None, metavar="DIR", help="then copy them to DIR (assets/data/ycb/labels)")
    p.set_defaults(func=cmd_physical_labels)
    p = sub.add_parser("export", help="write the first observation of each episode as a GraspNet-1B-layout dataset")
    p.add_argument("--env", default=None, help=f"registered env id (default {DEFAULT_ENV})")
    p.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE", help="gymnasium.make kwarg")
    p.add_argument("--episodes", type=int, default=10, help="episodes 0..N-1 become scenes 0..N-1 (N <= 190)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--camera", default="realsense", help="camera folder name: realsense or kinect")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_export)
    p = sub.add_parser("protocol", help="named, versioned protocols: list them or run one")
    p.add_argument("action", choices=["list", "run"])
    p.add_argument("name", nargs="?", help="protocol name (protocol list shows them)")
    p.add_argument("--policy", default=None)
    p.add_argument("--out", default=None)
    p.add_argument("--episodes", type=int, default=None, help="shorter (or longer) than the protocol: unofficial")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--backend", choices=["local", "ray"], default="local")
    p.add_argument("--address", default=None)
    p.add_argument("--attempt-timeout", type=float, default=300.0)
    p.add_argument("override", nargs="*", metavar="KEY=VALUE", help="policy config overrides")
    p.set_defaults(func=cmd_protocol)
    p = sub.add_parser("leaderboard", help="the standard results table of protocol runs, as markdown")
    p.add_argument("runs", nargs="+")
    p.set_defaults(func=cmd_leaderboard)
    p = sub.add_parser("eval-graspnet", help="GraspNet-1B AP of a dump folder (graspnetAPI's exact numbers)")
    _add_eval_graspnet_args(p)
    p.set_defaults(func=cmd_eval_graspnet, prog="graspfom-bench eval-graspnet")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    # argparse gives a command's KEY=VALUE positionals only the first run of them (``protocol run NAME --out X
    # K=V`` would leave K=V over): the rest are that command's overrides too.
    if extra and isinstance(getattr(args, "override", None), list) and all(
            "=" in e and not e.startswith("-") for e in extra):
        args.override = [*args.override, *extra]
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as e:
        print(f"graspfom-bench: error: {e}", file=sys.stderr)
        return 2


def eval_graspnet_main(argv: Sequence[str] | None = None) -> int:
    """The ``graspfom-eval-graspnet`` console script: ``graspfom-bench eval-graspnet`` under its own name."""
    parser = argparse.ArgumentParser(prog="graspfom-eval-graspnet",
                                     description="GraspNet-1B AP of a dump folder, with graspnetAPI's exact numbers")
    _add_eval_graspnet_args(parser)
    args = parser.parse_args(argv)
    args.prog = parser.prog
    return cmd_eval_graspnet(args)


if __name__ == "__main__":
    sys.exit(main())
