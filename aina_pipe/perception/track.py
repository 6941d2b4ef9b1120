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
    """Tracks query points from frame ``t0`` to the end (and leaves earlier frames invisible);
    :meth:`start` does the same one frame at a time (closed-loop observation)."""

    def __init__(self, params: LKParams = LKParams()):
        self.p = params

    def track(self, frames, queries: np.ndarray, t0: int = 0, groups: np.ndarray | None = None):
        """frames: a (T, H, W) uint8 sequence (read lazily, one frame at a time); queries (N, 2).
        Returns tracks (T, N, 2) float32 (the last known or predicted position where invisible)
        and visible (T, N) bool. ``groups`` (N,) restricts re-detection neighbours to one object."""
        T = frames.shape[0]
        tracks = np.full((T, len(queries), 2), np.nan, np.float32)
        visible = np.zeros((T, len(queries)), bool)
        online = self.start(np.asarray(frames[t0]), queries, groups)
        tracks[t0], visible[t0] = online.tracks[0], online.visible[0]
        for t in range(t0 + 1, T):
            tracks[t], visible[t] = online.step(np.asarray(frames[t]))
        return tracks, visible

    def start(self, frame: np.ndarray, queries: np.ndarray, groups: np.ndarray | None = None) -> "LKTrack":
        """Begin tracking ``queries`` (N, 2) px of ``frame`` (H, W) uint8; feed later frames to
        the returned track's ``step``."""
        return LKTrack(self.p, frame, queries, groups)


class LKTrack:
    """The state of one LK tracking run: ``tracks`` / ``visible`` hold every frame so far
    (lists of (N, 2) float32 px and (N,) bool, the query frame first)."""

    def __init__(self, params: LKParams, frame: np.ndarray, queries: np.ndarray, groups: np.ndarray | None = None):
        import cv2
        from scipy.spatial import cKDTree

        p = self.p = params
        queries = np.asarray(queries, np.float32)
        N = len(queries)
        self.queries, self.ref, self.prev = queries, frame, frame
        self.tracks, self.visible = [queries.copy()], [np.ones(N, bool)]
        self.template = _patches(frame, queries, p.patch_px)
        self.last_seen = np.zeros(N, int)
        # neighbours in the query frame (same object), for predicting where a lost point went
        groups = np.zeros(N, int) if groups is None else np.asarray(groups)
        nbrs = self.nbrs = np.zeros((N, p.neighbours), int)
        for g in np.unique(groups):
            idx = np.flatnonzero(groups == g)
            if len(idx) == 1:
                nbrs[idx] = idx[0]  # alone: no neighbour to predict from but itself
                continue
            k = min(p.neighbours + 1, len(idx))
            _, j = cKDTree(queries[idx]).query(queries[idx], k=k)
            j = j[:, 1:]  # drop each point itself; repeat its nearest ones when the group is small
            nbrs[idx] = idx[j[:, np.arange(p.neighbours) % j.shape[1]]]
        self.lk = dict(winSize=(p.window_px, p.window_px), maxLevel=p.levels,
                       criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        self.lk_anchor = dict(winSize=(p.window_px, p.window_px), maxLevel=1,
                              criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))

    def step(self, cur: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Track into the next frame (H, W) uint8; returns its points (N, 2) float32 px (the last
        known or predicted position where invisible) and visible (N,) bool."""
        import cv2

        p, prev = self.p, self.prev
        H, W = cur.shape
        last_tr, last_vis = self.tracks[-1], self.visible[-1]
        N = len(last_vis)
        tr, vis = np.full((N, 2), np.nan, np.float32), np.zeros(N, bool)
        # visible points, and lost ones from where their neighbours say they are (stricter to return)
        act = np.flatnonzero(np.isfinite(last_tr).all(axis=1))
        if act.size:
            p0 = last_tr[act].reshape(-1, 1, 2)
            p1, st, _ = cv2.calcOpticalFlowPyrLK(prev, cur, p0, None, **self.lk)
            back, st2, _ = cv2.calcOpticalFlowPyrLK(cur, prev, p1, None, **self.lk)
            p1 = p1.reshape(-1, 2)
            fb = np.linalg.norm(back.reshape(-1, 2) - p0.reshape(-1, 2), axis=1)
            ok = (st.ravel() == 1) & (st2.ravel() == 1) & (fb < p.fb_max_px)
            ok &= (p1[:, 0] >= 0) & (p1[:, 0] <= W - 1) & (p1[:, 1] >= 0) & (p1[:, 1] <= H - 1)
            if ok.any() and p.anchor:
                okx = np.flatnonzero(ok)
                init = p1[okx].reshape(-1, 1, 2).copy()
                pa, sta, _ = cv2.calcOpticalFlowPyrLK(self.ref, cur, self.queries[act[okx]].reshape(-1, 1, 2), init,
                                                      flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **self.lk_anchor)
                pa = pa.reshape(-1, 2)
                take = (sta.ravel() == 1) & (np.linalg.norm(pa - p1[okx], axis=1) < p.anchor_max_px)
                p1[okx[take]] = pa[take]
            if ok.any():
                ncc = _ncc(self.template[act[ok]], _patches(cur, p1[ok], p.patch_px))
                need = np.where(last_vis[act[ok]], p.ncc_min, p.redetect_ncc_min)
                good = np.flatnonzero(ok)[ncc >= need]
                tr[act[good]] = p1[good]
                vis[act[good]] = True
        self.tracks.append(tr)
        self.visible.append(vis)
        self._redetect(cur, tr, vis)
        seen = np.flatnonzero(vis)
        self.last_seen[seen] = len(self.tracks) - 1
        self.template[seen] = _patches(cur, tr[seen], p.patch_px)
        self.prev = cur
        return tr, vis

    def _redetect(self, cur, tr, vis) -> None:
        """Lost points (in place in this frame's ``tr``/``vis``): predict from neighbours seen both
        at the point's last sighting and now, then search for the template around the prediction."""
        import cv2

        p = self.p
        H, W = cur.shape
        half = p.patch_px // 2
        for i in np.flatnonzero(~vis):
            L = self.last_seen[i]
            tr_L, vis_L = self.tracks[L], self.visible[L]
            nb = self.nbrs[i][vis_L[self.nbrs[i]] & vis[self.nbrs[i]]]
            shift = np.median(tr[nb] - tr_L[nb], axis=0) if nb.size else np.zeros(2, np.float32)
            guess = tr_L[i] + shift
            tr[i] = guess
            r = p.redetect_radius_px
            x0, y0 = int(round(guess[0])) - r - half, int(round(guess[1])) - r - half
            x1, y1 = x0 + 2 * (r + half) + 1, y0 + 2 * (r + half) + 1
            if x0 < 0 or y0 < 0 or x1 > W or y1 > H:
                continue
            res = cv2.matchTemplate(cur[y0:y1, x0:x1].astype(np.float32), self.template[i], cv2.TM_CCOEFF_NORMED)
            _, best, _, loc = cv2.minMaxLoc(res)
            if best < p.redetect_ncc_min:
                continue
            # the peak must be unique: nothing else in the window (beyond the peak's own ±3 px) comes close
            res[max(0, loc[1] - 3):loc[1] + 4, max(0, loc[0] - 3):loc[0] + 4] = -1
            if res.max() > best - p.redetect_margin:
                continue
            tr[i] = (x0 + loc[0] + half, y0 + loc[1] + half)
            vis[i] = True
