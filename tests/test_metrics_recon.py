"""Reconstruction metrics: known answers."""

import numpy as np
import pytest
import trimesh

from benchmarks.metrics.recon import ReconConfig, frustum_mask, point_metrics, recon_metrics, sample_surface


@pytest.fixture(scope="module")
def sphere():
    return trimesh.creation.icosphere(subdivisions=5, radius=0.03)


def test_identical_meshes(sphere):
    r = recon_metrics(sphere.vertices, sphere.faces, sphere.vertices, sphere.faces)
    assert r.cd_mm == 0.0 and r.f1 == pytest.approx(100.0) and r.nc == pytest.approx(100.0)
    assert r.n_pred == r.n_gt == 10_000


def test_concentric_spheres_give_the_radius_gap(sphere):
    big = trimesh.creation.icosphere(subdivisions=5, radius=0.035)
    r = recon_metrics(big.vertices, big.faces, sphere.vertices, sphere.faces, config=ReconConfig(n_samples=20000))
    assert r.cd_mm == pytest.approx(5.0, abs=0.15)  # every nearest distance is ~ the 5 mm radius gap
    assert r.f1 == pytest.approx(100.0)
    assert r.nc > 99.0
    far = trimesh.creation.icosphere(subdivisions=5, radius=0.045)  # 15 mm gap > 10 mm threshold
    r = recon_metrics(far.vertices, far.faces, sphere.vertices, sphere.faces)
    assert r.f1 == 0.0 and r.cd_mm == pytest.approx(15.0, abs=0.3)


def test_pose_is_applied_and_seed_is_fixed(sphere):
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 0.5)
    moved = sphere.vertices + T[:3, 3]
    a = recon_metrics(moved, sphere.faces, sphere.vertices, sphere.faces, T_cam_gt=T)
    b = recon_metrics(moved, sphere.faces, sphere.vertices, sphere.faces, T_cam_gt=T)
    assert a == b and a.cd_mm < 1e-9


def test_point_metrics_hand_case():
    gt = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    pred = np.array([[0.0, 0, 0.005], [0.0, 0, 0.02]])
    n = np.tile([0.0, 0, 1], (2, 1))
    r = point_metrics(pred, n, gt, n, threshold=0.01)
    # acc: 0.005, 0.02 ; comp: 0.005, |(1,0,-0.005)| ; precision 1/2, recall 1/2
    comp1 = np.sqrt(1 + 0.005**2)
    assert r.cd_mm == pytest.approx(500 * ((0.005 + 0.02) / 2 + (0.005 + comp1) / 2))
    assert r.precision == pytest.approx(50) and r.recall == pytest.approx(50) and r.f1 == pytest.approx(50)
    assert r.nc == pytest.approx(100)


def test_frustum_flag(sphere):
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 0.5)
    pts = np.array([[0.0, 0, 1], [10.0, 0, 1], [0, 0, -1]])
    assert frustum_mask(pts, K, (640, 480)).tolist() == [True, False, False]
    with pytest.raises(ValueError, match="frustum"):
        recon_metrics(sphere.vertices, sphere.faces, sphere.vertices, sphere.faces, config=ReconConfig(frustum=True))
    r = recon_metrics(sphere.vertices + T[:3, 3], sphere.faces, sphere.vertices, sphere.faces, T_cam_gt=T,
                      config=ReconConfig(frustum=True), K=K, image_size=(640, 480))
    assert r.n_gt == 10_000  # the whole sphere is in view
    r = recon_metrics(sphere.vertices + T[:3, 3], sphere.faces, sphere.vertices, sphere.faces, T_cam_gt=T,
                      config=ReconConfig(frustum=True), K=K, image_size=(320, 480))
    assert 3000 < r.n_gt < 7000  # left half of the image only


def test_sample_surface_is_area_uniform():
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    pts, normals = sample_surface(box.vertices, box.faces, 60000, np.random.default_rng(1))
    counts = np.bincount(np.argmax(np.abs(normals), axis=1), minlength=3)
    assert np.all(np.abs(counts / 60000 - 1 / 3) < 0.01)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)


def test_read_only_gt_meshes_are_sampled_once_with_the_same_numbers(sphere):
    from assets.types import MeshData
    from benchmarks.metrics import recon

    gt = MeshData(sphere.vertices, sphere.faces)  # an asset's mesh: read-only arrays
    pred = trimesh.creation.icosphere(subdivisions=4, radius=0.032)
    T = np.eye(4)
    T[:3, 3] = (0.01, 0.0, 0.5)
    recon._GT_SAMPLES.clear()
    first = recon_metrics(pred.vertices + T[:3, 3], pred.faces, gt.vertices, gt.faces, T_cam_gt=T)
    assert len(recon._GT_SAMPLES) == 1
    again = recon_metrics(pred.vertices + T[:3, 3], pred.faces, gt.vertices, gt.faces, T_cam_gt=T)
    fresh = recon_metrics(pred.vertices + T[:3, 3], pred.faces, gt.vertices.copy(), gt.faces.copy(), T_cam_gt=T)
    assert first == again == fresh and len(recon._GT_SAMPLES) == 1  # writable copies are sampled, not memoised
    other = MeshData(sphere.vertices * 1.2, sphere.faces)  # another read-only mesh gets its own samples
    assert recon_metrics(pred.vertices + T[:3, 3], pred.faces, other.vertices, other.faces, T_cam_gt=T) != first
    assert len(recon._GT_SAMPLES) == 2
