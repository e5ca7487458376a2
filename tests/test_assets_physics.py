"""Mass properties (assets.physics) against closed-form solids."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from assets.physics import YCB_MASSES_KG, mass_properties
from assets.types import MeshData


def _md(m: trimesh.Trimesh) -> MeshData:
    return MeshData(m.vertices, m.faces)


def _box_inertia(mass, a, b, c):
    return mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def test_watertight_box_density_mass_and_inertia():
    a, b, c = 0.04, 0.06, 0.10
    box = trimesh.creation.box(extents=[a, b, c])
    box.apply_translation([0.01, -0.02, 0.05])
    props = mass_properties(_md(box), True, (_md(box),), density=800.0)
    assert props.mass == pytest.approx(800.0 * a * b * c, rel=1e-9)
    np.testing.assert_allclose(props.com, [0.01, -0.02, 0.05], atol=1e-12)
    np.testing.assert_allclose(props.inertia, _box_inertia(props.mass, a, b, c), rtol=1e-9, atol=1e-15)
    assert props.inertia_source == "watertight mesh" and "density 800" in props.mass_source


def test_measured_mass_scales_inertia():
    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    props = mass_properties(_md(box), True, (_md(box),), mass=0.2, mass_source="scale")
    assert props.mass == 0.2 and props.mass_source == "measured: scale"
    np.testing.assert_allclose(props.inertia, _box_inertia(0.2, 0.05, 0.05, 0.05), rtol=1e-9)


def test_open_mesh_uses_union_of_hulls_with_parallel_axis():
    # two unit-density boxes side by side = one 0.08 x 0.04 x 0.04 box
    left = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    left.apply_translation([-0.02, 0, 0])
    right = left.copy()
    right.apply_translation([0.04, 0, 0])
    open_mesh = trimesh.Trimesh(left.vertices, left.faces[:-2])  # not watertight
    props = mass_properties(_md(open_mesh), False, (_md(left), _md(right)), density=1000.0)
    assert props.inertia_source == "convex hulls"
    assert props.mass == pytest.approx(1000.0 * 0.08 * 0.04 * 0.04, rel=1e-9)
    np.testing.assert_allclose(props.com, 0.0, atol=1e-12)
    np.testing.assert_allclose(props.inertia, _box_inertia(props.mass, 0.08, 0.04, 0.04), rtol=1e-9, atol=1e-15)


def test_bad_mass_or_density_rejected():
    box = _md(trimesh.creation.box(extents=[0.05, 0.05, 0.05]))
    with pytest.raises(ValueError, match="mass"):
        mass_properties(box, True, (box,), mass=-1.0)
    with pytest.raises(ValueError, match="density"):
        mass_properties(box, True, (box,), density=0.0)


def test_measured_masses_are_plausible():
    assert len(YCB_MASSES_KG) == 21
    assert all(0.005 < m < 1.0 for m in YCB_MASSES_KG.values())


def test_cached_mass_properties_are_the_computed_ones_and_read_back(tmp_path, monkeypatch):
    import assets.physics as physics

    mug = trimesh.creation.annulus(r_min=0.03, r_max=0.04, height=0.08)
    args = (_md(mug), True, (_md(mug),), None, 700.0, "")
    fresh = mass_properties(*args)
    first = physics.cached_mass_properties(*args, root=tmp_path)
    assert len(list((tmp_path / physics.MASS_KIND).glob("*.npz"))) == 1

    def refuse(*a, **k):
        raise AssertionError("computed again instead of read from the cache")

    monkeypatch.setattr(physics, "mass_properties", refuse)
    again = physics.cached_mass_properties(*args, root=tmp_path)
    for p in (first, again):  # bit-identical to the integration: the physics must not move by a last bit
        assert p.mass == fresh.mass and p.volume == fresh.volume
        assert np.array_equal(p.com, fresh.com) and np.array_equal(p.inertia, fresh.inertia)
        assert (p.mass_source, p.inertia_source) == (fresh.mass_source, fresh.inertia_source)
    with pytest.raises(AssertionError, match="computed again"):  # another density is another entry
        physics.cached_mass_properties(_md(mug), True, (_md(mug),), None, 701.0, "", root=tmp_path)
