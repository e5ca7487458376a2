"""A run cut at a score floor: hand-built rows cut where the first low-scored grasp was sent, and a real sweep
with the approach filter's ``min_score`` that gives exactly the rows :func:`declined` computes from the run
without it."""

from pathlib import Path

import pytest

from benchmarks.analysis.decline import NO_GRASP, as_run, decline_curve, declined, floor_at_declutter, matched_table
from benchmarks.cli import main as cli_main
from benchmarks.run.records import read_jsonl
from benchmarks.run.rows import AttemptRow, EpisodeKey, EpisodeRow
from benchmarks.run.sweep import SweepConfig, run_sweep


def _attempt(episode: int, attempt: int, score: float, success: bool) -> AttemptRow:
    return AttemptRow(key=EpisodeKey("env", "p", "h", 0, episode), attempt=attempt,
                      outcome="success" if success else "slipped", reason="", reward=float(success),
                      grasp=(score,) + (0.0,) * 16, graspnet_id=None)


def _episode(episode: int, attempts: list[AttemptRow], objects: int = 3, **kw) -> EpisodeRow:
    wins = sum(r.success for r in attempts)
    return EpisodeRow(key=EpisodeKey("env", "p", "h", 0, episode), attempts=len(attempts), successes=wins,
                      objects=objects, cleared=wins, end_reason="table cleared", terminated=True, **kw)


def test_an_episode_is_cut_before_its_first_attempt_scoring_below_the_floor():
    a = [_attempt(0, 0, 0.5, True), _attempt(0, 1, 0.001, True), _attempt(0, 2, 0.4, False)]
    b = [_attempt(1, 0, 0.3, True), _attempt(1, 1, 0.2, True)]
    c = [_attempt(2, 0, 0.0001, False)]
    episodes = [_episode(0, a), _episode(1, b, objects=2), _episode(2, c)]
    rows, eps = declined(a + b + c, episodes, 0.01)
    assert [(r.key.episode, r.attempt) for r in rows] == [(0, 0), (1, 0), (1, 1)]
    assert (eps[0].attempts, eps[0].successes, eps[0].cleared, eps[0].end_reason) == (1, 1, 1, NO_GRASP)
    assert not eps[0].terminated and not eps[0].truncated
    assert eps[1] == episodes[1]  # nothing below the floor: unchanged
    assert (eps[2].attempts, eps[2].cleared, eps[2].objects) == (0, 0, 3)  # declined on its first view
    curve = decline_curve(a + b + c, episodes, [0.0, 0.01, 1.0])
    assert [row["attempts"] for row in curve] == [6, 3, 0]
    assert [row["declined"] for row in curve] == [0, 2, 3]
    assert curve[0]["gsr"]["estimate"] == pytest.approx(4 / 6) and curve[1]["gsr"]["estimate"] == 1.0
    assert curve[0]["declutter_rate"]["estimate"] == pytest.approx(4 / 8)
    assert curve[1]["declutter_rate"]["estimate"] == pytest.approx(3 / 8)
    with pytest.raises(ValueError, match="`min_score` must be a finite number, got nan"):
        declined(a, episodes[:1], float("nan"))


