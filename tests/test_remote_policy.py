"""Remote policies: a graspfom.serve server in its own process (no MuJoCo, no torch) drives sweeps; a server
that dies mid-episode fails that episode with the reason and the next one runs; malformed replies are
rejected naming the field; model-side errors come back with their traceback."""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest
import zmq

from benchmarks.policies import make_policy
from benchmarks.policies.remote import parse_address
from benchmarks.run.records import read_jsonl
from benchmarks.run.sweep import SweepConfig, run_sweep
from graspfom.errors import PolicyError
from graspfom.seeding import EpisodeStreams
from graspfom.serve import PROTOCOL_VERSION, PolicyServer, decode, encode

ROOT = Path(__file__).resolve().parents[1]
ENV_KWARGS = {"num_objects": 1, "width": 160, "height": 120, "render_width": 80, "render_height": 60,
              "max_attempts": 1}

#: A user's model in its own process: numpy only (a vertical grasp over each masked object), plus
#: graspfom.serve. Writes its sys.modules to argv[3] when stopped with SIGTERM.
SERVER = '''
import json, os, signal, sys
import numpy as np
from graspfom.serve import PolicyServer

mode, port, modules_out = sys.argv[1], int(sys.argv[2]), sys.argv[3]


class TopOfObject:
    name = "numpy-top"
    resets = 0

    def reset(self, seed):
        self.resets += 1

    def __call__(self, obs):
        if mode == "crash" and self.resets == 2:
            os._exit(3)  # dies while answering the first act of the second episode
        K, T = obs["intrinsics"].astype(float), obs["T_world_cam"].astype(float)
        rows, meshes = [], {}
        for label in np.unique(obs["mask"])[1:]:
            v, u = np.nonzero((obs["mask"] == label) & (obs["depth"] > 0))
            z = obs["depth"][v, u].astype(float)
            p_cam = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], 1)
            p = p_cam @ T[:3, :3].T + T[:3, 3]
            top = np.array([*p[:, :2].mean(0), p[:, 2].max()])
            R_world = np.stack([[0, 0, -1.0], [1.0, 0, 0], [0, -1.0, 0]], 1)  # approach -z, closing +x
            R = T[:3, :3].T @ R_world
            t = T[:3, :3].T @ (top - T[:3, 3])
            rows.append([float(top[2]), 0.08, 0.02, 0.02, *R.ravel(), *t, label - 1])
            meshes[int(label)] = (p_cam[:4], np.array([[0, 1, 2], [0, 2, 3]]))
        return np.array(rows).reshape(-1, 17), meshes


server = PolicyServer(TopOfObject(), port=port)
signal.signal(signal.SIGTERM, lambda *_: server.stop())
print("ready", flush=True)
server.serve_forever()
with open(modules_out, "w") as f:
    json.dump(sorted(sys.modules), f)
'''


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_server(script: Path, mode: str, port: int, modules_out: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, str(script), mode, str(port), str(modules_out)], cwd=ROOT,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


@pytest.fixture()
def server_script(tmp_path):
    path = tmp_path / "serve_numpy_top.py"
    path.write_text(textwrap.dedent(SERVER))
    return path


def test_server_process_without_mujoco_or_torch_drives_a_two_worker_sweep(server_script, tmp_path):
    port = _free_port()
    proc = _start_server(server_script, "ok", port, tmp_path / "modules.json")
    try:
        cfg = SweepConfig(env_kwargs=ENV_KWARGS, policy=f"remote:127.0.0.1:{port}", episodes=2, seed=1)
        summary = run_sweep(cfg, tmp_path / "run", workers=2, progress=False)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
    modules = json.loads((tmp_path / "modules.json").read_text())
    assert "mujoco" not in modules and "torch" not in modules
    project = {m for m in modules if m.split(".")[0] in ("graspfom", "sim", "envs", "assets", "benchmarks")}
    assert project <= {"graspfom", "graspfom.serve", "graspfom.registration", "graspfom.runtime"}, project
    attempts = read_jsonl(tmp_path / "run" / "attempts.jsonl")
    episodes = read_jsonl(tmp_path / "run" / "episodes.jsonl")
    assert summary["episodes"] == 2 and summary["episodes_failed"] == 0
    assert len(attempts) == 2 and all(not e["error"] for e in episodes)
    assert len({a["host_pid"] for a in episodes}) == 2  # one connection per worker process
    for a in attempts:  # the served rows were executed, scored offline, and their meshes too
        assert a["grasp"][1] == 0.08 and a["ap"] is not None and a["cd_mm"] is not None
        assert a["t_policy_remote_model"] >= 0 and a["t_policy_remote_overhead"] >= 0


