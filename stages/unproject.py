"""unproject: tracked object points and the hand's fingertips in 3D (per
recording, in the wild and in scene).

Outputs (frame ``world`` in the wild, ``robot_base`` in scene; in scene the two views' points are
merged, N in total): object_points (T, N, 3) float32 m (invisible points keep their last known
position, NaN before the first), object_visible (T, N) bool, depth_fill (T, N) uint8 (0
measured, 1 from neighbouring pixels, 2 from the point's previous position), fingertips
(T, 5, 3) float32 m (thumb … pinky; in the wild from the device's hand tracking, in scene
triangulated; NaN where the hand is not tracked), fingertips_valid (T,) bool, hand_landmarks
(T, 21, 3) float32 m (Aria's order; the same sources).
"""
from __future__ import annotations


def unproject(recording, ingest, track, out, rectify=None, depth=None, triangulate=None, *, fill_radius_px: int,
              max_gap_frames: int, occlusion_margin_m: float, min_visible_fraction: float):
    import numpy as np

    from aina_pipe.geometry.unproject import unproject_tracks
    from aina_pipe.perception.views import hand_in_frame, recording_views

    rid = recording["id"]
    views, frame = recording_views(ingest, rectify, depth)
    tracks, visible = np.asarray(track["tracks"]), np.asarray(track["visible"])
    view_index = np.asarray(track["view_index"])
    T, N = visible.shape
    points = np.full((T, N, 3), np.nan)
    vis = np.zeros((T, N), bool)
    fill = np.zeros((T, N), np.uint8)
    counts: dict[str, int] = {}
    for vi, v in enumerate(views):  # each point from the depth of the view it was tracked in
        sel = np.flatnonzero(view_index == vi)
        if not sel.size:
            continue
        P, V3, F, c = unproject_tracks(tracks[:, sel], visible[:, sel], v.depth, v.K, v.T_frame_cam,
                                       fill_radius_px=fill_radius_px, max_gap=max_gap_frames,
                                       occlusion_margin_m=occlusion_margin_m)
        points[:, sel], vis[:, sel], fill[:, sel] = P, V3, F
        counts = {k: counts.get(k, 0) + n for k, n in c.items()}
    t0 = int(track.attrs.get("query_frame", 0))
    frac = float(vis[t0:].mean()) if vis[t0:].size else 0.0
    if frac < min_visible_fraction:
        raise ValueError(f"recording {rid}: only {100 * frac:.1f}% of the tracked points have a 3D position "
                         f"(depth invalid or missing poses); nothing to learn from")
    tips, landmarks = hand_in_frame(ingest, triangulate)
    if tips is None:
        raise ValueError(f"recording {rid}: no hand tracking or device poses: no fingertips")
    tips_ok = np.isfinite(tips).all(axis=(1, 2))
    out.write("object_points", points.astype(np.float32), frame=frame, units="m", missing="nan before first sight")
    out.write("object_visible", vis)
    out.write("depth_fill", fill, codes=["measured", "neighbouring pixels", "previous position"])
    out.write("fingertips", tips.astype(np.float32), frame=frame, units="m",
              order=["thumb", "index", "middle", "ring", "pinky"], missing="nan")
    out.write("fingertips_valid", tips_ok)
    out.write("hand_landmarks", landmarks.astype(np.float32), frame=frame, units="m", order="Aria 21 landmarks",
              missing="nan")
    out.write("prompt_index", np.asarray(track["prompt_index"]))
    out.write("view_index", view_index, views=[v.name for v in views])
    out.set_attrs(frame=frame, units="m", query_frame=t0, visible_fraction=frac, **counts,
                  fingertip_frames=int(tips_ok.sum()))


def visualize(rec, entry, ingest=None, track=None, rectify=None, depth=None, triangulate=None):
    """Object points (seen: orange, held at their last position: grey) and the fingertips in the
    recording's 3D frame, each camera view and its image placed by its pose. The main view holds
    the frame with most points seen, looked at from the camera's side; a second one and the
    images follow the time cursor."""
    import numpy as np
    import rerun as rr
    import rerun.blueprint as rrb

    from aina_pipe.perception.views import recording_views
    from aina_pipe.viz import palette
    from aina_pipe.viz.views import at_frame, busiest_frame, eye_on

    O, vis, F = np.asarray(entry["object_points"]), np.asarray(entry["object_visible"]), np.asarray(entry["fingertips"])
    views = recording_views(ingest, rectify, depth)[0] if ingest is not None else []
    frames = {v.name: np.asarray(v.colour if v.colour is not None else v.grey) for v in views}  # one read, not per frame
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    written = {"world/object_points", "world/fingertips"}
    for t in range(O.shape[0]):
        rec.set_time("frame", sequence=t)
        ok = np.isfinite(O[t]).all(axis=1)
        colors = np.where(vis[t][ok, None], [palette.OBJECT], [palette.HELD]).astype(np.uint8)
        rec.log("world/object_points", rr.Points3D(O[t][ok], colors=colors, radii=0.003))
        if np.isfinite(F[t]).all():
            rec.log("world/fingertips", rr.Points3D(F[t], colors=[palette.FINGERTIPS], radii=0.008))
        for v in views:
            T = v.T_frame_cam[t]
            if not np.isfinite(T).all():
                continue
            W, H = v.size
            rec.log(f"world/{v.name}", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
            rec.log(f"world/{v.name}", rr.Pinhole(image_from_camera=v.K, width=W, height=H))
            rec.log(f"world/{v.name}/image", rr.Image(frames[v.name][t]))
            written |= {f"world/{v.name}", f"world/{v.name}/image"}
    t0 = busiest_frame(vis)
    cams = [v.T_frame_cam[t0][:3, 3] for v in views if np.isfinite(v.T_frame_cam[t0]).all()]
    eye = eye_on(np.concatenate([O[t0][vis[t0]], F[t0]]), toward=cams[0] if cams else None, distance=4.5)
    held = rrb.Spatial3DView(origin="world", name=f"frame {t0}: most points seen", eye_controls=eye,
                             time_ranges=at_frame(t0))
    cursor = [rrb.Spatial3DView(origin="world", name="time cursor", eye_controls=eye)]
    cursor += [rrb.Spatial2DView(origin=f"world/{v.name}", name=v.name) for v in views]
    rec.send_blueprint(rrb.Blueprint(rrb.Horizontal(held, rrb.Vertical(*cursor), column_shares=[2, 1])))
    return sorted(written)
