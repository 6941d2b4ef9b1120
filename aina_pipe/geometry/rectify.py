"""Stereo rectification of a fisheye pair onto one common pinhole camera (AINA's construction).

Frames: every camera frame uses OpenCV axes (x right, y down, z forward). The rectified
frame ``rect`` shares the left camera's centre; its x axis is the baseline (left centre →
right centre), its z axis (forward) is ``up × baseline`` with ``up`` the mean of the two
cameras' up directions (−y), and y = z × x (down). The right rectified camera is the same
frame shifted by the baseline B along x, so a 3D point at depth Z lands on the same row in
both images with disparity d = f·B/Z (pixels).

Remap tables come from projectaria_tools' own Fisheye624 ``project`` (with its validity
checks), evaluated once per calibration (its exact values) and kept in a small in-process cache.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class StereoRectification:
    """A rectified pinhole pair. Pixel centres are at integer coordinates.

    K: (3, 3) intrinsics shared by both rectified images (px).
    R_left_rect / R_right_rect: (3, 3) rotations rect → each fisheye camera frame.
    T_device_rect: (4, 4) rect → device (m), the pose of the rectified left camera.
    baseline_m: distance between the camera centres (m).
    map_left / map_right: (H, W, 2) and (H, W + right_margin_px, 2) float32 fisheye pixel of every
        rectified pixel, −1 where the ray leaves the fisheye's valid image (cv2.remap tables).
    right_margin_px: extra columns on the left of the right image (its principal point is
        cx + margin), so that near points at the left edge of the left image, which appear up to
        d = f·B/Z further left in the right image, are still inside it. Right-image x of a left
        pixel at disparity d: x − d + margin in the stored array.
    """

    K: np.ndarray
    width: int
    height: int
    baseline_m: float
    R_left_rect: np.ndarray
    R_right_rect: np.ndarray
    T_device_rect: np.ndarray
    left_label: str
    right_label: str
    map_left: np.ndarray = field(repr=False)
    map_right: np.ndarray = field(repr=False)
    right_margin_px: int = 0

    @property
    def f_px(self) -> float:
        return float(self.K[0, 0])

    @property
    def T_left_rect(self) -> np.ndarray:
        """(4, 4) rect → left fisheye camera (a pure rotation: the centres coincide)."""
        T = np.eye(4)
        T[:3, :3] = self.R_left_rect
        return T

    @property
    def valid_left(self) -> np.ndarray:
        """(H, W) bool: rectified-left pixels that see into the left fisheye image."""
        return self.map_left[..., 0] >= 0

    @property
    def valid_right(self) -> np.ndarray:
        """(H, W + margin) bool: right-image pixels that see into the right fisheye image."""
        return self.map_right[..., 0] >= 0

    def overlap(self) -> np.ndarray:
        """(H, W) bool: rectified-left pixels whose ray is seen by both cameras at infinity
        (the region where a disparity can exist)."""
        return self.valid_left & self.valid_right[:, self.right_margin_px:]

    def rectify_pair(self, img_left: np.ndarray, img_right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Remap a fisheye pair to the rectified pair (uint8, bilinear, 0 outside): left (H, W),
        right (H, W + right_margin_px)."""
        import cv2

        out = []
        for img, m in ((img_left, self.map_left), (img_right, self.map_right)):
            out.append(cv2.remap(img, m[..., 0], m[..., 1], cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=0))
        return out[0], out[1]

    def rays(self) -> np.ndarray:
        """(H, W, 3) un-normalised rays K⁻¹[u, v, 1] in the rect frame (z = 1)."""
        return _pixel_rays(self.K, self.width, self.height)


def _pixel_rays(K: np.ndarray, width: int, height: int, x_offset: int = 0) -> np.ndarray:
    """(height, width, 3) rays K⁻¹[u − x_offset, v, 1] (z = 1) of every pixel centre."""
    vv, uu = np.mgrid[0:height, 0:width].astype(np.float64)
    x = (uu - x_offset - K[0, 2]) / K[0, 0]
    y = (vv - K[1, 2]) / K[1, 1]
    return np.stack([x, y, np.ones_like(x)], axis=-1)


def baseline_m(calib_left, calib_right) -> float:
    """Distance between the two cameras' centres (m)."""
    return float(np.linalg.norm((np.linalg.inv(calib_left.T_device_camera) @ calib_right.T_device_camera)[:3, 3]))


