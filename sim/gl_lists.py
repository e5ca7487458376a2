"""Mesh display lists shared by the renderers of a thread: each distinct visual mesh is uploaded once.

``mujoco.MjrContext(model)`` compiles every mesh of its model into OpenGL display lists when it is made (a
5-object scene's five 16k-face visual meshes: 24 of the context's 33 ms, measured). The scenes of one object
set show the same meshes again and again, and display lists belong to the thread's GL context, not to an
``MjrContext``; MuJoCo draws a mesh geom with the list ``context.baseMesh + mjvGeom.dataid``. So a renderer
can draw a new scene's meshes from lists an earlier scene uploaded, by setting each mesh geom's ``dataid`` to
that list's offset from the drawing context's ``baseMesh`` before ``mjr_render``.

Per GL thread this module keeps

- one *drawing* context per render setting (:func:`render_setting`: the offscreen size, quality, map and
  colours of ``model.vis``, and ``stat.extent``), made with no mesh uploaded; every shared renderer of that
  setting draws through it;
- each distinct mesh's lists, keyed by its compiled content (:func:`mesh_key`), in a *holder* context that
  uploaded only the meshes new at the time (its offscreen buffer 1 × 1 pixel); holders live as long as the
  thread.

Images are bit-identical to a renderer with a context of its own (tested): the same lists drawn in the same
GL state. A model with GL objects of its own kind (textures, skins, height fields, flexes, planes) gets its own
context (:func:`shareable`), and meshes past :data:`MAX_SHARED_MESHES` are uploaded into a context owned by
the renderer that needs them.
"""

from __future__ import annotations

import hashlib
import threading
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator, Sequence

import mujoco
import numpy as np
import numpy.typing as npt

#: Distinct meshes a thread keeps uploaded (16k-face meshes are ~1 MB each in Mesa's display lists).
MAX_SHARED_MESHES = 256
_FONT = mujoco.mjtFontScale.mjFONTSCALE_100.value
_LOCAL = threading.local()


@contextmanager
def uploaded_empty(model: mujoco.MjModel, meshes: npt.ArrayLike) -> Iterator[None]:
    """While inside, ``meshes`` have no faces and no hull, so a new ``MjrContext`` uploads them empty; the
    model is restored on exit."""
    meshes = np.asarray(meshes, dtype=np.int64)
    faces, graphs = model.mesh_facenum[meshes].copy(), model.mesh_graphadr[meshes].copy()
    model.mesh_facenum[meshes], model.mesh_graphadr[meshes] = 0, -1
    try:
        yield
    finally:
        model.mesh_facenum[meshes], model.mesh_graphadr[meshes] = faces, graphs


@contextmanager
def _offscreen_size(model: mujoco.MjModel, width: int, height: int) -> Iterator[None]:
    g = model.vis.global_
    saved = (g.offwidth, g.offheight)
    g.offwidth, g.offheight = width, height
    try:
        yield
    finally:
        g.offwidth, g.offheight = saved


def make_context(model: mujoco.MjModel, upload: npt.ArrayLike | None = None, tiny: bool = False) -> mujoco.MjrContext:
    """A new ``MjrContext`` of ``model`` (the thread's GL context current) uploading only the meshes ``upload``
    (None: all); ``tiny``: with a 1 × 1 offscreen buffer (a context that only holds lists)."""
    skip = [] if upload is None else np.setdiff1d(np.arange(model.nmesh), np.asarray(upload, dtype=np.int64))
    size = (1, 1) if tiny else (model.vis.global_.offwidth, model.vis.global_.offheight)
    with uploaded_empty(model, skip), _offscreen_size(model, *size):
        return mujoco.MjrContext(model, _FONT)


def shareable(model: mujoco.MjModel) -> bool:
    """Whether every GL object ``model`` needs besides its meshes is the same for all models of its setting."""
    return bool(model.ntex == 0 and model.nskin == 0 and model.nhfield == 0 and model.nflex == 0
                and not np.any(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE))


def render_setting(model: mujoco.MjModel) -> tuple:
    """What a drawing context takes from its model (``mjr_makeContext``), besides meshes."""
    v = model.vis
    return (int(v.global_.offwidth), int(v.global_.offheight), float(v.global_.linewidth),
            int(v.quality.offsamples), int(v.quality.shadowsize), int(v.quality.numslices),
            int(v.quality.numstacks), int(v.quality.numquads), float(v.map.haze), float(v.map.fogstart),
            float(v.map.fogend), float(v.map.shadowclip), float(v.map.shadowscale), tuple(map(float, v.rgba.haze)),
            tuple(map(float, v.rgba.fog)), float(model.stat.extent))


