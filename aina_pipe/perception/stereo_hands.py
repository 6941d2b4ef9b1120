"""Hands without MPS: MediaPipe on both front SLAM images, triangulated with the stereo calibration.

Each frame: MediaPipe's hand of the asked side in the left and the right fisheye image (its
handedness, un-mirrored: aina_pipe.perception.mediapipe_hands); each landmark seen in both is
unprojected through its camera's Fisheye624 model to a ray, and the rays are triangulated by DLT
on normalised coordinates in the device frame (T_device_camera of each calibration). A landmark
whose reprojection misses either detection by more than ``max_reprojection_px``, or that lands
outside ``[min_depth_m, max_depth_m]`` in front of the left camera, is dropped (NaN).

Output frame: ``device`` (Aria's), metres, Aria's 21-landmark order — what MPS hand tracking gives.
"""
from __future__ import annotations

import numpy as np

from aina_pipe.geometry.triangulate import triangulate_dlt
from aina_pipe.sources.aria import FINGERTIP_INDICES, WRIST_INDEX, project_points, unproject_pixels


def triangulate_fisheye_pair(kp_left: np.ndarray, kp_right: np.ndarray, calib_left, calib_right, *,
                             max_reprojection_px: float = 8.0, min_depth_m: float = 0.05,
                             max_depth_m: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """(M, 2) px in each image (NaN = unseen) -> points (M, 3) device frame m (NaN = dropped) and
    the worse of the two reprojection errors (M,) px."""
    P, uv = [], []
    for kp, calib in ((kp_left, calib_left), (kp_right, calib_right)):
        ray = unproject_pixels(calib, kp, checks=False)
        with np.errstate(invalid="ignore", divide="ignore"):
            uv.append(np.where(ray[:, 2:3] > 1e-6, ray[:, :2] / ray[:, 2:3], np.nan))
        P.append(np.linalg.inv(calib.T_device_camera)[:3])
    X = triangulate_dlt(np.stack(P), np.stack(uv))
    errs, depth = [], None
    for kp, calib in ((kp_left, calib_left), (kp_right, calib_right)):
        T = np.linalg.inv(calib.T_device_camera)
        Xc = X @ T[:3, :3].T + T[:3, 3]
        errs.append(np.linalg.norm(project_points(calib, Xc, checks=False) - kp, axis=1))
        depth = Xc[:, 2] if depth is None else depth                     # along the left camera's axis
    err = np.fmax(errs[0], errs[1])
    err[~np.isfinite(X).all(axis=1)] = np.nan
    with np.errstate(invalid="ignore"):
        bad = ~(err <= max_reprojection_px) | ~((depth >= min_depth_m) & (depth <= max_depth_m))
    X[bad] = np.nan
    return X, err


def stereo_mediapipe_hands(pairs, calib_left, calib_right, *, side: str = "right",
                           detector=None, setting: str = "ingest.hands=stereo_mediapipe", **limits) -> dict:
    """Per frame, MediaPipe's ``side`` hand in both SLAM images, triangulated.

    pairs: an iterable of (left, right) (H, W) uint8 grey images at the same times (read once, in order).
    Returns landmarks (T, 21, 3) device m, valid (T,) (the five fingertips and the wrist known),
    keypoints (T, 2, 21, 2) px (left, right; NaN = not detected), score (T, 2),
    reprojection_px (T, 21) and the MediaPipe version."""
    from aina_pipe.perception.mediapipe_hands import MediaPipeHands

    own = detector is None
    det = MediaPipeHands(setting=setting) if own else detector
    kp, score, L, err = [], [], [], []
    try:
        for pair in pairs:
            found = [det.hand(np.asarray(img), side) for img in pair]
            kp.append(np.stack([k for k, _ in found]))
            score.append([s for _, s in found])
            if all(s > 0 for _, s in found):
                X, e = triangulate_fisheye_pair(*(k.astype(np.float64) for k, _ in found), calib_left, calib_right,
                                                **limits)
            else:
                X, e = np.full((21, 3), np.nan), np.full(21, np.nan)
            L.append(X)
            err.append(e)
    finally:
        if own:
            det.close()
    T = len(L)
    L = np.asarray(L, np.float64).reshape(T, 21, 3)
    kp = np.asarray(kp, np.float32).reshape(T, 2, 21, 2)
    score = np.asarray(score, np.float32).reshape(T, 2)
    err = np.asarray(err, np.float64).reshape(T, 21)
    valid = np.isfinite(L[:, [*FINGERTIP_INDICES, WRIST_INDEX]]).all(axis=(1, 2))
    return {"landmarks": L, "valid": valid, "keypoints": kp, "score": score, "reprojection_px": err,
            "mediapipe_version": det.version}