def right_margin_for(calib_left, calib_right, *, focal_scale: float, min_depth_m: float) -> int:
    """Columns the right image needs left of the left image's edge to keep points down to
    ``min_depth_m`` matchable: f·B/min_depth, rounded up to a multiple of 16 px."""
    f = focal_scale * float(calib_left.focal_lengths[0])
    return 16 * int(np.ceil(f * baseline_m(calib_left, calib_right) / min_depth_m / 16))


def rectified_frame(T_device_left: np.ndarray, T_device_right: np.ndarray) -> np.ndarray:
    """(3, 3) rotation rect → left camera: x = baseline, z = up × baseline, y = z × x."""
    T_left_right = np.linalg.inv(T_device_left) @ T_device_right
    baseline = T_left_right[:3, 3]
    if np.linalg.norm(baseline) < 1e-6:
        raise ValueError("the two cameras share one centre: no stereo baseline")
    x = baseline / np.linalg.norm(baseline)
    up = -(np.array([0.0, 1.0, 0.0]) + T_left_right[:3, 1])  # mean of both cameras' -y, in the left frame
    z = np.cross(up, x)
    if np.linalg.norm(z) < 1e-6:
        raise ValueError("the baseline is parallel to the cameras' up direction")
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def _project_grid(calib, rays_camera: np.ndarray) -> np.ndarray:
    """(N, 2) float32 fisheye pixels of (N, 3) camera-frame rays; −1 where projectaria_tools
    rejects the ray (behind the camera, outside the valid radius or the model's solid angle)."""
    from aina_pipe.sources.aria import project_points

    out = project_points(calib, rays_camera).astype(np.float32)  # NaN where rejected
    with np.errstate(invalid="ignore"):
        # remap samples bilinearly: keep a one-pixel margin so no sample mixes in the border
        bad = ~((out[:, 0] >= 0) & (out[:, 1] >= 0) & (out[:, 0] <= calib.width - 1) & (out[:, 1] <= calib.height - 1))
    out[bad] = -1.0
    return out


def _calib_fingerprint(c) -> tuple:
    """The exact values: calibrations equal only to rounding (one read back through sophus, one
    the simulator's) must not share a cached rectification, or its poses depend on which came first."""
    return (c.label, c.model, np.asarray(c.params, np.float64).tobytes(), c.width, c.height, c.valid_radius_px,
            np.asarray(c.T_device_camera, np.float64).tobytes())


_CACHE: dict[tuple, StereoRectification] = {}


def build_stereo_rectification(calib_left, calib_right, *, focal_scale: float = 1.25, width: int = 512,
                               height: int = 512, right_margin_px: int = 0) -> StereoRectification:
    """The rectified pair for two :class:`~aina_pipe.sources.aria.AriaCameraCalibration` s.

    focal = focal_scale × the left SLAM camera's focal length (projectaria_tools' Fisheye624
    ``f``); the principal point is the image centre (the right image adds ``right_margin_px``
    columns on its left). Cached per (calibrations, scale, size, margin).
    """
    if focal_scale <= 0 or width < 16 or height < 16:
        raise ValueError(f"rectification needs focal_scale > 0 and a size of at least 16 px, got "
                         f"focal_scale={focal_scale}, {width}x{height}")
    key = (_calib_fingerprint(calib_left), _calib_fingerprint(calib_right), float(focal_scale), int(width), int(height),
           int(right_margin_px))
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    T_dl, T_dr = calib_left.T_device_camera, calib_right.T_device_camera
    R_left_rect = rectified_frame(T_dl, T_dr)
    T_right_left = np.linalg.inv(T_dr) @ T_dl
    R_right_rect = T_right_left[:3, :3] @ R_left_rect
    f = focal_scale * float(calib_left.focal_lengths[0])
    K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
    rays = _pixel_rays(K, width, height).reshape(-1, 3)
    map_left = _project_grid(calib_left, rays @ R_left_rect.T).reshape(height, width, 2)
    m = int(right_margin_px)
    rays_r = _pixel_rays(K, width + m, height, x_offset=m).reshape(-1, 3)
    map_right = _project_grid(calib_right, rays_r @ R_right_rect.T).reshape(height, width + m, 2)
    T_device_rect = np.eye(4)
    T_device_rect[:3, :3] = T_dl[:3, :3] @ R_left_rect
    T_device_rect[:3, 3] = T_dl[:3, 3]
    rect = StereoRectification(
        K=K, width=int(width), height=int(height), baseline_m=baseline_m(calib_left, calib_right),
        R_left_rect=R_left_rect, R_right_rect=R_right_rect, T_device_rect=T_device_rect,
        left_label=calib_left.label, right_label=calib_right.label, map_left=map_left, map_right=map_right,
        right_margin_px=m)
    if len(_CACHE) > 8:
        _CACHE.clear()
    _CACHE[key] = rect
    return rect