def test_server_crash_mid_episode_fails_that_episode_and_the_next_reconnects(server_script, tmp_path):
    port = _free_port()
    first = _start_server(server_script, "crash", port, tmp_path / "m1.json")
    restarted: list[subprocess.Popen] = []

    def restart_after_crash():
        first.wait(timeout=300)
        restarted.append(_start_server(server_script, "ok", port, tmp_path / "m2.json"))

    watcher = threading.Thread(target=restart_after_crash, daemon=True)
    watcher.start()
    try:
        cfg = SweepConfig(env_kwargs=ENV_KWARGS, policy=f"remote:127.0.0.1:{port}",
                          policy_overrides={"timeout_s": "60"}, episodes=3, seed=1, metrics=False)
        summary = run_sweep(cfg, tmp_path / "run", workers=1, progress=False)
    finally:
        watcher.join(timeout=60)
        for proc in [first, *restarted]:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert first.returncode == 3
    episodes = {e["episode"]: e for e in read_jsonl(tmp_path / "run" / "episodes.jsonl")}
    assert sorted(episodes) == [0, 1, 2]
    assert "the server closed the connection" in episodes[1]["error"] and "episode 1, attempt 0" in episodes[1]["error"]
    assert episodes[1]["end_reason"].startswith("policy failed: ") and episodes[1]["attempts"] == 0
    assert episodes[0]["attempts"] == episodes[2]["attempts"] == 1
    assert not episodes[0]["error"] and not episodes[2]["error"] and summary["episodes_failed"] == 1


# ------------------------------------------------------------------------------ replies, in-process servers
OBS = {"rgb": np.zeros((12, 16, 3), np.uint8), "depth": np.full((12, 16), 0.5, np.float32),
       "mask": np.zeros((12, 16), np.int32), "intrinsics": np.eye(3, dtype=np.float32),
       "T_world_cam": np.eye(4, dtype=np.float32), "views": {"side": {"depth": np.ones((2, 2), np.float32)}}}


def _rows(n=3):
    rows = np.zeros((n, 17))
    rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3] = np.arange(n, 0, -1), 0.05, 0.02, 0.02
    rows[:, 4:13] = np.eye(3).reshape(-1)
    rows[:, 15] = 0.5
    return rows


class Scripted:
    """Replies with whatever ``reply`` gives; records what it saw."""

    name = "scripted"

    def __init__(self):
        self.reply, self.seeds, self.seen = (lambda obs: _rows()), [], None

    def reset(self, seed):
        self.seeds.append(seed)

    def __call__(self, obs):
        self.seen = obs
        return self.reply(obs)


