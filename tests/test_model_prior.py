"""Prior contract: grid sampling convention, normalisation, built-in prior, SAM 3D adapter (fake pipeline), cache."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from graspfom.errors import CacheError
from graspfom.model import CompletionPrior, LatentCache, ModelConfig, PriorOutput, PriorUnavailable, Sam3dPrior
from graspfom.model.prior import from_latent_coords, normalization_from_points, sample_grid, to_latent_coords

CFG = ModelConfig()


def test_sample_grid_reads_the_ij_raster_at_voxel_centres():
    g = 16
    grid = torch.arange(g**3, dtype=torch.float32).reshape(1, 1, g, g, g)  # value = (i*G + j)*G + k
    ijk = np.array([[0, 0, 0], [3, 7, 11], [15, 2, 9]])
    p_bar = torch.as_tensor(-1.0 + (2 * ijk + 1) / g, dtype=torch.float32)[None]
    values = sample_grid(grid, p_bar)[0, :, 0].numpy()
    assert np.allclose(values, (ijk[:, 0] * g + ijk[:, 1]) * g + ijk[:, 2])


def test_latent_coords_round_trip_and_observed_points_inside_the_cube():
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.05, -0.04, 0.5], [0.05, 0.04, 0.56], size=(300, 3))
    scale, shift = normalization_from_points(pts, CFG)
    R = Rotation.random(random_state=1).as_matrix()
    p_bar = to_latent_coords(torch.as_tensor(pts)[None], torch.tensor([scale]), torch.as_tensor(shift)[None],
                             torch.as_tensor(R)[None])[0].numpy()
    assert np.allclose(from_latent_coords(p_bar, scale, shift, R), pts)
    p_bar_id = to_latent_coords(torch.as_tensor(pts)[None], torch.tensor([scale]), torch.as_tensor(shift)[None],
                                torch.eye(3, dtype=torch.float64)[None])[0].numpy()
    assert np.abs(p_bar_id).max() <= 1.0 / CFG.box_scale + 1e-9
    assert np.isclose(p_bar_id[:, 2].min(), -1.0 / CFG.box_scale)  # the front-most point
    assert shift[2] + scale / 2 > pts[:, 2].max() + 0.05  # the cube reaches well behind the visible surface


def test_completion_prior_latent_shape_and_padding_invariance():
    torch.manual_seed(0)
    prior = CompletionPrior(CFG).eval()
    rng = np.random.default_rng(1)
    pts = torch.as_tensor(rng.uniform([-0.03, -0.03, 0.5], [0.03, 0.03, 0.53], (1, 200, 3)), dtype=torch.float32)
    scale, shift = normalization_from_points(pts[0].numpy(), CFG)
    args = (torch.tensor([scale], dtype=torch.float32), torch.as_tensor(shift, dtype=torch.float32)[None],
            torch.eye(3)[None])
    z = prior(pts, torch.ones(1, 200, dtype=torch.bool), *args)
    assert z.shape == (1, *CFG.latent_shape) and torch.isfinite(z).all()
    padded = torch.cat([pts, torch.full((1, 50, 3), 9.0)], dim=1)  # padding rows must not matter
    valid = torch.cat([torch.ones(1, 200), torch.zeros(1, 50)], dim=1).bool()
    assert torch.allclose(prior(padded, valid, *args), z, atol=1e-5)


class FakeSam3dPipeline:
    """Stands in for SAM 3D's InferencePipelinePointMap: same `run` signature and output keys."""

    def __init__(self):
        self.calls = []
        self.shape = torch.randn(1, 4096, 8, generator=torch.Generator().manual_seed(0))
        self.rotation = torch.tensor([[np.cos(0.3), 0.0, np.sin(0.3), 0.0]])  # wxyz, 0.6 rad about y
        self.translation = torch.tensor([[0.1, -0.2, 0.7]])
        self.scale = torch.tensor([[0.15, 0.15, 0.15]])

    def run(self, rgba, mask, seed=None, stage1_only=False, pointmap=None):
        self.calls.append(dict(rgba=rgba, mask=mask, seed=seed, stage1_only=stage1_only, pointmap=pointmap))
        return {"shape": self.shape, "rotation": self.rotation, "translation": self.translation, "scale": self.scale}


def test_sam3d_adapter_conventions_with_fake_pipeline():
    fake = FakeSam3dPipeline()
    rgb = np.full((4, 5, 3), 200, np.uint8)
    mask = np.zeros((4, 5), bool)
    mask[1:3, 1:4] = True
    pm = np.random.default_rng(0).normal(size=(4, 5, 3)) + [0, 0, 1]
    out = Sam3dPrior(pipeline=fake)(rgb, mask, pm)
    call = fake.calls[0]
    assert call["stage1_only"] and call["rgba"].shape == (4, 5, 4) and np.array_equal(call["rgba"][..., 3] > 0, mask)
    assert np.allclose(call["pointmap"], pm * [-1, -1, 1], atol=1e-6)  # OpenCV -> PyTorch3D camera
    tokens = fake.shape[0].numpy()
    assert out.latent.shape == (8, 16, 16, 16)
    assert np.allclose(out.latent[:, 2, 5, 7], tokens[(2 * 16 + 5) * 16 + 7])  # token order = ij raster
    C = np.diag([-1.0, -1.0, 1.0])
    R_y = Rotation.from_rotvec([0, 0.6, 0]).as_matrix()
    assert np.allclose(out.R_cam_lat, C @ R_y, atol=1e-6) and np.isclose(np.linalg.det(out.R_cam_lat), 1.0)
    assert np.allclose(out.shift, [-0.1, 0.2, 0.7]) and np.isclose(out.scale, 0.15)
    # x_cam = s (C R) x_obj + C t: the latent cube corner x_obj = 0.5 maps through from_latent_coords (p_bar = 1)
    x_obj = np.array([[0.5, -0.5, 0.5]])
    x_p3d = 0.15 * x_obj @ R_y.T + [0.1, -0.2, 0.7]
    assert np.allclose(from_latent_coords(2 * x_obj, out.scale, out.shift, out.R_cam_lat), x_p3d @ C.T)