def test_the_run_at_another_runs_declutter_rate_takes_the_highest_floor_that_clears_as_much():
    a = [_attempt(0, 0, 0.5, True), _attempt(0, 1, 0.004, True), _attempt(0, 2, 0.3, True)]  # 3 of 3
    b = [_attempt(1, 0, 0.2, True), _attempt(1, 1, 0.001, False), _attempt(1, 2, 0.002, True)]  # 2 of 3
    c = [_attempt(2, 0, 0.03, False), _attempt(2, 1, 0.4, True)]  # 1 of 2
    attempts, episodes = a + b + c, [_episode(0, a), _episode(1, b), _episode(2, c, objects=2)]
    assert as_run(attempts, episodes)["declutter_rate"]["estimate"] == pytest.approx(6 / 8)
    # DR along the floor: up to 0.001 6/8; 0.002 and 0.004 5/8 (episode 1 cut after its first attempt); 0.03 3/8
    # (episode 0 cut too); 0.2 2/8 (episode 2 cut at its first); 0.3 and up 1/8
    row = floor_at_declutter(attempts, episodes, 5 / 8)
    assert row["min_score"] == 0.004 and row["declutter_rate"]["estimate"] == pytest.approx(5 / 8)
    assert row["attempts"] == 3 + 1 + 2 and row["declined"] == 1
    assert floor_at_declutter(attempts, episodes, 0.5)["min_score"] == 0.004  # 3/8 at 0.03 is below the target
    assert floor_at_declutter(attempts, episodes, 3 / 8)["min_score"] == 0.03
    assert floor_at_declutter(attempts, episodes, 0.25)["min_score"] == 0.2
    assert floor_at_declutter(attempts, episodes, 0.0)["min_score"] == 0.5  # every object may stay: cut the most
    whole = floor_at_declutter(attempts, episodes, 0.9)  # clears less than the target already: nothing is cut
    assert whole["declined"] == 0 and whole["attempts"] == len(attempts)
    table = matched_table("model", row, "oracle", as_run(attempts, episodes))
    assert "model at the declutter rate of oracle" in table and "| model | 0.004 | 6 |" in table
    with pytest.raises(ValueError, match=r"`target` \(a declutter rate\) must be in \[0, 1\], got 1.5"):
        floor_at_declutter(attempts, episodes, 1.5)


def _sweep(out: Path, **overrides) -> tuple[list[dict], list[dict]]:
    config = SweepConfig(env_id="GraspFoM-Clutter-v0", policy="antipodal", episodes=4, seed=5, metrics=False,
                         env_kwargs={"num_objects": 3, "width": 320, "height": 180, "render_width": 160,
                                     "render_height": 120}, policy_overrides=overrides)
    run_sweep(config, out, workers=1, progress=False)
    return read_jsonl(out / "attempts.jsonl"), read_jsonl(out / "episodes.jsonl")


def _facts(rows: list) -> list[tuple]:
    rows = [r if isinstance(r, dict) else r.to_json() for r in rows]
    return sorted((r["episode"], r["attempt"], r["outcome"], tuple(r["grasp"])) for r in rows)


def test_a_sweep_with_min_score_is_the_run_without_it_cut_at_the_floor(tmp_path):
    attempts, episodes = _sweep(tmp_path / "all")
    later = sorted(r["grasp"][0] for r in attempts if r["attempt"] > 0)
    assert later, "the run needs an episode with a second attempt"
    floor = later[len(later) // 2]  # cuts some episode after its first attempt
    expected_rows, expected_episodes = declined(attempts, episodes, floor)
    assert 0 < len(expected_rows) < len(attempts)
    got_rows, got_episodes = _sweep(tmp_path / "floor", **{"approach_filter.min_score": repr(floor)})
    assert _facts(got_rows) == _facts(expected_rows)
    got = {e["episode"]: (e["attempts"], e["successes"], e["cleared"], e["end_reason"]) for e in got_episodes}
    assert got == {e.key.episode: (e.attempts, e.successes, e.cleared, e.end_reason) for e in expected_episodes}
    assert cli_main(["decline", str(tmp_path / "all"), "--min-score", "0", repr(floor)]) == 0  # writes into the run
    table = (tmp_path / "all" / "decline.md").read_text()
    assert f"| {floor:g} | {len(expected_rows)} | " in table and f"| 0 | {len(attempts)} | " in table
    # the whole run read at the declutter rate of the run cut at the floor: a floor at least as high, as many cleared
    assert cli_main(["decline", str(tmp_path / "all"), "--at-declutter-of", str(tmp_path / "floor"),
                     "--out", str(tmp_path / "matched")]) == 0
    matched = (tmp_path / "matched" / "decline.md").read_text()
    assert "all at the declutter rate of floor" in matched
    row = floor_at_declutter(attempts, episodes, as_run(got_rows, got_episodes)["declutter_rate"]["estimate"])
    assert row["min_score"] >= floor and row["declutter_rate"]["estimate"] >= as_run(
        got_rows, got_episodes)["declutter_rate"]["estimate"]
