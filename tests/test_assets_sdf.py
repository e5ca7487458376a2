"""Object SDFs from meshes (GraspNet conventions) and cached grasp labels."""

import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from assets.sdf import SAMPLE_SEED, compute_sdf, inside_mesh, object_grasp_labels, object_sdf, surface_samples
from assets.types import MeshData
from graspfom.grasp.annotate import AnnotatorConfig


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPFOM_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_sphere_and_box_against_analytic():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    sdf = compute_sdf(sphere)
    q = np.random.default_rng(0).uniform(-0.04, 0.04, (2000, 3))
    np.testing.assert_allclose(sdf.query(q), np.linalg.norm(q, axis=1) - 0.03, atol=3e-4)
    assert sdf.resolution == 0.002
    np.testing.assert_allclose(sdf.origin, sphere.vertices.min(axis=0) - 0.02)
    box = trimesh.creation.box((0.05, 0.08, 0.12))
    sdf = compute_sdf(box, resolution=0.003, padding=0.01)
    q = np.random.default_rng(1).uniform(-1, 1, (2000, 3)) * [0.034, 0.049, 0.069]  # inside the grid
    d = np.abs(q) - [0.025, 0.04, 0.06]
    true = np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(axis=1), 0)
    near = np.abs(true) < 0.006
    assert np.abs(sdf.query(q[near]) - true[near]).max() < 1e-3  # exact distances near the surface
    assert np.abs(sdf.query(q) - true).max() < 2e-3
    assert np.all(np.sign(sdf.query(q[np.abs(true) > 1e-3])) == np.sign(true[np.abs(true) > 1e-3]))


def test_object_sdf_is_cached(cache):
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.02)
    a = object_sdf(MeshData(mesh.vertices, mesh.faces))
    files = list((cache / "sdf").glob("*.npz"))
    assert len(files) == 1
    b = object_sdf(mesh)
    np.testing.assert_array_equal(a.values, b.values)
    c = object_sdf(mesh, resolution=0.003)
    assert c.resolution == 0.003 and len(list((cache / "sdf").glob("*.npz"))) == 2


def test_bad_parameters():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    with pytest.raises(ValueError, match="padding"):
        compute_sdf(mesh, resolution=0.002, padding=0.001)
    with pytest.raises(ValueError, match="resolution"):
        compute_sdf(mesh, resolution=0.5)
    with pytest.raises(TypeError, match="ObjectAsset"):
        object_sdf("mesh.obj")


def test_object_grasp_labels_cached(cache):
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.025)
    cfg = AnnotatorConfig(max_points=4, num_views=12)
    a = object_grasp_labels(mesh, cfg, resolution=0.003, progress=False)
    assert a["scores"].shape == (4, 12, 12, 4) and (a["scores"] > 0).any()
    assert len(list((cache / "grasp_labels").glob("*.npz"))) == 1
    b = object_grasp_labels(mesh, cfg, resolution=0.003, progress=False)
    np.testing.assert_array_equal(a["scores"], b["scores"])


