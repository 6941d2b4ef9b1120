"""track: query points on the prompted objects' masks, tracked through the recording (per
in-the-wild recording) in the rect_left images.

Outputs: tracks (T, N, 2) float32 px (rect_left; the last known or predicted position where
invisible), visible (T, N) bool, queries (N, 2), prompt_index (N,) (which prompt's mask each
point was sampled on). Frames before the query frame (the segment frame) are invisible.
Backend: ``lk`` (aina_pipe.perception.track: pyramidal LK + forward–backward check + template
check + re-detection). A CoTracker 3 adapter is not written yet.
"""
from __future__ import annotations


def track(recording, rectify, segment, out, *, backend: str = "lk", num_points: int = 500, grid_px: int = 4,
          seed: int = 0, window_px: int = 51, levels: int = 3, fb_max_px: float = 1.0, patch_px: int = 15,
          ncc_min: float = 0.6, redetect_radius_px: int = 24, min_visible_fraction: float = 0.05):
    import numpy as np

    from aina_pipe.perception.track import LKParams, LKTracker, TrackingError, sample_queries

    rid = recording["id"]
    if backend != "lk":
        raise ValueError(f"recording {rid}: unknown track backend {backend!r} (available: lk)")
    masks = np.asarray(segment["masks"])
    t0 = int(segment.attrs.get("frame", 0))
    try:
        queries, owner = sample_queries(masks, num_points, seed=seed, grid_px=grid_px)
    except TrackingError as exc:
        raise TrackingError(f"recording {rid}: {exc}") from None
    frames = rectify["rect_left"]
    tracker = LKTracker(LKParams(window_px=window_px, levels=levels, fb_max_px=fb_max_px, patch_px=patch_px,
                                 ncc_min=ncc_min, redetect_radius_px=redetect_radius_px))
    tracks, visible = tracker.track(frames, queries, t0, groups=owner)
    after = visible[t0 + 1:]
    frac = float(after.mean()) if after.size else 1.0
    if frac < min_visible_fraction:
        raise TrackingError(f"recording {rid}: all tracks were lost (only {100 * frac:.1f}% of the points are "
                            f"visible after frame {t0})")
    out.write("tracks", tracks, frame="rect_left", units="px")
    out.write("visible", visible)
    out.write("queries", queries, frame="rect_left", units="px", at_frame=t0)
    out.write("prompt_index", owner, prompts=segment.attrs.get("prompts", []))
    out.set_attrs(query_frame=t0, backend=backend, num_points=int(num_points), visible_fraction=frac,
                  per_frame_visible=[float(x) for x in visible.mean(axis=1)])


def visualize(rec, entry, rectify=None, segment=None):
    """Tracked points over the rectified images, visible points in green, lost ones in red."""
    import numpy as np
    import rerun as rr

    tr, vis = np.asarray(entry["tracks"]), np.asarray(entry["visible"])
    for t in range(tr.shape[0]):
        rec.set_time("frame", sequence=t)
        if rectify is not None:
            rec.log("track/image", rr.Image(np.asarray(rectify["rect_left"][t])))
        ok = np.isfinite(tr[t]).all(axis=1)
        colors = np.where(vis[t][ok, None], [[0, 220, 0]], [[230, 30, 30]]).astype(np.uint8)
        rec.log("track/image/points", rr.Points2D(tr[t][ok], colors=colors, radii=1.5))
    return ["track/image/points"] + (["track/image"] if rectify is not None else [])
