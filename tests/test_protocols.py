"""Named protocols: the table matches the code, a changed protocol is refused, short runs are marked; ablations
run on them as paired variants of one policy and are judged by their paired intervals."""

import dataclasses
import json
from pathlib import Path

import pytest

from benchmarks.analysis.ablation import VariantResult, ablation_results, paper_value
from benchmarks.analysis.leaderboard import leaderboard
from benchmarks.cli import main
from benchmarks.run.protocols import PROTOCOLS, check_protocol, current_fingerprints, protocol, run_protocol
from graspfom.errors import ConfigError


@pytest.mark.parametrize("name", sorted(PROTOCOLS))
def test_every_protocol_still_describes_the_code(name):
    # Failing here means the physics or the objects changed: define a new protocol version, do not edit this one.
    p = protocol(name)
    assert current_fingerprints(p) == (p.physics, p.objects)
    assert p.name.rsplit("-v", 1)[1].isdigit() and p.episodes >= 200 and p.env_kwargs["robot"] == "panda"


def test_a_protocol_whose_physics_changed_is_refused():
    p = dataclasses.replace(protocol("pile-seen-v2"), physics="0" * 64)
    with pytest.raises(ConfigError, match="new version"):
        check_protocol(p)
    with pytest.raises(ConfigError, match="defined"):
        protocol("pile-seen-v0")
    with pytest.raises(ConfigError, match="retired.*pile-seen-v2"):
        protocol("pile-seen-v1")


def test_another_mujoco_release_is_named_with_the_pinned_one(monkeypatch):
    import mujoco
    from sim.fingerprint import PINNED_MUJOCO

    pyproject = (Path(__file__).parents[1] / "pyproject.toml").read_text()
    assert f'"mujoco=={PINNED_MUJOCO}"' in pyproject  # the pin and the constant are one fact
    monkeypatch.setattr(mujoco, "__version__", "99.0.0")  # the fingerprint hashes the version: it changes
    with pytest.raises(ConfigError, match=rf"MuJoCo 99\.0\.0 is installed.*pip install mujoco=={PINNED_MUJOCO}"):
        check_protocol(protocol("pile-seen-v2"))


def test_a_shortened_run_is_marked_unofficial_on_the_leaderboard(tmp_path, capsys):
    out = tmp_path / "topdown"
    summary = run_protocol("pile-novel-v2", "topdown", out, episodes=1, workers=1, progress=False)
    stamp = json.loads((out / "protocol.json").read_text())
    assert stamp["protocol"] == "pile-novel-v2" and stamp["official"] is False and summary["episodes"] == 1
    table = leaderboard([out])
    assert "pile-novel-v2 (1 of 200 episodes, unofficial)" in table and "| topdown |" in table
    assert main(["protocol", "list"]) == 0 and "single-v2" in capsys.readouterr().out
    assert main(["leaderboard", str(out)]) == 0


