"""Run folders: durable commits, torn lines, resume, config refusal."""

import json

import pandas as pd
import pytest

from benchmarks.run.records import RunStore, config_hash


def _attempt(seed, ep, k, outcome="success"):
    return {"env_id": "E", "policy": "p", "config_hash": "h", "seed": seed, "episode": ep, "attempt": k,
            "outcome": outcome, "reason": "", "reward": float(outcome == "success"), "grasp": [0.0] * 17,
            "graspnet_id": None}


def _episode(seed, ep, n):
    return {"env_id": "E", "policy": "p", "config_hash": "h", "seed": seed, "episode": ep, "attempts": n,
            "successes": n, "objects": 5, "cleared": n}


def test_commit_and_reload(tmp_path):
    store = RunStore(tmp_path, {"env": "E", "episodes": 3})
    store.commit_episode([_attempt(0, 0, 0), _attempt(0, 0, 1)], _episode(0, 0, 2))
    again = RunStore(tmp_path, {"episodes": 3, "env": "E"})
    assert again.is_done(0, 0) and not again.is_done(0, 1)
    assert len(pd.read_json(tmp_path / "attempts.jsonl", lines=True)) == 2
    assert len(pd.read_json(tmp_path / "episodes.jsonl", lines=True)) == 1


def test_uncommitted_attempts_and_torn_lines_are_dropped(tmp_path):
    store = RunStore(tmp_path, {"a": 1})
    store.commit_episode([_attempt(0, 0, 0)], _episode(0, 0, 1))
    with open(tmp_path / "attempts.jsonl", "a") as f:  # a sweep killed after attempts, before the episode row
        f.write(json.dumps(_attempt(0, 1, 0)) + "\n")
        f.write('{"env_id": "E", "po')  # and torn mid-line
    with open(tmp_path / "episodes.jsonl", "a") as f:
        f.write('{"env_id"')
    resumed = RunStore(tmp_path, {"a": 1})
    assert resumed.done == {(0, 0)}
    assert [(a.key.episode, a.attempt) for a in resumed.attempts()] == [(0, 0)]
    assert len(resumed.episodes()) == 1
    resumed.commit_episode([_attempt(0, 1, 0)], _episode(0, 1, 1))
    assert len(RunStore(tmp_path, {"a": 1}).attempts()) == 2


def test_other_config_is_refused_with_the_keys(tmp_path):
    RunStore(tmp_path, {"policy": "graspfom", "episodes": 10})
    with pytest.raises(ValueError, match=r"differing keys: \['policy'\]"):
        RunStore(tmp_path, {"policy": "random", "episodes": 10})


def test_rows_missing_schema_keys_are_rejected(tmp_path):
    store = RunStore(tmp_path, {})
    bad = _attempt(0, 0, 0)
    del bad["outcome"]
    with pytest.raises(ValueError, match="outcome"):
        store.commit_episode([bad], _episode(0, 0, 1))


def test_config_hash_is_canonical():
    assert config_hash({"a": 1, "b": [1, 2]}) == config_hash({"b": [1, 2], "a": 1})
    assert config_hash({"a": 1}) != config_hash({"a": 2})
