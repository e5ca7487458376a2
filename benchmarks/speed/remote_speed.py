"""Remote-policy overhead on localhost, and rows of a remote run against the same policy in-process.

    python -m benchmarks.speed.remote_speed --calls 300 --episodes 6

1. Round trip per attempt: a real 640×360 RGB-D + mask observation of ``GraspFoM-Clutter-v0`` goes to a
   :mod:`graspfom.serve` server in another process (this script with ``--serve``) answering 50 fixed
   rows; overhead = wall time of ``RemotePolicy(obs)`` (encode, send, decode, validate, build the
   output) minus the server's time inside its policy. The ``reset`` round trip is timed as well.
2. Row identity: ``topdown`` served remotely through a two-line wrapper and ``topdown`` in-process run
   the same sweep (seed, episodes, 2 workers, offline metrics); their attempt rows are compared without
   the wall-clock fields (``t_*``) and the fields naming the run (``policy``, ``config_hash``).
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROWS = 50


def _serve(kind: str, port: int) -> None:
    """The server side: ``fixed`` answers the same 50 rows, ``topdown`` wraps the in-process baseline."""
    from graspfom.serve import PolicyServer

    if kind == "topdown":
        from benchmarks.policies import make_policy

        topdown = make_policy("topdown")
        policy = lambda obs: topdown(obs).grasps.array  # noqa: E731
    else:
        rows = np.zeros((ROWS, 17))
        rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3] = np.linspace(1, 0, ROWS), 0.05, 0.02, 0.02
        rows[:, 4:13] = np.eye(3).reshape(-1)
        rows[:, 15] = 0.5
        policy = lambda obs: rows  # noqa: E731
    server = PolicyServer(policy, port=port, name=kind)
    print("ready", flush=True)
    server.serve_forever()


def _start(kind: str) -> tuple[subprocess.Popen, int]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.speed.remote_speed", "--serve", kind, "--port", str(port)],
                            stdout=subprocess.PIPE, text=True)
    if proc.stdout.readline().strip() != "ready":
        raise RuntimeError(f"the {kind} server did not start")
    return proc, port


def round_trip(calls: int) -> None:
    import gymnasium as gym

    import graspfom  # noqa: F401
    from benchmarks.policies import make_policy
    from graspfom.seeding import EpisodeStreams

    env = gym.make("GraspFoM-Clutter-v0", width=640, height=360)
    obs, _ = env.reset(seed=0)
    env.close()
    payload = sum(np.asarray(obs[k]).nbytes for k in ("rgb", "depth", "mask", "intrinsics", "T_world_cam"))
    proc, port = _start("fixed")
    try:
        remote = make_policy(f"remote:127.0.0.1:{port}")
        resets, overhead, total = [], [], []
        for i in range(calls + 10):
            t0 = time.perf_counter()
            remote.reset(EpisodeStreams(0, i).policy)
            t1 = time.perf_counter()
            out = remote(obs)
            t2 = time.perf_counter()
            if i >= 10:  # warm-up excluded
                resets.append(t1 - t0)
                total.append(t2 - t1)
                overhead.append(t2 - t1 - out.timings["remote_model"])
        remote.close()
    finally:
        proc.terminate()
        proc.wait()
    ms = lambda v, q: 1000 * float(np.quantile(v, q))  # noqa: E731
    print(f"observation {obs['depth'].shape[1]}x{obs['depth'].shape[0]} RGB-D + mask: {payload / 2**20:.2f} MiB "
          f"per act, {ROWS} rows back; {calls} calls")
    print(f"  act overhead per attempt [ms]: median {ms(overhead, 0.5):.2f}  p90 {ms(overhead, 0.9):.2f}  "
          f"max {1000 * max(overhead):.2f}   (whole call median {ms(total, 0.5):.2f})")
    print(f"  reset round trip [ms]: median {ms(resets, 0.5):.2f}  p90 {ms(resets, 0.9):.2f}")


def row_identity(episodes: int, seed: int) -> None:
    from benchmarks.run.records import read_jsonl
    from benchmarks.run.sweep import SweepConfig, run_sweep

    proc, port = _start("topdown")
    runs = {}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for name in ("topdown", f"remote:127.0.0.1:{port}"):
                out = Path(tmp) / name.replace(":", "_")
                t0 = time.perf_counter()
                run_sweep(SweepConfig(policy=name, episodes=episodes, seed=seed), out, workers=2, progress=False)
                rows = sorted(read_jsonl(out / "attempts.jsonl"), key=lambda r: (r["episode"], r["attempt"]))
                runs[name] = (rows, time.perf_counter() - t0)
    finally:
        proc.terminate()
        proc.wait()
    (local, t_local), (remote, t_remote) = runs.values()
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("t_")  # noqa: E731
                           and k not in ("policy", "config_hash")} for r in rows]
    overhead = [r["t_policy_remote_overhead"] for r in remote]
    print(f"row identity, GraspFoM-Clutter-v0 seed {seed}, {episodes} episodes, 2 workers, offline metrics: "
          f"{len(local)} in-process vs {len(remote)} remote attempt rows -> identical: {strip(local) == strip(remote)}")
    print(f"  in a sweep: remote overhead per attempt median {1000 * float(np.median(overhead)):.2f} ms; "
          f"sweep wall time {t_local:.1f} s in-process, {t_remote:.1f} s remote")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--calls", type=int, default=300, help="timed act requests (after 10 warm-up ones)")
    p.add_argument("--episodes", type=int, default=6, help="episodes of the row-identity sweeps (0: skip)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--serve", choices=["fixed", "topdown"], help=argparse.SUPPRESS)
    p.add_argument("--port", type=int, default=0, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.serve:
        _serve(args.serve, args.port)
        return
    round_trip(args.calls)
    if args.episodes:
        row_identity(args.episodes, args.seed)


if __name__ == "__main__":
    main()
