"""align: one in-the-wild demo moved into the robot base frame by AINA's alignment with the
task's in-scene demo (per in-the-wild recording).

Yaw about gravity from a Kabsch fit of the initial hand keypoints (in the wild: the device's
hand tracking; in scene: triangulated); translation from the initial object-point centroids in
x, y and, by default, from the support planes' heights in z (``height_from``: the segment stage's
table planes; "centroid" = AINA); the rotation pivots about the in-the-wild centroid so the aligned
centroid coincides with the in-scene one (aina_pipe.geometry.align). Not in AINA, by default: the
yaw is refined within ±``refine_search_deg`` on the first-frame object clouds (people start from
different sides of an object, so the hand alone leaves ~20° of yaw error; 0 = the paper's method
exactly), by default registering the in-the-wild cloud in yaw and horizontal offset onto the
faces of the in-scene object's visual hull (``object_fit: hull``: the footprint of the in-scene
object's measured pixels at its segment frame, extruded from its table; a cloud that saw only part
of the object, e.g. the front of a white drawer, keeps its place on it instead of being slid to
the middle of the other view), or overlaying the clouds centred on their centroids (``yaw``), or
registering their upward-facing points (``yaw_xy``: the top faces both views see). The object fit
and the centroids use the anchor prompt's points (``fit_prompts: anchor``: the registry's
``anchor_prompt``, the object that stays put — the toy task's bowl, which the evaluation fixes
too; by default the first prompt), not every object's, whose layout differs in every demo; the
registry's ``align_yaw: hand`` keeps the hand's yaw and fits the offset only (a round bowl says
nothing about the yaw).

Outputs (frame ``robot_base``, m): object_points (T, N, 3), object_visible (T, N),
fingertips (T, 5, 3), fingertips_valid (T,), hand_landmarks (T, 21, 3); T_base_world (4, 4)
the alignment; T_base_world_fixed (4, 4) the "fixed camera-to-workspace offset" used by the
dataset variants that do not align (the first-frame head pose put at ``head_in_base_m`` looking
along +x). Attrs: yaw, Kabsch residuals, the frames and keypoints used, notes, and ``doubts``:
why the alignment should not be trusted (a yaw the shape barely picks, a cloud that stays off the
in-scene object: aina_pipe.geometry.alignment_doubts; a support plane off level, so probably not the
table), empty when there is none; the augment stage
leaves doubtful demos out of the training set (``augment.drop_doubtful``).
"""
from __future__ import annotations


