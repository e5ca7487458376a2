"""The shipped checkpoint loads as documented and its grasps on held-out rendered sim views (seed 1000;
the training views are seed 0) get a better offline AP than the same number of random grasps on the
observed surface (benchmarks.policies "random")."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graspfom.model import DATA_FIELDS, MODEL_PRESETS, load_checkpoint
from graspfom.policy import SHIPPED_CHECKPOINT, GraspFoMPolicy, GraspFoMPolicyConfig

HELD_OUT_SEED = 1000
VIEWS = (0, 1)


def test_shipped_checkpoint_loads_with_its_provenance():
    assert SHIPPED_CHECKPOINT.exists(), f"{SHIPPED_CHECKPOINT} is missing; see assets/data/checkpoints/MODEL_CARD.md"
    assert SHIPPED_CHECKPOINT.stat().st_size < 20 * 2**20
    model, ckpt = load_checkpoint(SHIPPED_CHECKPOINT, expected_config=MODEL_PRESETS["gfom-S"], ignore=DATA_FIELDS)
    assert len(ckpt["data_hash"]) == 64 and ckpt["step"] > 0 and "opt" not in ckpt
    assert torch.isfinite(model.anchors).all() and model.anchors.shape == (MODEL_PRESETS["gfom-S"].num_anchors, 7)
    assert np.isfinite(ckpt["metrics"]["train_total"]) and np.isfinite(ckpt["metrics"]["val_total"])
    card = (SHIPPED_CHECKPOINT.parent / "MODEL_CARD.md").read_text()
    assert ckpt["data_hash"] in card and "python -m graspfom.train" in card


@pytest.fixture(scope="module")
def held_out():
    import gymnasium

    import graspfom  # noqa: F401  (registers the env ids)
    from benchmarks.metrics.ap import EvalObject
    from benchmarks.datagen.train_eval import evaluate_view

    env = gymnasium.make("GraspFoM-Clutter-v0", object_set="ycb:seen", num_objects=5, width=320, height=240,
                         robot="floating")
    policy = GraspFoMPolicy(GraspFoMPolicyConfig(checkpoint=str(SHIPPED_CHECKPOINT), meshes=False))
    cache: dict[str, EvalObject] = {}
    rows = [evaluate_view(env, view, HELD_OUT_SEED, policy, cache) for view in VIEWS]
    env.close()
    return rows


def test_shipped_grasps_beat_random_grasps_on_held_out_views(held_out):
    for r in held_out:
        assert r.n_grasps > 0
    ap = np.mean([r.ap for r in held_out])
    ap_random = np.mean([r.ap_random for r in held_out])
    assert ap > ap_random, (ap, ap_random)
