"""What the alignment of an in-the-wild demo with the task's in-scene demo reads from the pipeline's
entries, and what it derives from them besides the fit itself (:mod:`aina_pipe.geometry.align`):
the anchor prompt's point masks, the segment stage's support planes (height under the object,
tilt), the in-scene object's measured pixels for its hull, the table-height translation, and the
fixed head-to-workspace transform of the variants that do not align. Frames: each demo's own
world (z up) and the robot base frame; metres.
"""
from __future__ import annotations

import numpy as np

from aina_pipe.geometry.align import Alignment, head_frame_to_workspace, object_centroid

KEYPOINTS = ("landmarks", "fingertips")
FIT_PROMPTS = ("anchor", "all")
ALIGN_YAW = ("objects", "hand")
HEIGHT_FROM = ("support_plane", "centroid")


def the_scene_demo(scene: dict, rid: str):
    """(id, entry) of the task's one in-scene demo; ValueError naming the recording otherwise."""
    if len(scene) != 1:
        raise ValueError(f"recording {rid}: the task needs exactly one in-scene demo to align to, "
                         f"it has {len(scene)} ({sorted(scene)})")
    (scene_id, entry), = scene.items()
    return scene_id, entry


def anchor_prompt(task: dict, rid: str) -> tuple[list[str], str | None]:
    """The task's prompts and its anchor prompt (the registry's ``anchor_prompt``, else the first
    prompt; None without prompts)."""
    prompts = list(task.get("prompts") or [])
    anchor = task.get("anchor_prompt") or (prompts[0] if prompts else None)
    if anchor is not None and anchor not in prompts:
        raise ValueError(f"recording {rid}: the task's anchor_prompt {anchor!r} is not one of its prompts {prompts}")
    return prompts, anchor


def fits_yaw(task: dict) -> bool:
    """Whether the objects refine the hand's yaw (the registry's ``align_yaw: objects``, the
    default) or the hand's yaw is kept (``align_yaw: hand``)."""
    align_yaw = task.get("align_yaw") or "objects"
    if align_yaw not in ALIGN_YAW:
        raise ValueError(f"task {task.get('name')}: align_yaw must be 'objects' or 'hand', got {align_yaw!r}")
    return align_yaw == "objects"


def prompt_masks(entries, prompts: list[str], anchor: str | None, fit_prompts: str) -> list:
    """Per unproject-like entry, the (N,) mask of its points that belong to the anchor prompt, or
    None (fit every point: ``fit_prompts: all``, no anchor, or no ``prompt_index``)."""
    return [np.asarray(u["prompt_index"]) == prompts.index(anchor)
            if fit_prompts == "anchor" and anchor is not None and "prompt_index" in u else None for u in entries]


def support_plane(segment_entry):
    """The segment stage's support plane (unit normal (3,), d: n·p + d = 0) or None."""
    plane = (segment_entry.attrs.get("plane") if segment_entry is not None else None) or {}
    n, d = plane.get("normal"), plane.get("d")
    return None if n is None or d is None else (np.asarray(n, float), float(d))


def table_height(segment_entry, at) -> float | None:
    """Height (z, m, in the segment's own frame) of the segment stage's support plane at the point
    ``at``'s x, y; None without a roughly horizontal plane."""
    plane = support_plane(segment_entry)
    if plane is None or abs(plane[0][2]) < 0.9:
        return None
    (nx, ny, nz), d = plane
    return float(-(d + nx * at[0] + ny * at[1]) / nz)


def plane_tilt_deg(segment_entry) -> float | None:
    """Angle (deg) between the support plane's normal and the frame's z (gravity up)."""
    plane = support_plane(segment_entry)
    return None if plane is None else float(np.degrees(np.arccos(min(1.0, abs(plane[0][2])))))


def table_heights(clouds, centroid_frames: int, segments) -> tuple[float | None, float | None]:
    """Each demo's table height under its object: ``clouds`` (points (T, N, 3), visible (T, N), mask
    or None) and ``segments`` (segment entries or None) of the in-the-wild and the in-scene demo.
    Read under the object's first-frames centroid, since a plane a fraction of a degree off level
    is centimetres off at the object when read at the frame's origin, metres away."""
    at = [object_centroid(P if f is None else P[:, f], V if f is None else V[:, f], centroid_frames)[0]
          for P, V, f in clouds]
    return table_height(segments[0], at[0]), table_height(segments[1], at[1])


