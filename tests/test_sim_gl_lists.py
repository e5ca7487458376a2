"""Shared mesh display lists (sim.gl_lists): the same images as a renderer of its own, each mesh uploaded once."""

import mujoco
import numpy as np
import pytest

from sim import SimConfig, Simulator
from sim import gl_lists
from sim.camera import FrameRenderer
from sim.primitives import box_asset, cylinder_asset, resting_pose, ycb_asset


def _scene(assets, xy):
    poses = [resting_pose(a, p, 0.4 * i) for i, (a, p) in enumerate(zip(assets, xy))]
    sim = Simulator(assets, poses, SimConfig())
    sim.settle(max_time=0.5)
    return sim


def _images(sim, share):
    r = FrameRenderer(sim.model, sim.index.mask_lut, undrawn_meshes=sim.undrawn_meshes(), share_meshes=share)
    try:
        cam = sim.index.cam_ids["main"]
        return r.render(sim.data, cam, 320, 240), r._shared is not None
    finally:
        r.close()


def _assert_same(a, b):
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


@pytest.fixture(scope="module")
def assets():
    # the last is a mesh no other test shows (the shared lists live as long as the test process's thread)
    return [box_asset(), ycb_asset("061_foam_brick"), cylinder_asset(),
            box_asset(extents=(0.031, 0.052, 0.043), name="odd_box")]


def test_shared_images_equal_own_context_and_meshes_upload_once(assets):
    first = _scene(assets[:3], [(0.0, -0.08), (0.06, 0.08), (-0.1, 0.05)])
    shared, used = _images(first, True)
    assert used
    _assert_same(shared, _images(first, False)[0])
    before = gl_lists.shared_counts()
    # other poses, one object more: only the new mesh is uploaded, and every image is still the same
    second = _scene([assets[1], assets[3], assets[0]], [(-0.05, 0.0), (0.08, -0.06), (0.0, 0.1)])
    shared, used = _images(second, True)
    assert used
    _assert_same(shared, _images(second, False)[0])
    after = gl_lists.shared_counts()
    assert after["meshes"] == before["meshes"] + 1 and after["holders"] == before["holders"] + 1
    assert after["drawing_contexts"] == before["drawing_contexts"]
    # the same objects again: nothing new to upload
    third = _scene(assets[:3], [(0.05, 0.05), (-0.06, -0.08), (0.1, -0.02)])
    shared, _ = _images(third, True)
    _assert_same(shared, _images(third, False)[0])
    assert gl_lists.shared_counts() == after
    assert set(np.unique(shared[2])) == {0, 1, 2, 3}  # every object is drawn (and masked)


def test_meshes_past_the_cap_get_a_context_of_their_own(assets, monkeypatch):
    sim = _scene(assets[:2], [(0.0, -0.08), (0.06, 0.08)])
    _images(sim, True)  # registered (or already there)
    counts = gl_lists.shared_counts()
    monkeypatch.setattr(gl_lists, "MAX_SHARED_MESHES", counts["meshes"])
    box = box_asset(extents=(0.04, 0.11, 0.03), name="flat_box")  # a mesh no scene has shown
    other = _scene([box, assets[1]], [(0.0, 0.05), (0.06, -0.08)])
    r = FrameRenderer(other.model, other.index.mask_lut, undrawn_meshes=other.undrawn_meshes())
    try:
        assert r._shared is not None and r._shared.own is not None
        cam = other.index.cam_ids["main"]
        _assert_same(r.render(other.data, cam, 320, 240), _images(other, False)[0])
    finally:
        r.close()
    assert gl_lists.shared_counts() == counts


def test_a_model_with_a_plane_draws_through_its_own_context():
    xml = """<mujoco><visual><global offwidth="320" offheight="240"/></visual><worldbody>
      <light pos="0 0 2"/><geom type="plane" size="1 1 0.1" rgba="0.5 0.5 0.5 1"/>
      <camera name="c" pos="0 0 1"/><geom type="box" size="0.1 0.1 0.1" pos="0 0 0.1"/></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    assert not gl_lists.shareable(m)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    r = FrameRenderer(m, np.arange(m.ngeom, dtype=np.int32))
    try:
        assert r._shared is None
        _, depth, mask = r.render(d, 0, 320, 240)
        assert depth[120, 160] == pytest.approx(0.8, abs=1e-3) and mask[120, 160] == 1
        assert mask[5, 5] == 0 and depth[5, 5] == pytest.approx(1.0, abs=1e-3)
    finally:
        r.close()


def test_mesh_key_is_the_compiled_content(assets):
    a = _scene(assets[:2], [(0.0, -0.08), (0.06, 0.08)])
    b = _scene([assets[1], assets[0]], [(0.05, 0.05), (-0.05, 0.0)])
    hulls_a, hulls_b = set(a.undrawn_meshes()), set(b.undrawn_meshes())
    keys_a = {gl_lists.mesh_key(a.model, i) for i in range(a.model.nmesh) if i not in hulls_a}
    keys_b = {gl_lists.mesh_key(b.model, i) for i in range(b.model.nmesh) if i not in hulls_b}
    assert len(keys_a) == 2 and keys_a == keys_b  # the same two meshes, whatever their slots and poses


def test_a_second_thread_draws_through_lists_of_its_own(assets):
    # display lists live in one thread's GL context: a renderer in another thread uploads its own, same images
    import threading

    sim = _scene(assets[:2], [(0.0, -0.08), (0.06, 0.08)])
    here, _ = _images(sim, True)
    out = {}

    def work():
        out["images"], out["shared"] = _images(sim, True)
        out["counts"] = gl_lists.shared_counts()

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert out["shared"] and out["counts"] == {"drawing_contexts": 1, "meshes": 2, "holders": 1}
    _assert_same(out["images"], here)