@pytest.fixture()
def served():
    policy = Scripted()
    server = PolicyServer(policy, port=0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield policy, server
    server.stop()
    thread.join(timeout=10)


def _remote(server, timeout_s="5"):
    return make_policy(f"remote:127.0.0.1:{server.port}", {"timeout_s": timeout_s})


def test_observation_and_seed_travel_as_arrays_and_rows_come_back(served):
    policy, server = served
    remote = _remote(server)
    assert remote.server_name == "scripted"
    remote.reset(EpisodeStreams(4, 2).policy)
    out = remote(OBS)
    assert policy.seeds == [EpisodeStreams(4, 2).int_seed("policy")]
    np.testing.assert_array_equal(out.grasps.array, _rows())
    assert policy.seen["depth"].dtype == np.float32 and policy.seen["views"]["side"]["depth"].shape == (2, 2)
    np.testing.assert_array_equal(policy.seen["rgb"], OBS["rgb"])
    policy.reply = lambda obs: np.zeros((0, 17), np.float32)  # no grasp is a valid answer
    assert len(remote(OBS).grasps) == 0
    tri = (np.eye(3), np.array([[0, 1, 2]]))
    wide = (2.0 * np.eye(3), np.array([[0, 1, 2]]))
    policy.reply = lambda obs: {"rows": _rows(), "meshes": {1: tri, 2: tri}, "collision_meshes": {1: wide}}
    out = remote(OBS)
    assert sorted(out.meshes) == [1, 2] and sorted(out.collision_meshes) == [1]
    np.testing.assert_array_equal(out.collision_meshes[1].vertices, 2.0 * np.eye(3))
    remote.close()


def _nan_width(obs):
    rows = _rows()
    rows[2, 1] = np.nan
    return rows


def _bad_rotation(obs):
    rows = _rows()
    rows[1, 4] = 3.0
    return rows


def _negative_width(obs):
    rows = _rows()
    rows[0, 1] = -0.01
    return rows


@pytest.mark.parametrize("reply, message", [
    (lambda obs: np.zeros((3, 16)), r"remote policy reply: rows must have shape \(N, 17\), got \(3, 16\)"),
    (_nan_width, r"remote policy reply: rows\[2\] has a NaN in width"),
    (_negative_width, r"rows\[0\] has width -0.01 m; allowed \[0.0, 1.0\] m"),
    (_bad_rotation, r"rows\[1\] has a rotation .* from SO\(3\)"),
    (lambda obs: (_rows(), {1: (np.zeros((3, 3)), np.array([[0, 1, 5]]))}), r"mesh 1: faces must be"),
    (lambda obs: {"rows": _rows(), "collision_meshes": {2: (np.full((3, 3), np.nan), np.array([[0, 1, 2]]))}},
     r"collision mesh 2: vertices must be a finite"),
])
def test_malformed_reply_is_rejected_naming_the_field(served, reply, message):
    policy, server = served
    remote = _remote(server)
    remote.reset(EpisodeStreams(0, 0).policy)
    policy.reply = reply
    with pytest.raises(PolicyError, match=message):
        remote(OBS)
    policy.reply = lambda obs: _rows()
    remote.reset(EpisodeStreams(0, 1).policy)  # a fresh connection for the next episode
    assert len(remote(OBS).grasps) == 3


def test_model_side_exception_comes_back_with_its_traceback(served):
    policy, server = served

    def broken_model(obs):
        raise RuntimeError("CUDA out of memory")

    policy.reply = broken_model
    remote = _remote(server)
    remote.reset(EpisodeStreams(0, 3).policy)
    with pytest.raises(PolicyError) as info:
        remote(OBS)
    text = str(info.value)
    assert text.startswith("remote policy raised RuntimeError: CUDA out of memory")
    assert "episode 3, attempt 0" in text and "remote traceback" in text and "broken_model" in text


def test_silent_server_times_out_and_missing_server_fails_at_build(served):
    policy, server = served
    gate = threading.Event()
    policy.reply = lambda obs: gate.wait(30) and _rows()
    remote = _remote(server, timeout_s="0.3")
    remote.reset(EpisodeStreams(0, 0).policy)
    with pytest.raises(PolicyError, match=r"no reply within 0.3 s"):
        remote(OBS)
    gate.set()
    port = _free_port()
    with pytest.raises(PolicyError, match=rf"no reply within 0.2 s .*127.0.0.1:{port}, handshake"):
        make_policy(f"remote:127.0.0.1:{port}", {"timeout_s": "0.2"})


def test_version_mismatch_is_refused_and_bad_names_are_explained(served):
    _, server = served
    sock = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(f"tcp://127.0.0.1:{server.port}")
    sock.send_multipart(encode({"op": "hello", "protocol": PROTOCOL_VERSION + 1, "client": "x"}))
    assert sock.poll(5000)
    header, _ = decode(sock.recv_multipart())
    sock.close()
    assert header["op"] == "error" and "protocol version mismatch" in header["error"]
    assert parse_address("remote:gpu-box:5555") == ("gpu-box", 5555)
    with pytest.raises(ValueError, match="remote:HOST:PORT"):
        make_policy("remote:5555")


def test_serve_module_imports_only_numpy_zmq_and_the_standard_library():
    code = ("import importlib.util, sys; before = set(sys.modules); "
            "spec = importlib.util.spec_from_file_location('serve', sys.argv[1]); "
            "spec.loader.exec_module(importlib.util.module_from_spec(spec)); "
            "print(' '.join(sorted({n.split('.')[0] for n in set(sys.modules) - before})))")
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / "graspfom" / "serve.py")], capture_output=True,
                         text=True, timeout=60, cwd="/").stdout.split()
    third_party = {n for n in out if n not in sys.stdlib_module_names and "cython" not in n}
    assert "numpy" in out and third_party <= {"numpy", "zmq"}, out


def test_readme_serve_example_answers_an_observation(tmp_path):
    code = re.search(r"```python\n(# serve_my_model.py.+?)```", (ROOT / "README.md").read_text(), re.S).group(1)
    port = _free_port()
    script = tmp_path / "serve_my_model.py"
    script.write_text(code.replace("port=5555", f"port={port}"))
    proc = subprocess.Popen([sys.executable, str(script)], cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                            stdout=subprocess.PIPE, text=True)
    try:
        assert f"--policy remote:127.0.0.1:{port}" in proc.stdout.readline()
        remote = make_policy(f"remote:127.0.0.1:{port}", {"timeout_s": "30"})
        obs = dict(OBS, intrinsics=np.array([[20.0, 0, 8], [0, 20, 6], [0, 0, 1]], np.float32),
                   T_world_cam=np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0.5], [0, 0, 0, 1]], np.float32))
        obs["mask"] = np.zeros((12, 16), np.int32)
        obs["mask"][4:8, 6:10] = 1
        remote.reset(EpisodeStreams(0, 0).policy)
        grasps = remote(obs).grasps
        remote.close()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    assert len(grasps) == 1 and grasps.object_ids.tolist() == [0]
    np.testing.assert_allclose(grasps.approaches[0], [0, 0, 1], atol=1e-6)  # straight down: the camera looks down
