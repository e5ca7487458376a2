"""Mesh loading, safe repair and validation (assets.mesh) on real trimesh files."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from assets.errors import MeshError
from assets.mesh import load_mesh, repair_mesh


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    """Keeps every cache write of these tests out of the user's $GRASPFOM_CACHE."""
    monkeypatch.setenv("GRASPFOM_CACHE", str(tmp_path / "graspfom_cache"))


def _write(path, mesh: trimesh.Trimesh):
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(path)
    return path


def test_box_loads_watertight_with_metric_extents(tmp_path):
    path = _write(tmp_path / "box.stl", trimesh.creation.box(extents=[0.05, 0.03, 0.1]))
    mesh, report = load_mesh(path, "box")
    assert report.watertight
    np.testing.assert_allclose(mesh.extents, [0.05, 0.03, 0.1], atol=1e-9)
    assert report.volume == pytest.approx(0.05 * 0.03 * 0.1, rel=1e-6)
    assert not mesh.vertices.flags.writeable


def test_scale_converts_millimetres(tmp_path):
    path = _write(tmp_path / "box_mm.ply", trimesh.creation.box(extents=[50.0, 30.0, 100.0]))
    mesh, report = load_mesh(path, "box_mm", scale=0.001)
    np.testing.assert_allclose(mesh.extents, [0.05, 0.03, 0.1], atol=1e-9)
    assert report.scale == 0.001


def test_object_100x_too_large_suggests_scale(tmp_path):
    path = _write(tmp_path / "big.obj", trimesh.creation.box(extents=[50.0, 30.0, 100.0]))  # millimetres
    with pytest.raises(MeshError, match=r"'big'.*big\.obj.*outside.*scale=0\.001"):
        load_mesh(path, "big")


def test_tiny_object_rejected(tmp_path):
    path = _write(tmp_path / "tiny.stl", trimesh.creation.box(extents=[0.001, 0.001, 0.002]))
    with pytest.raises(MeshError, match="tiny"):
        load_mesh(path, "tiny")


def test_missing_and_unreadable_files_name_object_and_file(tmp_path):
    with pytest.raises(MeshError, match=r"'ghost'.*nope\.ply.*does not exist"):
        load_mesh(tmp_path / "nope.ply", "ghost")
    bad = tmp_path / "garbage.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99\nend_header\n\x00\x01")
    with pytest.raises(MeshError, match=r"'garbage'.*garbage\.ply"):
        load_mesh(bad, "garbage")
    txt = tmp_path / "notes.txt"
    txt.write_text("hello")
    with pytest.raises(MeshError, match="suffix"):
        load_mesh(txt, "notes")


def test_nan_vertices_rejected(tmp_path):
    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    v = np.array(box.vertices)
    v[0, 0] = np.nan
    path = tmp_path / "nan.obj"
    lines = [f"v {a} {b} {c}" for a, b, c in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in box.faces]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(MeshError, match="NaN"):
        load_mesh(path, "nan")


def test_repair_merges_duplicates_drops_debris_and_fixes_winding():
    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    # unmerged copy: every face has its own vertices; flip half the faces; add a tiny far-away fragment
    tri = box.triangles.copy()
    tri[::2] = tri[::2, ::-1]
    debris = trimesh.creation.box(extents=[0.001, 0.001, 0.001])
    debris.apply_translation([0.2, 0, 0])
    soup = trimesh.util.concatenate([trimesh.Trimesh(**trimesh.triangles.to_kwargs(tri), process=False), debris])
    soup = trimesh.Trimesh(soup.vertices, np.vstack([soup.faces, soup.faces[:1]]), process=False)  # a duplicate face
    repaired, info = repair_mesh(soup)
    assert info["fragments_dropped"] == 1
    assert info["faces_removed"] >= 1
    assert repaired.is_watertight and repaired.is_winding_consistent
    assert repaired.volume == pytest.approx(0.05 ** 3, rel=1e-6)
    assert len(repaired.vertices) == 8


def test_repairs_open_meshes_and_several_bodies_are_reported_naming_the_object(tmp_path):
    two = trimesh.util.concatenate([trimesh.creation.box(extents=[0.04] * 3),
                                    trimesh.creation.box(extents=[0.04] * 3).apply_translation([0.1, 0, 0])])
    open_box = trimesh.creation.box(extents=[0.05] * 3)
    open_box.update_faces(np.arange(len(open_box.faces)) != 0)  # one face missing
    with pytest.warns(UserWarning, match=r"object 'pair'.*2 separate bodies"):
        load_mesh(_write(tmp_path / "pair.stl", two), "pair")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean mesh is loaded silently
        _, report = load_mesh(_write(tmp_path / "clean.stl", trimesh.creation.box(extents=[0.05] * 3)), "clean")
    assert report.watertight
    with pytest.warns(UserWarning, match=r"object 'lid'.*(filled holes|still open)"):
        load_mesh(_write(tmp_path / "lid.stl", open_box), "lid")


def test_a_prepared_mesh_is_cached_by_file_bytes_and_scale_and_loads_identically(tmp_path):
    import warnings

    from assets.cache import cache_root
    from assets.mesh import MESH_KIND

    path = _write(tmp_path / "a" / "box.stl", trimesh.creation.box(extents=[0.05, 0.04, 0.03]))
    first, report = load_mesh(path, "box")
    entries = list((cache_root() / MESH_KIND).glob("*.npz"))
    assert len(entries) == 1
    copy = _write(tmp_path / "b" / "same.stl", trimesh.creation.box(extents=[0.05, 0.04, 0.03]))
    again, report2 = load_mesh(copy, "same")  # same bytes elsewhere: the cached entry, this path in the report
    assert np.array_equal(again.vertices, first.vertices) and np.array_equal(again.faces, first.faces)
    assert report2.path == str(copy) and report2.volume == report.volume and report2.extents == report.extents
    assert len(list((cache_root() / MESH_KIND).glob("*.npz"))) == 1
    scaled, _ = load_mesh(path, "box", scale=0.5)  # another scale is another entry
    assert np.allclose(scaled.extents, 0.5 * first.extents) and len(list((cache_root() / MESH_KIND).glob("*.npz"))) == 2
    uncached, _ = load_mesh(path, "box", cache=False)
    assert np.array_equal(uncached.vertices, first.vertices)
    entries[0].write_bytes(b"not an npz")  # a corrupt entry is rebuilt, never trusted
    rebuilt, _ = load_mesh(path, "box")
    assert np.array_equal(rebuilt.vertices, first.vertices)
    pair = trimesh.util.concatenate([trimesh.creation.box(extents=[0.04] * 3),
                                     trimesh.creation.box(extents=[0.04] * 3).apply_translation([0.1, 0, 0])])
    pair_path = _write(tmp_path / "pair.stl", pair)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_mesh(pair_path, "pair")
    import assets.mesh as mesh_module

    mesh_module._WARNED.discard(str(pair_path))  # a fresh process: the cached mesh still says what was repaired
    with pytest.warns(UserWarning, match=r"object 'pair'.*2 separate bodies"):
        load_mesh(pair_path, "pair")
