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
nothing about the yaw). A press task (``contact_style`` ``press``, as the retarget stage resolves
it: the toaster) refines the hull fit's offset at its yaw with ``press_weight`` × the distance
from the demo's press to the in-scene demo's (aina_pipe.robot.retarget.press_point): the glasses'
view of a box's long side and top slides along it at no cost, which moves the press off a 4 cm
lever.

Outputs (frame ``robot_base``, m): object_points (T, N, 3), object_visible (T, N),
fingertips (T, 5, 3), fingertips_valid (T,), hand_landmarks (T, 21, 3); T_base_world (4, 4)
the alignment; T_base_world_fixed (4, 4) the "fixed camera-to-workspace offset" used by the
dataset variants that do not align (the first-frame head pose put at ``head_in_base_m`` looking
along +x). Attrs: yaw, Kabsch residuals, the frames and keypoints used, notes, and ``doubts``:
why the alignment should not be trusted (a yaw the shape barely picks, a cloud that stays off the
in-scene object, a press more than ``doubt_max_press_m`` from the in-scene one:
aina_pipe.geometry.alignment_doubts; a support plane off level, so probably not the table), empty
when there is none; ``press_world`` / ``scene_press_base`` / ``press_offset_m`` (press tasks); the augment stage
leaves doubtful demos out of the training set (``augment.drop_doubtful``).
"""
from __future__ import annotations


def align(recording, task, ingest, unproject, scene, out, segment=None, scene_segment=None, scene_ingest=None, *,
          keypoints: str, centroid_frames: int, refine_search_deg: float, object_fit: str, height_from: str,
          fit_prompts: str, head_in_base_m: tuple, doubt_min_yaw_contrast: float, doubt_max_object_fit_m: float,
          doubt_max_plane_tilt_deg: float, press_weight: float, doubt_max_press_m: float, contact_style: dict | None,
          contact_radius_m: float):
    import numpy as np

    from aina_pipe.geometry import align_inputs as ai
    from aina_pipe.geometry.align import align_wild_to_scene, alignment_doubts, apply_transform
    from aina_pipe.robot.retarget import task_contact_style

    rid = recording["id"]
    scene_id, sc = ai.the_scene_demo(scene, rid)
    if keypoints not in ai.KEYPOINTS:
        raise ValueError(f"align.keypoints must be 'landmarks' (all 21 both demos have) or 'fingertips', got {keypoints!r}")
    arrays = {k: np.asarray(unproject[k]) for k in ("object_points", "object_visible", "hand_landmarks",
                                                     "fingertips", "fingertips_valid")}
    s_arrays = {k: np.asarray(sc[k]) for k in ("object_points", "object_visible", "hand_landmarks", "fingertips")}
    if fit_prompts not in ai.FIT_PROMPTS:
        raise ValueError(f"align.fit_prompts must be 'anchor' (the task's anchor_prompt, else its first) or 'all', "
                         f"got {fit_prompts!r}")
    prompts, anchor = ai.anchor_prompt(task, rid)
    fit_yaw = ai.fits_yaw(task)
    fit = ai.prompt_masks((unproject, sc), prompts, anchor, fit_prompts)
    s_segment = (scene_segment or {}).get(scene_id)
    try:
        heights = ai.table_heights([(arrays["object_points"], arrays["object_visible"], fit[0]),
                                    (s_arrays["object_points"], s_arrays["object_visible"], fit[1])],
                                   centroid_frames, (segment, s_segment))
    except ValueError as exc:
        raise ValueError(f"recording {rid} (aligning to {scene_id}): {exc}") from None
    notes = []
    object_fit, hull_points = ai.choose_object_fit(
        object_fit, heights, scene_ingest.get(scene_id) if scene_ingest else None, s_segment,
        prompts.index(anchor) if fit_prompts == "anchor" and anchor else None, notes)
    press = ai.press_points((arrays, s_arrays), fit, scene_id, notes, radius_m=contact_radius_m) \
        if task_contact_style(task["name"], contact_style) == "press" else None
    try:
        a = align_wild_to_scene(arrays["object_points"], arrays["object_visible"], arrays["hand_landmarks"],
                                s_arrays["object_points"], s_arrays["object_visible"], s_arrays["hand_landmarks"],
                                keypoints=None if keypoints == "landmarks" else range(5),
                                centroid_frames=centroid_frames, refine_search_deg=refine_search_deg,
                                object_fit=object_fit, wild_fit=fit[0], scene_fit=fit[1], fit_yaw=fit_yaw,
                                wild_plane_height=heights[0], scene_plane_height=heights[1],
                                scene_hull_points=hull_points, press=press, press_weight=press_weight)
    except ValueError as exc:
        raise ValueError(f"recording {rid} (aligning to {scene_id}): {exc}") from None
    doubts = alignment_doubts(a, min_yaw_contrast=doubt_min_yaw_contrast, max_object_fit_m=doubt_max_object_fit_m,
                              max_press_offset_m=doubt_max_press_m)
    doubts += ai.plane_doubts({"its": segment, f"{scene_id}'s": s_segment}, doubt_max_plane_tilt_deg)
    T = ai.with_table_height(a.T_base_world, height_from, heights, notes)
    notes += ai.hand_frame_notes(a)
    T_fixed = ai.fixed_head_transform(ingest, head_in_base_m)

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
                  hull_z_base=None if a.hull is None else [heights[1], heights[1] + a.hull.top_m],
                  press_world=None if press is None else press[0].tolist(),
                  scene_press_base=None if press is None else press[1].tolist(),
                  press_offset_m=None if press is None else a.press_offset_m, press_weight=press_weight,
                  pivot="vertical axis through the in-the-wild first-frames object centroid")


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
