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

from aina_pipe.params.unproject import UnprojectParams as _UNP  # the unproject stage's: the defaults here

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
    lifter = TrackLifter(N, fill_radius_px=fill_radius_px, max_gap=max_gap, occlusion_margin_m=occlusion_margin_m)
    for t in range(T):
        points[t], vis3[t], fill[t] = lifter.step(tracks[t], visible[t], depth[t] if visible[t].any() else None,
                                                  K, T_world_cam[t])
    return points, vis3, fill, lifter.counts


class TrackLifter:
    """Tracked pixels + depth → 3D, one frame at a time (causal: the offline stage and the
    closed-loop observation use the same steps). Depth is looked up at the pixel (or filled
    from valid pixels within ``fill_radius_px``), else the point's previous depth along this
    camera's ray is kept for up to ``max_gap`` frames; a depth ``occlusion_margin_m`` nearer than
    where the point was is an occluder in front of it, not the point. Points keep their last
    known position while unseen (NaN before the first)."""

    def __init__(self, n: int, *, fill_radius_px: int = _UNP.fill_radius_px, max_gap: int = _UNP.max_gap_frames,
                 occlusion_margin_m: float = _UNP.occlusion_margin_m):
        self.fill_radius_px, self.max_gap, self.occlusion_margin_m = fill_radius_px, max_gap, occlusion_margin_m
        self.last = np.full((n, 3), np.nan)
        self.last_t = np.full(n, -10**9)
        self.t = -1
        self.counts = {"measured": 0, "space_filled": 0, "time_filled": 0, "occluded": 0, "no_depth": 0}

    def step(self, uv: np.ndarray, visible: np.ndarray, depth, K: np.ndarray, T_world_cam: np.ndarray):
        """One frame: uv (N, 2) px, visible (N,) bool, depth (H, W) m (NaN invalid; unused when no
        point is visible), T_world_cam (4, 4). Returns points (N, 3) m, visible (N,) bool and fill
        (N,) uint8 codes."""
        self.t += 1
        t, last, last_t = self.t, self.last, self.last_t
        N = len(last)
        vis3, fill = np.zeros(N, bool), np.zeros(N, np.uint8)
        Tw = T_world_cam
        if not np.isfinite(Tw).all():
            return last.copy(), vis3, fill
        idx = np.flatnonzero(visible)
        if idx.size:
            uv = uv[idx].astype(np.float64)
            z, how = _lookup(np.asarray(depth), uv, self.fill_radius_px)
            # where each point was, seen from this frame's camera (for time fill and occlusion)
            Tcw = np.linalg.inv(Tw)
            prev_cam = last[idx] @ Tcw[:3, :3].T + Tcw[:3, 3]
            recent = (t - last_t[idx] <= self.max_gap) & np.isfinite(prev_cam).all(axis=1)
            occluded = recent & np.isfinite(z) & (z < prev_cam[:, 2] - self.occlusion_margin_m)
            timefill = ~np.isfinite(z) & recent
            z = np.where(timefill, prev_cam[:, 2], z)
            how = np.where(timefill, FILL_TIME, how)
            ok = np.isfinite(z) & (z > 0) & ~occluded
            P = lift_pixels(uv, z, K, Tw)
            sel = idx[ok]
            last[sel] = P[ok]
            last_t[idx[ok & (how != FILL_TIME)]] = t  # a time fill does not restart the gap
            vis3[sel] = True
            fill[sel] = how[ok]
            c = self.counts
            c["occluded"] += int(occluded.sum())
            c["no_depth"] += int((~np.isfinite(z) & ~occluded).sum())
            c["measured"] += int((ok & (how == FILL_NONE)).sum())
            c["space_filled"] += int((ok & (how == FILL_SPACE)).sum())
            c["time_filled"] += int((ok & (how == FILL_TIME)).sum())
        return last.copy(), vis3, fill


def hand_landmarks_world(landmarks_device: np.ndarray, T_world_device: np.ndarray,
                         valid: np.ndarray | None = None) -> np.ndarray:
    """(T, 21, 3) device-frame hand landmarks → world (m), NaN where the hand or pose is missing."""
    lm = np.asarray(landmarks_device, dtype=np.float64)
    T = np.asarray(T_world_device, dtype=np.float64)
    world = np.einsum("tij,tnj->tni", T[:, :3, :3], lm) + T[:, None, :3, 3]
    if valid is not None:
        world[~np.asarray(valid, dtype=bool)] = np.nan
    return world
