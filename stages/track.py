"""track: query points on the prompted objects' masks, tracked through the recording in each
view (per recording: rect_left in the wild, both RGB-D cameras in scene, N split between them).

Outputs: tracks (T, N, 2) float32 px in the image of the point's view (the last known or
predicted position where invisible), visible (T, N) bool, queries (N, 2), prompt_index (N,)
(which prompt's mask each point was sampled on), view_index (N,). Frames before the query frame
(the segment frame) are invisible. Backend: ``lk`` (aina_pipe.perception.track: pyramidal LK +
forward–backward check + template check + each object's motion (RANSAC) + re-detection; with
``hand_occlusion`` the tracked hand — device hand tracking in the wild, the triangulate stage in
scene — marks the points it covers as occluded and carries the object it holds) or ``cotracker``
(CoTracker 3 offline from local weights: aina_pipe.perception.neural.CoTrackerTracker,
``weights_path`` + ``code_path``).
"""
from __future__ import annotations


def track(recording, ingest, segment, out, rectify=None, triangulate=None, *, backend: str, num_points: int,
          grid_px: int, seed: int, window_px: int, levels: int, fb_max_px: float, patch_px: int, ncc_min: float,
          redetect_radius_px: int, motion_model: bool, motion_ransac_px: float, hand_occlusion: bool,
          min_visible_fraction: float, weights_path: str | None, code_path: str | None):
    import numpy as np

    from aina_pipe.perception.track import HandSilhouette, LKParams, LKTracker, TrackingError, queries_per_view
    from aina_pipe.perception.views import hand_in_frame, recording_views

    rid = recording["id"]
    if backend not in ("lk", "cotracker"):
        raise ValueError(f"recording {rid}: unknown track backend {backend!r} (available: lk, cotracker)")
    masks = np.asarray(segment["masks"])                      # (V, K, H, W)
    t0 = int(segment.attrs.get("frame", 0))
    views, _ = recording_views(ingest, rectify)
    try:
        queries_of = queries_per_view(masks, num_points, seed=seed, grid_px=grid_px, view_names=[v.name for v in views])
    except TrackingError as exc:
        raise TrackingError(f"recording {rid}: {exc}") from None
    if backend == "cotracker":
        from aina_pipe.perception.neural import CoTrackerTracker

        tracker = CoTrackerTracker(weights_path, code_path)
    else:
        tracker = LKTracker(LKParams(window_px=window_px, levels=levels, fb_max_px=fb_max_px, patch_px=patch_px,
                                     ncc_min=ncc_min, redetect_radius_px=redetect_radius_px,
                                     motion_model=motion_model, motion_ransac_px=motion_ransac_px))
    landmarks = hand_in_frame(ingest, triangulate)[1] if hand_occlusion else None
    parts = []
    for vi, q, owner in queries_of:
        owner, share = owner.astype(np.int16), len(q)
        hand = None if landmarks is None else HandSilhouette.in_view(landmarks, views[vi].T_frame_cam, views[vi].K,
                                                                     views[vi].size)
        tr, vis = tracker.track(views[vi].grey, q, t0, groups=owner, hand=hand)
        parts.append((q, owner, np.full(share, vi, np.int16), tr, vis))
    queries, owner, view_index = (np.concatenate([part[i] for part in parts]) for i in range(3))
    tracks = np.concatenate([part[3] for part in parts], axis=1)
    visible = np.concatenate([part[4] for part in parts], axis=1)
    after = visible[t0 + 1:]
    frac = float(after.mean()) if after.size else 1.0
    if frac < min_visible_fraction:
        raise TrackingError(f"recording {rid}: all tracks were lost (only {100 * frac:.1f}% of the points are "
                            f"visible after frame {t0})")
    names = [v.name for v in views]
    out.write("tracks", tracks, frame="image of view_index", units="px", views=names)
    out.write("visible", visible)
    out.write("queries", queries, frame="image of view_index", units="px", at_frame=t0)
    out.write("prompt_index", owner, prompts=segment.attrs.get("prompts", []))
    out.write("view_index", view_index, views=names)
    out.set_attrs(query_frame=t0, backend=backend, num_points=int(num_points), views=names, visible_fraction=frac,
                  hand_occlusion=landmarks is not None,
                  per_frame_visible=[float(x) for x in visible.mean(axis=1)])


def visualize(rec, entry, ingest=None, segment=None, rectify=None):
    """Tracked points over each view's images, visible points in green, lost ones in red."""
    import numpy as np
    import rerun as rr

    from aina_pipe.perception.views import recording_views

    tr, vis, view = np.asarray(entry["tracks"]), np.asarray(entry["visible"]), np.asarray(entry["view_index"])
    names = entry.attrs.get("views", [])
    views = recording_views(ingest, rectify)[0] if ingest is not None else []
    written = set()
    for t in range(tr.shape[0]):
        rec.set_time("frame", sequence=t)
        for vi, name in enumerate(names):
            if vi < len(views):
                rec.log(f"track/{name}", rr.Image(views[vi].image(t)))
                written.add(f"track/{name}")
            sel = (view == vi) & np.isfinite(tr[t]).all(axis=1)
            colors = np.where(vis[t][sel, None], [[0, 220, 0]], [[230, 30, 30]]).astype(np.uint8)
            rec.log(f"track/{name}/points", rr.Points2D(tr[t][sel], colors=colors, radii=1.5))
            written.add(f"track/{name}/points")
    return sorted(written)