def test_surface_samples_cached_equal_to_the_seeded_draw_and_read_without_trimesh(cache, tmp_path):
    box = trimesh.creation.box((0.05, 0.08, 0.12))
    mesh = MeshData(np.asarray(box.vertices), np.asarray(box.faces))
    a = surface_samples(mesh, 700)
    np.testing.assert_array_equal(a, trimesh.sample.sample_surface(box, 700, seed=SAMPLE_SEED)[0])
    assert len(list((cache / "surface_samples").glob("*.npz"))) == 1
    np.testing.assert_array_equal(surface_samples(mesh, 700), a)
    assert surface_samples(mesh, 300).shape == (300, 3) and len(list((cache / "surface_samples").glob("*.npz"))) == 2
    # a process that finds them cached reads them without importing trimesh (0.45 s of an oracle worker's start)
    np.save(tmp_path / "v.npy", mesh.vertices), np.save(tmp_path / "f.npy", mesh.faces)
    code = (f"import sys, numpy as np; from assets.sdf import surface_samples; from assets.types import MeshData; "
            f"m = MeshData(np.load(r'{tmp_path / 'v.npy'}'), np.load(r'{tmp_path / 'f.npy'}')); "
            f"p = surface_samples(m, 700); np.save(r'{tmp_path / 'p.npy'}', p); print('trimesh' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ), check=True)
    assert run.stdout.strip() == "False", run.stderr
    np.testing.assert_array_equal(np.load(tmp_path / "p.npy"), a)


def test_inside_mesh_sees_walls_thinner_than_the_sdf_grid():
    # A tube with a 1.5 mm wall (a cup's or a bowl's): no 2 mm grid cell lies inside it, so the SDF's sign calls
    # its inside outside; inside_mesh must agree with the analytic truth everywhere, near the wall and far from it.
    r_in, r_out, h = 0.030, 0.0315, 0.06
    tube = trimesh.creation.annulus(r_min=r_in, r_max=r_out, height=h, sections=256)
    mesh = MeshData(np.asarray(tube.vertices), np.asarray(tube.faces))
    sdf = compute_sdf(tube)
    rng = np.random.default_rng(0)
    ang = rng.uniform(0, 2 * np.pi, 4000)
    r = np.concatenate([rng.uniform(r_in - 0.004, r_out + 0.004, 3000), rng.uniform(0.0, 0.045, 1000)])
    z = rng.uniform(-0.04, 0.04, 4000)
    q = np.stack([r * np.cos(ang), r * np.sin(ang), z], axis=1)
    # the 256-gon's inner and outer faces lie within 3 µm of the circles: keep clear of them by 10 µm
    clear = (np.minimum(np.abs(r - r_in), np.abs(r - r_out)) > 1e-5) & (np.abs(np.abs(z) - h / 2) > 1e-5)
    truth = (r > r_in) & (r < r_out) & (np.abs(z) < h / 2)
    got = inside_mesh(q, mesh, sdf)
    assert truth[clear].sum() > 300
    np.testing.assert_array_equal(got[clear], truth[clear])
    u = sdf.to_grid(q)
    by_sign = sdf.query_grid(u) < 0
    assert by_sign[clear & truth].mean() < 0.5  # what the grid alone gets wrong (the old occupancy labels)
    box = trimesh.creation.box((0.05, 0.08, 0.12))  # thick walls: both agree away from the faces
    p = rng.uniform(-0.04, 0.04, (2000, 3)) * [1, 1.5, 2]
    d = np.abs(p) - [0.025, 0.04, 0.06]
    inside = np.all(d < 0, axis=1)
    far = np.abs(np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(axis=1), 0)) > 1e-5
    got = inside_mesh(p, MeshData(np.asarray(box.vertices), np.asarray(box.faces)), compute_sdf(box))
    np.testing.assert_array_equal(got[far], inside[far])


def test_a_grown_mesh_holds_every_point_closer_than_the_growth_to_its_surface():
    # MeshInside.grown: inside, or nearer to the surface than `by` — against the analytic distance to a box and to
    # the 1.5 mm tube (whose wall it must thicken from both sides).
    from assets.sdf import MeshInside

    rng = np.random.default_rng(1)
    box = trimesh.creation.box((0.05, 0.08, 0.12))
    test = MeshInside(MeshData(np.asarray(box.vertices), np.asarray(box.faces)), compute_sdf(box))
    p = rng.uniform(-0.035, 0.035, (4000, 3)) * [1, 1.4, 2]
    d = np.abs(p) - [0.025, 0.04, 0.06]
    dist = np.where(np.all(d < 0, axis=1), 0.0, np.linalg.norm(np.maximum(d, 0), axis=1))  # 0 inside
    by = 0.0025
    clear = np.abs(dist - by) > 1e-6
    np.testing.assert_array_equal(test.grown(p, by)[clear], (dist < by)[clear])
    assert ((dist > 0) & (dist < by)).sum() > 50  # outside, within reach: now inside
    r_in, r_out, h = 0.030, 0.0315, 0.06
    tube = trimesh.creation.annulus(r_min=r_in, r_max=r_out, height=h, sections=256)
    test = MeshInside(MeshData(np.asarray(tube.vertices), np.asarray(tube.faces)), compute_sdf(tube))
    r = rng.uniform(r_in - 0.005, r_out + 0.005, 3000)
    ang, z = rng.uniform(0, 2 * np.pi, 3000), rng.uniform(-0.02, 0.02, 3000)
    q = np.stack([r * np.cos(ang), r * np.sin(ang), z], axis=1)
    radial = np.maximum(r_in - r, 0) + np.maximum(r - r_out, 0)  # |z| < h/2 - 1 cm: the side walls only
    clear = np.abs(radial - by) > 1e-4  # the 256-gon lies within 3 µm of the circles
    np.testing.assert_array_equal(test.grown(q, by)[clear], (radial < by)[clear])
    with pytest.raises(ValueError, match="by must be"):
        test.grown(q, 0.01)
