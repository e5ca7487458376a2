"""Truncated anchored diffusion: forward process, DDIM from anchors, schedule/config checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from graspfom.errors import ConfigError
from graspfom.model import AnchoredDiffusion, GraspFoM, ModelConfig

CFG = ModelConfig()


def anchors(n=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(n, 7, generator=g) * 1.6 - 0.8


def test_timesteps_follow_config():
    assert AnchoredDiffusion(CFG).ddim_timesteps() == [16, 12, 8, 4]
    assert AnchoredDiffusion(dataclasses.replace(CFG, num_refine=2)).ddim_timesteps() == [16, 8]
    steps = AnchoredDiffusion(CFG).sample_timesteps(5000, torch.Generator().manual_seed(0))
    assert int(steps.min()) == 0 and int(steps.max()) == CFG.t_max - 1


def test_ddim_with_zero_noise_and_ideal_denoiser_returns_the_anchor():
    diff = AnchoredDiffusion(CFG)
    a = anchors()
    # the ideal denoiser for a point mass at each anchor: x0 = x_t / sqrt(abar_t) when x_t carries no noise
    ideal = lambda x_t, t: x_t / diff.alphas_cumprod[t].float().sqrt()[:, None]  # noqa: E731
    out = diff.sample(ideal, a, noise=None)
    assert torch.allclose(out, a, atol=1e-6)


def test_ddim_returns_the_denoised_pose():
    diff = AnchoredDiffusion(CFG)
    target = anchors(seed=1)
    calls = []

    def denoiser(x_t, t):
        calls.append(int(t[0]))
        return target

    out = diff.sample(denoiser, anchors(), noise=torch.randn(6, 7, generator=torch.Generator().manual_seed(2)))
    assert torch.allclose(out, target)
    assert calls == diff.ddim_timesteps()


def test_real_denoiser_zero_noise_is_deterministic_and_matches_manual_chain():
    torch.manual_seed(0)
    cfg = dataclasses.replace(CFG, d_model=32, num_heads=2)
    model = GraspFoM(cfg).eval()
    for p in model.denoiser.out.parameters():  # make D_theta non-trivial
        torch.nn.init.normal_(p, std=0.05)
    diff = AnchoredDiffusion(cfg)
    h = torch.randn(6, cfg.d_model, generator=torch.Generator().manual_seed(3))
    den = lambda x, t: model.denoise(h, x, t)  # noqa: E731
    a = anchors()
    out1, out2 = diff.sample(den, a), diff.sample(den, a)
    assert torch.equal(out1, out2)
    x = diff.initial_state(a, None)
    ab = diff.alphas_cumprod.float()
    steps = diff.ddim_timesteps()
    with torch.no_grad():
        for i, t in enumerate(steps):
            x0 = den(x, torch.full((6,), t)).clamp(-1, 1)
            if i + 1 < len(steps):
                eps = (x - ab[t].sqrt() * x0) / (1 - ab[t]).sqrt()
                x = ab[steps[i + 1]].sqrt() * x0 + (1 - ab[steps[i + 1]]).sqrt() * eps
    assert torch.allclose(out1, x0, atol=1e-6)
    assert not torch.allclose(out1, a, atol=1e-3)


def test_forward_process_is_anchored_and_truncated():
    diff = AnchoredDiffusion(CFG)
    a = anchors(1).repeat(20000, 1)
    t = torch.full((20000,), CFG.t_max - 1)
    x_t = diff.q_sample(a, t, torch.randn(a.shape, generator=torch.Generator().manual_seed(0)))
    abar = float(diff.alphas_cumprod[CFG.t_max - 1])
    assert torch.allclose(x_t.mean(0), a[0] * abar**0.5, atol=0.01)
    assert np.isclose(float(x_t.std(0).mean()), (1 - abar) ** 0.5, rtol=0.03)
    assert (1 - abar) ** 0.5 < 0.25  # truncation keeps hypotheses near their anchor


def test_training_loss_is_zero_for_a_perfect_denoiser():
    diff = AnchoredDiffusion(CFG)
    x0 = anchors(seed=4)
    loss = diff.training_loss(lambda x_t, t: x0, x0, anchors(), torch.zeros(6, dtype=torch.long), torch.randn(6, 7))
    assert torch.allclose(loss, torch.zeros(6))


@pytest.mark.parametrize("field,value", [("t_init", 50), ("num_refine", 18), ("t_max", 0), ("num_anchors", 0)])
def test_bad_diffusion_config_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        dataclasses.replace(CFG, **{field: value})


def test_denoiser_shares_one_pose_feature_over_its_k_hypotheses():
    torch.manual_seed(0)
    model = GraspFoM(CFG).eval()
    for p in model.denoiser.parameters():  # non-trivial weights (the gates and output start at zero)
        torch.nn.init.normal_(p, std=0.2)
    s, k = 6, CFG.num_anchors
    h, x = torch.randn(s, CFG.d_model), torch.randn(s * k, 7)
    t = torch.full((s * k,), 12, dtype=torch.long)
    with torch.no_grad():
        shared = model.denoise(h, x, t)
        repeated = model.denoise(h.repeat_interleave(k, dim=0), x, t)  # one feature per row
    torch.testing.assert_close(shared, repeated, rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="must divide"):
        model.denoise(h[:5], x, t)
    t_mixed = t.clone()
    t_mixed[1] = 4  # two hypotheses of the first seed at different timesteps
    with pytest.raises(ValueError, match="share their timestep"):
        model.denoise(h, x, t_mixed)
