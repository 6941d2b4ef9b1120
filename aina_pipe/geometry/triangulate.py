"""Multi-view triangulation of 2D keypoints (direct linear transform) with reprojection errors.

Frames: P_v = K_v [R | t] maps the common frame (e.g. robot_base) to view v's pixels;
T_frame_cam (4, 4) is the camera pose in the common frame (OpenCV axes).
"""
from __future__ import annotations

import numpy as np


def projection_matrix(K: np.ndarray, T_frame_cam: np.ndarray) -> np.ndarray:
    """(3, 4) P = K · T_cam_frame[:3]."""
    return K @ np.linalg.inv(T_frame_cam)[:3]


def triangulate_dlt(P: np.ndarray, uv: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Points seen in V views: P (V, 3, 4), uv (V, M, 2) px with NaN where unseen.
    Returns X (M, 3); NaN for points seen in fewer than two views. Rows are normalised so each
    view counts equally; ``weights`` (V, M) scale them (e.g. detector confidence)."""
    V, M, _ = uv.shape
    X = np.full((M, 3), np.nan)
    seen = np.isfinite(uv).all(axis=2)
    w = np.ones((V, M)) if weights is None else np.asarray(weights, float)
    for m in range(M):
        vs = np.flatnonzero(seen[:, m])
        if len(vs) < 2:
            continue
        rows = []
        for v in vs:
            u, y = uv[v, m]
            for r in (u * P[v, 2] - P[v, 0], y * P[v, 2] - P[v, 1]):
                rows.append(w[v, m] * r / (np.linalg.norm(r[:3]) + 1e-12))
        _, _, vt = np.linalg.svd(np.asarray(rows))
        h = vt[-1]
        if abs(h[3]) > 1e-12:
            X[m] = h[:3] / h[3]
    return X


def reprojection_errors(P: np.ndarray, uv: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(V, M) pixel distance between uv and the projection of X (NaN where unseen)."""
    Xh = np.c_[X, np.ones(len(X))]
    proj = np.einsum("vij,mj->vmi", P, Xh)
    with np.errstate(invalid="ignore", divide="ignore"):
        px = proj[..., :2] / proj[..., 2:3]
    return np.linalg.norm(px - uv, axis=-1)
