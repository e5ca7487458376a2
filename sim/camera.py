"""Cameras and rendering: OpenCV ↔ MuJoCo camera conversion (done here and nowhere else), RGB, metric
z-depth and instance masks, the depth-noise model, and back-projection.

MuJoCo cameras look along −z with +y up; OpenCV cameras look along +z with +y down, so
``R_world_mj = R_world_cv · diag(1, −1, −1)``. Intrinsics are set through the camera's physical
parameters (``sensor_size``, ``focal_pixel``, ``principal_pixel``), so the rendered image obeys the
configured K exactly.

One GL context per thread is shared by every :class:`FrameRenderer` (EGL contexts are per thread); each
renderer owns its model's ``MjvScene`` and draws through an ``MjrContext`` shared by the thread's renderers of
the same setting, with each distinct visual mesh uploaded once (:mod:`sim.gl_lists`). Depth and mask come
from one render pass (segmentation colours in the colour buffer, depth in the depth buffer), RGB from another.
"""

from __future__ import annotations

import threading

import mujoco
import numpy as np
import numpy.typing as npt

from sim.config import CameraConfig, DepthNoise
from sim.gl_lists import SharedDraw, make_context, shared_draw

_CV_TO_MJ = np.diag([1.0, -1.0, -1.0])
_GL_LOCAL = threading.local()
_GL_CREATED = False  # any thread of this process created a GL context


def has_rendered() -> bool:
    """True once this process (any thread) has created its OpenGL context for rendering.

    GL state does not survive ``fork``: a child forked after this is True cannot render.
    """
    return _GL_CREATED


def camera_spec_params(cam: CameraConfig) -> dict:
    """Keyword arguments for ``MjsBody.add_camera`` reproducing ``cam`` (pose and K) in MuJoCo."""
    R_mj = cam.T_world_cam[:3, :3] @ _CV_TO_MJ
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R_mj).reshape(9))
    # A nominal 1 px = 1 µm sensor; focal_pixel / principal_pixel are what count.
    sensor = [cam.width * 1e-6, cam.height * 1e-6]
    principal = [(cam.width - 1) / 2.0 - cam.cx, (cam.height - 1) / 2.0 - cam.cy]
    return dict(pos=cam.T_world_cam[:3, 3].tolist(), quat=quat.tolist(), resolution=[cam.width, cam.height],
                sensor_size=sensor, focal_pixel=[cam.fx, cam.fy], principal_pixel=principal)


def _gl_context() -> object:
    global _GL_CREATED
    ctx = getattr(_GL_LOCAL, "ctx", None)
    if ctx is None:
        from mujoco import gl_context

        if gl_context.GLContext is None:
            raise RuntimeError("no OpenGL backend: set MUJOCO_GL to egl or osmesa for headless rendering")
        # Sized like the largest offscreen buffer: OSMesa renders into this surface itself.
        ctx = gl_context.GLContext(1280, 960)
        _GL_LOCAL.ctx = ctx
        _GL_CREATED = True
    ctx.make_current()
    return ctx


def max_scene_geoms(model: mujoco.MjModel) -> int:
    """Room in an ``MjvScene`` for every geom, site and tendon of ``model`` plus decorations (a 2000-geom scene
    took 5.4 ms to allocate, a 500-geom one 1.1 ms)."""
    return int(model.ngeom + model.nsite + model.ntendon + 64)


