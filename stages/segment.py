"""segment: masks of the objects the task's prompts name, in the first usable frame (per
in-the-wild recording), in the rect_left image.

Outputs: masks (K, H, W) bool, one per prompt in registry order (frame ``rect_left``, at
``frame``); attrs: prompts, frame, backend, the support plane (world, n·p + d = 0), and per
prompt the chosen object's cluster info (first-contact frame, closest fingertip approach, size).
Backend: ``classical`` (aina_pipe.perception.segment: plane + clusters + which the hand
touches). A Grounded-SAM 2 adapter for real text prompts is not written yet.
"""
from __future__ import annotations


def segment(recording, task, ingest, rectify, depth, out, *, backend: str = "classical", plane_distance_m: float = 0.008,
            min_height_m: float = 0.012, max_height_m: float = 0.5, cluster_eps_m: float = 0.02,
            min_cluster_points: int = 40, min_object_points: int = 800, contact_radius_m: float = 0.04, place_radius_m: float = 0.12,
            hand_exclusion_m: float = 0.04, close_px: int = 5,
            grow_px: int = 25, grabcut_iters: int = 4, merge_gap_m: float = 0.04):
    import numpy as np

    from aina_pipe.perception import segment as S

    rid = recording["id"]
    prompts = list(task.get("prompts") or [])
    if not prompts:
        raise ValueError(f"recording {rid}: task {task.get('name')!r} lists no prompts to segment")
    if backend != "classical":
        raise ValueError(f"recording {rid}: unknown segment backend {backend!r} (available: classical)")
    ok = np.asarray(rectify["frame_ok"])
    T_wr = np.asarray(rectify["T_world_rect"])
    usable = np.flatnonzero(ok & np.isfinite(T_wr).all(axis=(1, 2)))
    if not usable.size:
        raise ValueError(f"recording {rid}: no frame has both usable stereo and a device pose")
    t0 = int(usable[0])
    K = np.asarray(rectify["K"])
    z = np.asarray(depth["depth"][t0])
    points, pixels = S.depth_to_world(z, K, T_wr[t0])
    if len(points) < 1000:
        raise ValueError(f"recording {rid}: frame {t0} has only {len(points)} pixels with depth: nothing to segment")
    tips, hand0 = _fingertips_world(ingest)
    try:
        n, d, inliers = S.fit_support_plane(points, distance_m=plane_distance_m)
        exclude = S.hand_points(hand0[t0]) if hand0 is not None else None
        clusters = S.objects_on_plane(points, pixels, n, d, inliers, min_height_m=min_height_m,
                                      max_height_m=max_height_m, eps_m=cluster_eps_m, min_points=min_cluster_points,
                                      exclude=exclude, exclude_radius_m=hand_exclusion_m)
        if tips is None:
            raise S.SegmentationError("the recording has no hand tracking, which names the objects")
        chosen = S.name_clusters(clusters, prompts, tips, contact_radius_m=contact_radius_m,
                                 place_radius_m=place_radius_m, hints=task.get("hints"),
                                 min_object_points=min_object_points)
    except S.SegmentationError as exc:
        raise S.SegmentationError(f"recording {rid}: {exc}") from None
    H, W = z.shape
    image = np.asarray(rectify["rect_left"][t0])
    labels = np.zeros((H, W), np.int32)  # 1 = support plane, 2 + i = cluster i
    labels[pixels[inliers, 1], pixels[inliers, 0]] = 1
    for i, c in enumerate(clusters):
        labels[c.pixels[:, 1], c.pixels[:, 0]] = 2 + i
    masks = []
    for p in prompts:
        i = chosen[p]["cluster"]
        obj = S.merge_fragments(clusters, i, merge_gap_m)
        chosen[p]["points_merged"] = int(len(obj.points))
        own = np.zeros((H, W), bool)
        own[obj.pixels[:, 1], obj.pixels[:, 0]] = True
        masks.append(S.cluster_mask(obj, image, (labels > 0) & ~own, close_px=close_px,
                                    grow_px=grow_px, grabcut_iters=grabcut_iters))
    masks = np.stack(masks)
    out.write("masks", masks, frame="rect_left", prompts=prompts, at_frame=t0)
    out.set_attrs(prompts=prompts, frame=t0, backend=backend, plane_world={"normal": n.tolist(), "d": float(d)},
                  objects=chosen, clusters_found=len(clusters),
                  distractor_clusters=len(clusters) - len(prompts))


def _fingertips_world(ingest):
    """(T, 5, 3) fingertips and (T, 21, 3) landmarks of the right hand in the world, NaN missing."""
    import numpy as np

    from aina_pipe.geometry.unproject import hand_landmarks_world

    if "hand_landmarks" not in ingest or "T_world_device" not in ingest:
        return None, None
    world = hand_landmarks_world(np.asarray(ingest["hand_landmarks"]), np.asarray(ingest["T_world_device"]),
                                 np.asarray(ingest["hand_valid"]) if "hand_valid" in ingest else None)
    return world[:, :5], world


def visualize(rec, entry, ingest=None, rectify=None, depth=None):
    """The first frame with each prompt's mask as a segmentation layer."""
    import numpy as np
    import rerun as rr

    t0 = int(entry.attrs.get("frame", 0))
    prompts = entry.attrs.get("prompts", [])
    masks = np.asarray(entry["masks"])
    seg = np.zeros(masks.shape[1:], np.uint8)
    for k in range(len(masks)):
        seg[masks[k]] = k + 1
    rec.log("segment", rr.AnnotationContext([(k + 1, p) for k, p in enumerate(prompts)]), static=True)
    written = ["segment/masks"]
    if rectify is not None:
        rec.log("segment/image", rr.Image(np.asarray(rectify["rect_left"][t0])), static=True)
        written.append("segment/image")
    rec.log("segment/masks", rr.SegmentationImage(seg), static=True)
    return written
