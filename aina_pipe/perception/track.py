"""Point tracking through a recording without neural weights: query points sampled on the
object masks, tracked frame to frame with pyramidal Lucas–Kanade (OpenCV) and a
forward–backward check, verified against an appearance template (normalised cross-
correlation), and re-detected after a loss (occlusion by the hand, motion blur) where the
point's neighbours say it should be.

Coordinates: pixels (u, v) of the tracked image, pixel centres at integers.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class TrackingError(ValueError):
    """Tracking cannot start or produced nothing usable (per recording)."""


def sample_queries(masks: np.ndarray, n: int, *, seed: int = 0, grid_px: int = 4, erode_px: int = 3):
    """``n`` query points spread over the prompts' masks (K, H, W) bool: n // K per prompt (the
    remainder to the first ones), drawn without replacement from each eroded mask on a
    ``grid_px`` grid (AINA's 4 px), repeated only when a mask has fewer grid points than its share.
    Returns points (n, 2) float32 (u, v) and prompt index (n,) int16."""
    import cv2

    K = len(masks)
    if K == 0 or n <= 0:
        raise TrackingError("no masks to sample query points from")
    rng = np.random.default_rng(seed)
    shares = [n // K + (1 if k < n % K else 0) for k in range(K)]
    pts, owner = [], []
    for k, (m, share) in enumerate(zip(masks, shares)):
        core = cv2.erode(m.astype(np.uint8), np.ones((2 * erode_px + 1,) * 2, np.uint8)).astype(bool) if erode_px else m
        if core.sum() < 4:
            core = m
        vv, uu = np.nonzero(core)
        on_grid = (uu % grid_px == 0) & (vv % grid_px == 0)
        if on_grid.sum() >= min(share, 8):
            uu, vv = uu[on_grid], vv[on_grid]
        if len(uu) == 0:
            raise TrackingError(f"the mask of prompt {k} is empty: no query points")
        pick = rng.choice(len(uu), size=share, replace=len(uu) < share)
        pts.append(np.stack([uu[pick], vv[pick]], axis=1))
        owner.append(np.full(share, k, np.int16))
    return np.concatenate(pts).astype(np.float32), np.concatenate(owner)


@dataclass(frozen=True)
class LKParams:
    window_px: int = 21
    levels: int = 3
    fb_max_px: float = 1.0        # forward–backward disagreement above this = lost
    patch_px: int = 11            # appearance template side
    ncc_min: float = 0.75         # template match needed to stay / become visible again
    redetect_radius_px: int = 24  # search radius around the neighbour-predicted position
    redetect_ncc_min: float = 0.8  # template match needed to come back (stricter than to stay)
    redetect_margin: float = 0.1  # ... and by this much better than any other place in the window
    neighbours: int = 8
    anchor: bool = True           # refine each step against the query frame (LK from it, no drift)
    anchor_max_px: float = 3.0    # accept the anchored position only this close to the step's estimate (px)


def _patches(img: np.ndarray, pts: np.ndarray, size: int) -> np.ndarray:
    import cv2

    return np.stack([cv2.getRectSubPix(img, (size, size), (float(x), float(y))) for x, y in pts]).astype(np.float32) \
        if len(pts) else np.zeros((0, size, size), np.float32)


def _ncc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a.reshape(len(a), -1) - a.reshape(len(a), -1).mean(axis=1, keepdims=True)
    b = b.reshape(len(b), -1) - b.reshape(len(b), -1).mean(axis=1, keepdims=True)
    den = np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1)) + 1e-6
    return (a * b).sum(axis=1) / den


class LKTracker:
    """Tracks query points from frame ``t0`` to the end (and leaves earlier frames invisible)."""

    def __init__(self, params: LKParams = LKParams()):
        self.p = params

    def track(self, frames, queries: np.ndarray, t0: int = 0, groups: np.ndarray | None = None):
        """frames: a (T, H, W) uint8 sequence (read lazily, one frame at a time); queries (N, 2).
        Returns tracks (T, N, 2) float32 (the last known or predicted position where invisible)
        and visible (T, N) bool. ``groups`` (N,) restricts re-detection neighbours to one object."""
        import cv2
        from scipy.spatial import cKDTree

        p = self.p
        T = frames.shape[0]
        N = len(queries)
        tracks = np.full((T, N, 2), np.nan, np.float32)
        visible = np.zeros((T, N), bool)
        prev = np.asarray(frames[t0])
        H, W = prev.shape
        tracks[t0] = queries
        visible[t0] = True
        template = _patches(prev, queries, p.patch_px)
        last_seen = np.full(N, t0)
        # neighbours in the query frame (same object), for predicting where a lost point went
        groups = np.zeros(N, int) if groups is None else np.asarray(groups)
        nbrs = np.zeros((N, p.neighbours), int)
        for g in np.unique(groups):
            idx = np.flatnonzero(groups == g)
            if len(idx) == 1:
                nbrs[idx] = idx[0]  # alone: no neighbour to predict from but itself
                continue
            k = min(p.neighbours + 1, len(idx))
            _, j = cKDTree(queries[idx]).query(queries[idx], k=k)
            j = j[:, 1:]  # drop each point itself; repeat its nearest ones when the group is small
            nbrs[idx] = idx[j[:, np.arange(p.neighbours) % j.shape[1]]]
        lk = dict(winSize=(p.window_px, p.window_px), maxLevel=p.levels,
                  criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        ref = prev
        lk_anchor = dict(winSize=(p.window_px, p.window_px), maxLevel=1,
                         criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        for t in range(t0 + 1, T):
            cur = np.asarray(frames[t])
            # visible points, and lost ones from where their neighbours say they are (stricter to return)
            act = np.flatnonzero(np.isfinite(tracks[t - 1]).all(axis=1))
            if act.size:
                p0 = tracks[t - 1, act].reshape(-1, 1, 2)
                p1, st, _ = cv2.calcOpticalFlowPyrLK(prev, cur, p0, None, **lk)
                back, st2, _ = cv2.calcOpticalFlowPyrLK(cur, prev, p1, None, **lk)
                p1 = p1.reshape(-1, 2)
                fb = np.linalg.norm(back.reshape(-1, 2) - p0.reshape(-1, 2), axis=1)
                ok = (st.ravel() == 1) & (st2.ravel() == 1) & (fb < p.fb_max_px)
                ok &= (p1[:, 0] >= 0) & (p1[:, 0] <= W - 1) & (p1[:, 1] >= 0) & (p1[:, 1] <= H - 1)
                if ok.any() and p.anchor:
                    okx = np.flatnonzero(ok)
                    init = p1[okx].reshape(-1, 1, 2).copy()
                    pa, sta, _ = cv2.calcOpticalFlowPyrLK(ref, cur, queries[act[okx]].reshape(-1, 1, 2), init,
                                                          flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **lk_anchor)
                    pa = pa.reshape(-1, 2)
                    take = (sta.ravel() == 1) & (np.linalg.norm(pa - p1[okx], axis=1) < p.anchor_max_px)
                    p1[okx[take]] = pa[take]
                if ok.any():
                    ncc = _ncc(template[act[ok]], _patches(cur, p1[ok], p.patch_px))
                    need = np.where(visible[t - 1, act[ok]], p.ncc_min, p.redetect_ncc_min)
                    good = np.flatnonzero(ok)[ncc >= need]
                    tracks[t, act[good]] = p1[good]
                    visible[t, act[good]] = True
            self._redetect(cur, t, tracks, visible, last_seen, template, nbrs)
            seen = np.flatnonzero(visible[t])
            last_seen[seen] = t
            template[seen] = _patches(cur, tracks[t, seen], p.patch_px)
            prev = cur
        return tracks, visible

    def _redetect(self, cur, t, tracks, visible, last_seen, template, nbrs) -> None:
        """Lost points: predict from neighbours seen both at the point's last sighting and now,
        then search for the template around the prediction."""
        import cv2

        p = self.p
        H, W = cur.shape
        lost = np.flatnonzero(~visible[t])
        half = p.patch_px // 2
        for i in lost:
            L = last_seen[i]
            nb = nbrs[i][visible[L, nbrs[i]] & visible[t, nbrs[i]]]
            shift = np.median(tracks[t, nb] - tracks[L, nb], axis=0) if nb.size else np.zeros(2, np.float32)
            guess = tracks[L, i] + shift
            tracks[t, i] = guess
            r = p.redetect_radius_px
            x0, y0 = int(round(guess[0])) - r - half, int(round(guess[1])) - r - half
            x1, y1 = x0 + 2 * (r + half) + 1, y0 + 2 * (r + half) + 1
            if x0 < 0 or y0 < 0 or x1 > W or y1 > H:
                continue
            res = cv2.matchTemplate(cur[y0:y1, x0:x1].astype(np.float32), template[i], cv2.TM_CCOEFF_NORMED)
            _, best, _, loc = cv2.minMaxLoc(res)
            if best < p.redetect_ncc_min:
                continue
            # the peak must be unique: nothing else in the window (beyond the peak's own ±3 px) comes close
            res[max(0, loc[1] - 3):loc[1] + 4, max(0, loc[0] - 3):loc[0] + 4] = -1
            if res.max() > best - p.redetect_margin:
                continue
            tracks[t, i] = (x0 + loc[0] + half, y0 + loc[1] + half)
            visible[t, i] = True
