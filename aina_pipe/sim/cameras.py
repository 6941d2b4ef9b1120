"""Camera rendering with MuJoCo: pinhole and fisheye images, depth and segmentation.

What is here
------------
- :func:`render_pinhole`: RGB, metric z-depth and geom/body segmentation from an
  arbitrary OpenCV camera pose and intrinsics: one colour pass and one id-colour pass whose read
  returns segment ids and the depth buffer together (`mujoco.Renderer` needs three passes).
- :func:`render_fisheye`: a fisheye image through a projectaria_tools
  calibration, made by rendering a wide pinhole view (or, if the fisheye's valid
  area cannot be covered by one pinhole, several cube faces) and remapping every
  fisheye pixel through the calibration's ``unproject``; the remap tables are
  cached per (calibration, render parameters) (:func:`fisheye_remap`).
- Pose helpers (:func:`look_at`, :func:`intrinsics_from_fov`, :func:`mujoco_camera_pose`) and
  the cached offscreen contexts (:func:`renderers_freed`, :func:`close_renderers`).

The cameras rendered with them: the Aria Gen 2 rig (:mod:`aina_pipe.sim.aria_rig`), the in-scene
RGB-D pair (:mod:`aina_pipe.sim.rgbd_camera`); their sensor models are in
:mod:`aina_pipe.sim.sensor_noise`.

Conventions
-----------
Metres; 4x4 float64 ``T_a_b`` maps points in frame b to frame a; camera frames
are OpenCV's (x right, y down, z forward), which is also Aria's.

MuJoCo's cameras look along their -z axis with +y up and +x right, so
``R_world_mjcam = R_world_cv @ diag(1, -1, -1)`` (:data:`R_CV_MUJOCO`; the
same matrix maps either way). We do not need a camera in the model: after
``Renderer.update_scene`` we overwrite the scene's OpenGL camera
(``scene.camera[0..1]``: ``pos`` = camera centre, ``forward`` = OpenCV +z,
``up`` = OpenCV -y, and an asymmetric frustum built from K so that pixel
*centres* sit at integer coordinates as in OpenCV: left/right =
near*(-0.5-cx)/fx, near*(W-0.5-cx)/fx, top/bottom = near*(cy+0.5)/fy,
-near*(H-0.5-cy)/fy). The headlight (if the model has one) is moved with it.
This supports any pose (roll included) and any principal point;
:func:`mujoco_camera_pose` gives the pos/quat for a model camera instead.

Outputs
-------
- depth (true): float32 metres along the camera's optical (z) axis, NaN where
  no geometry is hit (sky/background) and, for fisheye images, outside the
  valid radius. For fisheye images it is the z coordinate in the *fisheye*
  camera frame (not the range along the ray, and not the z of the intermediate
  pinhole).
- segmentation: int32 geom ids (or body ids with ``seg="body"``), -1 for
  background/outside the valid radius/non-geom visuals.
- RealSense-like noisy depth: 0 marks invalid pixels (RealSense convention).

Rendering needs an OpenGL context: ``MUJOCO_GL`` defaults here to ``egl``
(set it before mujoco is imported elsewhere; ``osmesa`` also works, slower to
set up on some machines). Contexts are cached per (model, size); code that builds model after
model frees its own with :func:`renderers_freed` (the simulator and the rollouts do). Heavy
libraries (mujoco, cv2, projectaria_tools) are imported inside the functions that use them.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import threading
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from aina_pipe.sources.aria import AriaCameraCalibration

__all__ = [
    "FisheyeRemap",
    "R_CV_MUJOCO",
    "close_renderers",
    "fisheye_remap",
    "intrinsics_from_fov",
    "look_at",
    "mujoco_camera_pose",
    "render_fisheye",
    "render_pinhole",
    "renderers_freed",
]

#: Maps OpenCV camera coordinates to MuJoCo camera coordinates (and back: it is its own inverse).
R_CV_MUJOCO = np.diag([1.0, -1.0, -1.0])


# --------------------------------------------------------------------------------------
# Poses and intrinsics
# --------------------------------------------------------------------------------------


def look_at(eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_camera`` (OpenCV axes) of a camera at ``eye`` looking at ``target``, image
    "up" towards ``up``."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def intrinsics_from_fov(width: int, height: int, fov_deg: float) -> np.ndarray:
    """3x3 pinhole K with horizontal field of view ``fov_deg``, square pixels, centred."""
    if not 0.0 < fov_deg < 180.0:
        raise ValueError(f"fov_deg must be in (0, 180), got {fov_deg}")
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def mujoco_camera_pose(T_world_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pos, quat wxyz) of a MuJoCo camera (looks along -z, y up) matching an OpenCV camera pose."""
    import mujoco

    R = np.asarray(T_world_camera, dtype=np.float64)[:3, :3] @ R_CV_MUJOCO
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R).reshape(-1))
    return np.asarray(T_world_camera, dtype=np.float64)[:3, 3].copy(), quat