def align(recording, task, ingest, unproject, scene, out, segment=None, scene_segment=None, scene_ingest=None, *,
          keypoints: str, centroid_frames: int, refine_search_deg: float, object_fit: str, height_from: str,
          fit_prompts: str, head_in_base_m: tuple, doubt_min_yaw_contrast: float, doubt_max_object_fit_m: float,
          doubt_max_plane_tilt_deg: float):
    import numpy as np

    from aina_pipe.geometry.align import (align_wild_to_scene, alignment_doubts, apply_transform,
                                          head_frame_to_workspace, object_centroid)

    rid = recording["id"]
    if len(scene) != 1:
        raise ValueError(f"recording {rid}: the task needs exactly one in-scene demo to align to, "
                         f"it has {len(scene)} ({sorted(scene)})")
    (scene_id, sc), = scene.items()
    if keypoints not in ("landmarks", "fingertips"):
        raise ValueError(f"align.keypoints must be 'landmarks' (all 21 both demos have) or 'fingertips', got {keypoints!r}")
    arrays = {k: np.asarray(unproject[k]) for k in ("object_points", "object_visible", "hand_landmarks",
                                                     "fingertips_valid")}
    s_arrays = {k: np.asarray(sc[k]) for k in ("object_points", "object_visible", "hand_landmarks")}
    if fit_prompts not in ("anchor", "all"):
        raise ValueError(f"align.fit_prompts must be 'anchor' (the task's anchor_prompt, else its first) or 'all', "
                         f"got {fit_prompts!r}")
    prompts = list(task.get("prompts") or [])
    anchor = task.get("anchor_prompt") or (prompts[0] if prompts else None)
    if anchor is not None and anchor not in prompts:
        raise ValueError(f"recording {rid}: the task's anchor_prompt {anchor!r} is not one of its prompts {prompts}")
    align_yaw = task.get("align_yaw") or "objects"
    if align_yaw not in ("objects", "hand"):
        raise ValueError(f"task {task.get('name')}: align_yaw must be 'objects' or 'hand', got {align_yaw!r}")
    fit_yaw = align_yaw == "objects"
    fit = [np.asarray(u["prompt_index"]) == prompts.index(anchor)
           if fit_prompts == "anchor" and anchor is not None and "prompt_index" in u else None for u in (unproject, sc)]
    s_segment = (scene_segment or {}).get(scene_id)
    # each table's height under its demo's object (a plane a fraction of a degree off level is
    # centimetres off at the object when read at the frame's origin, metres away)
    try:
        at = [object_centroid(P if f is None else P[:, f], V if f is None else V[:, f], centroid_frames)[0]
              for P, V, f in ((arrays["object_points"], arrays["object_visible"], fit[0]),
                              (s_arrays["object_points"], s_arrays["object_visible"], fit[1]))]
    except ValueError as exc:
        raise ValueError(f"recording {rid} (aligning to {scene_id}): {exc}") from None
    h_w, h_s = _table_height(segment, at[0]), _table_height(s_segment, at[1])
    notes, hull_points = [], None
    if object_fit == "hull" and (h_w is None or h_s is None):
        notes.append("no support plane on one side: object_fit yaw_xy instead of hull")
        object_fit = "yaw_xy"
    elif object_fit == "hull":
        hull_points = _scene_object_pixels(scene_ingest.get(scene_id) if scene_ingest else None, s_segment,
                                           prompts.index(anchor) if fit_prompts == "anchor" and anchor else None)
        if hull_points is None:
            notes.append("the object hull is built from the in-scene demo's tracked points "
                         "(no in-scene depth and masks)")
    try:
        a = align_wild_to_scene(arrays["object_points"], arrays["object_visible"], arrays["hand_landmarks"],
                                s_arrays["object_points"], s_arrays["object_visible"], s_arrays["hand_landmarks"],
                                keypoints=None if keypoints == "landmarks" else range(5),
                                centroid_frames=centroid_frames, refine_search_deg=refine_search_deg,
                                object_fit=object_fit, wild_fit=fit[0], scene_fit=fit[1], fit_yaw=fit_yaw,
                                wild_plane_height=h_w, scene_plane_height=h_s, scene_hull_points=hull_points)
    except ValueError as exc:
        raise ValueError(f"recording {rid} (aligning to {scene_id}): {exc}") from None
    doubts = alignment_doubts(a, min_yaw_contrast=doubt_min_yaw_contrast, max_object_fit_m=doubt_max_object_fit_m)
    for who, seg in (("its", segment), (f"{scene_id}'s", s_segment)):
        tilt = _plane_tilt_deg(seg)
        if tilt is not None and tilt > doubt_max_plane_tilt_deg:
            doubts.append(f"{who} support plane is {tilt:.1f}° off level (> {doubt_max_plane_tilt_deg:g}°): "
                          "probably not the table, so the heights are off")
    T = a.T_base_world.copy()
    if height_from == "support_plane":
        # the objects stand on a table in both demos: match the tables' heights (the segment stage's
        # RANSAC planes), not the visible-surface centroids (each demo sees the object from its own side)
        if h_w is None or h_s is None:
            notes.append("no support plane on one side: height from the object centroids")
        else:
            T[2, 3] = h_s - h_w
    elif height_from != "centroid":
        raise ValueError(f"align.height_from must be 'support_plane' or 'centroid', got {height_from!r}")
    if a.wild_hand_frame > 0:
        notes.append(f"hand first tracked at frame {a.wild_hand_frame}: the rotation uses that frame")
    if a.scene_hand_frame > 0:
        notes.append(f"in-scene hand first triangulated at frame {a.scene_hand_frame}")
    T_wd = np.asarray(ingest["T_world_device"], dtype=np.float64)
    pose_ok = np.asarray(ingest["pose_valid"], bool) if "pose_valid" in ingest else np.ones(len(T_wd), bool)
    first_pose = int(np.flatnonzero(pose_ok)[0]) if pose_ok.any() else 0
    z = [np.asarray(ingest.attrs[c]["T_device_camera"], float)[:3, 2] for c in ("calib_left", "calib_right")]
    T_fixed = head_frame_to_workspace(T_wd[first_pose], z[0] + z[1], np.asarray(head_in_base_m, float))

    out.write("object_points", apply_transform(T, arrays["object_points"]).astype(np.float32), frame="robot_base",
              units="m", missing="nan before first sight")
    out.write("object_visible", arrays["object_visible"])
    lm = apply_transform(T, arrays["hand_landmarks"]).astype(np.float32)
    out.write("fingertips", lm[:, :5], frame="robot_base", units="m", order=["thumb", "index", "middle", "ring", "pinky"])
    out.write("fingertips_valid", arrays["fingertips_valid"])
    out.write("hand_landmarks", lm, frame="robot_base", units="m", order="Aria 21 landmarks")
    out.write("T_base_world", T, frame="robot_base <- world", units="m")
    out.write("T_base_world_fixed", T_fixed, frame="robot_base <- world (fixed head offset, no alignment)", units="m")
    out.set_attrs(frame="robot_base", units="m", scene_recording=scene_id, yaw_rad=a.yaw,
                  yaw_deg=float(np.degrees(a.yaw)), hand_yaw_deg=float(np.degrees(a.hand_yaw)),
                  object_fit=object_fit, object_fit_m=a.object_fit_m,
                  object_offset_m=a.object_offset_m.tolist(), yaw_contrast=a.yaw_contrast,
                  yaw_from="object" if a.yaw != a.hand_yaw else "hand", fit_prompts=fit_prompts,
                  anchor_prompt=anchor if fit_prompts == "anchor" else None, kabsch_rms_m=a.kabsch_rms_m,
                  yaw_only_rms_m=a.yaw_rms_m,
                  tilt_discarded_deg=float(np.degrees(a.tilt_discarded_rad)),
                  pivot_world=a.wild_centroid.tolist(), scene_centroid_base=a.scene_centroid.tolist(),
                  translation_m=T[:3, 3].tolist(), wild_hand_frame=a.wild_hand_frame,
                  scene_hand_frame=a.scene_hand_frame, keypoints_used=a.keypoints, notes=notes, doubts=doubts,
                  hull_footprint_base=None if a.hull is None else a.hull.footprint.tolist(),
                  hull_z_base=None if a.hull is None else [h_s, h_s + a.hull.top_m],
                  pivot="vertical axis through the in-the-wild first-frames object centroid")


