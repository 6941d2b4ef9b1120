"""segment: masks of the objects the task's prompts name, in the first usable frame, in every
view of the recording (in the wild: rect_left; in scene: each RGB-D camera).

Outputs: masks (V, K, H, W) bool, one per view and prompt (registry order), at ``frame``;
attrs: prompts, views, frame, backend, the support plane (the recording's 3D frame, n·p + d = 0),
and per prompt the chosen object (first-contact frame, closest fingertip approach, size).
Backends: ``classical`` (aina_pipe.perception.segment: support plane + clusters on it + which one
the hand touches, from every view's depth merged) or ``grounded_sam2`` (the prompts as text to
Grounded-SAM 2 from local weights in every view's frame: aina_pipe.perception.neural; settings
``code_path``, ``gdino_weights_path``, ``sam2_weights_path``, ``gdino_config``, ``sam2_config``,
``box_threshold``, ``text_threshold``). The support plane is fitted either way (align uses it).
"""
from __future__ import annotations


def segment(recording, task, ingest, out, rectify=None, depth=None, triangulate=None, *, backend: str,
            plane_distance_m: float, min_height_m: float, max_height_m: float, cluster_eps_m: float,
            min_cluster_points: int, min_object_points: int, min_object_extent_m: float, dwell_frames: int,
            contact_radius_m: float, place_radius_m: float, hand_exclusion_m: float, merge_gap_m: float,
            inner_floor_margin_m: float, extent_margin_m: float, close_px: int, grow_px: int, grabcut_iters: int,
            code_path: str | None, gdino_weights_path: str | None, sam2_weights_path: str | None, gdino_config: str,
            sam2_config: str, box_threshold: float, text_threshold: float):
    import numpy as np

    from aina_pipe.perception import segment as S
    from aina_pipe.perception.views import hand_in_frame, no_pose_reason, recording_views

    rid = recording["id"]
    prompts = list(task.get("prompts") or [])
    if not prompts:
        raise ValueError(f"recording {rid}: task {task.get('name')!r} lists no prompts to segment")
    if backend not in ("classical", "grounded_sam2"):
        raise ValueError(f"recording {rid}: unknown segment backend {backend!r} (available: classical, grounded_sam2)")
    views, frame = recording_views(ingest, rectify, depth)
    tips, hand = hand_in_frame(ingest, triangulate)
    usable = np.flatnonzero(np.all([v.frame_ok & np.isfinite(v.T_frame_cam).all(axis=(1, 2)) for v in views], axis=0))
    if not usable.size:
        raise ValueError(f"recording {rid}: no frame has both usable depth and a camera pose{no_pose_reason(ingest)}")
    t0 = int(usable[0])
    depths = []
    for i, v in enumerate(views):
        z = np.asarray(v.depth[t0]).copy()
        z[_hand_pixels(ingest, v, i, hand, t0, z.shape)] = np.nan  # the hand is not an object
        depths.append(z)
    cameras = [(v.K, v.T_frame_cam[t0]) for v in views]
    points, pixels = S.lift_views(depths, cameras)
    if len(points) < 1000:
        raise ValueError(f"recording {rid}: frame {t0} has only {len(points)} pixels with depth: nothing to segment")
    try:
        n, d, inliers = S.fit_support_plane(points, distance_m=plane_distance_m)
    except S.SegmentationError as exc:
        raise S.SegmentationError(f"recording {rid}: {exc}") from None
    plane = {"normal": n.tolist(), "d": float(d), "frame": frame}
    if backend == "grounded_sam2":
        from aina_pipe.perception.neural import GroundedSam2Segmenter

        model = GroundedSam2Segmenter(code_path=code_path, gdino_weights_path=gdino_weights_path,
                                      sam2_weights_path=sam2_weights_path, gdino_config=gdino_config,
                                      sam2_config=sam2_config, box_threshold=box_threshold,
                                      text_threshold=text_threshold)
        W, H = views[0].size
        masks = np.zeros((len(views), len(prompts), H, W), bool)
        chosen = {p: {"score": [], "box": []} for p in prompts}
        for vi, v in enumerate(views):
            image = np.asarray(v.image(t0))
            rgb = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=2)
            try:
                masks[vi], scores, boxes = model.segment(rgb, prompts)
            except S.SegmentationError as exc:
                raise S.SegmentationError(f"recording {rid}: view {v.name}: {exc}") from None
            for k, p in enumerate(prompts):
                chosen[p]["score"].append(float(scores[k]))
                chosen[p]["box"].append([float(x) for x in boxes[k]])
                chosen[p].setdefault("mask_pixels_per_view", []).append(int(masks[vi, k].sum()))
        out.write("masks", masks, frame="image", views=[v.name for v in views], prompts=prompts, at_frame=t0)
        out.set_attrs(prompts=prompts, views=[v.name for v in views], frame=t0, space=frame, backend=backend,
                      plane=plane, objects=chosen)
        return
    try:
        exclude = S.hand_points(hand[t0]) if hand is not None else None
        clusters = S.objects_on_plane(points, pixels, n, d, inliers, min_height_m=min_height_m,
                                      max_height_m=max_height_m, eps_m=cluster_eps_m, min_points=min_cluster_points,
                                      exclude=exclude, exclude_radius_m=hand_exclusion_m)
        if tips is None:
            raise S.SegmentationError("the recording has no hand trajectory, which names the objects")
        chosen = S.name_clusters(clusters, prompts, tips, contact_radius_m=contact_radius_m,
                                 place_radius_m=place_radius_m, hints=task.get("hints"), merge_gap_m=merge_gap_m,
                                 min_object_points=min_object_points, min_extent_m=min_object_extent_m,
                                 dwell_frames=dwell_frames)
    except S.SegmentationError as exc:
        raise S.SegmentationError(f"recording {rid}: {exc}") from None
    objects, masks = S.object_masks([v.image(t0) for v in views], points, pixels, clusters,
                                    [chosen[p]["cluster"] for p in prompts], plane=(n, d), cameras=cameras,
                                    merge_gap_m=merge_gap_m, close_px=close_px, grow_px=grow_px,
                                    grabcut_iters=grabcut_iters, min_height_m=min_height_m,
                                    inner_floor_margin_m=inner_floor_margin_m, extent_margin_m=extent_margin_m)
    for p, obj in zip(prompts, objects):
        chosen[p]["points_merged"] = int(len(obj.points))
    for k, p in enumerate(prompts):
        chosen[p]["mask_pixels_per_view"] = [int(masks[vi, k].sum()) for vi in range(len(views))]
    out.write("masks", masks, frame="image", views=[v.name for v in views], prompts=prompts, at_frame=t0)
    out.set_attrs(prompts=prompts, views=[v.name for v in views], frame=t0, space=frame, backend=backend,
                  plane=plane, objects=chosen,
                  clusters_found=len(clusters))


