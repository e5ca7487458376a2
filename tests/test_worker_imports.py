"""What a sweep worker imports: a heuristic policy's worker loads neither torch nor trimesh once the caches hold
its objects (meshes, hulls, mass properties, SDFs), so it starts without paying for them; the top-down baseline,
which estimates no normals and has no meshes to score, does not load ``scipy.spatial`` either (KD-trees)."""

from __future__ import annotations

import json
import subprocess
import sys

WORKER = """
import json, sys, warnings
warnings.simplefilter("ignore")
from benchmarks.run.local_backend import WorkerSpec, build_worker
from benchmarks.run.episode import run_episode
spec = WorkerSpec("GraspFoM-Clutter-v0", {}, "topdown", {}, "test")
env, policy, metrics = build_worker(spec)
for seed in range(2):
    env.reset(seed=seed)
run_episode(env, policy, spec.episode_key(0, 0), metrics)  # the offline metrics load cached SDFs
env.close()
print(json.dumps(sorted(m for m in ("torch", "trimesh", "networkx", "scipy.spatial") if m in sys.modules)))
"""


def _worker_imports() -> list[str]:
    out = subprocess.run([sys.executable, "-c", WORKER], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_heuristic_worker_with_warm_caches_imports_neither_torch_nor_trimesh_nor_kd_trees():
    first = _worker_imports()  # may build what the cache lacks (trimesh then loads the mesh files)
    assert "torch" not in first
    assert _worker_imports() == []
