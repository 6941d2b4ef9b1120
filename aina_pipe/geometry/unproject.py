"""Lift tracked pixels to 3D with a depth image per frame and the camera's pose.

Frames: tracks and depth in one camera (e.g. rect_left: pixels, metres along its z), poses
T_world_cam (T, 4, 4). A point's depth is read at its pixel; where that is invalid it is filled
from valid depths within a small window (space) or, for up to ``max_gap`` frames, from the
point's last 3D position seen from the current camera (time); otherwise the point is invisible
in that frame. A depth far in front of where the point was (the hand passing in front of it)
marks it occluded. Invisible points keep their last known position; NaN before the first.
"""
from __future__ import annotations

import numpy as np

FILL_NONE, FILL_SPACE, FILL_TIME = 0, 1, 2


def lift_pixels(uv: np.ndarray, z: np.ndarray, K: np.ndarray, T_frame_cam: np.ndarray) -> np.ndarray:
    """(n, 2) pixels with depth z (n,) (m along the camera z) → (n, 3) points in the frame of
    ``T_frame_cam`` (camera → frame, 4 × 4)."""
    P = np.c_[uv, np.ones(len(uv))] @ np.linalg.inv(K).T * np.asarray(z, dtype=np.float64)[:, None]
    return P @ T_frame_cam[:3, :3].T + T_frame_cam[:3, 3]


def _lookup(depth: np.ndarray, uv: np.ndarray, radius: int) -> tuple[np.ndarray, np.ndarray]:
    """Depth at rounded pixels, else the median of the valid depths within ``radius`` px.
    Returns z (n,) (NaN where nothing valid) and how it was found (0 direct, 1 window)."""
    H, W = depth.shape
    u = np.clip(np.rint(uv[:, 0]).astype(int), 0, W - 1)
    v = np.clip(np.rint(uv[:, 1]).astype(int), 0, H - 1)
    z = depth[v, u].astype(np.float64)
    how = np.zeros(len(uv), np.uint8)
    for i in np.flatnonzero(~np.isfinite(z)):
        win = depth[max(0, v[i] - radius):v[i] + radius + 1, max(0, u[i] - radius):u[i] + radius + 1]
        ok = win[np.isfinite(win)]
        if ok.size >= 3:
            z[i] = float(np.median(ok))
            how[i] = FILL_SPACE
    return z, how


def unproject_tracks(tracks: np.ndarray, visible: np.ndarray, depth, K: np.ndarray, T_world_cam: np.ndarray, *,
                     fill_radius_px: int = 3, max_gap: int = 3, occlusion_margin_m: float = 0.03):
    """tracks (T, N, 2) px, visible (T, N) bool, depth: (T, H, W) m (lazy frames are fine).
    Returns points (T, N, 3) world m, visible (T, N) bool, fill (T, N) uint8 (0 measured, 1
    space-filled, 2 time-filled) and counts of each outcome."""
    T, N = visible.shape
    points = np.full((T, N, 3), np.nan)
    vis3 = np.zeros((T, N), bool)
    fill = np.zeros((T, N), np.uint8)
    last = np.full((N, 3), np.nan)
    last_t = np.full(N, -10**9)
    counts = {"measured": 0, "space_filled": 0, "time_filled": 0, "occluded": 0, "no_depth": 0}
    for t in range(T):
        Tw = T_world_cam[t]
        if not np.isfinite(Tw).all():
            points[t] = last
            continue
        idx = np.flatnonzero(visible[t])
        if idx.size:
            uv = tracks[t, idx].astype(np.float64)
            z, how = _lookup(np.asarray(depth[t]), uv, fill_radius_px)
            # where each point was, seen from this frame's camera (for time fill and occlusion)
            Tcw = np.linalg.inv(Tw)
            prev_cam = last[idx] @ Tcw[:3, :3].T + Tcw[:3, 3]
            recent = (t - last_t[idx] <= max_gap) & np.isfinite(prev_cam).all(axis=1)
            occluded = recent & np.isfinite(z) & (z < prev_cam[:, 2] - occlusion_margin_m)
            timefill = ~np.isfinite(z) & recent
            z = np.where(timefill, prev_cam[:, 2], z)
            how = np.where(timefill, FILL_TIME, how)
            ok = np.isfinite(z) & (z > 0) & ~occluded
            P = lift_pixels(uv, z, K, Tw)
            sel = idx[ok]
            last[sel] = P[ok]
            last_t[idx[ok & (how != FILL_TIME)]] = t  # a time fill does not restart the gap
            vis3[t, sel] = True
            fill[t, sel] = how[ok]
            counts["occluded"] += int(occluded.sum())
            counts["no_depth"] += int((~np.isfinite(z) & ~occluded).sum())
            counts["measured"] += int((ok & (how == FILL_NONE)).sum())
            counts["space_filled"] += int((ok & (how == FILL_SPACE)).sum())
            counts["time_filled"] += int((ok & (how == FILL_TIME)).sum())
        points[t] = last
    return points, vis3, fill, counts


def hand_landmarks_world(landmarks_device: np.ndarray, T_world_device: np.ndarray,
                         valid: np.ndarray | None = None) -> np.ndarray:
    """(T, 21, 3) device-frame hand landmarks → world (m), NaN where the hand or pose is missing."""
    lm = np.asarray(landmarks_device, dtype=np.float64)
    T = np.asarray(T_world_device, dtype=np.float64)
    world = np.einsum("tij,tnj->tni", T[:, :3, :3], lm) + T[:, None, :3, 3]
    if valid is not None:
        world[~np.asarray(valid, dtype=bool)] = np.nan
    return world