def _plane(segment_entry):
    """The segment stage's support plane (unit normal (3,), d: n·p + d = 0) or None."""
    import numpy as np

    plane = (segment_entry.attrs.get("plane") if segment_entry is not None else None) or {}
    n, d = plane.get("normal"), plane.get("d")
    return None if n is None or d is None else (np.asarray(n, float), float(d))


def _table_height(segment_entry, at) -> float | None:
    """Height (z, m, in the segment's own frame) of the segment stage's support plane at the point
    ``at``'s x, y."""
    plane = _plane(segment_entry)
    if plane is None or abs(plane[0][2]) < 0.9:
        return None
    (nx, ny, nz), d = plane
    return float(-(d + nx * at[0] + ny * at[1]) / nz)


def _plane_tilt_deg(segment_entry) -> float | None:
    """Angle (deg) between the support plane's normal and the frame's z (gravity up)."""
    import numpy as np

    plane = _plane(segment_entry)
    return None if plane is None else float(np.degrees(np.arccos(min(1.0, abs(plane[0][2])))))


def _scene_object_pixels(scene_ingest, scene_segment, prompt: int | None, stride: int = 2):
    """Every measured pixel (every ``stride``-th) of the in-scene object (the ``prompt``-th mask;
    None: all prompts) at the segment stage's frame, lifted to the robot base frame (m): (K, 3),
    or None without the in-scene RGB-D depth and masks. Far denser than the tracked points, whose
    sparse sample cuts the corners off the object's outline."""
    import numpy as np

    from aina_pipe.perception.segment import depth_to_world
    from aina_pipe.perception.views import recording_views

    if scene_ingest is None or scene_segment is None or "masks" not in scene_segment:
        return None
    try:
        views, _ = recording_views(scene_ingest)
    except ValueError:
        return None
    masks, t0 = np.asarray(scene_segment["masks"]), int(scene_segment.attrs["frame"])
    names = list(scene_segment.attrs.get("views") or [v.name for v in views])
    points = []
    for v in views:
        if v.name not in names:
            continue
        mask = masks[names.index(v.name)]
        mask = mask.any(axis=0) if prompt is None else mask[prompt]
        z = np.asarray(v.depth[t0], np.float32).copy()
        z[~mask] = np.nan
        points.append(depth_to_world(z, v.K, v.T_frame_cam[t0], stride=stride)[0])
    points = np.concatenate(points) if points else np.zeros((0, 3))
    return points if len(points) >= 100 else None


