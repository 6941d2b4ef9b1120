"""The right front SLAM camera's small rotation, refined from features matched in the images.

Factory extrinsics drift by a fraction of a degree (temperature, knocks); on the rectified pair
that is pixels of vertical offset, which stereo matching cannot absorb. Features are matched
between the two fisheye images of frames sampled across a recording (OpenCV SIFT / ORB / AKAZE,
Lowe's ratio test, candidates gated to the rows and disparities the factory calibration allows),
turned into rays through projectaria_tools' ``unproject``, and the rotation of the right camera
about its own centre (3 parameters; optionally a focal scale) that makes their rectified rows
agree is fitted: RANSAC on the linearised residuals, then a Cauchy-loss least squares (scipy).

Frames: rays are in each camera's frame (OpenCV axes). The correction ``R`` acts in the right
camera's frame: ``T_device_right_refined = T_device_right · [R, 0; 0, 1]``. Residuals are rectified
vertical offsets in pixels (rect_left row − rect_right row) at the rectified focal ``f_px``, in the
frame :func:`aina_pipe.geometry.rectify.rectified_frame` builds from the corrected calibration.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DETECTORS = ("sift", "orb", "akaze")


@dataclass(frozen=True)
class RectifiedView:
    """Where a ray must land to count: the rectified image (px) both views share."""

    f_px: float
    width: int
    height: int
    margin_px: int = 0


def _rotation(w: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(w).as_matrix()


def corrected_T_left_right(T_left_right: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(4, 4) right → left with the right camera turned by the rotation vector ``w`` (rad, its frame)."""
    T = np.array(T_left_right, dtype=np.float64)
    T[:3, :3] = T[:3, :3] @ _rotation(w)
    return T