class FrameRenderer:
    """Renders one model's cameras into numpy images; create once per model and reuse.

    Args:
        model: the compiled model (its offscreen framebuffer bounds every image size).
        geom_mask_value: (ngeom,) int32, mask value of each geom (0 = background, k = slot k−1).
        undrawn_meshes: ids of meshes only geoms this renderer never shows use (the objects' collision hulls,
            in a hidden geom group for good): they are not uploaded to the GPU (23 of a 5-object scene's
            52 ms renderer context, measured; images identical).
        share_meshes: draw through the thread's shared context and mesh lists (:mod:`sim.gl_lists`; the
            meshes a scene shares with earlier ones are not uploaded again); False: a context of its own.
    """

    def __init__(self, model: mujoco.MjModel, geom_mask_value: np.ndarray,
                 undrawn_meshes: npt.ArrayLike = (), share_meshes: bool = True) -> None:
        self._model = model
        self._option = mujoco.MjvOption()
        _gl_context()
        undrawn = np.asarray(undrawn_meshes, dtype=np.int64)
        self._shared: SharedDraw | None = shared_draw(model, undrawn) if share_meshes else None
        if self._shared is not None:
            self._ctx, self._own = self._shared.context, self._shared.own
        else:
            self._ctx = self._own = make_context(model, upload=np.setdiff1d(np.arange(model.nmesh), undrawn))
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=max_scene_geoms(model))
        self._free_cam = mujoco.MjvCamera()
        self._mask_lut = np.asarray(geom_mask_value, dtype=np.int32)
        self._max = (model.vis.global_.offwidth, model.vis.global_.offheight)

    def _check_size(self, width: int, height: int) -> mujoco.MjrRect:
        if not (0 < width <= self._max[0] and 0 < height <= self._max[1]):
            raise ValueError(f"image size {width}x{height} exceeds the offscreen buffer {self._max[0]}x{self._max[1]}")
        return mujoco.MjrRect(0, 0, int(width), int(height))

    def _update(self, data: mujoco.MjData, camera: int | mujoco.MjvCamera) -> None:
        if isinstance(camera, mujoco.MjvCamera):
            cam = camera
        else:
            cam = self._free_cam
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = int(camera)
        mujoco.mjv_updateScene(self._model, data, self._option, None, cam, mujoco.mjtCatBit.mjCAT_ALL.value,
                               self._scene)
        if self._shared is not None:
            self._shared.remap(self._scene)

    def render(self, data: mujoco.MjData, camera: int | mujoco.MjvCamera, width: int, height: int,
               rgb: bool = True, depth: bool = True, mask: bool = True) -> tuple:
        """Returns ``(rgb (H,W,3) uint8 | None, depth (H,W) float32 [m] | None, mask (H,W) int32 | None)``.

        Depth is planar z-depth; pixels with no surface inside the clipping range read 0.
        """
        _gl_context()
        if self._ctx is None:
            raise RuntimeError("this FrameRenderer was closed")
        rect = self._check_size(width, height)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._update(data, camera)
        out_rgb = out_depth = out_mask = None
        if rgb:
            buf = np.empty((height, width, 3), dtype=np.uint8)
            mujoco.mjr_render(rect, self._scene, self._ctx)
            mujoco.mjr_readPixels(buf, None, rect, self._ctx)
            out_rgb = np.ascontiguousarray(buf[::-1])
        if depth or mask:
            flags = self._scene.flags
            saved = flags.copy()
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
            try:
                seg_buf = np.empty((height, width, 3), dtype=np.uint8)
                z_buf = np.empty((height, width), dtype=np.float32)
                mujoco.mjr_render(rect, self._scene, self._ctx)
                mujoco.mjr_readPixels(seg_buf, z_buf, rect, self._ctx)
            finally:
                np.copyto(flags, saved)
            segid = (seg_buf[::-1].astype(np.int32) @ np.array([1, 256, 65536], dtype=np.int32))
            if depth:
                out_depth = self._metric_depth(z_buf[::-1])
                out_depth[segid == 0] = 0.0
            if mask:
                out_mask = self._segid_to_mask()[segid]
        return out_rgb, out_depth, out_mask

    def _metric_depth(self, z: np.ndarray) -> np.ndarray:
        """Reversed-Z depth buffer → metric z-depth (float32), as ``mujoco.Renderer`` computes it."""
        extent = self._model.stat.extent
        znear = np.float32(self._model.vis.map.znear * extent)
        zfar = np.float32(self._model.vis.map.zfar * extent)
        c = -(zfar + znear) / (zfar - znear)
        d = -(np.float32(2) * zfar * znear) / (zfar - znear)
        c = np.float32(-0.5) * c - np.float32(0.5)
        d = np.float32(-0.5) * d
        metric = (d / (z.astype(np.float64) + c)).astype(np.float32)
        metric[metric >= zfar * np.float32(0.9999)] = 0.0
        return np.ascontiguousarray(metric)

    def _segid_to_mask(self) -> np.ndarray:
        n = self._scene.ngeom
        lut = np.zeros(n + 1, dtype=np.int32)
        geom_type = int(mujoco.mjtObj.mjOBJ_GEOM)
        for i in range(n):
            g = self._scene.geoms[i]
            if g.segid >= 0 and int(g.objtype) == geom_type and 0 <= g.objid < len(self._mask_lut):
                lut[g.segid + 1] = self._mask_lut[g.objid]
        return lut

    def close(self) -> None:
        """Frees this renderer's own GL resources (a shared drawing context and its lists stay)."""
        if self._ctx is not None:
            _gl_context()
            if self._own is not None:
                # Unbind this context's framebuffer before freeing it, so the next context starts clean.
                mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_WINDOW.value, self._own)
                self._own.free()
            self._ctx = self._own = None


def apply_depth_noise(depth: np.ndarray, noise: DepthNoise, rng: np.random.Generator) -> np.ndarray:
    """``z · Gamma(k, 1/k) + N(0, σ²)`` then dropout, on valid pixels only; returns a new float32 image."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"depth noise needs a numpy Generator (the sensor stream), got {type(rng).__name__}")
    z = depth.astype(np.float64)
    valid = z > 0
    if noise.gamma_shape is not None:
        k = float(noise.gamma_shape)
        z = z * rng.gamma(k, 1.0 / k, size=z.shape)
    if noise.sigma_m > 0:
        z = z + rng.normal(0.0, noise.sigma_m, size=z.shape)
    if noise.dropout > 0:
        valid &= rng.random(z.shape) >= noise.dropout
    z[~valid | (z <= 0)] = 0.0
    return z.astype(np.float32)


def deproject(depth: npt.ArrayLike, K: npt.ArrayLike, mask: npt.ArrayLike | None = None) -> np.ndarray:
    """Back-projects valid depth pixels to (N, 3) camera-frame points (OpenCV axes) [m].

    ``x = (u − cx) z / fx``, ``y = (v − cy) z / fy`` with u the column and v the row (pixel centres).
    ``mask``: optional (H, W) bool selecting pixels. Pixels with depth 0 are skipped.
    """
    z = np.asarray(depth, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    sel = z > 0
    if mask is not None:
        sel &= np.asarray(mask, dtype=bool)
    v, u = np.nonzero(sel)
    zz = z[v, u]
    return np.stack([(u - K[0, 2]) * zz / K[0, 0], (v - K[1, 2]) * zz / K[1, 1], zz], axis=-1)
