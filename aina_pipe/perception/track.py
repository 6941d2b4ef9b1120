"""Point tracking through a recording without neural weights: query points sampled on the
object masks, tracked frame to frame with pyramidal Lucas–Kanade (OpenCV) and a
forward–backward check, verified against an appearance template (normalised cross-
correlation), and re-detected after a loss (occlusion by the hand, motion blur) where the
object's motion says it should be.

Each object's points move together: every frame a RANSAC homography (an affine map with few
points) from the query frame to now is fitted to the object's visible points; points that
disagree with it and with their neighbours are dropped as drifted (a part moving on its own,
such as a drawer, agrees with its neighbours), and lost points are predicted through it. With the
tracked hand (:class:`HandSilhouette`) points under the hand count as occluded, and an object
held in the hand follows the hand's motion when its templates match better there.

Coordinates: pixels (u, v) of the tracked image, pixel centres at integers.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from aina_pipe.params.track import TrackParams as _TRK  # the track stage's parameters: the defaults here


class TrackingError(ValueError):
    """Tracking cannot start or produced nothing usable (per recording)."""


def sample_queries(masks: np.ndarray, n: int, *, seed: int = _TRK.seed, grid_px: int = _TRK.grid_px, erode_px: int = 3):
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
    """The LK tracker's settings: those the track stage exposes default to its parameters
    (aina_pipe.params.track, documented there), the rest are the tracker's own."""

    window_px: int = _TRK.window_px
    levels: int = _TRK.levels
    fb_max_px: float = _TRK.fb_max_px
    patch_px: int = _TRK.patch_px
    ncc_min: float = _TRK.ncc_min
    redetect_radius_px: int = _TRK.redetect_radius_px
    redetect_ncc_min: float = 0.8  # template match needed to come back (stricter than to stay)
    redetect_margin: float = 0.1  # ... and by this much better than any other place in the window
    neighbours: int = 8
    anchor: bool = True           # refine each step against the query frame (LK from it, no drift)
    anchor_max_px: float = 3.0    # accept the anchored position only this close to the step's estimate (px)
    motion_model: bool = _TRK.motion_model
    motion_ransac_px: float = _TRK.motion_ransac_px
    motion_min_points: int = 6    # visible points needed to fit an object's motion
    homography_min_points: int = 40  # a homography from this many visible points, an affine map below
    carry_radius_px: float = 60.0  # an object this close to the hand (median, px) may move with it ...
    carry_margin: float = 0.05    # ... when its templates match this much better there (median NCC)



def queries_per_view(masks: np.ndarray, num_points: int, *, seed: int, grid_px: int,
                     view_names: list[str] | None = None) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """The query points of the first frame's masks (V, K, H, W) bool: [(view, queries (n, 2) px,
    prompt index of each)] over the views that see every prompt (else any), ``num_points`` split
    over those views and each view's share over its prompts (:func:`sample_queries`, seeded
    ``seed + view``): what the track stage and the closed loop both track."""
    seen = [vi for vi in range(len(masks)) if masks[vi].any(axis=(1, 2)).all()]
    seen = seen or [vi for vi in range(len(masks)) if masks[vi].any()]
    if not seen:
        raise TrackingError("every mask is empty: no query points")
    out = []
    for j, vi in enumerate(seen):
        share = num_points // len(seen) + (1 if j < num_points % len(seen) else 0)
        keep = masks[vi].any(axis=(1, 2))
        try:
            q, owner = sample_queries(masks[vi][keep], share, seed=seed + vi, grid_px=grid_px)
        except TrackingError as exc:
            raise TrackingError(f"view {view_names[vi] if view_names else vi}: {exc}") from None
        out.append((vi, q, np.flatnonzero(keep)[owner]))
    return out

def lk_params(params: dict) -> LKParams:
    """LKParams from the track stage's parameters (pipeline.yaml; the keys LKParams does not know,
    such as ``backend`` or ``num_points``, are ignored)."""
    names = {f.name for f in fields(LKParams)}
    return LKParams(**{k: v for k, v in params.items() if k in names})


