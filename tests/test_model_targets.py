"""Analytic views and per-point targets on a box, checked against closed-form geometry."""

from __future__ import annotations

import numpy as np
import trimesh

from graspfom.meshes import volume_centroid
from graspfom.model import ModelConfig, targets_from_candidates
from graspfom.model.synthetic import (
    antipodal_candidates,
    occupancy_samples,
    ray_hits,
    render_partial_view,
    splat_partial_view,
)

CFG = ModelConfig()
EXT = np.array([0.06, 0.04, 0.08])
K_CAM = np.array([[300.0, 0.0, 40.0], [0.0, 300.0, 30.0], [0.0, 0.0, 1.0]])


def box_in_camera(z=0.5):
    box = trimesh.creation.box(EXT)
    return box.vertices + [0.0, 0.0, z], box.faces


def test_ray_hits_match_the_box_planes():
    v, f = box_in_camera()
    origins = np.array([[0.003, 0.007, 0.0], [0.01, 0.005, 0.5], [0.2, 0.0, 0.0]])  # off the faces' diagonals
    dirs = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t, tri, count = ray_hits(v, f, origins, dirs)
    assert np.isclose(t[0], 0.5 - EXT[2] / 2) and count[0] == 2
    assert np.isclose(t[1], EXT[0] / 2 - 0.01) and count[1] == 1  # from inside: one exit
    assert np.isinf(t[2]) and tri[2] == -1 and count[2] == 0


def test_partial_view_lies_on_the_visible_face():
    v, f = box_in_camera()
    pts, nrm, pix = render_partial_view(v, f, K_CAM, (60, 80))
    assert len(pts) > 100 and pix.shape == (len(pts), 2)
    assert np.allclose(pts[:, 2], 0.5 - EXT[2] / 2)  # only the front face is visible head-on
    assert np.allclose(nrm, [0.0, 0.0, -1.0])  # facing the camera
    s_pts, s_nrm, _ = splat_partial_view(v, f, K_CAM, (60, 80), np.random.default_rng(0), 200000)
    # splatting is approximate at silhouette pixels: within 2 mm of the face, about as many pixels
    assert np.all(np.abs(s_pts[:, 2] - (0.5 - EXT[2] / 2)) < 0.002) and abs(len(s_pts) - len(pts)) < 0.1 * len(pts)


def test_antipodal_candidates_on_the_front_face_centre():
    v, f = box_in_camera()
    p = np.array([[0.0, 0.0, 0.5 - EXT[2] / 2]])
    R, d, mu, free, width = antipodal_candidates(v, f, p, np.array([[0.0, 0.0, -1.0]]), num_angles=4, depths=(0.02,))
    assert R.shape == (1, 4, 3, 3) and np.allclose(R[0, :, :, 0], [0.0, 0.0, 1.0])
    closing = np.abs(R[0, :, :2, 1])  # |y| components along the box's x / y axes
    along_x, along_y = np.argmax(closing[:, 0]), np.argmax(closing[:, 1])
    assert np.isclose(mu[0, along_x], 0.0) and np.isclose(width[0, along_x], EXT[0])
    assert np.isclose(mu[0, along_y], 0.0) and np.isclose(width[0, along_y], EXT[1])
    diagonal = [k for k in range(4) if k not in (along_x, along_y)]
    assert np.all(mu[0, diagonal] > 0.5) and np.all(free[0])


def test_occupancy_labels_match_the_box():
    v, f = box_in_camera()
    pts, labels = occupancy_samples(v, f, 0.15, np.array([0.0, 0.0, 0.5]), 2000, np.random.default_rng(0))
    inside = np.all(np.abs(pts - [0.0, 0.0, 0.5]) < EXT / 2, axis=1)
    assert np.mean(labels == inside) > 0.995 and 0.1 < labels.mean() < 0.9
    assert np.allclose(volume_centroid(v, f), [0.0, 0.0, 0.5])


def test_targets_follow_their_definitions():
    v, f = box_in_camera()
    pts, nrm, _ = render_partial_view(v, f, K_CAM, (60, 80))
    R, d, mu, free, _ = antipodal_candidates(v, f, pts, nrm, num_angles=6, depths=(0.01, 0.03))
    occ_p, occ_l = np.zeros((4, 3)), np.zeros(4)
    t = targets_from_candidates(pts, R, d, mu, free, volume_centroid(v, f), occ_p, occ_l, CFG)
    assert np.all((t.graspness >= 0) & (t.graspness <= 1)) and np.isclose(t.graspness.max(), 1.0)
    assert np.all(t.quality[t.positive] > 0) and np.all(t.quality[~t.positive] == 0)
    assert np.all(np.abs(t.pose) <= 1.0) and np.all(t.pose[~t.positive] == 0)
    assert np.allclose(t.quality[t.positive], 1.0)  # a box has mu = 0 grasps everywhere on its face
    centre = np.argmin(np.linalg.norm(pts[:, :2], axis=1))
    edge = np.argmax(np.linalg.norm(pts[:, :2], axis=1))
    # the best grasp at the face centre closes on the line at depth d/2 behind the face: r = EXT_z/2 - d/2
    d_best = t.pose[centre, 6] * 0.5 * (CFG.depth_max - CFG.depth_min) + 0.5 * (CFG.depth_max + CFG.depth_min)
    assert np.isclose(t.affordance[centre], np.exp(-((EXT[2] / 2 - d_best / 2) ** 2) / (2 * 0.03**2)), atol=2e-3)
    assert t.affordance[edge] < t.affordance[centre]
    assert np.isclose(d_best, 0.03)  # quality ties go to the deeper of the two candidate depths