def rect_coordinates(rays_l: np.ndarray, rays_r: np.ndarray, T_left_right: np.ndarray,
                     f_px: float) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) rectified (x, y) px of left and right rays, principal point at 0, in the frame built
    from ``T_left_right`` (NaN behind the rectified camera)."""
    from aina_pipe.geometry.rectify import rectified_frame

    R = rectified_frame(np.eye(4), T_left_right)            # rect → left
    out = []
    for rays, R_cam in ((rays_l, np.eye(3)), (rays_r, T_left_right[:3, :3])):
        p = rays @ (R.T @ R_cam).T                           # camera → left → rect
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(p[:, 2] > 1e-6, p[:, 2], np.nan)
        out.append(f_px * p[:, :2] / z[:, None])
    return out[0], out[1]


def vertical_residuals(rays_l, rays_r, T_left_right, w, f_px: float) -> np.ndarray:
    """(N,) px: rectified left row − right row of each match with the right camera turned by ``w``."""
    xy_l, xy_r = rect_coordinates(rays_l, rays_r, corrected_T_left_right(T_left_right, w), f_px)
    return xy_l[:, 1] - xy_r[:, 1]


def _inside(xy: np.ndarray, view: RectifiedView, x_extra: float = 0.0) -> np.ndarray:
    cx, cy = (view.width - 1) / 2.0, (view.height - 1) / 2.0
    with np.errstate(invalid="ignore"):
        return ((np.abs(xy[:, 1]) <= cy) & (xy[:, 0] >= -cx - x_extra) & (xy[:, 0] <= cx)
                & np.isfinite(xy).all(axis=1))


def _features(img: np.ndarray, detector: str, max_features: int):
    """Keypoints (N, 2) px and descriptors on the image's lit part (the black border a simulation
    leaves outside the pixels it rendered gives no features)."""
    import cv2

    det = {"sift": lambda: cv2.SIFT_create(nfeatures=max_features),
           "orb": lambda: cv2.ORB_create(nfeatures=max_features),
           "akaze": lambda: cv2.xfeatures2d.AKAZE_create()}[detector]()  # contrib in OpenCV 5
    mask = cv2.erode((img > 0).astype(np.uint8), np.ones((15, 15), np.uint8))
    kp, desc = det.detectAndCompute(img, mask)
    # OpenCV's SIFT reports positions in its 2x upsampled first octave halved: 0.25 px right and low
    # of the pixel-centre convention projectaria_tools uses (measured on an image and its 180° turn)
    shift = 0.25 if detector == "sift" else 0.0
    return np.array([k.pt for k in kp], dtype=np.float64).reshape(-1, 2) - shift, desc


def match_frame(img_l: np.ndarray, img_r: np.ndarray, calib_l, calib_r, view: RectifiedView, *,
                detector: str = "sift", ratio: float = 0.8, max_features: int = 1500,
                gate_px: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """Matched features: left rays (N, 3) (camera frame) and right fisheye pixels (N, 2). A candidate pair must lie
    within ``gate_px`` rows of each other and at a non-negative disparity under the factory
    calibration, inside the rectified view; the ratio test picks among those (guided matching)."""
    import cv2

    if detector not in DETECTORS:
        raise ValueError(f"unknown feature detector {detector!r} (one of {list(DETECTORS)})")
    (pl, dl), (pr, dr) = _features(img_l, detector, max_features), _features(img_r, detector, max_features)
    empty = np.zeros((0, 3)), np.zeros((0, 2))
    if len(pl) < 2 or len(pr) < 2:
        return empty
    rl, rr = calib_l.unproject(pl), calib_r.unproject(pr)
    okl, okr = np.isfinite(rl).all(axis=1), np.isfinite(rr).all(axis=1)
    T_lr = np.linalg.inv(calib_l.T_device_camera) @ calib_r.T_device_camera
    xy_l, xy_r = rect_coordinates(np.nan_to_num(rl), np.nan_to_num(rr), T_lr, view.f_px)
    okl &= _inside(xy_l, view)
    okr &= _inside(xy_r, view, view.margin_px + gate_px)
    disparity = xy_l[:, None, 0] - xy_r[None, :, 0]
    allowed = ((np.abs(xy_l[:, None, 1] - xy_r[None, :, 1]) < gate_px) & (disparity > -gate_px)
               & (disparity < view.margin_px + gate_px) & okl[:, None] & okr[None, :])
    if not allowed.any():
        return empty
    norm = cv2.NORM_L2 if detector == "sift" else cv2.NORM_HAMMING
    knn = cv2.BFMatcher(norm).knnMatch(dl, dr, k=2, mask=allowed.astype(np.uint8))
    pairs = [(m[0].queryIdx, m[0].trainIdx) for m in knn
             if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    if not pairs:
        return empty
    i, j = np.array(pairs).T
    return rl[i], pr[j]


def _ransac(r0: np.ndarray, J: np.ndarray, inlier_px: float, rng, iterations: int = 300) -> np.ndarray:
    """Inlier mask of the linear model r0 + J·w that most matches agree with."""
    n, k = J.shape
    best = np.zeros(n, dtype=bool)
    for _ in range(iterations):
        s = rng.choice(n, size=k + 1, replace=False)
        w, *_ = np.linalg.lstsq(J[s], -r0[s], rcond=None)
        inl = np.abs(r0 + J @ w) < inlier_px
        if inl.sum() > best.sum():
            best = inl
    return best


@dataclass
class Refinement:
    """A fitted correction of the right camera and what supports it."""

    rotvec: np.ndarray            # (3,) rad, right camera frame
    focal_scale: float            # right camera focal × this (1 when not fitted)
    matches: int                  # candidate matches
    inliers: int                  # matches used in the final fit
    before_px: np.ndarray         # |vertical residual| of the inliers, factory calibration
    after_px: np.ndarray          # ... with the correction
    std_deg: np.ndarray           # (3,) standard error of each rotation component

    @property
    def rotation_deg(self) -> float:
        return float(np.degrees(np.linalg.norm(self.rotvec)))

    @property
    def R(self) -> np.ndarray:
        return _rotation(self.rotvec)

    def diagnostics(self) -> dict:
        q = lambda a: float(np.percentile(a, 90)) if len(a) else None  # noqa: E731
        med = lambda a: float(np.median(a)) if len(a) else None  # noqa: E731
        return {"matches": self.matches, "matches_used": self.inliers, "rotation_deg": self.rotation_deg,
                "rotvec_deg": [float(v) for v in np.degrees(self.rotvec)],
                "rotation_std_deg": [float(v) for v in self.std_deg], "focal_scale": self.focal_scale,
                "vertical_residual_px_before": {"median": med(self.before_px), "p90": q(self.before_px)},
                "vertical_residual_px_after": {"median": med(self.after_px), "p90": q(self.after_px)}}


def _residual_fn(rays_l, px_r, calib_r, T_left_right, f_px, fit_focal: bool):
    """params → residuals (px): 3 rotation components, and with ``fit_focal`` a focal scale whose
    right rays are unprojected again through the scaled calibration."""
    rays_r = calib_r.unproject(px_r)

    def fn(p):
        rr = _scaled(calib_r, 1.0 + p[3]).unproject(px_r) if fit_focal else rays_r
        return vertical_residuals(rays_l, rr, T_left_right, p[:3], f_px)
    return fn


def _scaled(calib, scale: float):
    """The calibration with its focal length (projection parameter 0) times ``scale``."""
    from aina_pipe.sources.aria import camera_calibration_from_dict

    d = calib.to_dict()
    d["params"] = [d["params"][0] * scale, *d["params"][1:]]
    return camera_calibration_from_dict(d)


def fit_right_rotation(rays_l: np.ndarray, px_r: np.ndarray, calib_l, calib_r, f_px: float, *,
                       inlier_px: float = 2.0, fit_focal: bool = False, seed: int = 0) -> Refinement:
    """The right camera's rotation (and focal scale) that zeroes the rectified vertical residual of
    the matches (``rays_l`` left rays, ``px_r`` the right fisheye pixels), robustly."""
    from scipy.optimize import least_squares

    T_lr = np.linalg.inv(calib_l.T_device_camera) @ calib_r.T_device_camera
    fn = _residual_fn(rays_l, px_r, calib_r, T_lr, f_px, fit_focal)
    k = 4 if fit_focal else 3
    p0 = np.zeros(k)
    r0 = fn(p0)
    eps = 1e-5
    J = np.stack([(fn(p0 + eps * np.eye(k)[i]) - r0) / eps for i in range(k)], axis=1)
    inl = _ransac(r0, J, inlier_px, np.random.default_rng(seed))
    p = p0
    for _ in range(2):  # fit on the inliers, then take the inliers of the fit and fit again
        sub = _residual_fn(rays_l[inl], px_r[inl], calib_r, T_lr, f_px, fit_focal)
        sol = least_squares(sub, p, loss="cauchy", f_scale=0.5 * inlier_px, x_scale=1e-3)
        p = sol.x
        inl = np.abs(fn(p)) < inlier_px
    sub = _residual_fn(rays_l[inl], px_r[inl], calib_r, T_lr, f_px, fit_focal)
    Jf = least_squares(sub, p, max_nfev=1).jac if inl.sum() > k else np.zeros((1, k))
    res = sub(p)
    sigma2 = float(np.mean(res ** 2)) if len(res) else np.inf
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = np.linalg.pinv(Jf.T @ Jf) * sigma2
    return Refinement(rotvec=p[:3], focal_scale=1.0 + (p[3] if fit_focal else 0.0), matches=len(rays_l),
                      inliers=int(inl.sum()), before_px=np.abs(r0[inl]), after_px=np.abs(res),
                      std_deg=np.degrees(np.sqrt(np.clip(np.diag(cov)[:3], 0, None))))


def sample_frames(n_frames: int, usable: np.ndarray, count: int) -> np.ndarray:
    """Up to ``count`` frame indices spread evenly over the usable frames."""
    idx = np.flatnonzero(usable[:n_frames])
    if len(idx) <= count:
        return idx
    return idx[np.unique(np.linspace(0, len(idx) - 1, count).round().astype(int))]


def refine_right_camera(pairs, calib_l, calib_r, view: RectifiedView, *, detector: str = "sift",
                        ratio: float = 0.8, inlier_px: float = 2.0, fit_focal: bool = False,
                        max_features: int = 1500) -> Refinement:
    """Match every (left, right) fisheye image pair, then fit the right camera's correction."""
    matched = [match_frame(np.asarray(img_l), np.asarray(img_r), calib_l, calib_r, view, detector=detector,
                           ratio=ratio, max_features=max_features) for img_l, img_r in pairs]
    rays_l = np.concatenate([m[0] for m in matched]) if matched else np.zeros((0, 3))
    px_r = np.concatenate([m[1] for m in matched]) if matched else np.zeros((0, 2))
    k = 4 if fit_focal else 3
    if len(rays_l) <= 3 * k:
        return Refinement(np.zeros(3), 1.0, len(rays_l), 0, np.zeros(0), np.zeros(0), np.full(3, np.inf))
    return fit_right_rotation(rays_l, px_r, calib_l, calib_r, view.f_px, inlier_px=inlier_px, fit_focal=fit_focal)