def sampled_fisheye_pixels(rect: StereoRectification, calib_left, calib_right,
                           grow_px: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """The fisheye pixels :meth:`StereoRectification.rectify_pair` reads: (H, W) bool of the left
    and of the right camera (the 2 × 2 pixels around every bilinear sample, grown by ``grow_px``).
    Everything else in the fisheye images can be left out without changing the rectified pair."""
    import cv2

    out = []
    for m, c in ((rect.map_left, calib_left), (rect.map_right, calib_right)):
        read = np.zeros((c.height, c.width), np.uint8)
        xy = m.reshape(-1, 2)
        xy = xy[(xy >= 0).all(axis=1)]
        x0, y0 = np.floor(xy[:, 0]).astype(int), np.floor(xy[:, 1]).astype(int)
        x1, y1 = np.minimum(x0 + 1, c.width - 1), np.minimum(y0 + 1, c.height - 1)
        for yy, xx in ((y0, x0), (y0, x1), (y1, x0), (y1, x1)):
            read[yy, xx] = 1
        if grow_px > 0:
            read = cv2.dilate(read, np.ones((2 * grow_px + 1,) * 2, np.uint8))
        out.append(read.astype(bool))
    return out[0], out[1]


def fisheye_pixels_read(calib_left, calib_right, *, focal_scale: float, width: int, height: int,
                        min_depth_m: float) -> dict[str, np.ndarray]:
    """Per camera label, the (H, W) bool fisheye pixels the rectify stage reads with these
    parameters (its right margin from ``min_depth_m`` included; :func:`sampled_fisheye_pixels`)."""
    margin = right_margin_for(calib_left, calib_right, focal_scale=focal_scale, min_depth_m=min_depth_m)
    rect = build_stereo_rectification(calib_left, calib_right, focal_scale=focal_scale, width=width, height=height,
                                      right_margin_px=margin)
    left, right = sampled_fisheye_pixels(rect, calib_left, calib_right)
    return {calib_left.label: left, calib_right.label: right}


def fisheye_depth_to_rectified(rect: StereoRectification, depth_left_fisheye: np.ndarray) -> np.ndarray:
    """A left-fisheye depth image (m along that camera's z, NaN empty) seen from rect_left:
    (H, W) float32 m along the rect z axis, nearest-pixel lookup (so depth edges stay sharp)."""
    import cv2

    z_fish = cv2.remap(np.nan_to_num(depth_left_fisheye.astype(np.float32), nan=0.0), rect.map_left[..., 0],
                       rect.map_left[..., 1], cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    # a rect ray r (z = 1) is R·r in the fisheye frame: Z_fish = (R·r)_z · Z_rect
    cos = (rect.rays() @ rect.R_left_rect.T)[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.where((z_fish > 0) & rect.valid_left, z_fish / cos, np.nan)
    return z.astype(np.float32)


def seen_by_both(rect: StereoRectification, depth_rect: np.ndarray, depth_right_fisheye: np.ndarray, *,
                 rel_tol: float = 0.03) -> np.ndarray:
    """(H, W) bool: rect_left pixels whose point (depth ``depth_rect``, m along the rect z, NaN
    none) the right camera sees too — its match x − f·B/Z lands inside the right fisheye image and
    the right camera's own depth there (``depth_right_fisheye``, m along its z; ground truth)
    agrees within ``rel_tol`` (not occluded). Stereo can only measure these pixels."""
    import cv2

    H, W = depth_rect.shape
    m = rect.right_margin_px
    with np.errstate(invalid="ignore", divide="ignore"):
        xr = np.rint(np.arange(W)[None, :] - rect.f_px * rect.baseline_m / depth_rect) + m
    inside = np.isfinite(xr) & (xr >= 0) & (xr <= W + m - 1)
    rows = np.broadcast_to(np.arange(H)[:, None], (H, W))
    at = rect.map_right[rows, np.where(inside, xr, 0).astype(int)]
    z_seen = cv2.remap(np.nan_to_num(depth_right_fisheye.astype(np.float32), nan=0.0), np.ascontiguousarray(at[..., 0]),
                       np.ascontiguousarray(at[..., 1]), cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=0)
    P = rect.rays() * depth_rect[..., None] - np.array([rect.baseline_m, 0.0, 0.0])
    z_point = (P @ rect.R_right_rect.T)[..., 2]
    with np.errstate(invalid="ignore"):
        return inside & (at[..., 0] >= 0) & (z_seen > 0) & (np.abs(z_seen - z_point) <= rel_tol * z_point)
