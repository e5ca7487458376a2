"""Scene meshes through content-addressed ``.msh`` files: the same compiled model, renders and shadows."""

import warnings

import mujoco
import numpy as np

from sim import SimConfig, Simulator
from sim import mesh_files
from sim.primitives import box_asset, resting_pose, ycb_asset
from sim.scene import build_scene_spec

#: Fields that name where a mesh came from, not what it is.
_PATH_FIELDS = {"mesh_pathadr", "paths", "npaths"}


def _assets():
    assets = [ycb_asset("005_tomato_soup_can"), box_asset()]
    poses = [resting_pose(assets[0], (0.05, 0.0)), resting_pose(assets[1], (-0.08, 0.05), 0.4)]
    return assets, poses


def _array_fields(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(model):
        if name.startswith("_") or name in _PATH_FIELDS:
            continue
        try:
            value = getattr(model, name)
        except Exception:
            continue
        if isinstance(value, np.ndarray):
            out[name] = value
    return out


def _compile_with_arrays(monkeypatch, assets, poses):
    with monkeypatch.context() as m:
        m.setattr("sim.objects.mesh_file", lambda mesh, root=None: None)
        spec, _ = build_scene_spec(assets, poses, SimConfig())
        return spec, spec.compile()


def test_file_meshes_compile_to_the_model_the_vertex_arrays_give(monkeypatch, tmp_path):
    monkeypatch.setenv("GRASPFOM_CACHE", str(tmp_path))
    assets, poses = _assets()
    arrays_spec, from_arrays = _compile_with_arrays(monkeypatch, assets, poses)
    assert all(not m.file for m in arrays_spec.meshes)
    for _ in range(2):  # the second compile takes the processed meshes from MuJoCo's cache
        spec, _ = build_scene_spec(assets, poses, SimConfig())
        assert all(m.file.endswith(".msh") for m in spec.meshes if m.name.startswith("obj"))
        from_files = spec.compile()
        a, b = _array_fields(from_arrays), _array_fields(from_files)
        assert a.keys() == b.keys()
        differ = [k for k in a if a[k].shape != b[k].shape or not np.array_equal(a[k], b[k])]
        assert differ == []
    assert from_files.nmesh == from_arrays.nmesh > len(assets)


def test_msh_file_holds_the_float32_vertices_and_faces(tmp_path):
    mesh = ycb_asset("005_tomato_soup_can").visual
    path = mesh_files.mesh_file(mesh, root=tmp_path)
    raw = path.read_bytes()
    nv, nn, nt, nf = np.frombuffer(raw[:16], dtype=np.int32)
    assert (nv, nn, nt, nf) == (len(mesh.vertices), 0, 0, len(mesh.faces))
    vertices = np.frombuffer(raw[16:16 + 12 * nv], dtype=np.float32).reshape(-1, 3)
    faces = np.frombuffer(raw[16 + 12 * nv:], dtype=np.int32).reshape(-1, 3)
    np.testing.assert_array_equal(vertices, mesh.vertices.astype(np.float32))
    np.testing.assert_array_equal(faces, mesh.faces)
    assert mesh_files.mesh_file(mesh, root=tmp_path) == path  # same content, same name
    other = box_asset().visual
    assert mesh_files.mesh_file(other, root=tmp_path) != path


def test_an_unwritable_cache_falls_back_to_vertex_arrays_with_one_warning(monkeypatch, tmp_path):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setattr(mesh_files, "_warned", False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert mesh_files.mesh_file(box_asset().visual, root=blocker) is None
        assert mesh_files.mesh_file(box_asset().visual, root=blocker) is None
    messages = [str(w.message) for w in caught if "mesh files cannot be written" in str(w.message)]
    assert len(messages) == 1 and str(blocker) in messages[0]


def test_no_light_casts_a_shadow_so_the_scene_needs_no_shadow_map():
    assets, poses = _assets()
    spec, _ = build_scene_spec(assets, poses, SimConfig())
    model = spec.compile()
    assert model.vis.quality.shadowsize == 0
    assert model.nlight > 0 and not model.light_castshadow.any()


def test_observations_match_a_scene_built_from_vertex_arrays(monkeypatch, tmp_path):
    monkeypatch.setenv("GRASPFOM_CACHE", str(tmp_path))
    assets, poses = _assets()
    with monkeypatch.context() as m:
        m.setattr("sim.objects.mesh_file", lambda mesh, root=None: None)
        ref = Simulator(assets, poses, SimConfig())
    sim = Simulator(assets, poses, SimConfig())
    try:
        a, b = ref.observe(), sim.observe()
        np.testing.assert_array_equal(a.rgb, b.rgb)
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.mask, b.mask)
    finally:
        ref.close()
        sim.close()