def test_sam3d_adapter_without_package_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "sam3d_objects", None)
    with pytest.raises(PriorUnavailable, match="pip install") as info:
        Sam3dPrior()
    assert "prior='builtin'" in str(info.value) and isinstance(info.value, ImportError)


def test_latent_cache_round_trip_and_errors(tmp_path):
    cache = LatentCache(tmp_path)
    rng = np.random.default_rng(0)
    out = PriorOutput(latent=rng.normal(size=(8, 16, 16, 16)).astype(np.float32), scale=0.2,
                      shift=np.array([0.0, 0.1, 0.6]), R_cam_lat=np.eye(3))
    key = "scene_0003/realsense/0042/obj_017"
    assert key not in cache
    path = cache.save(key, out)
    assert key in cache and path.parent == tmp_path and cache.path_for("scene_0003/realsense/0042/obj_018") != path
    back = cache.load(key)
    assert np.allclose(back.latent, out.latent, atol=2e-3) and back.scale == 0.2 and np.allclose(back.shift, out.shift)
    fake = FakeSam3dPipeline()
    prior = Sam3dPrior(pipeline=fake)
    img = np.zeros((2, 2, 3), np.uint8)
    cache.get_or_compute("view-b", prior, img, np.ones((2, 2), bool), np.ones((2, 2, 3)))
    cache.get_or_compute("view-b", prior, img, np.ones((2, 2), bool), np.ones((2, 2, 3)))
    assert len(fake.calls) == 1
    with pytest.raises(CacheError, match="no cached latent"):
        cache.load("missing")
    with pytest.raises(CacheError, match="`latent` has shape"):
        cache.load(key, latent_shape=(8, 8, 8, 8))
    path.write_bytes(b"not an npz")
    with pytest.raises(CacheError, match="corrupt"):
        cache.load(key)


def test_builtin_prior_implements_the_protocol(tmp_path):
    from graspfom.model.prior import BuiltinPrior

    torch.manual_seed(0)
    prior = BuiltinPrior(CompletionPrior(CFG).eval())
    pm = np.full((6, 8, 3), np.nan)
    pm[1:5, 2:7] = np.random.default_rng(0).uniform([-0.02, -0.02, 0.5], [0.02, 0.02, 0.52], (4, 5, 3))
    mask = np.isfinite(pm[..., 2])
    out = prior(np.zeros((6, 8, 3), np.uint8), mask, pm)
    assert out.latent.shape == CFG.latent_shape and np.allclose(out.R_cam_lat, np.eye(3))
    assert np.allclose((out.scale, *out.shift), (CFG.box_scale * np.ptp(pm[mask], 0).max(),
                                                 *normalization_from_points(pm[mask], CFG)[1]))
    LatentCache(tmp_path).save("v", out)
    with pytest.raises(ValueError, match="no finite point"):
        prior(np.zeros((6, 8, 3), np.uint8), np.zeros((6, 8), bool), pm)


def test_compiled_channels_last_sampler_equals_grid_sample_inside_on_and_outside_the_cube():
    from graspfom.model.trilinear import sample_channels_last

    g = torch.Generator().manual_seed(3)
    grid = torch.randn(1, 32, 16, 16, 16, generator=g)
    # inside, on voxel centres, on the faces and corners of the cube, and beyond it (the border value)
    p = torch.cat([torch.rand(500, 3, generator=g) * 2 - 1, torch.rand(200, 3, generator=g) * 3.0 - 1.5,
                   torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0], [1.0, -1.0, 0.0], [-1 + 1 / 16, 1 - 1 / 16, 0.0]])])
    expected = sample_grid(grid, p[None])[0].numpy()
    got = sample_channels_last(grid[0].permute(1, 2, 3, 0).numpy(), p.numpy())
    assert got.shape == expected.shape and got.dtype == np.float32
    np.testing.assert_allclose(got, expected, rtol=0, atol=2e-6 * float(np.abs(expected).max()))
    with pytest.raises(ValueError, match="grid must be"):
        sample_channels_last(np.zeros((4, 4, 5, 2)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="p_bar must be"):
        sample_channels_last(np.zeros((4, 4, 4, 2)), np.zeros((1, 2)))
    assert sample_channels_last(np.zeros((4, 4, 4, 2)), np.zeros((0, 3))).shape == (0, 2)


def test_inference_query_is_the_decoder_function():
    from graspfom.model import GraspFoM

    torch.manual_seed(0)
    decoder = GraspFoM(CFG).h_surf.eval()
    latent = torch.randn(3, CFG.latent_channels, CFG.latent_res, CFG.latent_res, CFG.latent_res)
    p = torch.rand(3, 400, 3) * 2.2 - 1.1
    with torch.no_grad():
        expected = decoder.query(decoder.feature_grid(latent), p)
        got = decoder.query_inference(decoder.inference_grid(latent), p)
    assert got.shape == expected.shape == (3, 400)
    torch.testing.assert_close(got, expected, rtol=0, atol=1e-5 * float(expected.abs().max()))