def mesh_key(model: mujoco.MjModel, mesh: int) -> bytes:
    """A digest of everything ``mjr_uploadMesh`` draws of mesh ``mesh``: vertices, normals, faces, texcoords."""
    m, i = model, int(mesh)
    va, vn = m.mesh_vertadr[i], m.mesh_vertnum[i]
    na, nn = m.mesh_normaladr[i], m.mesh_normalnum[i]
    fa, fn = m.mesh_faceadr[i], m.mesh_facenum[i]
    h = hashlib.sha1(usedforsecurity=False)  # a content key, not a security one; 2x blake2b's speed here
    for part in (m.mesh_vert[va:va + vn], m.mesh_normal[na:na + nn], m.mesh_face[fa:fa + fn],
                 m.mesh_facenormal[fa:fa + fn]):
        h.update(np.ascontiguousarray(part).tobytes())
    ta = m.mesh_texcoordadr[i]
    if ta >= 0:
        h.update(np.ascontiguousarray(m.mesh_texcoord[ta:ta + m.mesh_texcoordnum[i]]).tobytes())
        h.update(np.ascontiguousarray(m.mesh_facetexcoord[fa:fa + fn]).tobytes())
    return h.digest()


class _ThreadLists:
    def __init__(self) -> None:
        self.draw: dict[tuple, mujoco.MjrContext] = {}
        self.lists: dict[bytes, int] = {}  # mesh key → the absolute name of its mesh list (hull list: + 1)
        self.holders: list[mujoco.MjrContext] = []


def _thread_lists() -> _ThreadLists:
    state = getattr(_LOCAL, "state", None)
    if state is None:
        state = _LOCAL.state = _ThreadLists()
    return state


@dataclass
class SharedDraw:
    """How one model's renderer draws through the shared lists.

    Attributes:
        context: the thread's drawing context of the model's setting (shared: never free it).
        dataid: (2 · nmesh,) int, ``mjvGeom.dataid`` of a mesh geom → the value to draw it with (−1: not drawn).
        own: a context holding the lists of meshes past :data:`MAX_SHARED_MESHES`, owned by this renderer
            (free it with the renderer), or None.
    """

    context: mujoco.MjrContext
    dataid: np.ndarray
    own: mujoco.MjrContext | None

    def remap(self, scene: mujoco.MjvScene) -> None:
        """Points the mesh geoms of an updated ``scene`` at the shared lists."""
        mesh, sdf = int(mujoco.mjtGeom.mjGEOM_MESH), int(mujoco.mjtGeom.mjGEOM_SDF)
        for i in range(scene.ngeom):
            g = scene.geoms[i]
            if g.type in (mesh, sdf) and g.dataid >= 0:
                g.dataid = int(self.dataid[g.dataid])


def shared_draw(model: mujoco.MjModel, undrawn: Sequence[int] | np.ndarray = ()) -> SharedDraw | None:
    """The shared drawing of ``model`` (the thread's GL context current), uploading what is new; None when the
    model cannot be drawn that way (:func:`shareable`, or lists that precede the drawing context's).

    ``undrawn``: meshes no geom this renderer shows uses (never uploaded; drawn as nothing).
    """
    if not shareable(model):
        return None
    state = _thread_lists()
    setting = render_setting(model)
    draw = state.draw.get(setting)
    if draw is None:
        draw = state.draw[setting] = make_context(model, upload=[])
    drawn = np.setdiff1d(np.arange(model.nmesh), np.asarray(undrawn, dtype=np.int64))
    keys = {int(i): mesh_key(model, i) for i in drawn}
    first: dict[bytes, int] = {}
    for i, k in keys.items():
        if k not in state.lists:
            first.setdefault(k, i)
    own, names = None, state.lists
    if first:
        holder = make_context(model, upload=sorted(first.values()), tiny=True)
        new = {k: int(holder.baseMesh) + 2 * i for k, i in first.items()}
        if len(state.lists) + len(new) <= MAX_SHARED_MESHES:
            state.lists.update(new)
            state.holders.append(holder)
        else:
            own, names = holder, {**state.lists, **new}
    dataid = np.full(2 * model.nmesh, -1, dtype=np.int64)
    base = int(draw.baseMesh)
    for i, k in keys.items():
        dataid[2 * i] = names[k] - base
        dataid[2 * i + 1] = names[k] + 1 - base
    if np.any(dataid[2 * drawn] < 0):
        if own is not None:
            own.free()
        return None
    return SharedDraw(draw, dataid, own)


def shared_counts() -> dict[str, int]:
    """This thread's drawing contexts, shared meshes and holder contexts (for tests and diagnostics)."""
    state = _thread_lists()
    return {"drawing_contexts": len(state.draw), "meshes": len(state.lists), "holders": len(state.holders)}