class HandSilhouette:
    """The tracked hand as one camera sees it: ``landmarks_px`` (T, 21, 2) (NaN where the hand is
    not tracked) and, per frame, :meth:`mask` — the bones drawn as discs of the finger radius at
    their depth, the palm as the hull of wrist and knuckles (Aria landmark order) and the start of
    the forearm (``forearm_m`` beyond the wrist, away from the middle knuckle)."""

    PALM = (5, 6, 8, 11, 14, 17)  # wrist, thumb and finger knuckles
    MIN_Z_M = 0.05                # nearer than this to the camera (or behind it): not drawn

    def __init__(self, landmarks_cam: np.ndarray, K: np.ndarray, size: tuple[int, int], radius_m: float = 0.012,
                 margin_px: int = 2, forearm_m: float = 0.06, forearm_radius_m: float = 0.03):
        """landmarks_cam (T, 21, 3) m in the camera frame (z forward), K (3, 3), size (W, H)."""
        lm = np.asarray(landmarks_cam, np.float64)
        self.landmarks_cam, self.K, self.size = lm, np.asarray(K, np.float64), size
        self.radius_m, self.margin_px = radius_m, margin_px
        self.forearm_m, self.forearm_radius_m = forearm_m, forearm_radius_m
        z = lm[..., 2:3]
        with np.errstate(invalid="ignore", divide="ignore"):
            px = (lm @ self.K.T)[..., :2] / z
        ok = np.isfinite(px).all(axis=(1, 2)) & (z[..., 0] > self.MIN_Z_M).all(axis=1)
        self.landmarks_px = np.where(ok[:, None, None], px, np.nan).astype(np.float32)

    @classmethod
    def in_view(cls, landmarks_frame: np.ndarray, T_frame_cam: np.ndarray, K: np.ndarray, size: tuple[int, int],
                **kw) -> "HandSilhouette":
        """From landmarks (T, 21, 3) in the recording's 3D frame and the camera's poses (T, 4, 4)."""
        T_fc = np.asarray(T_frame_cam, np.float64)
        known = np.isfinite(T_fc).all(axis=(1, 2))
        T_cf = np.full(T_fc.shape, np.nan)
        T_cf[known] = np.linalg.inv(T_fc[known])
        lm = np.einsum("tij,tnj->tni", T_cf[:, :3, :3], np.asarray(landmarks_frame, np.float64)) + T_cf[:, None, :3, 3]
        return cls(lm, K, size, **kw)

    def mask(self, t: int) -> np.ndarray | None:
        """(H, W) bool of frame ``t``, or None where the hand is not tracked."""
        import cv2

        from aina_pipe.perception.segment import hand_points

        if not np.isfinite(self.landmarks_px[t]).all():
            return None
        W, H = self.size
        m = np.zeros((H, W), np.uint8)
        L = self.landmarks_cam[t]
        P = hand_points(L, spacing_m=0.005)
        R = np.full(len(P), self.radius_m)
        span = np.linalg.norm(L[5] - L[11])
        if self.forearm_m > 0 and span > 1e-6:  # the wrist's continuation away from the middle knuckle
            back = (L[5] - L[11]) / span
            arm = L[5] + np.linspace(0.0, self.forearm_m, max(2, int(self.forearm_m / 0.005)))[:, None] * back
            P, R = np.r_[P, arm], np.r_[R, np.full(len(arm), self.forearm_radius_m)]
        keep = P[:, 2] > self.MIN_Z_M
        P, R = P[keep], R[keep]
        uv = (P @ self.K.T)[:, :2] / P[:, 2:3]
        radius = np.round(self.K[0, 0] * R / P[:, 2] + self.margin_px).astype(int)
        for (u, v), r in zip(uv, radius):
            if -W < u < 2 * W and -H < v < 2 * H:
                cv2.circle(m, (int(round(u)), int(round(v))), int(r), 1, -1)
        palm = self.landmarks_px[t, list(self.PALM)]
        cv2.fillConvexPoly(m, np.round(cv2.convexHull(palm)).astype(np.int32), 1)
        return m.astype(bool)


def _patches(img: np.ndarray, pts: np.ndarray, size: int) -> np.ndarray:
    import cv2

    return np.stack([cv2.getRectSubPix(img, (size, size), (float(x), float(y))) for x, y in pts]).astype(np.float32) \
        if len(pts) else np.zeros((0, size, size), np.float32)


