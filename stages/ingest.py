"""ingest: a recording's raw streams as cached arrays (source stage).

Aria recordings (`kind: aria_vrs`): the front SLAM stereo pair resampled to
`rate_hz` on the device clock, device poses (on-device VIO or MPS) and the right
hand's 21 landmarks (on-device hand tracking or MPS). Images are streamed frame
by frame so a long recording never sits in memory.
"""
from __future__ import annotations

from pathlib import Path


def ingest(recording, out, *, rate_hz: float = 10.0, max_frames: int | None = None):
    kind = recording.get("kind")
    if kind != "aria_vrs":
        raise ValueError(f"recording {recording['id']}: unknown kind {kind!r} (ingest reads: aria_vrs)")
    _ingest_aria(recording, out, rate_hz=rate_hz, max_frames=max_frames)


def _ingest_aria(recording, out, *, rate_hz: float, max_frames: int | None) -> None:
    import numpy as np

    from aina_pipe.sources.aria import iter_aria_stereo_frames, read_aria_recording

    mps = recording.get("mps_dir")
    rec = read_aria_recording(recording["path"], rate_hz=rate_hz, max_frames=max_frames, load_images=False,
                              mps_dir=Path(mps) if mps else None)
    T = len(rec)
    h, w = rec.calib_left.height, rec.calib_left.width
    left = out.stream("slam_left", (T, h, w), np.uint8, frame=rec.left_label, units="intensity")
    right = out.stream("slam_right", (T, rec.calib_right.height, rec.calib_right.width), np.uint8,
                       frame=rec.right_label, units="intensity")
    for _, img_l, img_r in iter_aria_stereo_frames(recording["path"], rec.left_frame_indices, rec.right_frame_indices,
                                                   left_label=rec.left_label, right_label=rec.right_label,
                                                   check_integrity=False):
        left.append(img_l)
        right.append(img_r)
    out.write("timestamps_ns", rec.timestamps_ns, units="ns", clock="device")
    out.write("frame_offsets_ns", np.stack([rec.left_offsets_ns, rec.right_offsets_ns], axis=1), units="ns",
              columns=["left", "right"])
    if rec.T_world_device is not None:
        out.write("T_world_device", rec.T_world_device, frame="world<-device", units="m",
                  source=rec.trajectory_source, world=rec.trajectory_frame)
        out.write("pose_valid", rec.pose_valid)
    if rec.right_hand_landmarks_device is not None:
        out.write("hand_landmarks", rec.right_hand_landmarks_device, frame="device", units="m", hand="right",
                  order="aria-21", source=rec.hand_source)
        out.write("hand_valid", rec.right_hand_valid)
    out.set_attrs(**rec.attrs())


def visualize(rec, entry):
    """The stereo pair per frame, the device trajectory and the right hand in the world frame."""
    import numpy as np
    import rerun as rr

    base = "ingest"
    written = [f"{base}/slam_left", f"{base}/slam_right"]
    poses = np.asarray(entry["T_world_device"]) if "T_world_device" in entry else None
    hands = np.asarray(entry["hand_landmarks"]) if "hand_landmarks" in entry else None
    for t, ts in enumerate(np.asarray(entry["timestamps_ns"])):
        rec.set_time("frame", sequence=t)
        rec.set_time("device_time", duration=float(ts) * 1e-9)
        rec.log(f"{base}/slam_left", rr.Image(np.asarray(entry["slam_left"][t])))
        rec.log(f"{base}/slam_right", rr.Image(np.asarray(entry["slam_right"][t])))
        if poses is not None and np.isfinite(poses[t]).all():
            rec.log(f"{base}/world/device", rr.Transform3D(translation=poses[t][:3, 3], mat3x3=poses[t][:3, :3]))
            if hands is not None and np.isfinite(hands[t]).all():
                rec.log(f"{base}/world/device/right_hand", rr.Points3D(hands[t], radii=0.004))
    if poses is not None:
        valid = np.isfinite(poses[:, :3, 3]).all(axis=1)
        rec.log(f"{base}/world/trajectory", rr.LineStrips3D([poses[valid, :3, 3]]), static=True)
        written += [f"{base}/world/device", f"{base}/world/trajectory"]
    if hands is not None:
        written.append(f"{base}/world/device/right_hand")
    return written
