"""A worker that crashes or hangs is replaced, its episode recorded as failed with the reason; the sweep
goes on. A worker that cannot even start stops the sweep with an error instead of burning episodes."""

import os
import sys
import textwrap

import pytest

from benchmarks.run.records import read_jsonl
from benchmarks.run.sweep import SweepConfig, run_sweep

ENV_KWARGS = {"num_objects": 1, "width": 160, "height": 120, "render_width": 80, "render_height": 60,
              "max_attempts": 1}

POLICY_MODULE = '''
import os, time
from benchmarks.policies import make_policy


class Misbehaving:
    name = "misbehaving"

    def __init__(self, mode, env):
        self.mode, self.env, self.inner = mode, env, make_policy("topdown")

    def reset(self, rng):
        self.inner.reset(rng)

    def __call__(self, obs):
        if self.env.unwrapped._episode == 1:
            if self.mode == "crash":
                os._exit(3)
            time.sleep(600)
        return self.inner(obs)


def crashing(overrides, env=None):
    return Misbehaving("crash", env)


def hanging(overrides, env=None):
    return Misbehaving("hang", env)


def broken(overrides, env=None):
    raise RuntimeError("this policy cannot be built")
'''


@pytest.fixture()
def policy_module(tmp_path, monkeypatch):
    (tmp_path / "misbehaving_policies.py").write_text(textwrap.dedent(POLICY_MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))  # spawned workers inherit sys.path
    yield "misbehaving_policies"
    sys.modules.pop("misbehaving_policies", None)


@pytest.mark.parametrize("factory, reason", [("crashing", "worker exited with code 3"),
                                             ("hanging", "no attempt finished within 6 s")])
def test_failed_worker_is_replaced_and_recorded(policy_module, tmp_path, factory, reason):
    cfg = SweepConfig(env_kwargs=ENV_KWARGS, policy=f"{policy_module}:{factory}", episodes=3, seed=1, metrics=False)
    summary = run_sweep(cfg, tmp_path / "run", workers=1, attempt_timeout_s=6.0, progress=False)
    episodes = {e["episode"]: e for e in read_jsonl(tmp_path / "run" / "episodes.jsonl")}
    assert sorted(episodes) == [0, 1, 2]
    assert reason in episodes[1]["error"] and episodes[1]["attempts"] == 0
    assert episodes[0]["attempts"] == 1 and episodes[2]["attempts"] == 1 and not episodes[2]["error"]
    assert summary["episodes_failed"] == 1


def test_worker_that_cannot_start_stops_the_sweep(policy_module, tmp_path):
    cfg = SweepConfig(env_kwargs=ENV_KWARGS, policy=f"{policy_module}:broken", episodes=2, seed=1, metrics=False)
    with pytest.raises(RuntimeError, match="cannot be built"):
        run_sweep(cfg, tmp_path / "run", workers=1, progress=False)
    assert read_jsonl(tmp_path / "run" / "episodes.jsonl") == []


PARENT = '''
import os, signal
from benchmarks.run.local_backend import LocalPool, WorkerSpec
pool = LocalPool(WorkerSpec("GraspFoM-Clutter-v0", {ENV_KWARGS!r}, "topdown", {{}}, "t", metrics=False), workers=2)
episodes = pool.run([(0, e) for e in range(400)])
next(episodes)  # one episode done: both workers are up and busy
print(" ".join(str(proc.pid) for proc, _ in pool._procs.values()), flush=True)
os.kill(os.getpid(), signal.SIGKILL)  # the sweep's parent dies without closing its pool
'''


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False


def test_workers_of_a_killed_sweep_exit_instead_of_lingering():
    import subprocess
    import time

    parent = subprocess.Popen([sys.executable, "-c", PARENT.format(ENV_KWARGS=ENV_KWARGS)], stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True)
    pids = [int(p) for p in parent.stdout.readline().split()]  # not to EOF: orphans would hold the pipe open
    parent.wait(timeout=300)
    parent.stdout.close()
    assert len(pids) == 2
    deadline = time.monotonic() + 120  # each finishes the episode it is on, then sees the parent gone
    while any(_running(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.5)
    left = [p for p in pids if _running(p)]
    for p in left:
        os.kill(p, 9)
    assert not left, f"workers {left} outlived their parent"
