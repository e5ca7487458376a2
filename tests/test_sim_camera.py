"""Rendering with the real MuJoCo renderer: depth back-projection, masks, intrinsics, noise, determinism."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from graspfom.grasp import transform_points
from sim import CameraConfig, DepthNoise, SimConfig, Simulator, look_at_camera
from sim.camera import deproject
from sim.primitives import box_asset, cylinder_asset, resting_pose, ycb_asset


@pytest.fixture(scope="module")
def scene():
    assets = [box_asset(), ycb_asset("061_foam_brick"), cylinder_asset()]
    poses = [resting_pose(assets[0], (0.0, -0.08), 0.3), resting_pose(assets[1], (0.06, 0.08), -0.5),
             resting_pose(assets[2], (-0.1, 0.05))]
    side = CameraConfig(width=320, height=240, fx=300.0, fy=300.0, cx=160.0, cy=120.0,
                        T_world_cam=look_at_camera((0.0, 0.55, 0.4)), name="side")
    sim = Simulator(assets, poses, SimConfig(extra_cameras=(side,)))
    sim.settle()
    yield sim, assets
    sim.close()


def _world_points(view, sel):
    return transform_points(view.T_world_cam, deproject(view.depth, view.intrinsics, sel))


def test_observation_types_and_shapes(scene):
    sim, _ = scene
    obs = sim.observe()
    assert obs.rgb.shape == (360, 640, 3) and obs.rgb.dtype == np.uint8
    assert obs.depth.shape == (360, 640) and obs.depth.dtype == np.float32
    assert obs.mask.shape == (360, 640) and obs.mask.dtype == np.int32
    np.testing.assert_allclose(obs.intrinsics, [[463.6, 0, 325.7], [0, 463.6, 174.8], [0, 0, 1]])
    assert set(np.unique(obs.mask)) == {0, 1, 2, 3}
    assert set(obs.extra) == {"side"} and obs.extra["side"].depth.shape == (240, 320)
    only_depth = sim.observe(rgb=False, mask=False)
    assert only_depth.rgb is None and only_depth.mask is None
    np.testing.assert_array_equal(only_depth.depth, obs.depth)


@pytest.mark.parametrize("camera", ["main", "side"])
def test_table_pixels_deproject_to_table_plane(scene, camera):
    sim, _ = scene
    obs = sim.observe()
    view = obs if camera == "main" else obs.extra["side"]
    sel = (view.mask == 0) & (view.depth > 0)
    assert sel.sum() > 0.5 * sel.size
    p = _world_points(view, sel)
    assert np.abs(p[:, 2]).max() < 1e-3


def _distance_to_mesh(points, vertices, faces, k=64):
    """Exact point-to-surface distance over the k faces with the nearest centroids (no rtree needed)."""
    tri = vertices[faces]
    k = min(k, len(tri))
    _, idx = cKDTree(tri.mean(axis=1)).query(points, k=k)
    cand = tri[idx.ravel()]
    closest = trimesh.triangles.closest_point(cand, np.repeat(points, k, axis=0))
    d = np.linalg.norm(closest - np.repeat(points, k, axis=0), axis=1).reshape(len(points), k)
    return d.min(axis=1)


def test_object_pixels_deproject_onto_their_mesh(scene):
    sim, assets = scene
    obs = sim.observe()
    rng = np.random.default_rng(0)
    for slot, asset in enumerate(assets):
        p = _world_points(obs, obs.mask == slot + 1)
        assert len(p) > 200, f"slot {slot} barely visible"
        p = p[rng.choice(len(p), size=min(400, len(p)), replace=False)]
        T = sim.object_pose(slot)
        dist = _distance_to_mesh(p, transform_points(T, asset.visual.vertices), asset.visual.faces)
        assert dist.max() < 2e-3, f"slot {slot}: {dist.max() * 1e3:.2f} mm off the mesh"


def test_robot_is_parked_out_of_view(scene):
    sim, _ = scene
    from sim.camera import FrameRenderer

    r = FrameRenderer(sim.model, sim.index.is_robot_geom.astype(np.int32))
    try:
        for cam in sim.config.cameras:
            _, _, m = r.render(sim.data, sim.index.cam_ids[cam.name], cam.width, cam.height, False, False, True)
            assert (m > 0).sum() == 0
    finally:
        r.close()


def test_depth_noise_uses_the_sensor_stream(scene):
    sim, _ = scene
    noisy = Simulator(sim.objects, [sim.object_pose(k) for k in range(3)],
                      SimConfig(depth_noise=DepthNoise(sigma_m=0.002, dropout=0.1, gamma_shape=None)))
    clean = sim.observe().depth
    a = noisy.observe(np.random.default_rng(7)).depth
    b = noisy.observe(np.random.default_rng(7)).depth
    c = noisy.observe(np.random.default_rng(8)).depth
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    valid = (a > 0) & (clean > 0)
    assert 0.85 < valid.sum() / (clean > 0).sum() < 0.95  # ~10 % dropout
    assert 0.001 < np.std(a[valid] - clean[valid]) < 0.004
    with pytest.raises(ValueError, match="sensor_rng"):
        noisy.observe()
    noisy.close()


def test_same_scene_gives_bit_identical_depth():
    a = box_asset()
    depths = []
    for _ in range(2):
        sim = Simulator([a, a], [resting_pose(a, (0.0, 0.0), 0.2), resting_pose(a, (0.02, 0.0), 0.0)
                                 @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.06], [0, 0, 0, 1.0]])])
        sim.settle(1.0)
        depths.append(sim.observe(rgb=False, mask=False).depth)
        sim.close()
    assert np.array_equal(depths[0], depths[1])


def test_remove_object_hides_it(scene):
    sim, _ = scene
    snap = sim.snapshot()
    sim.remove_object(1)
    obs = sim.observe()
    assert (obs.mask == 2).sum() == 0 and (obs.mask == 1).sum() > 0
    states = sim.object_states()
    assert states[1].removed and not states[1].on_table and states[0].on_table
    sim.restore(snap)
    assert (sim.observe().mask == 2).sum() > 0
    with pytest.raises(ValueError, match="slot"):
        sim.remove_object(7)


def test_render_view_shows_robot(scene):
    sim, _ = scene
    img = sim.render_view(320, 240)
    assert img.shape == (240, 320, 3) and img.std() > 5


def test_has_rendered_once_a_view_was_rendered(scene):
    from sim.camera import has_rendered

    scene[0].observe(rgb=False, depth=False)
    assert has_rendered()  # a child forked from this process could not render (envs.base refuses to)


def test_collision_hulls_are_not_uploaded_and_images_are_unchanged(scene):
    import mujoco

    from sim.camera import FrameRenderer
    from sim.objects import COLLISION_GROUP

    sim, _ = scene
    m = sim.model
    mesh_geoms = m.geom_type == mujoco.mjtGeom.mjGEOM_MESH
    hulls = np.unique(m.geom_dataid[mesh_geoms & (m.geom_group == COLLISION_GROUP)])
    assert len(hulls) > 0
    faces, graphs = m.mesh_facenum.copy(), m.mesh_graphadr.copy()
    slim = FrameRenderer(m, sim.index.mask_lut, undrawn_meshes=hulls)
    full = FrameRenderer(m, sim.index.mask_lut)  # every mesh uploaded
    np.testing.assert_array_equal(m.mesh_facenum, faces)  # the model is restored
    np.testing.assert_array_equal(m.mesh_graphadr, graphs)
    cam = sim.index.cam_ids["main"]
    for a, b in zip(slim.render(sim.data, cam, 320, 240), full.render(sim.data, cam, 320, 240)):
        np.testing.assert_array_equal(a, b)
    # what it saves is real: a renderer that skips a drawn mesh loses that object in the image
    visual = np.unique(m.geom_dataid[mesh_geoms & (m.geom_group != COLLISION_GROUP)])
    broken = FrameRenderer(m, sim.index.mask_lut, undrawn_meshes=visual)
    assert not np.array_equal(broken.render(sim.data, cam, 320, 240)[2], full.render(sim.data, cam, 320, 240)[2])
    for r in (slim, full, broken):
        r.close()
