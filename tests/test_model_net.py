"""GraspFoM module: shapes, the updater flag, external latents, losses on a real box view."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from graspfom.grasp import look_rotation, make_transform
from graspfom.model import (
    LOSS_NAMES,
    MODEL_PRESETS,
    AnchoredDiffusion,
    GraspFoM,
    GraspFoMPredictor,
    ObjectObservation,
    collate_objects,
    collate_targets,
    fit_anchor_bank,
    graspfom_losses,
)
from graspfom.model.synthetic import analytic_view

CFG = MODEL_PRESETS["gfom-tiny"]
K_CAM = np.array([[320.0, 0.0, 64.0], [0.0, 320.0, 48.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def views():
    torch.set_num_threads(1)
    out = []
    for i, ext in enumerate([(0.05, 0.04, 0.07), (0.03, 0.06, 0.05)]):
        box = trimesh.creation.box(ext)
        T = make_transform(look_rotation([0.3 - 0.5 * i, 0.2, 1.0], [1.0, 0.3, 0.0]), [0.02 * i, 0.0, 0.45])
        out.append(analytic_view(box.vertices, box.faces, T, K_CAM, (96, 128), CFG, np.random.default_rng(i)))
    return out


def make_model(config, views, seed=0):
    torch.manual_seed(seed)
    model = GraspFoM(config)
    model.set_anchors(fit_anchor_bank(np.concatenate([v.candidate_targets for v in views]), config,
                                      np.random.default_rng(0)))
    return model


def test_encode_shapes(views):
    model = make_model(CFG, views).eval()
    batch = collate_objects([v.prepared for v in views])
    enc = model.encode(batch)
    b, n, d, k = 2, CFG.num_points, CFG.d_model, CFG.num_anchors
    assert enc.latent.shape == enc.latent_updated.shape == (b, *CFG.latent_shape)
    assert enc.tokens.shape == enc.pose_features.shape == (b, n, d)
    assert enc.grasp_logits.shape == enc.quality.shape == enc.affordance_logits.shape == enc.omega.shape == (b, n)
    assert enc.mode_logits.shape == (b, n, k) and enc.p_bar.shape == (b, n, 3)
    assert torch.all(enc.omega[~batch.valid] == 0)
    assert torch.equal(enc.latent_updated, enc.latent)  # zero-initialised updater starts from the prior
    x = model.denoise(enc.pose_features[0, :5], model.anchors[:5], torch.zeros(5, dtype=torch.long))
    assert torch.equal(x, model.anchors[:5])  # zero-initialised D_theta output: identity at the start


def test_losses_are_finite_and_all_terms_present(views):
    model = make_model(CFG, views)
    targets = collate_targets([v.targets for v in views], CFG.num_points)
    batch = collate_objects([v.prepared for v in views])
    terms = graspfom_losses(model, AnchoredDiffusion(CFG), batch, targets, torch.Generator().manual_seed(0))
    assert set(terms.terms) == set(LOSS_NAMES) and torch.isfinite(terms.total)
    terms.total.backward()
    assert model.updater.out.weight.grad is not None and model.updater.out.weight.grad.abs().sum() > 0


def test_updater_off_changes_nothing_but_the_latent_update(views):
    on = make_model(CFG, views)
    torch.nn.init.normal_(on.updater.out.weight, std=0.05)  # a "trained" updater with a non-zero residual
    off = GraspFoM(dataclasses.replace(CFG, updater=False))
    missing, unexpected = off.load_state_dict(on.state_dict(), strict=False)
    assert not missing and unexpected and all(k.startswith("updater.") for k in unexpected)
    on.eval(), off.eval()
    batch = collate_objects([v.prepared for v in views])
    with torch.no_grad():
        e_on, e_off = on.encode(batch), off.encode(batch)
    for name in ("latent", "tokens", "pose_features", "grasp_logits", "quality", "affordance_logits", "mode_logits"):
        assert torch.equal(getattr(e_on, name), getattr(e_off, name)), name
    assert torch.equal(e_off.latent_updated, e_off.latent)
    assert not torch.allclose(e_on.latent_updated, e_on.latent)
    obs = [ObjectObservation(v.points, v.normals, np.zeros_like(v.points)) for v in views]
    # Widths read from the observed points only: the grasps do not see the latent update. (The default
    # width_mode="completed" centres the fingers on the decoded surface, which the update does shape.)
    observed = {"width_mode": "centred"}
    g_on = GraspFoMPredictor(on, overrides=observed).predict(obs, np.random.default_rng(1))
    g_off = GraspFoMPredictor(off, overrides=observed).predict(obs, np.random.default_rng(1))
    assert all(np.array_equal(a.grasps.array, b.grasps.array) for a, b in zip(g_on, g_off))
    terms_off = graspfom_losses(off, AnchoredDiffusion(off.config), batch,
                                collate_targets([v.targets for v in views], CFG.num_points), torch.Generator())
    assert float(terms_off.terms["rec_upd"].detach()) == 0.0


def test_external_prior_uses_the_given_latent(views):
    cfg = dataclasses.replace(CFG, prior="external")
    model = make_model(cfg, views).eval()
    assert model.prior is None
    latents = [np.random.default_rng(i).normal(size=cfg.latent_shape).astype(np.float32) for i in range(2)]
    batch = collate_objects([v.prepared for v in views], latents)
    enc = model.encode(batch)
    assert torch.allclose(enc.latent, torch.as_tensor(np.stack(latents)))
    with pytest.raises(ValueError, match="external"):
        model.encode(collate_objects([v.prepared for v in views]))


def test_missing_anchor_bank_is_an_actionable_error(views):
    model = GraspFoM(CFG)
    with pytest.raises(ValueError, match="set_anchors"):
        GraspFoMPredictor(model)
    with pytest.raises(ValueError, match="set_anchors"):
        graspfom_losses(model, AnchoredDiffusion(CFG), collate_objects([views[0].prepared]),
                        collate_targets([views[0].targets], CFG.num_points), torch.Generator())
