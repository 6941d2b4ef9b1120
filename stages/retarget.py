"""retarget: the person's fingertips mapped onto the Ability Hand (per recording).

From the unprojected hand landmarks: wrist poses (aina_pipe.robot.retarget.wrist_frames), the
fingers that touch the object (fingertips within ``contact_radius_m`` of visible object points on
``min_contact_frames`` frames; when none does, those nearer than the widest gap between the fingers'
closest approaches: a drawer's handle is hidden from the in-scene cameras), the task's contact style
(a ``hook`` hooks with ``hook_fingers``) and robot-hand pitch offset (per task name:
aina_pipe.robot.retarget.TASK_HAND, measured; ``contact_style`` / ``pitch_offset_deg`` {task: value}
override it, e.g. ``+retarget.pitch_offset_deg.toaster=45``), then per frame the robot hand pose and
joints whose fingertips the robot can reach exactly (aina_pipe.robot.retarget.retarget_fingertips).
The training set uses these fingertips by default (``augment.fingertips=robot``; ``human`` = AINA,
the person's fingertips as they are). For the tasks in ``fill_palm`` a palm landmark a frame lacks
is put where the rigid palm of the nearest complete frame says
(:func:`aina_pipe.robot.retarget.fill_palm`), so one occluded MCP joint does not cost the wrist
pose.

Outputs, in the unproject stage's frame (``world`` in the wild, ``robot_base`` in scene), m:
fingertips (T, 5, 3) the robot's, fingertips_valid (T,), T_frame_hand (T, 4, 4) robot hand-base
poses, hand_joints (T, 6) rad (index..pinky MCP, thumb rotator, flexor).  Attrs: contact fingers
and per-finger contact frame counts, the contact map {robot finger: human finger}, style, pitch,
and per finger the median distance between the robot's fingertip and the person's (how far
retargeting moved it; a mapped finger moves by the others' average misfit only).
"""
from __future__ import annotations

def retarget(recording, task, unproject, out, *, contact_style: dict | None, pitch_offset_deg: dict | None,
             contact_radius_m: float, min_contact_frames: int, hook_fingers: list, fill_palm: tuple | list):
    import numpy as np

    from aina_pipe.robot.model import FINGERTIP_NAMES as FINGERS
    from aina_pipe.robot.retarget import (CONTACT_STYLES, TASK_HAND, WRIST_LANDMARKS, TaskHand, contact_fingers,
                                          contact_map, fill_palm as fill_palm_landmarks, finger_distances,
                                          retarget_fingertips, task_contact_style, tucked_fingers, wrist_frames)

    rid, name = recording["id"], task["name"]
    hand = TASK_HAND.get(name, TaskHand("fingers", 0.0))
    style = task_contact_style(name, contact_style)
    if style not in CONTACT_STYLES:
        raise ValueError(f"recording {rid}: retarget.contact_style for task {name!r} must be one of "
                         f"{CONTACT_STYLES}, got {style!r}")
    pitch_deg = float((pitch_offset_deg or {}).get(name, hand.pitch_offset_deg))
    L = np.asarray(unproject["hand_landmarks"], np.float64)
    if name in (fill_palm or ()):
        L = fill_palm_landmarks(L)
    F = np.asarray(unproject["fingertips"], np.float64)
    ok = (np.asarray(unproject["fingertips_valid"], bool) & np.isfinite(F).all(axis=(1, 2))
          & np.isfinite(L[:, list(WRIST_LANDMARKS)]).all(axis=(1, 2)))
    if not ok.any():
        raise ValueError(f"recording {rid}: no frame has the fingertips and the wrist, index, middle and pinky "
                         f"MCP landmarks (the wrist pose); nothing to retarget")
    O = np.asarray(unproject["object_points"], np.float64)
    V = np.asarray(unproject["object_visible"], bool)
    F_ok = np.where(ok[:, None, None], F, np.nan)
    distances = finger_distances(F_ok, O, V)
    contacts = distances <= contact_radius_m
    fingers = contact_fingers(contacts, min_contact_frames, distances)
    cmap = contact_map(style, fingers, F_ok, contacts.any(axis=1) & ok, hook_fingers=hook_fingers)
    T_wrist = wrist_frames(np.where(ok[:, None, None], L, np.nan))
    tucked = tucked_fingers(style, cmap)
    R, T_hand, q_hand, valid = retarget_fingertips(F_ok, T_wrist, cmap, pitch_offset=np.radians(pitch_deg),
                                                   tucked=tucked)
    moved = np.linalg.norm(R[valid] - F[valid], axis=-1)  # (V, 5) robot vs person, same finger
    frame = unproject.attrs.get("frame", "world")
    out.write("fingertips", R.astype(np.float32), frame=frame, units="m", order=list(FINGERS), hand="Ability Hand")
    out.write("fingertips_valid", valid)
    out.write("T_frame_hand", T_hand, frame=f"{frame} <- robot hand base", units="m")
    out.write("hand_joints", q_hand.astype(np.float32), units="rad",
              order=["index_mcp", "middle_mcp", "ring_mcp", "pinky_mcp", "thumb_rotator", "thumb_flexor"])
    out.set_attrs(frame=frame, units="m", contact_style=style, pitch_offset_deg=pitch_deg,
                  contact_fingers=[FINGERS[i] for i in fingers], contact_frames=contacts.sum(axis=0).tolist(),
                  contact_map={FINGERS[r]: FINGERS[h] for r, h in cmap.items()},
                  tucked_fingers=[FINGERS[i] for i in tucked],
                  moved_median_m=np.median(moved, axis=0).round(4).tolist() if moved.size else None,
                  frames_valid=int(valid.sum()), frames=int(len(valid)))


def visualize(rec, entry, unproject=None):
    """Human fingertips (blue) and the robot's (orange) per frame, with the robot hand-base axes,
    in the recording's 3D frame."""
    import numpy as np
    import rerun as rr

    from aina_pipe.robot.model import FINGERTIP_NAMES

    R, T = np.asarray(entry["fingertips"]), np.asarray(entry["T_frame_hand"])
    H = np.asarray(unproject["fingertips"]) if unproject is not None else None
    for t in range(len(R)):
        rec.set_time("frame", sequence=t)
        if np.isfinite(R[t]).all():
            rec.log("world/robot_fingertips", rr.Points3D(R[t], colors=[[255, 140, 0]], radii=0.008,
                                                          labels=list(FINGERTIP_NAMES)))
            rec.log("world/robot_hand", rr.Transform3D(translation=T[t, :3, 3], mat3x3=T[t, :3, :3], axis_length=0.05))
        if H is not None and np.isfinite(H[t]).all():
            rec.log("world/human_fingertips", rr.Points3D(H[t], colors=[[0, 160, 255]], radii=0.006))
    return ["world/robot_fingertips", "world/robot_hand", "world/human_fingertips"]