def test_ablate_runs_the_default_and_each_variant_on_the_protocol_and_tables_them(tmp_path, capsys):
    root = tmp_path / "abl"
    args = ["ablate", "--policy", "topdown", "--protocol", "single-v2", "--episodes", "3", "--workers", "1",
            "--variant", "max_depth=0.001", "--out", str(root)]
    assert main(args + ["--report"]) == 0
    for variant in ("base", "max_depth=0.001"):
        stamp = json.loads((root / "single-v2" / variant / "protocol.json").read_text())
        assert stamp["protocol"] == "single-v2" and stamp["episodes"] == 3 and stamp["official"] is False
        assert (root / "single-v2" / variant / "report.md").exists()
    results = ablation_results(root)
    assert [(r.protocol, r.variant) for r in results] == [("single-v2", "base"), ("single-v2", "max_depth=0.001")]
    assert results[0].comparison is None and results[1].comparison["paired_episodes"] == 3
    table = (root / "ablation.md").read_text()
    assert "| single-v2 | base | 3 |" in table and "| single-v2 | max_depth=0.001 | 3 |" in table
    assert "too few paired episodes (3 < 30)" in table and "78.87" not in table  # the paper's rows are GraspFoM's
    capsys.readouterr()
    assert main(["ablation-table", str(root), "--out", str(tmp_path / "t.md")]) == 0
    assert (tmp_path / "t.md").read_text() == table
    capsys.readouterr()
    assert main(args[:1] + ["--env", "GraspFoM-Single-v0"] + args[1:]) == 2
    assert "--protocol fixes the env, seed and metrics; drop --env" in capsys.readouterr().err
    assert main(args + ["--no-metrics"]) == 2 and "drop --no-metrics" in capsys.readouterr().err
    assert main(args + ["--seed", "3"]) == 2 and "drop --seed" in capsys.readouterr().err
    assert main(["ablate", "--policy", "topdown", "--protocol", "pile-seen-v1", "--variant", "max_depth=0.01",
                 "--out", str(tmp_path / "x")]) == 2
    assert "pile-seen-v1" in capsys.readouterr().err and not (tmp_path / "x").exists()


def _result(first: tuple[float, float], p: float, cleared: tuple[float, float], episodes: int = 200) -> VariantResult:
    iv = lambda lo, hi: {"estimate": (lo + hi) / 2, "low": lo, "high": hi}  # noqa: E731
    comparison = {"paired_episodes": episodes, "first_grasp": {"difference": iv(*first), "p_value_mcnemar": p},
                  "declutter_difference": iv(*cleared)}
    return VariantResult("pile-seen-v2", "N_ref=2", "graspfom", {}, comparison)


def test_a_variant_differs_only_where_its_paired_interval_excludes_zero():
    # compare_runs gives base − variant: intervals above zero mean the variant is worse.
    assert _result((-0.02, 0.05), 0.4, (-0.01, 0.03)).verdict == "no difference shown"
    assert _result((0.01, 0.09), 0.01, (-0.01, 0.03)).verdict == "worse (first grasp)"
    assert _result((0.01, 0.09), 0.08, (-0.01, 0.03)).verdict == "no difference shown"  # the exact test disagrees
    assert _result((-0.09, -0.01), 0.003, (-0.06, -0.02)).verdict == "better (first grasp), better (cleared)"
    assert _result((-0.9, -0.5), 0.001, (-0.9, -0.5), episodes=3).verdict.startswith("too few paired episodes (3")
    assert VariantResult("pile-seen-v2", "base", "graspfom", {}, None).verdict == "default"
    assert paper_value("N_ref=2") == paper_value("checkpoint=N_ref=2") == "AP 73.20 / 65.50 / 45.10"
    assert paper_value("checkpoint=mine") == "–"


def test_ablation_variants_are_tabled_base_first_then_in_natural_order(tmp_path):
    from benchmarks.analysis.ablation import _variant_dirs

    names = ["checkpoint=T_max=60", "checkpoint=K=12", "base", "checkpoint=K=4", "checkpoint=T_max=40", "notarun"]
    for name in names:
        (tmp_path / name).mkdir()
        if name != "notarun":
            (tmp_path / name / "episodes.jsonl").write_text("")
    assert [d.name for d in _variant_dirs(tmp_path)] == ["base", "checkpoint=K=4", "checkpoint=K=12",
                                                         "checkpoint=T_max=40", "checkpoint=T_max=60"]


def test_protocol_run_takes_overrides_after_its_options(tmp_path):
    out = tmp_path / "run"
    assert main(["protocol", "run", "single-v2", "--policy", "topdown", "--out", str(out), "--episodes", "1",
                 "--workers", "1", "max_depth=0.03"]) == 0
    assert json.loads((out / "config.json").read_text())["config"]["policy_overrides"] == {"max_depth": "0.03"}
    with pytest.raises(SystemExit):
        main(["protocol", "run", "single-v2", "--policy", "topdown", "--out", str(out), "--bogus"])