def _check_pose(T: Any) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"T_world_camera must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError("T_world_camera's rotation is not a proper rotation matrix")
    return T


# --------------------------------------------------------------------------------------
# MuJoCo rendering
# --------------------------------------------------------------------------------------

_RENDERERS: dict[tuple[int, int, int, bool], tuple[Any, "_Offscreen"]] = {}
_RENDER_LOCK = threading.RLock()


def _mujoco():
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    return mujoco


class _Offscreen:
    """One offscreen GL context and scene of a fixed size: two passes per view, a colour pass
    (RGB read back) and an id-colour pass whose single read returns both the segment ids and the
    depth buffer (``mujoco.Renderer`` renders three passes for the same three images, and
    converts full frames where :func:`render_fisheye` needs only the sampled pixels). Buffers are
    returned in OpenGL row order (bottom row first)."""

    def __init__(self, model, width: int, height: int):
        mujoco = _mujoco()
        self.model, self.width, self.height = model, int(width), int(height)
        self.gl = mujoco.GLContext(self.width, self.height)
        self.gl.make_current()
        self.ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.ctx)
        self.ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self.scene = mujoco.MjvScene(model, maxgeom=10000)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        mujoco.mjv_defaultFreeCamera(model, self.camera)
        self.rect = mujoco.MjrRect(0, 0, self.width, self.height)

    def render(self, data, T_world_camera: np.ndarray, K: np.ndarray,
               scene_option) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """rgb (H, W, 3) uint8, depth buffer (H, W) float32 (reversed-z NDC), segment-id colours
        (H, W, 3) uint8 and the (ngeom + 1, 2) table segment id + 1 -> (object id, object type)."""
        mujoco = _mujoco()
        self.gl.make_current()
        mujoco.mjv_updateScene(self.model, data, scene_option, None, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        _set_gl_camera(self.scene, self.model, T_world_camera, K, self.width, self.height)
        rgb = np.empty((self.height, self.width, 3), np.uint8)
        mujoco.mjr_render(self.rect, self.scene, self.ctx)
        mujoco.mjr_readPixels(rgb, None, self.rect, self.ctx)
        flags = self.scene.flags.copy()
        try:
            self.scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
            self.scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
            ids = np.empty((self.height, self.width, 3), np.uint8)
            ndc = np.empty((self.height, self.width), np.float32)
            mujoco.mjr_render(self.rect, self.scene, self.ctx)
            mujoco.mjr_readPixels(ids, ndc, self.rect, self.ctx)
        finally:
            np.copyto(self.scene.flags, flags)
        n = self.scene.ngeom
        table = np.full((n + 1, 2), -1, np.int32)
        for g in self.scene.geoms[:n]:
            if g.segid != -1:
                table[g.segid + 1] = (g.objid, g.objtype)
        return rgb, ndc, ids, table

    def close(self) -> None:
        if self.ctx is not None:
            self.gl.make_current()
            self.ctx.free()
            self.ctx = None
            self.gl.free()


def _depth_from_buffer(ndc: np.ndarray, model) -> np.ndarray:
    """Metric z-depth (float32, metres) from reversed-z depth-buffer values, with the same
    float32 frustum coefficients and float64 arithmetic as ``mujoco.Renderer``."""
    extent = model.stat.extent
    zfar, znear = np.float32(model.vis.map.zfar * extent), np.float32(model.vis.map.znear * extent)
    c = -(zfar + znear) / (zfar - znear)
    d = -(np.float32(2) * zfar * znear) / (zfar - znear)
    c, d = np.float32(-0.5) * c - np.float32(0.5), np.float32(-0.5) * d
    return (d / (ndc.astype(np.float64) + c)).astype(np.float32)


def _geom_ids_from_colours(ids: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Geom id per pixel (int32, -1 = background or a non-geom visual) from id colours (..., 3)."""
    mujoco = _mujoco()
    seg = ids[..., 0].astype(np.int32) | (ids[..., 1].astype(np.int32) << 8) | (ids[..., 2].astype(np.int32) << 16)
    geom_of_segment = np.where(table[:, 1] == int(mujoco.mjtObj.mjOBJ_GEOM), table[:, 0], -1).astype(np.int32)
    return geom_of_segment.take(np.minimum(seg, len(table) - 1))


def _renderer(model, width: int, height: int, msaa: bool = True) -> _Offscreen:
    """A cached :class:`_Offscreen` for (model, size, msaa); enlarges the model's offscreen buffer if
    needed. ``msaa=False`` creates the context without multisampling (the model's
    ``vis.quality.offsamples`` is set to 0 while the context is made, then restored)."""
    key = (id(model), int(width), int(height), bool(msaa))
    hit = _RENDERERS.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    g = model.vis.global_
    g.offwidth = max(int(g.offwidth), int(width))
    g.offheight = max(int(g.offheight), int(height))
    samples = int(model.vis.quality.offsamples)
    if not msaa:
        model.vis.quality.offsamples = 0
    try:
        r = _Offscreen(model, width, height)
    except Exception as exc:
        raise RuntimeError(
            f"cannot create a MuJoCo offscreen renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}): {exc}. "
            "Headless machines need MUJOCO_GL=egl (Debian: libegl1 libgl1 libgl1-mesa-dri) or "
            "MUJOCO_GL=osmesa (libosmesa6), set before mujoco is first imported."
        ) from exc
    finally:
        model.vis.quality.offsamples = samples
    _RENDERERS[key] = (model, r)  # the model reference keeps id(model) from being reused
    return r


@contextlib.contextmanager
def renderers_freed():
    """Frees, on leaving the block (or the function it decorates), the renderers made inside it.
    Each is a GL context with framebuffers for one model (~100 MB at the SLAM cameras' 1471²
    pinhole); a worker simulating recording after recording would otherwise keep every one."""
    with _RENDER_LOCK:
        before = set(_RENDERERS)
    try:
        yield
    finally:
        with _RENDER_LOCK:
            for key in [k for k in _RENDERERS if k not in before]:
                _RENDERERS.pop(key)[1].close()


def close_renderers() -> None:
    """Free every cached renderer (GL contexts and framebuffers)."""
    with _RENDER_LOCK:
        for _, r in _RENDERERS.values():
            try:
                r.close()
            except Exception:
                pass
        _RENDERERS.clear()


def _set_gl_camera(scene, model, T_world_camera: np.ndarray, K: np.ndarray, width: int, height: int) -> None:
    """Point the scene's OpenGL camera (both stereo halves) along an OpenCV camera pose and K."""
    near = float(model.vis.map.znear * model.stat.extent)
    far = float(model.vis.map.zfar * model.stat.extent)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    left = near * (-0.5 - cx) / fx
    right = near * (width - 0.5 - cx) / fx
    top = near * (cy + 0.5) / fy
    bottom = -near * (height - 0.5 - cy) / fy
    pos = T_world_camera[:3, 3]
    forward = T_world_camera[:3, 2]  # OpenCV +z
    up = -T_world_camera[:3, 1]  # OpenCV -y
    for cam in (scene.camera[0], scene.camera[1]):
        cam.pos[:] = pos
        cam.forward[:] = forward
        cam.up[:] = up
        cam.frustum_center = 0.5 * (left + right)
        # MuJoCo uses frustum_width as the half width when non-zero (else it derives it from
        # the aspect ratio, which is the same value for square pixels).
        cam.frustum_width = 0.5 * (right - left)
        cam.frustum_bottom = bottom
        cam.frustum_top = top
        cam.frustum_near = near
        cam.frustum_far = far
        cam.orthographic = 0
    for i in range(scene.nlight):
        light = scene.lights[i]
        if light.headlight:
            light.pos[:] = pos
            light.dir[:] = forward


def _default_scene_option():
    mujoco = _mujoco()
    opt = mujoco.MjvOption()
    opt.sitegroup[:] = 0  # sites are not physical: keep them out of sensor images
    return opt


def _resolve_K(width: int, height: int, fov_deg: float | None, K: Any) -> np.ndarray:
    if (fov_deg is None) == (K is None):
        raise ValueError("give exactly one of fov_deg (horizontal) or K")
    if K is None:
        return intrinsics_from_fov(width, height, float(fov_deg))
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[0, 1]) > 1e-12:
        raise ValueError(f"K must be a 3x3 pinhole matrix with positive focal lengths and no skew, got {K}")
    return K


def render_pinhole(
    model,
    data,
    T_world_camera: Any,
    width: int,
    height: int,
    fov_deg: float | None = None,
    K: Any = None,
    *,
    seg: str = "geom",
    scene_option=None,
    msaa: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render an ideal pinhole camera at an arbitrary pose.

    Args:
        model, data: MuJoCo model and data (call ``mj_forward`` first so geoms are placed).
        T_world_camera: (4, 4) OpenCV camera -> MuJoCo world.
        width, height: image size in pixels.
        fov_deg: horizontal field of view (square pixels, centred principal point), or
        K: a 3x3 intrinsic matrix (pixel centres at integer coordinates, as OpenCV).
        seg: ``"geom"`` (geom ids) or ``"body"`` (body ids) in the segmentation.
        scene_option: a ``mujoco.MjvOption`` (default: everything but sites).
        msaa: multisample anti-aliasing of the colour image with the model's
            ``vis.quality.offsamples`` (segmentation is never blended).

    Returns:
        rgb (H, W, 3) uint8; depth (H, W) float32, metres along the camera's z
        axis, NaN where nothing is hit; segmentation (H, W) int32, -1 = none.
        Geometry closer than the model's near plane (``vis.map.znear * stat.extent``)
        is clipped.
    """
    T = _check_pose(T_world_camera)
    K = _resolve_K(width, height, fov_deg, K)
    if seg not in ("geom", "body"):
        raise ValueError(f"seg must be 'geom' or 'body', got {seg!r}")
    rgb, ndc, ids, table = _render_buffers(model, data, T, K, width, height, scene_option, msaa)
    depth, segm = _depth_and_segmentation(model, ndc, ids, table, seg)
    return np.ascontiguousarray(rgb[::-1]), depth[::-1].copy(), segm[::-1].copy()


def _render_buffers(model, data, T: np.ndarray, K: np.ndarray, width: int, height: int, scene_option, msaa: bool):
    """:meth:`_Offscreen.render` on the cached context for this size (OpenGL row order)."""
    with _RENDER_LOCK:
        r = _renderer(model, width, height, msaa)
        return r.render(data, T, K, scene_option or _default_scene_option())


def _depth_and_segmentation(model, ndc: np.ndarray, ids: np.ndarray, table: np.ndarray, seg: str):
    """Metric depth (NaN where no geom is hit or at the far plane) and geom or body ids (-1 none)
    for depth-buffer values and id colours of the same pixels (any shape)."""
    segm = _geom_ids_from_colours(ids, table)
    depth = _depth_from_buffer(ndc, model)
    far = float(model.vis.map.zfar * model.stat.extent)
    depth[(segm < 0) | (depth >= far * (1 - 1e-4))] = np.nan
    if seg == "body":
        body = np.asarray(model.geom_bodyid, dtype=np.int32)
        segm = np.where(segm >= 0, body[np.clip(segm, 0, None)], -1).astype(np.int32)
    return depth, segm


# --------------------------------------------------------------------------------------
# Fisheye rendering through a projectaria_tools calibration
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Face:
    R_camera_face: np.ndarray  # (3, 3) face (OpenCV pinhole) axes in the fisheye camera frame
    K: np.ndarray
    width: int
    height: int


@dataclass(frozen=True, eq=False)
class FisheyeRemap:
    """Cached tables mapping every fisheye pixel to the pinhole view(s) rendered for it."""

    width: int
    height: int
    faces: tuple[_Face, ...]
    face_index: np.ndarray  # (H, W) int8: which face each fisheye pixel samples, -1 = outside valid radius
    map_x: np.ndarray  # (H, W) float32 pinhole x per fisheye pixel (in its face), -1 where invalid
    map_y: np.ndarray
    depth_scale: np.ndarray  # (H, W) float32: fisheye z = face z * depth_scale
    rays: np.ndarray = field(repr=False)  # (H, W, 3) float32 unit rays in the fisheye camera frame, NaN invalid
    # per face, for resampling its OpenGL buffers (bottom row first) without flipping them:
    face_maps: tuple[tuple[np.ndarray, np.ndarray], ...] = field(repr=False)  # cv2.remap (x, y) into the buffer, -1 off the face
    face_pixels: tuple[np.ndarray, ...] = field(repr=False)   # flat fisheye pixel indices the face serves
    face_samples: tuple[np.ndarray, ...] = field(repr=False)  # their nearest buffer pixels (flat index)

    @property
    def valid(self) -> np.ndarray:
        return self.face_index >= 0


_REMAP_CACHE: dict[tuple, FisheyeRemap] = {}
_RAYS_CACHE: dict[tuple, np.ndarray] = {}
_REMAP_CACHE_MAX = 16


def _calib_key(calib: AriaCameraCalibration) -> tuple:
    return (calib.model, tuple(float(v) for v in calib.params), calib.width, calib.height, calib.valid_radius_px)


def _unproject_grid(calib: AriaCameraCalibration) -> np.ndarray:
    """(H, W, 3) unit rays for every pixel centre (projectaria_tools ``unproject`` with checks), NaN
    invalid; read-only, cached per calibration (a render region reuses the whole image's rays)."""
    key = _calib_key(calib)
    hit = _RAYS_CACHE.get(key)
    if hit is None:
        hit = _RAYS_CACHE[key] = _unproject_every_pixel(calib)
        hit.setflags(write=False)
        if len(_RAYS_CACHE) > _REMAP_CACHE_MAX:
            _RAYS_CACHE.pop(next(iter(_RAYS_CACHE)))
    return hit


def _unproject_every_pixel(calib: AriaCameraCalibration) -> np.ndarray:
    cc = calib.calib
    h, w = calib.height, calib.width
    out = np.full((h * w, 3), np.nan)
    vv, uu = np.mgrid[0:h, 0:w]
    pix = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64)
    unproject = cc.unproject
    for i, p in enumerate(pix):
        ray = unproject(p)
        if ray is not None:
            out[i] = ray
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    out = out / norm
    return out.reshape(h, w, 3)


def _frame_with_z(z: np.ndarray) -> np.ndarray:
    """A rotation whose third column is ``z`` (OpenCV-like face axes)."""
    ref = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def fisheye_remap(
    calib: AriaCameraCalibration, *, oversample: float = 1.0, max_half_fov_deg: float = 75.0,
    region: np.ndarray | None = None,
) -> FisheyeRemap:
    """Remap tables for :func:`render_fisheye` (cached: the same object for the same inputs).

    Every fisheye pixel centre inside the valid radius is unprojected with the
    calibration (projectaria_tools). If all those rays are within
    ``max_half_fov_deg`` of the optical axis along both image axes (true for the
    Gen 2 SLAM and RGB cameras: about 63 deg and 70 deg), one pinhole is
    rendered, with the tight (asymmetric) frustum around them; else up to 5 cube
    faces (front, +-x, +-y; 90 deg each) are rendered and each fisheye pixel
    samples the face its ray points into most. The pinhole focal length is the
    fisheye focal length times ``oversample``, i.e. the same angular resolution
    at the image centre (the pinhole over-samples towards its edges).

    ``region`` (H, W) bool: render only these fisheye pixels (the rest is treated as outside the
    valid radius: black, no depth, no segment), e.g. the ones a rectification reads
    (:func:`aina_pipe.geometry.rectify.sampled_fisheye_pixels`); the frustum shrinks to them.
    """
    region = None if region is None else np.asarray(region, bool)
    region_key = None if region is None else hashlib.sha1(np.packbits(region)).hexdigest()
    key = (_calib_key(calib), float(oversample), float(max_half_fov_deg), region_key)
    hit = _REMAP_CACHE.get(key)
    if hit is not None:
        return hit
    f_fish = float(np.mean(calib.focal_lengths)) if calib.model == "LINEAR" else float(calib.focal_lengths[0])
    f = f_fish * float(oversample)
    h, w = calib.height, calib.width
    rays = _unproject_grid(calib)
    valid = np.all(np.isfinite(rays), axis=2)
    if not valid.any():
        raise ValueError(f"{calib.label}: no pixel of the calibration unprojects to a forward ray")
    r = rays[valid]
    with np.errstate(divide="ignore", invalid="ignore"):
        tx, ty = r[:, 0] / r[:, 2], r[:, 1] / r[:, 2]
    lim = math.tan(math.radians(max_half_fov_deg))
    inside = None if region is None else _region_of_valid(calib, region, valid)  # the valid rays it keeps
    with np.errstate(divide="ignore", invalid="ignore"):
        single = bool(np.all(r[:, 2] > 1e-6)) and np.abs(tx).max() <= lim and np.abs(ty).max() <= lim
    # the faces are laid out for the whole image; a region then renders only its own pixels
    whole = (f * tx.min(), f * tx.max(), f * ty.min(), f * ty.max()) if single else None
    if inside is not None:
        valid &= region
        r, tx, ty = r[inside], tx[inside], ty[inside]
    maps = _FaceMaps.empty(h, w)
    if single:
        faces = [_pinhole_face(f, whole, tx, ty, inside is not None, valid, maps)]
    else:
        faces = _cube_faces(f, r, valid, maps)
    table = _remap_table(w, h, faces, maps, rays)
    if len(_REMAP_CACHE) >= _REMAP_CACHE_MAX:
        _REMAP_CACHE.pop(next(iter(_REMAP_CACHE)))
    _REMAP_CACHE[key] = table
    return table


_FACE_MARGIN = 2  # px of each rendered face beyond the outermost ray it serves


@dataclass
class _FaceMaps:
    """Per fisheye pixel (H, W): the face it samples (-1: none), where on that face (px, OpenCV
    rows top down) and the ratio of the fisheye ray's z to the face's (depth along the face's axis
    to depth along the camera's)."""

    face_index: np.ndarray
    map_x: np.ndarray
    map_y: np.ndarray
    depth_scale: np.ndarray

    @classmethod
    def empty(cls, h: int, w: int) -> "_FaceMaps":
        return cls(np.full((h, w), -1, dtype=np.int8), np.full((h, w), -1.0, dtype=np.float32),
                   np.full((h, w), -1.0, dtype=np.float32), np.full((h, w), np.nan, dtype=np.float32))


def _region_of_valid(calib: AriaCameraCalibration, region: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Which of the ``valid`` pixels' rays the render ``region`` keeps (checked: its shape, not empty)."""
    if np.shape(region) != (calib.height, calib.width):
        raise ValueError(f"{calib.label}: the render region is {np.shape(region)}, the image "
                         f"{(calib.height, calib.width)}")
    inside = region[valid]
    if not inside.any():
        raise ValueError(f"{calib.label}: no valid pixel inside the render region")
    return inside


def _pinhole_face(f: float, whole: tuple, tx: np.ndarray, ty: np.ndarray, windowed: bool, valid: np.ndarray,
                  maps: _FaceMaps) -> _Face:
    """One pinhole along the optical axis, its frustum tight around the whole image's rays
    (``whole``: x0, x1, y0, y1 in px at focal ``f``) or, ``windowed``, a window of the same pixel
    grid around the region's rays ``tx``, ``ty`` (x/z, y/z), so what it renders is unchanged."""
    margin = _FACE_MARGIN
    x0, x1, y0, y1 = whole
    fw = int(math.ceil(x1 - x0)) + 2 * margin + 1
    fh = int(math.ceil(y1 - y0)) + 2 * margin + 1
    K = np.array([[f, 0.0, margin - x0], [0.0, f, margin - y0], [0.0, 0.0, 1.0]])
    if windowed:
        px, py = f * tx + K[0, 2], f * ty + K[1, 2]
        ax, ay = max(0, int(math.floor(px.min())) - margin), max(0, int(math.floor(py.min())) - margin)
        fw = min(fw, int(math.ceil(px.max())) + margin + 1) - ax
        fh = min(fh, int(math.ceil(py.max())) + margin + 1) - ay
        K = K - np.array([[0.0, 0.0, ax], [0.0, 0.0, ay], [0.0, 0.0, 0.0]])
    maps.face_index[valid] = 0
    maps.map_x[valid] = f * tx + K[0, 2]
    maps.map_y[valid] = f * ty + K[1, 2]
    maps.depth_scale[valid] = 1.0
    return _Face(np.eye(3), K, fw, fh)


def _cube_faces(f: float, r: np.ndarray, valid: np.ndarray, maps: _FaceMaps) -> list[_Face]:
    """Up to 5 cube faces (front, +-x, +-y; 90 deg each, focal ``f``), each valid pixel's ray ``r``
    sampling the face it points into most; rays pointing backwards (> ~107 deg off axis) are
    dropped from ``valid``."""
    h, w = valid.shape
    axes = [np.array(a, dtype=np.float64) for a in ((0, 0, 1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0))]
    dots = np.stack([r @ a for a in axes], axis=1)
    choice = np.argmax(dots, axis=1)
    behind = dots.max(axis=1) < 0.3
    if behind.any():
        rows, cols = np.unravel_index(np.flatnonzero(valid.ravel())[behind], (h, w))
        valid[rows, cols] = False
        r, choice = r[~behind], choice[~behind]
    size = int(math.ceil(2 * f)) + 2 * _FACE_MARGIN + 1
    c = (size - 1) / 2.0
    K = np.array([[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]])
    flat = np.flatnonzero(valid.ravel())
    faces: list[_Face] = []
    for k, a in enumerate(axes):
        sel = choice == k
        if not sel.any():
            continue
        R = _frame_with_z(a)
        q = r[sel] @ R  # ray in face coordinates
        idx = len(faces)
        faces.append(_Face(R, K, size, size))
        rows, cols = np.unravel_index(flat[sel], (h, w))
        maps.face_index[rows, cols] = idx
        maps.map_x[rows, cols] = f * q[:, 0] / q[:, 2] + c
        maps.map_y[rows, cols] = f * q[:, 1] / q[:, 2] + c
        maps.depth_scale[rows, cols] = r[sel][:, 2] / q[:, 2]
    return faces


def _remap_table(w: int, h: int, faces: list[_Face], maps: _FaceMaps, rays: np.ndarray) -> FisheyeRemap:
    """The read-only remap table: per face its cv2 remap maps (OpenGL rows, bottom up), the fisheye
    pixels it serves and the nearest face pixel each of them samples."""
    face_maps, face_pixels, face_samples = [], [], []
    for k, face in enumerate(faces):
        m = maps.face_index == k
        gl_y = np.where(m, (face.height - 1) - maps.map_y, -1).astype(np.float32)  # OpenGL rows run bottom up
        face_maps.append((np.where(m, maps.map_x, -1).astype(np.float32), gl_y))
        face_pixels.append(np.flatnonzero(m))
        ix = np.clip(np.rint(maps.map_x[m]).astype(np.int64), 0, face.width - 1)
        iy = np.clip(np.rint(gl_y[m]).astype(np.int64), 0, face.height - 1)
        face_samples.append(iy * face.width + ix)
    table = FisheyeRemap(
        width=w, height=h, faces=tuple(faces), face_index=maps.face_index, map_x=maps.map_x, map_y=maps.map_y,
        depth_scale=maps.depth_scale, rays=rays.astype(np.float32), face_maps=tuple(face_maps),
        face_pixels=tuple(face_pixels), face_samples=tuple(face_samples),
    )
    for arr in (maps.face_index, maps.map_x, maps.map_y, maps.depth_scale, *face_pixels, *face_samples,
                *(a for pair in face_maps for a in pair)):
        arr.setflags(write=False)
    return table


def render_fisheye(
    model,
    data,
    T_world_camera: Any,
    calib: AriaCameraCalibration,
    *,
    grey: bool | None = None,
    seg: str = "geom",
    oversample: float = 1.0,
    max_half_fov_deg: float = 75.0,
    scene_option=None,
    msaa: bool = False,
    region: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render a fisheye camera (e.g. Fisheye624) described by a projectaria_tools calibration.

    Renders the pinhole view(s) of :func:`fisheye_remap` and resamples them:
    the image bilinearly (``cv2.remap``), depth and segmentation with the
    nearest pinhole pixel (the same one for both, so they agree).

    Args:
        T_world_camera: (4, 4) fisheye camera (OpenCV axes) -> world.
        calib: the camera's :class:`AriaCameraCalibration`.
        grey: grey-scale output; default: True for SLAM cameras (label contains "slam").
        msaa: multisampling in the pinhole render; off by default because the pinhole
            already over-samples the fisheye everywhere (and it costs ~2x on llvmpipe).
        region: (H, W) bool, render only these pixels (see :func:`fisheye_remap`).

    Returns:
        image (H, W) uint8 if grey else (H, W, 3) uint8, 0 outside the valid radius;
        depth (H, W) float32, metres along the fisheye camera's z axis, NaN outside the
        valid radius or where nothing is hit; segmentation (H, W) int32, -1 there.
    """
    import cv2

    T = _check_pose(T_world_camera)
    table = fisheye_remap(calib, oversample=oversample, max_half_fov_deg=max_half_fov_deg, region=region)
    if grey is None:
        grey = "slam" in calib.label.lower()
    h, w = table.height, table.width
    image = np.zeros((h, w, 3), dtype=np.uint8)
    depth = np.full(h * w, np.nan, dtype=np.float32)
    segm = np.full(h * w, -1, dtype=np.int32)
    for k, face in enumerate(table.faces):
        T_world_face = T.copy()
        T_world_face[:3, :3] = T[:3, :3] @ face.R_camera_face
        rgb_f, ndc_f, ids_f, ids_table = _render_buffers(model, data, T_world_face, face.K, face.width, face.height,
                                                         scene_option, msaa)
        mx, my = table.face_maps[k]
        remapped = cv2.remap(rgb_f, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                             borderValue=0)
        if len(table.faces) == 1:
            image = remapped  # pixels off the face map to -1: the border value, 0
        else:
            np.copyto(image, remapped, where=(table.face_index == k)[..., None])
        # depth and ids only at the sampled pinhole pixels
        pix, samples = table.face_pixels[k], table.face_samples[k]
        depth_m, segm[pix] = _depth_and_segmentation(model, ndc_f.reshape(-1).take(samples),
                                                     ids_f.reshape(-1, 3).take(samples, axis=0), ids_table, seg)
        depth[pix] = depth_m * table.depth_scale.reshape(-1).take(pix)
    depth, segm = depth.reshape(h, w), segm.reshape(h, w)
    if grey:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        image[~table.valid] = 0
    return image, depth, segm
