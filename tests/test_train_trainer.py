"""The trainer on a small analytic data set written in the real shard format: resume equals an
uninterrupted run, checkpoints carry config + anchors + data hash + metrics, and 2-process gloo DDP
(really two processes under torchrun) ends with identical weights on both ranks."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from graspfom.errors import ConfigError
from graspfom.grasp import look_rotation, make_transform
from graspfom.model import DATA_FIELDS, MODEL_PRESETS, load_checkpoint
from graspfom.model.synthetic import analytic_view
from graspfom.train import (
    DatasetError,
    ObjectSample,
    ObjectViewDataset,
    TrainConfig,
    param_digest,
    train,
    write_manifest,
    write_shard,
)

K_CAM = np.array([[300.0, 0.0, 48.0], [0.0, 300.0, 40.0], [0.0, 0.0, 1.0]])
TINY = MODEL_PRESETS["gfom-tiny"]


def _samples() -> list[ObjectSample]:
    meshes = [trimesh.creation.box((0.05, 0.04, 0.07)), trimesh.creation.cylinder(radius=0.025, height=0.08,
                                                                                   sections=16)]
    out, rng = [], np.random.default_rng(0)
    for view in range(6):
        mesh = meshes[view % 2]
        R = look_rotation(rng.normal(size=3) + [0, 0, 2.0], rng.normal(size=3))
        T_cam_obj = make_transform(R, [rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), 0.45])
        v = analytic_view(mesh.vertices, mesh.faces, T_cam_obj, K_CAM, (80, 96), TINY, rng, num_occupancy=256,
                          num_angles=6)
        p = v.prepared
        t = v.targets
        m = p.num_valid
        out.append(ObjectSample(points=p.points[:m], normals=p.normals[:m], rgb=np.full((m, 3), 128, np.uint8),
                                graspness=t.graspness, quality=t.quality, affordance=t.affordance,
                                positive=t.positive, pose=t.pose, occ_points=t.occ_points, occ_labels=t.occ_labels,
                                anchor_poses=v.candidate_targets[:200], view=view, object_id=view % 2,
                                name=f"shape{view % 2}", T_cam_obj=T_cam_obj))
    return out


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data")
    samples = _samples()
    shards = []
    for i, chunk in enumerate((samples[:3], samples[3:])):
        name = f"shard-{i:06d}.npz"
        shards.append({"file": name, "sha256": write_shard(root / name, chunk), "views": [3 * i, 3 * i + 3],
                       "samples": len(chunk)})
    write_manifest(root, {"params": {"kind": "analytic test set"}, "params_hash": "test", "views": 6,
                          "complete": True, "shards": shards})
    return root


def _config(data: Path, out: Path, steps: int, **kw) -> TrainConfig:
    base = dict(data=str(data), out=str(out), preset="gfom-tiny", steps=steps, batch_size=2, lr=1e-3,
                val_fraction=0.2, val_every=0, ckpt_every=2, log_every=1, val_samples=4, seed=3)
    return TrainConfig(**{**base, **kw})


def test_dataset_round_trip(dataset_dir):
    ds = ObjectViewDataset(dataset_dir)
    ref = _samples()
    assert len(ds) == len(ref) == 6
    for got, want in zip((ds[i] for i in range(len(ds))), ref):
        np.testing.assert_allclose(got.points, want.points, atol=1e-7)
        np.testing.assert_array_equal(got.positive, want.positive)
        np.testing.assert_allclose(got.pose, want.pose, atol=1e-6)
        np.testing.assert_array_equal(got.occ_labels, want.occ_labels.astype(np.uint8))
        np.testing.assert_allclose(got.T_cam_obj, want.T_cam_obj)
        assert got.name == want.name and got.view == want.view
    assert len(ds.anchor_targets()) == sum(len(s.anchor_poses) for s in ref)
    assert len(ObjectViewDataset(dataset_dir, views=[0, 5])) == 2


def test_corrupt_or_missing_data_is_named(dataset_dir, tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    with pytest.raises(DatasetError, match="manifest.json does not exist"):
        ObjectViewDataset(bad)
    for f in dataset_dir.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    shard = bad / "shard-000001.npz"
    shard.write_bytes(shard.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(DatasetError, match="shard-000001.npz has sha256"):
        ObjectViewDataset(bad)


def test_resume_equals_uninterrupted_run(dataset_dir, tmp_path):
    torch.set_num_threads(1)
    full = train(_config(dataset_dir, tmp_path / "full", 4))
    train(_config(dataset_dir, tmp_path / "cut", 2))
    with pytest.raises(ConfigError, match="--resume"):
        train(_config(dataset_dir, tmp_path / "cut", 4))
    resumed = train(_config(dataset_dir, tmp_path / "cut", 4), resume=True)
    assert full.step == resumed.step == 4
    m_full, ckpt = load_checkpoint(tmp_path / "full" / "model.pt", expected_config=TINY)
    m_cut, _ = load_checkpoint(tmp_path / "cut" / "model.pt", expected_config=TINY)
    assert param_digest(m_full) == param_digest(m_cut)
    init = train(_config(dataset_dir, tmp_path / "zero", 1))  # a different trajectory changes the weights
    assert param_digest(load_checkpoint(init.out / "model.pt")[0]) != param_digest(m_full)
    # the checkpoint carries what the shipped model needs
    assert ckpt["step"] == 4 and ckpt["data_hash"] == ObjectViewDataset(dataset_dir).data_hash
    assert ckpt["anchors"].shape == (TINY.num_anchors, 7) and torch.equal(ckpt["anchors"], m_full.anchors)
    assert {"train_total", "val_total", "step_s_mean", "peak_mem_mb"} <= set(ckpt["metrics"])
    assert "opt" not in ckpt and "opt" in torch.load(tmp_path / "full" / "checkpoint.pt", weights_only=True)
    log = [json.loads(line) for line in (tmp_path / "full" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log if r["event"] == "train"] == [1, 2, 3, 4]
    assert all(r["step_s"] > 0 and r["peak_mem_mb"] > 0 for r in log if r["event"] == "train")


def test_resume_refuses_other_data(dataset_dir, tmp_path):
    train(_config(dataset_dir, tmp_path / "run", 1))
    other = tmp_path / "other"
    other.mkdir()
    for f in dataset_dir.iterdir():
        (other / f.name).write_bytes(f.read_bytes())
    manifest = json.loads((other / "manifest.json").read_text())
    write_manifest(other, {**manifest, "params_hash": "another"})
    with pytest.raises(ConfigError, match="was trained on data"):
        train(_config(other, tmp_path / "run", 2), resume=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ddp_two_gloo_processes_end_with_identical_weights(dataset_dir, tmp_path):
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr", "127.0.0.1",
           "--master_port", str(_free_port()), "-m", "graspfom.train", "--data", str(dataset_dir), "--out", str(out),
           "--preset", "gfom-tiny", "--steps", "3", "--batch-size", "2", "--lr", "1e-3", "--val-fraction", "0.2",
           "--val-every", "0", "--ckpt-every", "0", "--log-every", "1", "--seed", "5"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    ranks = [json.loads((out / "ranks" / f"rank-{r}.json").read_text()) for r in (0, 1)]
    assert ranks[0]["param_sha256"] == ranks[1]["param_sha256"]
    assert ranks[0]["first_batch"] != ranks[1]["first_batch"], "ranks drew the same data: sync proves nothing"
    model, ckpt = load_checkpoint(out / "model.pt")
    assert param_digest(model) == ranks[0]["param_sha256"] and ckpt["step"] == 3
    start = json.loads((out / "log.jsonl").read_text().splitlines()[0])
    assert start["world_size"] == 2


def test_learning_rate_schedule_and_config_errors(tmp_path):
    cfg = TrainConfig(data="d", out="o", steps=100, lr=1e-3, lr_schedule="cosine", warmup_steps=10, min_lr_ratio=0.1)
    assert cfg.learning_rate(0) == pytest.approx(1e-4) and cfg.learning_rate(9) == pytest.approx(1e-3)
    assert cfg.learning_rate(10) == pytest.approx(1e-3) and cfg.learning_rate(100) == pytest.approx(1e-4)
    lrs = [cfg.learning_rate(s) for s in range(10, 100)]
    assert all(a >= b for a, b in zip(lrs, lrs[1:]))
    assert TrainConfig(data="d", out="o").learning_rate(5000) == 1e-4  # the AdamW 1e-4, constant
    with pytest.raises(ConfigError, match="preset 'gfom-XL' is unknown; available"):
        TrainConfig(data="d", out="o", preset="gfom-XL")
    with pytest.raises(ConfigError, match="lr_schedule"):
        TrainConfig(data="d", out="o", lr_schedule="step")


def test_model_fields_train_one_variant_per_setting(dataset_dir, tmp_path):
    from graspfom.train.__main__ import build_parser
    from graspfom.train.config import parse_model_overrides

    assert parse_model_overrides(["K=4", "T_max=40", "updater=off"], "gfom-tiny") == {
        "num_anchors": 4, "t_max": 40, "updater": False}
    with pytest.raises(ConfigError, match="override K='four': expected int"):
        parse_model_overrides(["K=four"], "gfom-tiny")
    with pytest.raises(ConfigError, match="unknown ModelConfig fields \\['anchors'\\]"):
        _config(dataset_dir, tmp_path / "x", 2, model={"anchors": 4})
    args = build_parser().parse_args(["--data", "d", "--out", "o", "--model", "K=4", "--model", "t_max=40"])
    assert args.model == ["K=4", "t_max=40"]
    cfg = _config(dataset_dir, tmp_path / "k4", 2, model={"num_anchors": 4})
    train(cfg)
    model, _ = load_checkpoint(tmp_path / "k4" / "model.pt")
    assert model.config.num_anchors == 4 and model.config == replace(TINY, num_anchors=4)
    assert model.anchors.shape[0] == 4


def test_warm_start_begins_at_the_init_weights_and_anchors_and_refuses_another_config(dataset_dir, tmp_path):
    from graspfom.model.checkpoint import CheckpointError

    train(_config(dataset_dir, tmp_path / "base", 2))
    base, _ = load_checkpoint(tmp_path / "base" / "model.pt")
    # lr tiny: one step moves the weights by ~1e-12, so the result must sit at the init weights, not at a fresh init
    train(_config(dataset_dir, tmp_path / "warm", 1, init=str(tmp_path / "base" / "model.pt"), lr=1e-12))
    warm, _ = load_checkpoint(tmp_path / "warm" / "model.pt")
    assert torch.equal(warm.anchors, base.anchors)
    for (name, a), (_, b) in zip(base.state_dict().items(), warm.state_dict().items()):
        assert torch.allclose(a.float(), b.float(), atol=1e-6), name
    start = json.loads((tmp_path / "warm" / "log.jsonl").read_text().splitlines()[0])
    assert start["event"] == "start" and start["init"].endswith("model.pt")
    with pytest.raises(CheckpointError, match="num_anchors"):
        train(_config(dataset_dir, tmp_path / "other", 1, init=str(tmp_path / "base" / "model.pt"),
                      model={"num_anchors": 4}))


def test_a_model_learns_the_occupancy_its_data_label_and_a_fine_tune_may_change_it(dataset_dir, tmp_path):
    # Data labelled against objects grown by 2 mm (DatagenConfig.occupancy_dilation) make a model whose meshes
    # are shrunk back by 2 mm, also as a fine-tune of a model of the objects themselves; a model config that says
    # otherwise is refused, naming the field.
    import shutil

    grown = tmp_path / "grown"
    shutil.copytree(dataset_dir, grown)
    manifest = json.loads((grown / "manifest.json").read_text())
    manifest["params"] = {**manifest["params"], "occupancy_dilation": 0.002}
    (grown / "manifest.json").write_text(json.dumps(manifest))
    train(_config(dataset_dir, tmp_path / "base", 1))
    assert load_checkpoint(tmp_path / "base" / "model.pt")[0].config.occupancy_dilation == 0.0
    train(_config(grown, tmp_path / "fine", 1, init=str(tmp_path / "base" / "model.pt")))
    fine, _ = load_checkpoint(tmp_path / "fine" / "model.pt", expected_config=TINY, ignore=DATA_FIELDS)
    assert fine.config.occupancy_dilation == 0.002
    with pytest.raises(ConfigError, match="occupancy_dilation"):
        train(_config(grown, tmp_path / "bad", 1, model={"occupancy_dilation": 0.0}))
