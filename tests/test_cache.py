"""The content-addressed cache: keys, atomic writes, corruption and key mismatch."""

import numpy as np
import pytest

from assets.cache import cache_key, cached_npz, load_npz, save_npz
from graspfom.errors import CacheError


def test_key_depends_on_every_part_and_is_order_free_for_mappings():
    a = np.arange(6.0)
    assert cache_key(a, {"x": 1, "y": 2}) == cache_key(a.copy(), {"y": 2, "x": 1})
    assert cache_key(a, {"x": 1}) != cache_key(a, {"x": 2})
    assert cache_key(a) != cache_key(a.astype(np.float32))
    assert cache_key(a) != cache_key(a.reshape(2, 3))
    assert cache_key(b"ab", "c") != cache_key(b"a", "bc")


def test_cached_npz_builds_once(tmp_path):
    calls = []

    def build():
        calls.append(1)
        return {"v": np.arange(3)}

    first, hit1 = cached_npz("thing", "k1", build, root=tmp_path)
    second, hit2 = cached_npz("thing", "k1", build, root=tmp_path)
    assert (hit1, hit2) == (False, True) and len(calls) == 1
    np.testing.assert_array_equal(second["v"], [0, 1, 2])
    assert not list((tmp_path / "thing").glob("*.tmp"))


def test_corrupt_or_foreign_file_is_detected_and_rebuilt(tmp_path):
    path = tmp_path / "thing" / "k1.npz"
    save_npz(path, {"v": np.ones(2)}, key="k1")
    with pytest.raises(CacheError, match="built for key"):
        load_npz(path, key="other")
    path.write_bytes(b"not a zip file")
    with pytest.raises(CacheError, match="unreadable"):
        load_npz(path, key="k1")
    data, hit = cached_npz("thing", "k1", lambda: {"v": np.zeros(2)}, root=tmp_path)
    assert not hit and load_npz(path, key="k1")["v"].tolist() == [0.0, 0.0]


def test_cache_entries_are_stored_uncompressed_and_older_compressed_ones_rewritten_on_first_read(tmp_path):
    import zipfile

    def stored(path):
        with zipfile.ZipFile(path) as z:
            return {i.compress_type for i in z.infolist()} == {zipfile.ZIP_STORED}

    grid = np.random.default_rng(0).standard_normal((16, 16, 16)).astype(np.float32)
    cached_npz("sdf", "new", lambda: {"grid": grid}, root=tmp_path)
    assert stored(tmp_path / "sdf" / "new.npz")
    old = tmp_path / "sdf" / "old.npz"
    save_npz(old, {"grid": grid}, key="old")  # compressed, as every entry was before
    assert not stored(old)
    data, hit = cached_npz("sdf", "old", lambda: pytest.fail("a hit must not rebuild"), root=tmp_path)
    assert hit and stored(old)
    np.testing.assert_array_equal(data["grid"], grid)
    np.testing.assert_array_equal(load_npz(old, "old")["grid"], grid)


def test_cache_root_honours_env(monkeypatch, tmp_path):
    from assets.cache import cache_root

    monkeypatch.setenv("GRASPFOM_CACHE", str(tmp_path / "c"))
    assert cache_root() == tmp_path / "c"


def test_keys_of_computed_floats_ignore_last_bit_noise_but_not_physical_changes():
    # Mass properties summed over a mesh differ in their last bits between numpy builds; keys built from
    # them must not (shipped labels and protocol fingerprints would go stale on another machine).
    import dataclasses

    from assets.cache import quantized
    from assets.physical_labels import physical_label_key
    from sim.primitives import box_asset

    x = np.array([0.1, 1.0 / 3.0, 2.5e-4, -7.25, 0.0])
    assert np.array_equal(quantized(x), quantized(x * (1 + 4e-16)))
    assert not np.array_equal(quantized(x[:4]), quantized(x[:4] * (1 + 1e-7)))
    assert np.all(np.abs(quantized(x) - x) <= 1e-9 * np.abs(x))
    box = box_asset()
    key = physical_label_key(box, {"p": 1}, "f" * 64)
    noisy = dataclasses.replace(box, mass=box.mass * (1 + 2e-16), com=box.com + 1e-19)
    assert physical_label_key(noisy, {"p": 1}, "f" * 64) == key
    heavier = dataclasses.replace(box, mass=box.mass * 1.001)
    assert physical_label_key(heavier, {"p": 1}, "f" * 64) != key


def test_a_file_objects_label_key_follows_its_source_not_its_vertex_order():
    # Meshes whose fragments the repair drops come out in another vertex order on another machine; the
    # labels' physics (hulls, mass properties) is the same, so their key must be too.
    import dataclasses

    from assets.physical_labels import physical_label_key
    from assets.types import MeshData
    from sim.primitives import box_asset

    box = box_asset()
    filed = dataclasses.replace(box, metadata={**box.metadata, "hull_key": "a" * 64})
    v, f = box.visual.vertices, box.visual.faces
    perm = np.arange(len(v))[::-1]
    reordered = MeshData(v[perm], np.argsort(perm)[f][::-1])
    key = physical_label_key(filed, {"p": 1}, "f" * 64)
    assert physical_label_key(dataclasses.replace(filed, visual=reordered), {"p": 1}, "f" * 64) == key
    assert physical_label_key(dataclasses.replace(filed, metadata={"hull_key": "b" * 64}), {"p": 1}, "f" * 64) != key
    # without a source (generated objects) the vertices themselves are the identity
    assert physical_label_key(dataclasses.replace(box, visual=reordered), {"p": 1}, "f" * 64) != \
        physical_label_key(box, {"p": 1}, "f" * 64)
