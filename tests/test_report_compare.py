"""Summaries, paired comparison on a constructed case, reports with valid PNGs, and logged offline metrics."""

import numpy as np
import pytest
from PIL import Image

from benchmarks.cli import main as cli_main
from benchmarks.run.records import RunStore
from benchmarks.analysis.report import write_report
from benchmarks.analysis.summary import compare_runs, summarize


def _runs(outcomes_by_episode: list[list[str]], policy: str, objects: int = 3):
    attempts, episodes = [], []
    for ep, outcomes in enumerate(outcomes_by_episode):
        for k, o in enumerate(outcomes):
            attempts.append({"env_id": "E", "policy": policy, "config_hash": "h", "seed": 0, "episode": ep,
                             "attempt": k, "outcome": o, "reason": "", "reward": float(o == "success"),
                             "grasp": [0.0] * 17, "graspnet_id": None, "ap": 0.5 if o == "success" else 0.1,
                             "t_policy": 0.01})
        n_succ = sum(o == "success" for o in outcomes)
        episodes.append({"env_id": "E", "policy": policy, "config_hash": "h", "seed": 0, "episode": ep,
                         "attempts": len(outcomes), "successes": n_succ, "objects": objects, "cleared": n_succ})
    return attempts, episodes


# A wins the first grasp of 12 of 20 paired episodes and never loses one; B always fails first.
A = _runs([["success", "success", "success"]] * 12 + [["empty", "empty"]] * 8, "A")
B = _runs([["empty", "success", "empty", "empty"]] * 12 + [["empty", "empty"]] * 8, "B")


def test_summary_pools_like_vgn():
    s = summarize(*A, np.random.default_rng(0))
    assert s["attempts"] == 52 and s["successes"] == 36
    assert s["grasp_success_rate"]["estimate"] == pytest.approx(36 / 52)
    assert s["declutter_rate"]["estimate"] == pytest.approx(36 / 60)
    assert s["first_grasp_success"]["estimate"] == pytest.approx(12 / 20)
    assert s["outcomes"] == {"empty": 16, "success": 36}


def test_paired_comparison_known_answer():
    c = compare_runs(*A, *B, np.random.default_rng(0))
    fg = c["first_grasp"]
    assert (c["paired_episodes"], fg["a_only"], fg["b_only"]) == (20, 12, 0)
    assert fg["p_value_mcnemar"] == pytest.approx(2 * 0.5**12)
    assert fg["significant"] and fg["difference"]["estimate"] == pytest.approx(0.6)
    # Cleared fraction: A clears 3/3 in 12 episodes, B 1/3 → mean difference 12 · (2/3) / 20 = 0.4.
    assert c["declutter_difference"]["estimate"] == pytest.approx(0.4)
    same = compare_runs(*A, *A, np.random.default_rng(0))
    assert not same["first_grasp"]["significant"] and same["first_grasp"]["p_value_mcnemar"] == 1.0


def _store(path, runs, policy):
    store = RunStore(path, {"policy": policy})
    attempts, episodes = runs
    for e in episodes:
        store.commit_episode([a for a in attempts if a["episode"] == e["episode"]], e)
    return path


def test_report_and_compare_cli(tmp_path, capsys):
    a, b = _store(tmp_path / "A", A, "A"), _store(tmp_path / "B", B, "B")
    report = write_report([a, b], tmp_path / "rep")
    text = report.read_text()
    assert "| A |" in text and "| B |" in text and "Wilson" in text
    for png in ("success.png", "outcomes.png", "ap_vs_success.png"):
        with Image.open(tmp_path / "rep" / png) as im:
            im.verify()
        assert f"({png})" in text
    assert cli_main(["compare", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "A only 12, B only 0" in out and "a real difference" in out
    assert cli_main(["compare", str(tmp_path / "missing")]) == 2


def test_runs_with_the_same_folder_name_get_distinct_labels(tmp_path):
    from benchmarks.analysis.report import run_labels

    a, b, c = tmp_path / "sleep_on" / "topdown", tmp_path / "sleep_off" / "topdown", tmp_path / "x" / "oracle"
    assert run_labels([a, b, c]) == ["sleep_on/topdown", "sleep_off/topdown", "x/oracle"]
    assert run_labels([a, c]) == ["topdown", "oracle"]


def test_memory_trend_separates_cache_warm_up_from_a_leak():
    from benchmarks.analysis.summary import memory_trend

    warm = [600 + min(k, 20) * 10 for k in range(60)]  # fills caches for 20 episodes, then flat at 800
    leak = [600 + 2.0 * k for k in range(60)]  # 2 MiB per episode throughout
    rows = [{"host_pid": 1, "host_rss_mb": v} for v in warm] + [{"host_pid": 2, "host_rss_mb": v} for v in leak]
    rows.append({"episode": 99})  # a row from before the field existed is ignored
    by_pid = {m["pid"]: m for m in memory_trend(rows)}
    assert by_pid[1]["first_mb"] == 600 and by_pid[1]["max_mb"] == 800 and by_pid[1]["half_mb"] == 800
    assert by_pid[1]["slope_mb_per_100"] == pytest.approx(0.0, abs=1e-9)
    assert by_pid[2]["slope_mb_per_100"] == pytest.approx(200.0)


def test_collision_kinds_read_from_reasons():
    from benchmarks.analysis.summary import collision_kind

    prefix = "robot-scene contact force 40 N during approach"
    assert collision_kind(f"{prefix} (finger_right on slot 3 (the aimed object) 32 N, hand on slot 1 8 N)") == (
        "hand on the aimed object")
    assert collision_kind(f"{prefix} (finger_left on slot 4 33 N)") == "hand on another object"
    assert collision_kind(f"{prefix} (link4 on slot 4 15 N, link5 on slot 4 15 N)") == "arm on an object"
    assert collision_kind(f"{prefix} (finger_left on the table 40 N)") == "on the table"
    assert collision_kind(prefix) == "not named"  # a row written before the pairs were named


def test_per_object_counts_what_each_grasp_aimed_at_and_the_report_lists_it(tmp_path):
    from benchmarks.analysis.summary import per_object

    attempts, episodes = _runs([["success", "slipped", "success"], ["collision", "success"]], "A")
    names = ["bowl", "bowl", "can", "bowl", ""]  # the last row's grasp was unusable: no object named
    for row, name in zip(attempts, names):
        row["aimed_name"] = name
    table = per_object(attempts)
    assert list(table) == ["bowl", "can"]  # most failures first
    assert table["bowl"] == {"attempts": 3, "successes": 1, "outcomes": {"collision": 1, "slipped": 1, "success": 1}}
    assert table["can"] == {"attempts": 1, "successes": 1, "outcomes": {"success": 1}}
    text = write_report([_store(tmp_path / "A", (attempts, episodes), "A")], tmp_path / "rep").read_text()
    assert "## Per object" in text and "| bowl | 1/3 (coll 1, slip 1) |" in text and "| can | 1/1 |" in text
    old = write_report([_store(tmp_path / "B", B, "B")], tmp_path / "rep_old").read_text()
    assert "## Per object" not in old  # rows written before the name was recorded
