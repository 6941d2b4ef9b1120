"""Point tracking on images warped by known homographies, TAP-Vid metrics, and lifting tracks to 3D."""
import numpy as np
import pytest

from aina_pipe.geometry.unproject import FILL_SPACE, FILL_TIME, hand_landmarks_world, unproject_tracks
from aina_pipe.metrics import tapvid_metrics
from aina_pipe.perception.track import LKParams, LKTracker, TrackingError, sample_queries


def _texture(seed=0, size=(240, 320)):
    import cv2

    rng = np.random.default_rng(seed)
    img = np.zeros(size, np.float32)
    for s in (2, 4, 8, 16):
        n = rng.standard_normal((size[0] // s + 1, size[1] // s + 1)).astype(np.float32)
        img += cv2.resize(n, (size[1], size[0]), interpolation=cv2.INTER_CUBIC) * s ** 0.5
    return np.clip(128 + 40 * img / img.std(), 0, 255).astype(np.uint8)


def _homography(t):
    a, s = np.radians(0.6 * t), 1.0 + 0.004 * t
    c = np.array([160.0, 120.0])
    R = np.array([[s * np.cos(a), -s * np.sin(a)], [s * np.sin(a), s * np.cos(a)]])
    H = np.eye(3)
    H[:2, :2] = R
    H[:2, 2] = c - R @ c + [1.7 * t, 0.9 * t]
    H[2, :2] = [1e-5 * t, -0.5e-5 * t]
    return H


def _warped_sequence(T=20, occlude=None):
    import cv2

    base = _texture()
    frames, Hs = [], []
    for t in range(T):
        H = _homography(t)
        f = cv2.warpPerspective(base, H, (320, 240), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        if occlude is not None and occlude[0] <= t < occlude[1]:
            f[100:160, 140:200] = 30                   # a flat dark occluder (a hand passing)
        frames.append(f)
        Hs.append(H)
    return np.stack(frames), Hs


def _true_tracks(q, Hs):
    out = []
    for H in Hs:
        p = np.c_[q, np.ones(len(q))] @ H.T
        out.append(p[:, :2] / p[:, 2:3])
    return np.stack(out)


def test_lk_follows_a_known_homography_sequence():
    frames, Hs = _warped_sequence()
    vv, uu = np.mgrid[70:170:10, 100:220:10]
    q = np.c_[uu.ravel(), vv.ravel()].astype(np.float32)
    tracks, vis = LKTracker(LKParams(window_px=21)).track(frames, q, 0)
    truth = _true_tracks(q, Hs)
    err = np.linalg.norm(tracks - truth, axis=-1)
    assert vis.mean() > 0.95 and np.median(err[vis]) < 0.3
    m = tapvid_metrics(tracks, vis, truth, np.ones(vis.shape, bool), (320, 240))
    assert m["delta_avg"] > 0.95 and m["occlusion_accuracy"] > 0.95


def test_occluded_points_are_flagged_and_come_back():
    frames, Hs = _warped_sequence(T=24, occlude=(8, 12))
    vv, uu = np.mgrid[90:150:8, 110:190:8]
    q = np.c_[uu.ravel(), vv.ravel()].astype(np.float32)
    truth = _true_tracks(q, Hs)
    covered = np.zeros((24, len(q)), bool)
    for t in range(8, 12):
        u, v = truth[t, :, 0], truth[t, :, 1]
        covered[t] = (u > 142) & (u < 198) & (v > 102) & (v < 158)
    # a small template and a strict match: the track stage's looser ones (15 px, 0.6) keep ~11 % of
    # the covered points visible on this synthetic texture
    tracks, vis = LKTracker(LKParams(window_px=21, patch_px=11, ncc_min=0.75)).track(frames, q, 0)
    assert covered.sum() > 20
    assert (~vis[covered]).mean() > 0.9                          # flagged while covered
    back = covered[8:12].any(axis=0)
    err = np.linalg.norm(tracks[20] - truth[20], axis=-1)
    assert vis[20, back].mean() > 0.8 and np.median(err[back & vis[20]]) < 1.0   # re-detected, on target


def test_queries_are_spread_over_prompts_and_small_masks_repeat():
    masks = np.zeros((2, 100, 120), bool)
    masks[0, 10:90, 10:90] = True
    masks[1, 92:96, 100:104] = True                                # a tiny mask
    q, owner = sample_queries(masks, 501, seed=1)
    assert q.shape == (501, 2) and (owner == 0).sum() == 251 and (owner == 1).sum() == 250
    assert masks[owner, q[:, 1].astype(int), q[:, 0].astype(int)].all()
    assert len(np.unique(q[owner == 0], axis=0)) == 251             # enough grid points: no repeats
    assert np.all(q[owner == 0] % 4 == 0)                           # on the 4 px grid
    q2, _ = sample_queries(masks, 501, seed=1)
    np.testing.assert_array_equal(q, q2)                            # deterministic
    masks[1] = False
    with pytest.raises(TrackingError, match="mask of prompt 1 is empty"):
        sample_queries(masks, 10)


def test_all_tracks_lost_is_an_error_from_the_stage(tmp_path):
    from stereo_fixtures import FakeEntry, run_stage
    from stages.track import track

    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, (6, 120, 160), dtype=np.uint8)   # no frame resembles the one before
    masks = np.zeros((1, 1, 120, 160), bool)                       # (views, prompts, H, W)
    masks[0, 0, 40:80, 60:100] = True
    seg = FakeEntry({"masks": masks}, {"frame": 0, "prompts": ["toaster"]})
    rect = FakeEntry({"rect_left": frames, "K": np.eye(3), "T_world_rect": np.tile(np.eye(4), (6, 1, 1)),
                      "frame_ok": np.ones(6, bool)})
    with pytest.raises(TrackingError, match="rec-x: all tracks were lost"):
        run_stage(track, tmp_path, recording={"id": "rec-x"}, ingest=FakeEntry({}), rectify=rect, segment=seg,
                  num_points=50, window_px=21, patch_px=11)


def test_tapvid_metrics_follow_the_definition():
    T, N = 5, 4
    gt = np.random.default_rng(0).uniform(0, 500, (T, N, 2))
    vis = np.ones((T, N), bool)
    perfect = tapvid_metrics(gt, vis, gt, vis, (512, 512))
    assert perfect["delta_avg"] == 1.0 and perfect["average_jaccard"] == 1.0 and perfect["occlusion_accuracy"] == 1.0
    off = gt + [6.0, 0.0]                                           # 3 px at the 256 scale
    m = tapvid_metrics(off, vis, gt, vis, (512, 512))
    assert m["delta_avg"] == pytest.approx(3 / 5)                   # within 4, 8, 16 only
    hidden = vis.copy()
    hidden[2:, 0] = False
    m = tapvid_metrics(gt, vis, gt, hidden, (512, 512))             # predicted visible where occluded
    assert m["occlusion_accuracy"] == pytest.approx(1 - 3 / 16) and m["average_jaccard"] < 1.0


def test_unproject_fills_from_space_then_time_and_flags_occlusion():
    T, H, W = 8, 60, 80
    K = np.array([[100.0, 0, 40], [0, 100.0, 30], [0, 0, 1]])
    depth = np.full((T, H, W), 0.6, np.float32)
    tracks = np.tile(np.array([[20.0, 20.0], [60.0, 40.0]], np.float32), (T, 1, 1))
    vis = np.ones((T, 2), bool)
    depth[1, 20, 20] = np.nan                       # one bad pixel: neighbours fill it
    depth[2:6] = np.nan                             # no depth at all for 4 frames
    depth[7, 38:43, 58:63] = 0.3                    # something in front of point 1
    T_wc = np.tile(np.eye(4), (T, 1, 1))
    T_wc[:, :3, 3] = [1.0, 2.0, 0.5]
    P, v3, fill, counts = unproject_tracks(tracks, vis, depth, K, T_wc, max_gap=3)
    expected0 = np.array([(20 - 40) / 100 * 0.6, (20 - 30) / 100 * 0.6, 0.6]) + [1.0, 2.0, 0.5]
    np.testing.assert_allclose(P[0, 0], expected0, atol=1e-6)
    assert v3[1, 0] and fill[1, 0] == FILL_SPACE
    assert v3[2:5].all() and (fill[2:5] == FILL_TIME).all()        # held by the previous position
    assert not v3[5].any() and counts["no_depth"] >= 2              # the gap is longer than max_gap
    np.testing.assert_allclose(P[5, 0], expected0, atol=1e-6)      # invisible points keep their last position
    assert v3[7, 0] and not v3[7, 1] and counts["occluded"] == 1


def test_hand_landmarks_go_to_the_world():
    lm = np.random.default_rng(0).normal(0, 0.1, (3, 21, 3))
    T = np.tile(np.eye(4), (3, 1, 1))
    T[:, :3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:, :3, 3] = [0.5, 0.0, 1.2]
    w = hand_landmarks_world(lm, T, np.array([True, False, True]))
    np.testing.assert_allclose(w[0], lm[0] @ T[0, :3, :3].T + T[0, :3, 3])
    assert np.isnan(w[1]).all()


def _sliding_occluder_sequence(T=16):
    """The warped texture with a different texture (a hand) sliding across it at 4 px/frame;
    returns frames, the homographies and the occluder's masks (T, H, W) bool."""
    import cv2

    frames, Hs = _warped_sequence(T)
    hand = _texture(seed=5, size=(60, 50))
    masks = np.zeros(frames.shape, bool)
    for t in range(T):
        x0 = 90 + 4 * t
        frames[t, 100:160, x0:x0 + 50] = hand
        masks[t, 98:162, x0 - 2:x0 + 52] = True
    return frames, Hs, masks


def test_points_under_the_hand_are_occluded_and_follow_their_object():
    frames, Hs, masks = _sliding_occluder_sequence()
    vv, uu = np.mgrid[70:170:8, 80:240:8]
    q = np.c_[uu.ravel(), vv.ravel()].astype(np.float32)
    truth = _true_tracks(q, Hs)
    covered = np.zeros((len(frames), len(q)), bool)
    for t in range(1, len(frames)):
        u, v = np.round(truth[t]).astype(int).T
        covered[t] = masks[t, np.clip(v, 0, 239), np.clip(u, 0, 319)]
    assert covered.sum() > 100

    def run(params, with_hand):
        online = LKTracker(params).start(frames[0], q)
        for t in range(1, len(frames)):
            online.step(frames[t], None, masks[t] if with_hand else None)
        return np.stack(online.tracks), np.stack(online.visible)

    tracks, vis = run(LKParams(window_px=21), True)
    err = np.linalg.norm(tracks - truth, axis=-1)
    assert (~vis[covered]).mean() > 0.95                    # under the hand: occluded
    assert np.median(err[covered]) < 1.0                    # ... and where the object's motion puts them
    assert np.median(err[~covered & vis]) < 0.5
    old, _ = run(LKParams(window_px=21, motion_model=False), False)
    assert np.median(np.linalg.norm(old - truth, axis=-1)[covered]) > 2 * np.median(err[covered])


def test_a_drifted_point_is_dropped_but_a_part_moving_with_its_neighbours_is_kept():
    from aina_pipe.perception.track import LKTrack

    frame = _texture()
    vv, uu = np.mgrid[40:200:10, 40:280:10]
    q = np.c_[uu.ravel(), vv.ravel()].astype(np.float32)
    track = LKTrack(LKParams(), frame, q)
    tr, vis = q + [3.0, -1.0], np.ones(len(q), bool)       # the object moved by (3, -1) px
    part = (q[:, 0] >= 220) & (q[:, 1] >= 150)             # a corner part slid a further 10 px
    tr[part] += [10.0, 0.0]
    drifted = 0                                            # one point dragged 12 px off
    tr[drifted] += [0.0, 12.0]
    track._follow_objects(frame, q, tr, vis, None)
    assert not vis[drifted]
    assert vis[part].mean() > 0.9                          # off the object's motion, with its neighbours
    assert vis[~part].sum() == (~part).sum() - 1
    np.testing.assert_allclose(track._follow_objects(frame, q, tr.copy(), vis.copy(), None)[drifted],
                               q[drifted] + [3.0, -1.0], atol=0.05)


def test_hand_silhouette_covers_the_projected_hand():
    from aina_pipe.perception.track import HandSilhouette
    from aina_pipe.sim.hand import landmarks, open_hand

    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    lm = landmarks(open_hand(spread=1.0)) + [0.0, 0.0, 0.5]  # a flat hand 0.5 m in front of the camera
    hand = HandSilhouette(np.stack([lm, np.full((21, 3), np.nan)]), K, (320, 240), radius_m=0.006, margin_px=0)
    m = hand.mask(0)
    px = np.round(hand.landmarks_px[0]).astype(int)
    assert m[px[:, 1], px[:, 0]].all()
    a, b = hand.landmarks_px[0][[9, 10]]                   # across the index finger's middle bone: 2 f r / z wide
    mid, n = (a + b) / 2, np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
    width = sum(m[int(round(y)), int(round(x))] for x, y in mid + np.arange(-8, 9)[:, None] * n)
    assert abs(width - 2 * 300.0 * 0.006 / 0.5) <= 2
    assert not m[5, 5] and hand.mask(1) is None            # far from the hand; an untracked frame
    T = np.repeat(np.eye(4)[None], 2, axis=0)
    T[1] = np.nan                                          # no camera pose: no silhouette
    seen = HandSilhouette.in_view(np.stack([lm, lm]), T, K, (320, 240))
    assert seen.mask(0) is not None and seen.mask(1) is None


def _carried_object_sequence(T=12, speed=(18.0, 5.0)):
    """A small textured object on another texture, static for 4 frames while a hand (21 landmarks
    on a ring around it) closes in, then carried at ``speed`` px/frame with the hand's fingers
    over its top third. Returns frames, the object's corner per frame, hand landmarks (T, 21, 2)
    and the fingers' masks."""
    background, obj = _texture(seed=1), _texture(seed=9, size=(28, 28))
    ring = 26.0 * np.c_[np.cos(np.linspace(0, 2 * np.pi, 21, endpoint=False)),
                        np.sin(np.linspace(0, 2 * np.pi, 21, endpoint=False))]
    frames, corner, hands, masks = [], [], [], []
    for t in range(T):
        o = np.array([80.0, 100.0]) + np.array(speed) * max(0, t - 3)
        x, y = int(round(o[0])), int(round(o[1]))
        f, m = background.copy(), np.zeros(background.shape, bool)
        f[y:y + 28, x:x + 28] = obj
        if t > 3:
            f[y - 4:y + 10, x - 4:x + 32] = 40
            m[y - 6:y + 12, x - 6:x + 34] = True
        frames.append(f)
        corner.append(o)
        hands.append((o + 14 + ring + [max(0.0, 30.0 - 10 * t), 0.0]).astype(np.float32))
        masks.append(m)
    return np.stack(frames), np.array(corner), np.stack(hands), np.stack(masks)


def test_an_object_held_in_the_hand_moves_with_it():
    frames, corner, hands, masks = _carried_object_sequence()
    vv, uu = np.mgrid[113:126:3, 83:106:3]                 # below the fingers
    q = np.c_[uu.ravel(), vv.ravel()].astype(np.float32)
    truth = q[None] + (corner - corner[0])[:, None]

    def run(carry_radius_px):
        track = LKTracker(LKParams(window_px=21, carry_radius_px=carry_radius_px)).start(frames[0], q, None, hands[0])
        for t in range(1, len(frames)):
            track.step(frames[t], hands[t], masks[t])
        return np.linalg.norm(np.stack(track.tracks) - truth, axis=-1)

    assert np.median(run(60.0)[4:]) < 0.5                  # carried: on the object while it moves 18 px a frame
    assert np.median(run(0.0)[-1]) > 20                    # without the hand's motion the tracks are left behind


def test_a_homography_gives_no_prediction_beyond_its_line_at_infinity():
    import warnings

    from aina_pipe.perception.track import _apply_map

    M = np.array([[1.0, 0.0, 5.0], [0.0, 1.0, -2.0], [0.01, 0.0, 1.0]])  # w = 0.01 x + 1: infinite at x = -100
    pts = np.array([[10.0, 20.0], [-100.0, 3.0], [-150.0, 3.0]], np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                     # no divide-by-zero warning either
        out = _apply_map(M, pts)
    np.testing.assert_allclose(out[0], [15.0 / 1.1, 18.0 / 1.1], rtol=1e-6)
    assert np.isnan(out[1:]).all()                         # at (w = 0) and beyond (w < 0) the line
    np.testing.assert_allclose(_apply_map(M[:2], pts[:1]), [[15.0, 18.0]])  # affine: as it was