def scene_object_pixels(scene_ingest, scene_segment, prompt: int | None, stride: int = 2):
    """Every measured pixel (every ``stride``-th) of the in-scene object (the ``prompt``-th mask;
    None: all prompts) at the segment stage's frame, lifted to the robot base frame (m): (K, 3),
    or None without the in-scene RGB-D depth and masks. Far denser than the tracked points, whose
    sparse sample cuts the corners off the object's outline."""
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


def press_points(demos, fit, scene_id: str, notes: list, *, radius_m: float):
    """(the wild demo's press (3,), its frame; the in-scene demo's (3,), base) from ``demos`` (their
    arrays: fingertips, object_points, object_visible) and the anchor masks ``fit``
    (:func:`aina_pipe.robot.retarget.press_point`), or None, noted, when either demo touches nothing."""
    from aina_pipe.robot.retarget import press_point

    found = [press_point(d["fingertips"], d["object_points"][:, m], d["object_visible"][:, m], radius_m=radius_m)
             for d, m in zip(demos, fit)]
    missing = [who for who, p in zip(("its", f"{scene_id}'s"), found) if p is None]
    if missing:
        notes.append(f"no press found in {' and '.join(missing)} fingertips: the object fit does not weigh it")
        return None
    return found[0], found[1]


def choose_object_fit(object_fit: str, heights, scene_ingest, scene_segment, prompt: int | None, notes: list):
    """(object fit, in-scene hull points or None): the ``hull`` fit needs both support planes (else
    ``yaw_xy``) and builds the hull from the in-scene object's measured pixels when there are depth
    and masks (else from its tracked points, None here); ``notes`` gets what was substituted."""
    if object_fit != "hull":
        return object_fit, None
    if heights[0] is None or heights[1] is None:
        notes.append("no support plane on one side: object_fit yaw_xy instead of hull")
        return "yaw_xy", None
    hull_points = scene_object_pixels(scene_ingest, scene_segment, prompt)
    if hull_points is None:
        notes.append("the object hull is built from the in-scene demo's tracked points "
                     "(no in-scene depth and masks)")
    return object_fit, hull_points


def plane_doubts(segments: dict, max_tilt_deg: float) -> list[str]:
    """A doubt per support plane (``segments``: whose → segment entry) more than ``max_tilt_deg``
    off level: probably not the table, so the heights taken from it are off."""
    doubts = []
    for who, seg in segments.items():
        tilt = plane_tilt_deg(seg)
        if tilt is not None and tilt > max_tilt_deg:
            doubts.append(f"{who} support plane is {tilt:.1f}° off level (> {max_tilt_deg:g}°): "
                          "probably not the table, so the heights are off")
    return doubts


def with_table_height(T_base_world: np.ndarray, height_from: str, heights, notes: list) -> np.ndarray:
    """A copy of the alignment whose z offset matches the tables' heights (``height_from:
    support_plane``: the objects stand on a table in both demos, while each demo sees the object's
    surface from its own side) or keeps the object centroids' (``centroid``, AINA's)."""
    T = T_base_world.copy()
    if height_from == "support_plane":
        if heights[0] is None or heights[1] is None:
            notes.append("no support plane on one side: height from the object centroids")
        else:
            T[2, 3] = heights[1] - heights[0]
    elif height_from != "centroid":
        raise ValueError(f"align.height_from must be 'support_plane' or 'centroid', got {height_from!r}")
    return T


def hand_frame_notes(a: Alignment) -> list[str]:
    """Notes on the frames the hands were first seen at, when not the first."""
    notes = []
    if a.wild_hand_frame > 0:
        notes.append(f"hand first tracked at frame {a.wild_hand_frame}: the rotation uses that frame")
    if a.scene_hand_frame > 0:
        notes.append(f"in-scene hand first triangulated at frame {a.scene_hand_frame}")
    return notes


def fixed_head_transform(ingest, head_in_base_m) -> np.ndarray:
    """(4, 4) robot_base <- world without alignment: the first valid head pose of the ingest entry
    put at ``head_in_base_m`` looking along +x (along the two front cameras' mean optical axis)."""
    T_wd = np.asarray(ingest["T_world_device"], dtype=np.float64)
    pose_ok = np.asarray(ingest["pose_valid"], bool) if "pose_valid" in ingest else np.ones(len(T_wd), bool)
    first_pose = int(np.flatnonzero(pose_ok)[0]) if pose_ok.any() else 0
    z = [np.asarray(ingest.attrs[c]["T_device_camera"], float)[:3, 2] for c in ("calib_left", "calib_right")]
    return head_frame_to_workspace(T_wd[first_pose], z[0] + z[1], np.asarray(head_in_base_m, float))