def visualize(rec, entry, item: str = "demo", index: int = 0, logged=frozenset(), ingest=None, unproject=None,
              scene=None, segment=None, scene_segment=None, scene_ingest=None):
    """The aligned demo's object cloud (first frame) and fingertip paths over the in-scene demo's
    and its object's hull, in the robot base frame; each demo in its own colour, and what the
    demos share (the in-scene demo, the hull, the blueprint) logged once however many are overlaid
    (``aina inspect align`` with no item)."""
    import numpy as np
    import rerun as rr
    import rerun.blueprint as rrb

    from aina_pipe.viz import palette
    from aina_pipe.viz.views import eye_on, finite_rows, log_demo, log_hull

    log_demo(rec, f"align/{item}", entry["object_points"], entry["object_visible"], entry["fingertips"],
             palette.demo(index))
    written = [f"align/{item}"]
    framed = []
    for sid, sc in (scene or {}).items():
        SO, SV = np.asarray(sc["object_points"]), np.asarray(sc["object_visible"])
        t0 = int(np.argmax(SV.any(axis=1)))
        framed += [SO[t0][SV[t0]], np.asarray(sc["fingertips"]).reshape(-1, 3)]
        if f"align/in_scene/{sid}" not in logged:
            log_demo(rec, f"align/in_scene/{sid}", SO, SV, sc["fingertips"], palette.IN_SCENE, radius_m=0.004)
            written.append(f"align/in_scene/{sid}")
    footprint, heights = entry.attrs.get("hull_footprint_base"), entry.attrs.get("hull_z_base")
    if footprint and "align/in_scene/hull" not in logged:  # the hull the demo was registered onto
        log_hull(rec, "align/in_scene/hull", footprint, heights, palette.HULL)
        written.append("align/in_scene/hull")
    if not logged:
        rec.log("align", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        centre = finite_rows(framed[0] if framed else np.asarray(entry["object_points"])[0]).mean(axis=0)
        framed.append(np.asarray(entry["fingertips"]).reshape(-1, 3))
        eye = eye_on(np.concatenate(framed), target=centre, distance=1.8)
        rec.send_blueprint(rrb.Blueprint(rrb.Spatial3DView(origin="align", name="aligned demos (robot base)",
                                                           eye_controls=eye)))
    return written
