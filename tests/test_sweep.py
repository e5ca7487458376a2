"""Sweeps with the real env: identical rows for 1 vs 2 workers, Ray and a remote policy, resume after kill -9, CLI."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from benchmarks.policies import make_policy
from benchmarks.run.records import read_jsonl
from benchmarks.run.sweep import SweepConfig, run_sweep
from graspfom.serve import PolicyServer

ENV_KWARGS = {"num_objects": 2, "width": 320, "height": 180, "render_width": 160, "render_height": 120}


def _config(episodes=2, policy="topdown", metrics=False, **kw):
    return SweepConfig(env_id="GraspFoM-Clutter-v0", env_kwargs=dict(ENV_KWARGS, **kw), policy=policy,
                       episodes=episodes, seed=3, metrics=metrics)


def _rows(out: Path) -> list[dict]:
    """Attempt rows without wall-clock fields, in (episode, attempt) order."""
    rows = [{k: v for k, v in r.items() if not k.startswith("t_")} for r in read_jsonl(out / "attempts.jsonl")]
    return sorted(rows, key=lambda r: (r["episode"], r["attempt"]))


@pytest.fixture(scope="module")
def one_worker_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("w1")
    summary = run_sweep(_config(), out, workers=1, progress=False)
    return out, summary


def test_sweep_writes_schema_rows_and_summary(one_worker_run):
    out, summary = one_worker_run
    attempts, episodes = read_jsonl(out / "attempts.jsonl"), read_jsonl(out / "episodes.jsonl")
    assert len(episodes) == 2 and summary["episodes"] == 2 and summary["attempts"] == len(attempts) > 0
    for key in ("env_id", "policy", "config_hash", "seed", "episode", "attempt", "outcome", "reason", "reward",
                "grasp", "graspnet_id"):
        assert all(key in r for r in attempts), key
    assert all(len(r["grasp"]) == 17 for r in attempts)
    assert any(k.startswith("t_") for k in attempts[0])
    for key in ("env_id", "policy", "config_hash", "seed", "episode", "attempts", "successes", "objects", "cleared"):
        assert all(key in e for e in episodes), key
    stored = json.loads((out / "summary.json").read_text())
    assert stored["grasp_success_rate"]["estimate"] == pytest.approx(
        sum(r["outcome"] == "success" for r in attempts) / len(attempts))


def test_two_workers_give_identical_rows(one_worker_run, tmp_path):
    out1, _ = one_worker_run
    run_sweep(_config(), tmp_path, workers=2, progress=False)
    assert _rows(tmp_path) == _rows(out1)


def test_ray_backend_equals_local(one_worker_run, tmp_path):
    pytest.importorskip("ray")
    out1, _ = one_worker_run
    run_sweep(_config(), tmp_path, workers=2, backend="ray", progress=False)
    assert _rows(tmp_path) == _rows(out1)


def test_remote_policy_on_ray_gives_the_in_process_rows(one_worker_run, tmp_path):
    """topdown served by graspfom.serve (a thread of this process), run as remote:HOST:PORT on Ray workers."""
    pytest.importorskip("ray")
    out1, _ = one_worker_run
    topdown = make_policy("topdown")
    server = PolicyServer(lambda obs: topdown(obs).grasps.array, port=0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        run_sweep(_config(policy=f"remote:127.0.0.1:{server.port}"), tmp_path, workers=2, backend="ray", progress=False)
    finally:
        server.stop()
        thread.join(timeout=10)
    names = ("policy", "config_hash")
    assert [{k: v for k, v in r.items() if k not in names} for r in _rows(tmp_path)] == \
        [{k: v for k, v in r.items() if k not in names} for r in _rows(out1)]


def test_rerun_resumes_and_other_config_is_refused(one_worker_run, tmp_path):
    out1, _ = one_worker_run
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "benchmarks.cli", "sweep", "--env", "GraspFoM-Clutter-v0", "--policy", "topdown",
           "--episodes", "3", "--seed", "3", "--workers", "1", "--no-metrics", "--out", str(tmp_path)]
    for k, v in ENV_KWARGS.items():
        cmd += ["--env-kwarg", f"{k}={v}"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and len(read_jsonl(tmp_path / "episodes.jsonl")) < 1:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole sweep, workers included
    proc.wait()
    done_before = len(read_jsonl(tmp_path / "episodes.jsonl"))
    assert 1 <= done_before <= 3
    assert subprocess.run(cmd, env=env, capture_output=True).returncode == 0
    episodes = read_jsonl(tmp_path / "episodes.jsonl")
    assert sorted(e["episode"] for e in episodes) == [0, 1, 2]
    # Episodes are identified by (seed, index): the first two equal the uninterrupted 2-episode run.
    assert [r for r in _rows(tmp_path) if r["episode"] < 2] == [
        dict(r, config_hash=_rows(tmp_path)[0]["config_hash"]) for r in _rows(out1)]
    changed = subprocess.run(cmd[:-2] + ["--out", str(tmp_path), "width=0.05"], env=env, capture_output=True, text=True)
    assert changed.returncode == 2 and "another config" in changed.stderr


def test_a_run_grows_by_more_episodes_and_reports_into_itself(one_worker_run, tmp_path):
    import shutil

    from benchmarks.cli import main

    out1, _ = one_worker_run  # 2 episodes
    grown = tmp_path / "grown"
    shutil.copytree(out1, grown)
    summary = run_sweep(_config(episodes=3), grown, workers=1, progress=False)
    rows = _rows(grown)
    assert sorted({r["episode"] for r in rows}) == [0, 1, 2]
    assert [r for r in rows if r["episode"] < 2] == _rows(out1)  # kept, same identity
    assert summary["episodes"] == 3 and summary["episodes_requested"] == 3
    assert json.loads((grown / "config.json").read_text()) == json.loads((out1 / "config.json").read_text())
    assert main(["report", str(grown)]) == 0 and (grown / "report.md").exists()
    assert main(["compare", str(grown)]) == 0 and (grown / "compare.md").exists()
    assert main(["report", str(grown), str(out1)]) == 2  # two runs need --out


def test_report_video_replays_logged_episodes(one_worker_run, tmp_path):
    import cv2

    from benchmarks.cli import main

    out1, _ = one_worker_run
    assert main(["report", str(out1), "--out", str(tmp_path), "--video", "1"]) == 0
    videos = sorted((tmp_path / "videos").glob("*.mp4"))
    assert [v.name for v in videos] == [f"{out1.name}-episode-0.mp4"]
    cap = cv2.VideoCapture(str(videos[0]))
    attempts = sum(r["episode"] == 0 for r in read_jsonl(out1 / "attempts.jsonl"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) > 2 * attempts  # the motion of each attempt, not stills
    cap.release()
    assert "videos/" in (tmp_path / "report.md").read_text()


def test_vgn_preset_sets_the_protocol(tmp_path):
    from benchmarks.cli import main

    out = tmp_path / "vgn"
    assert main(["sweep", "--preset", "vgn-packed", "--policy", "topdown", "--episodes", "1", "--workers", "1",
                 "--no-metrics", "--env-kwarg", "num_objects=2", "--env-kwarg", "width=320",
                 "--env-kwarg", "height=180", "--out", str(out)]) == 0
    cfg = json.loads((out / "config.json").read_text())["config"]
    assert cfg["env_id"] == "GraspFoM-Packed-v0"
    assert cfg["env_kwargs"] == {"num_objects": 2, "robot": "floating", "max_consecutive_failures": 2,
                                 "width": 320, "height": 180}
    assert main(["sweep", "--preset", "vgn-typo", "--out", str(tmp_path / "x")]) == 2
