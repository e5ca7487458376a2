"""Checkpoint round trip (weights_only=True) and mismatch / corruption errors naming the field."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from graspfom.model import MODEL_PRESETS, CheckpointError, GraspFoM, load_checkpoint, save_checkpoint
from graspfom.model.checkpoint import checkpoint_dict

CFG = MODEL_PRESETS["gfom-tiny"]


def model_with_weights(config=CFG):
    torch.manual_seed(0)
    model = GraspFoM(config)
    torch.nn.init.normal_(model.updater.out.weight, std=0.05)
    model.set_anchors(np.random.default_rng(0).uniform(-1, 1, (config.num_anchors, 7)))
    return model


def test_round_trip_restores_weights_anchors_and_metadata(tmp_path):
    model = model_with_weights()
    path = save_checkpoint(tmp_path / "m.pt", model, step=12, metrics={"loss": 0.5}, data_hash="abc")
    raw = torch.load(path, weights_only=True)  # plain data only
    assert raw["format_version"] == 1 and raw["config"] == CFG.to_dict() and raw["step"] == 12
    loaded, ckpt = load_checkpoint(path, expected_config=CFG)
    assert ckpt["metrics"] == {"loss": 0.5} and ckpt["data_hash"] == "abc"
    assert torch.equal(loaded.anchors, model.anchors)
    for (name, a), (_, b) in zip(model.state_dict().items(), loaded.state_dict().items()):
        assert torch.equal(a, b), name
    assert not loaded.training
    assert path.stat().st_size < 20e6


def test_default_model_checkpoint_is_small(tmp_path):
    path = save_checkpoint(tmp_path / "s.pt", GraspFoM(MODEL_PRESETS["gfom-S"]))
    assert path.stat().st_size < 20e6


def test_config_mismatch_names_the_fields(tmp_path):
    path = save_checkpoint(tmp_path / "m.pt", model_with_weights())
    with pytest.raises(CheckpointError, match=r"num_anchors: expected 12, checkpoint has 8"):
        load_checkpoint(path, expected_config=dataclasses.replace(CFG, num_anchors=12))


def test_weights_that_do_not_fit_the_config_name_the_parameter(tmp_path):
    ckpt = checkpoint_dict(model_with_weights())
    ckpt["model"]["e_mode.linear.weight"] = torch.zeros(3, CFG.d_model)
    torch.save(ckpt, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match=r"model\.e_mode\.linear\.weight.*\(3, 32\)"):
        load_checkpoint(tmp_path / "bad.pt")


@pytest.mark.parametrize("mutate,pattern", [
    (lambda c: c.pop("anchors"), r"lacks field\(s\) \['anchors'\]"),
    (lambda c: c.update(format_version=99), "format_version"),
    (lambda c: c["config"].update(hidden_size=5), "hidden_size"),
    (lambda c: c["model"].pop("h_surf.head.1.bias"), "missing"),
])
def test_bad_fields_are_named(tmp_path, mutate, pattern):
    ckpt = checkpoint_dict(model_with_weights())
    mutate(ckpt)
    torch.save(ckpt, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match=pattern):
        load_checkpoint(tmp_path / "bad.pt")


def test_corrupt_or_missing_file(tmp_path):
    path = save_checkpoint(tmp_path / "m.pt", model_with_weights())
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.pt")


def test_inference_settings_are_rewritten_and_nothing_else(tmp_path):
    from graspfom.model import with_inference_settings

    path = save_checkpoint(tmp_path / "m.pt", model_with_weights(), step=3, data_hash="abc")
    out = with_inference_settings(path, tmp_path / "n.pt", {"mesh_resolution": 24, "seed_budget": None})
    before, after = torch.load(path, weights_only=True), torch.load(out, weights_only=True)
    assert after["config"] == {**before["config"], "mesh_resolution": 24, "seed_budget": None}
    assert after["step"] == 3 and after["data_hash"] == "abc" and torch.equal(after["anchors"], before["anchors"])
    assert all(torch.equal(after["model"][k], v) for k, v in before["model"].items())
    assert load_checkpoint(out)[0].config.mesh_resolution == 24
    with pytest.raises(ValueError, match="d_model"):  # the weights depend on it
        with_inference_settings(path, tmp_path / "x.pt", {"d_model": 64})
    with pytest.raises(ValueError, match="mesh_smooth"):
        with_inference_settings(path, tmp_path / "x.pt", {"mesh_smooth": -1})
    assert not (tmp_path / "x.pt").exists()
