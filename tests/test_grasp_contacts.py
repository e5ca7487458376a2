"""The friction a grasp's first contacts need, on analytic surfaces: flat faces and a sphere's equator need
almost none, a 45° cone's flank needs μ = 1, a surface seen only from behind needs more than any pad has, and a
hand with nothing between its fingers gives no estimate."""

import numpy as np
import pytest
import trimesh

from graspfom.grasp import GraspGroup
from graspfom.grasp.contacts import contact_friction

#: Approach straight down (−z), closing along x.
R_DOWN = np.stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], axis=1)


def _samples(mesh):
    points, faces = trimesh.sample.sample_surface(mesh, 20000, seed=0)
    return points, mesh.face_normals[faces]


def _need(mesh, centre, width=0.04, depth=0.02):
    grasps = GraspGroup.from_poses(R_DOWN[None], np.asarray(centre, dtype=float)[None], [width], depths=[depth])
    return contact_friction(grasps, *_samples(mesh), open_margin=0.02)[0]


def test_flat_faces_and_a_sphere_need_little_friction_a_cone_flank_needs_its_slope():
    assert np.all(_need(trimesh.creation.box((0.04, 0.04, 0.06)), [0, 0, 0.02]) < 0.15)
    assert np.all(_need(trimesh.creation.icosphere(4, 0.03), [0, 0, 0]) < 0.05)
    cone = trimesh.creation.cone(0.05, 0.05)  # flank at 45°: the pads meet it where it slopes away at 45°
    np.testing.assert_allclose(_need(cone, [0, 0, 0.045], width=0.02), [1.0, 1.0], atol=0.1)


def test_a_surface_facing_away_from_a_pad_needs_unbounded_friction():
    # only the inside of a slab's far wall lies between the fingers: its normals point away from both pads' sides
    slab = trimesh.creation.box((0.004, 0.06, 0.06))
    points, normals = _samples(slab)
    points = points + [0.012, 0.0, 0.0]
    flipped = -normals  # a wall seen from its inside
    grasps = GraspGroup.from_poses(R_DOWN[None], np.array([[0.0, 0.0, 0.02]]), [0.04], depths=[0.02])
    need = contact_friction(grasps, points, flipped, open_margin=0.02)[0]
    assert np.isinf(need).any()


def test_no_estimate_without_surface_between_the_fingers_and_shapes_are_checked():
    far = trimesh.creation.box((0.02, 0.02, 0.02))
    points, normals = _samples(far)
    grasps = GraspGroup.from_poses(R_DOWN[None], np.array([[0.3, 0.0, 0.0]]), [0.04], depths=[0.02])
    assert np.isnan(contact_friction(grasps, points, normals, open_margin=0.02)).all()
    assert contact_friction(GraspGroup(), points, normals, 0.02).shape == (0, 2)
    with pytest.raises(ValueError, match="same shape"):
        contact_friction(grasps, points, normals[:10], 0.02)