def _hand_pixels(ingest, view, index: int, hand, t0: int, shape, window: int = 3):
    """Where the hand is in a view's first frame: its 3D landmarks projected, and in scene the
    view's own 2D detections (the hand may be seen by one camera only), from the frames t0 ..
    t0 + window together (a detector misses the hand in single frames; it moves little)."""
    import numpy as np

    from aina_pipe.perception.segment import hand_pixel_mask

    mask = np.zeros(shape, bool)
    T_cam = np.linalg.inv(view.T_frame_cam[t0])
    frames = range(t0, min(t0 + window + 1, len(view.T_frame_cam)))
    for t in frames:
        if hand is not None and np.isfinite(hand[t]).any():
            P = hand[t] @ T_cam[:3, :3].T + T_cam[:3, 3]          # NaN rows: landmarks not known
            front = np.isfinite(P).all(axis=1) & (P[:, 2] > 0.05)
            uv = np.full((21, 2), np.nan)
            uv[front] = (P[front] @ view.K.T)[:, :2] / P[front, 2:3]
            if front.any():
                z = float(np.median(P[front, 2]))
                mask |= hand_pixel_mask(uv, shape, thickness_px=int(max(8, 0.03 * view.K[0, 0] / z)))
        if "hands2d" in ingest and view.colour is not None:
            kp = np.asarray(ingest["hands2d"][t, index], dtype=np.float64)
            if np.isfinite(kp).any():
                mask |= hand_pixel_mask(kp, shape, thickness_px=int(max(8, 0.03 * view.K[0, 0] / 0.8)))
    return mask


def visualize(rec, entry, ingest=None, rectify=None, depth=None, triangulate=None):
    """The segment frame of every view with each prompt's mask laid over it, half transparent
    (the background, class 0, fully so), one view per camera side by side."""
    import numpy as np
    import rerun as rr
    import rerun.blueprint as rrb

    from aina_pipe.perception.views import recording_views
    from aina_pipe.viz import palette

    t0 = int(entry.attrs.get("frame", 0))
    prompts = entry.attrs.get("prompts", [])
    masks = np.asarray(entry["masks"])
    views = recording_views(ingest, rectify, depth)[0] if ingest is not None else []
    classes = [rr.AnnotationInfo(id=0, label="background", color=palette.BACKGROUND)]
    classes += [rr.AnnotationInfo(id=k + 1, label=p, color=palette.prompt(k)) for k, p in enumerate(prompts)]
    rec.log("segment", rr.AnnotationContext(classes), static=True)
    written, names = [], list(entry.attrs.get("views", []))
    for vi, name in enumerate(names):
        seg = np.zeros(masks.shape[2:], np.uint8)
        for k in range(masks.shape[1]):
            seg[masks[vi, k]] = k + 1
        if vi < len(views):
            rec.log(f"segment/{name}/image", rr.Image(views[vi].image(t0)), static=True)
            written.append(f"segment/{name}/image")
        rec.log(f"segment/{name}/masks", rr.SegmentationImage(seg, opacity=0.55), static=True)
        written.append(f"segment/{name}/masks")
    side_by_side = [rrb.Spatial2DView(origin=f"segment/{n}", name=f"{n} · frame {t0}") for n in names]
    rec.send_blueprint(rrb.Blueprint(rrb.Horizontal(*side_by_side)))
    return written