def _under(mask: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(n,) bool: the points (n, 2) px fall on ``mask`` (H, W) bool (nearest pixel, clipped to the
    image; NaN points never do)."""
    H, W = mask.shape
    finite = np.isfinite(pts).all(axis=1)
    u = np.clip(np.round(np.nan_to_num(pts[:, 0])).astype(int), 0, W - 1)
    v = np.clip(np.round(np.nan_to_num(pts[:, 1])).astype(int), 0, H - 1)
    return finite & mask[v, u]


def _apply_map(M: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points (n, 2) through a 2 × 3 affine map or a 3 × 3 homography (normalised to M[2, 2] > 0,
    as OpenCV returns it); NaN for points it sends to or beyond its line at infinity (w ≤ 0: a
    degenerate fit has no image for them)."""
    if M.shape[0] == 2:
        return (pts @ M[:, :2].T + M[:, 2]).astype(np.float32)
    h = np.c_[pts, np.ones(len(pts))] @ M.T
    w = h[:, 2:3]
    return (h[:, :2] / np.where(w > 0, w, np.nan)).astype(np.float32)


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

    def track(self, frames, queries: np.ndarray, t0: int = 0, groups: np.ndarray | None = None,
              hand: HandSilhouette | None = None):
        """frames: a (T, H, W) uint8 sequence (read lazily, one frame at a time); queries (N, 2).
        Returns tracks (T, N, 2) float32 (the last known or predicted position where invisible)
        and visible (T, N) bool. ``groups`` (N,) says which object each point is on (one motion
        each); ``hand`` the tracked hand in this camera (occlusion and carrying)."""
        T = frames.shape[0]
        tracks = np.full((T, len(queries), 2), np.nan, np.float32)
        visible = np.zeros((T, len(queries)), bool)
        online = self.start(np.asarray(frames[t0]), queries, groups,
                            hand.landmarks_px[t0] if hand is not None else None)
        tracks[t0], visible[t0] = online.tracks[0], online.visible[0]
        for t in range(t0 + 1, T):
            hand_t = (hand.landmarks_px[t], hand.mask(t)) if hand is not None else (None, None)
            tracks[t], visible[t] = online.step(np.asarray(frames[t]), *hand_t)
        return tracks, visible

    def start(self, frame: np.ndarray, queries: np.ndarray, groups: np.ndarray | None = None,
              hand_px: np.ndarray | None = None) -> "LKTrack":
        """Begin tracking ``queries`` (N, 2) px of ``frame`` (H, W) uint8 (``hand_px`` (21, 2): the
        hand in it, if known); feed later frames to the returned track's ``step``."""
        return LKTrack(self.p, frame, queries, groups, hand_px)


class LKTrack:
    """The state of one LK tracking run: ``tracks`` / ``visible`` hold every frame so far
    (lists of (N, 2) float32 px and (N,) bool, the query frame first)."""

    def __init__(self, params: LKParams, frame: np.ndarray, queries: np.ndarray, groups: np.ndarray | None = None,
                 hand_px: np.ndarray | None = None):
        import cv2
        from scipy.spatial import cKDTree

        p = self.p = params
        queries = np.asarray(queries, np.float32)
        N = len(queries)
        self.queries, self.ref, self.prev = queries, frame, frame
        self.groups = np.zeros(N, int) if groups is None else np.asarray(groups)
        self.motions: dict[int, np.ndarray] = {}  # object -> its map from the query frame to the last frame
        self.hand_px = hand_px                   # the hand's landmarks (21, 2) px in the last frame, if known
        self.tracks, self.visible = [queries.copy()], [np.ones(N, bool)]
        self.template = _patches(frame, queries, p.patch_px)
        self.last_seen = np.zeros(N, int)
        # neighbours in the query frame (same object), for predicting where a lost point went
        # while its object has no motion yet
        groups = self.groups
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

    def step(self, cur: np.ndarray, hand_px: np.ndarray | None = None,
             hand_mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Track into the next frame (H, W) uint8; returns its points (N, 2) float32 px (the last
        known or predicted position where invisible) and visible (N,) bool. ``hand_px`` (21, 2)
        and ``hand_mask`` (H, W) bool: the tracked hand in this frame, when known."""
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
        if hand_mask is not None:  # under the hand: occluded, whatever LK found
            vis[_under(hand_mask, tr)] = False
        guess = self._follow_objects(cur, last_tr, tr, vis, hand_px) if p.motion_model else None
        self.tracks.append(tr)
        self.visible.append(vis)
        self._redetect(cur, tr, vis, guess, hand_mask)
        seen = np.flatnonzero(vis)
        self.last_seen[seen] = len(self.tracks) - 1
        self.template[seen] = _patches(cur, tr[seen], p.patch_px)
        self.prev = cur
        self.hand_px = hand_px
        return tr, vis

    def _follow_objects(self, cur, last_tr, tr, vis, hand_px) -> np.ndarray:
        """Each object's motion from the query frame to now, fitted (RANSAC) to its visible points
        (in place: points off it lose visibility) or, for an object held in the hand, the hand's
        motion since the last frame. Returns where every point should be now (N, 2) px (NaN for
        an object without a motion yet)."""
        import cv2

        p = self.p
        guess = np.full(tr.shape, np.nan, np.float32)
        carry = None
        if hand_px is not None and self.hand_px is not None and np.isfinite(hand_px).all() \
                and np.isfinite(self.hand_px).all():
            carry, _ = cv2.estimateAffine2D(self.hand_px, hand_px, method=cv2.LMEDS)
        for g in np.unique(self.groups):
            idx = np.flatnonzero(self.groups == g)
            seen = idx[vis[idx]]
            if len(seen) >= p.motion_min_points:
                src, dst = self.queries[seen], tr[seen]
                if len(seen) >= p.homography_min_points:
                    M, inl = cv2.findHomography(src, dst, cv2.RANSAC, p.motion_ransac_px, maxIters=500)
                else:
                    M, inl = cv2.estimateAffine2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=p.motion_ransac_px,
                                                  maxIters=500)
                if M is not None:
                    self.motions[g] = M
                    off = seen[~inl.ravel().astype(bool)]
                    vis[off[~self._moves_with_neighbours(off, tr, vis)]] = False
            if g not in self.motions:
                continue
            guess[idx] = _apply_map(self.motions[g], self.queries[idx])
            if carry is None:
                continue
            prev = last_tr[idx]
            near = np.min(np.linalg.norm(prev[:, None] - self.hand_px[None], axis=-1), axis=1)
            if not np.isfinite(prev).all() or np.median(near) > p.carry_radius_px:
                continue
            held = _apply_map(carry, prev)
            now = np.where(vis[idx, None], tr[idx], guess[idx])
            ncc_held = np.median(_ncc(self.template[idx], _patches(cur, held, p.patch_px)))
            ncc_now = np.median(_ncc(self.template[idx], _patches(cur, now, p.patch_px)))
            if ncc_held > ncc_now + p.carry_margin:  # it moved with the hand: its tracks stayed behind
                guess[idx] = held
                vis[idx] = False
                M, _ = cv2.estimateAffine2D(self.queries[idx], held, method=cv2.LMEDS)
                if M is not None:
                    self.motions[g] = M
        return guess

    def _moves_with_neighbours(self, idx, tr, vis) -> np.ndarray:
        """(len(idx),) bool: the point moved from the query frame as its visible neighbours did
        (within the RANSAC tolerance): a part moving on its own (a drawer sliding out of its
        cabinet), not a drifted track."""
        nb = self.nbrs[idx]
        ok = vis[nb]
        enough = ok.sum(axis=1) >= 3
        moved = np.where(ok[..., None], tr[nb] - self.queries[nb], np.nan)[enough]
        agree = np.zeros(len(idx), bool)
        if enough.any():
            dev = (tr[idx[enough]] - self.queries[idx[enough]]) - np.nanmedian(moved, axis=1)
            agree[enough] = np.linalg.norm(dev, axis=1) < self.p.motion_ransac_px
        return agree

    def _redetect(self, cur, tr, vis, guess, hand_mask) -> None:
        """Lost points (in place in this frame's ``tr``/``vis``): predicted by their object's motion
        (``guess``) or, without one, from neighbours seen both at the point's last sighting and now;
        then the template is searched for around the prediction (not under the hand)."""
        import cv2

        p = self.p
        H, W = cur.shape
        half = p.patch_px // 2
        for i in np.flatnonzero(~vis):
            if guess is not None and np.isfinite(guess[i]).all():
                tr[i] = guess[i]
            else:
                L = self.last_seen[i]
                tr_L, vis_L = self.tracks[L], self.visible[L]
                nb = self.nbrs[i][vis_L[self.nbrs[i]] & vis[self.nbrs[i]]]
                shift = np.median(tr[nb] - tr_L[nb], axis=0) if nb.size else np.zeros(2, np.float32)
                tr[i] = tr_L[i] + shift
            r = p.redetect_radius_px
            u, v = int(round(tr[i, 0])), int(round(tr[i, 1]))
            x0, y0 = u - r - half, v - r - half
            x1, y1 = x0 + 2 * (r + half) + 1, y0 + 2 * (r + half) + 1
            if x0 < 0 or y0 < 0 or x1 > W or y1 > H:
                continue
            if hand_mask is not None and hand_mask[v, u]:  # under the hand (inside the image: the window is)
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