def corrected_calibration(calib_r, refinement: Refinement):
    """The right camera's calibration with the correction applied (extrinsic rotation, focal)."""
    from aina_pipe.sources.aria import camera_calibration_from_dict

    d = calib_r.to_dict()
    T = np.asarray(d["T_device_camera"], dtype=np.float64)
    T[:3, :3] = T[:3, :3] @ refinement.R
    d["T_device_camera"] = T.tolist()
    d["params"] = [d["params"][0] * refinement.focal_scale, *d["params"][1:]]
    return camera_calibration_from_dict(d)


def robust_rotation(Rs: np.ndarray, iterations: int = 5) -> np.ndarray:
    """(3, 3) the rotation whose tangent-space deviations to the (N, 3, 3) ``Rs`` have zero median
    per component (a few samples far off, e.g. while an estimate converges, do not move it)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_matrix(Rs).mean().as_matrix()
    for _ in range(iterations):
        w = Rotation.from_matrix(np.einsum("ji,njk->nik", R, Rs)).as_rotvec()
        R = R @ _rotation(np.median(w, axis=0))
    return R


def rotation_spread_deg(Rs: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(N,) angle (deg) of each of ``Rs`` from ``R``."""
    from scipy.spatial.transform import Rotation

    return np.degrees(Rotation.from_matrix(np.einsum("ji,njk->nik", R, Rs)).magnitude())


def robust_pose(Ts: np.ndarray) -> np.ndarray:
    """(4, 4) robust rotation (:func:`robust_rotation`) and median translation of (N, 4, 4) poses."""
    T = np.eye(4)
    T[:3, :3] = robust_rotation(Ts[:, :3, :3])
    T[:3, 3] = np.median(Ts[:, :3, 3], axis=0)
    return T


def relative_rotations(T_device_left: np.ndarray, T_device_right: np.ndarray) -> np.ndarray:
    """(N, 3, 3) right → left rotations of (N, 4, 4) camera poses in the device frame."""
    return np.einsum("nji,njk->nik", T_device_left[:, :3, :3], T_device_right[:, :3, :3])


def group_frames(R_left_right: np.ndarray, max_spread_deg: float) -> list[np.ndarray]:
    """Consecutive frames whose right → left rotation (T, 3, 3) stays within ``max_spread_deg`` / 2 of
    the group's first frame: each group shares one rectification."""
    groups, start = [], 0
    for t in range(1, len(R_left_right) + 1):
        if t == len(R_left_right) or rotation_spread_deg(R_left_right[t:t + 1], R_left_right[start])[0] > max_spread_deg / 2:
            groups.append(np.arange(start, t))
            start = t
    return groups
