"""ingest: a recording's raw streams as cached arrays (source stage).

Aria recordings (`kind: aria_vrs`): the front SLAM stereo pair resampled to
`rate_hz` on the device clock, the RGB camera at the nearest times (downscaled by `rgb_scale`,
its calibration rescaled alike; 0 skips it), device poses (on-device VIO or MPS) and the right
hand's 21 landmarks: ``hands=mps`` — MPS hand tracking, else the on-device hand tracking;
``stereo_mediapipe`` — MediaPipe on both front SLAM images, triangulated with the stereo calibration
(aina_pipe.perception.stereo_hands; no MPS needed); ``auto`` — ``mps`` when the recording has hand
tracking, else ``stereo_mediapipe`` (when MediaPipe is installed). RGB-D folders (`rgbd_folder`,
aina_pipe.sources.rgbd): per camera colour, depth (m) and calibration, in the schema of a
simulated in-scene recording. Simulated recordings
(`sim_wild`, `sim_scene`) are read from the folder the `simulate` stage made, in
the same schema (in-scene: RGB-D per camera in the robot base frame). Images are
streamed frame by frame so a long recording never sits in memory.

Poses are in a z-up world: a trajectory's world is turned by its own gravity (attrs
``gravity``). What ingest assumed (no gravity, no trajectory) is in attrs ``warnings``, what it
left out (frames, by ``rate_hz``; attrs ``frame_rate``) in ``notes``; both go to the job log too.
"""
from __future__ import annotations

from pathlib import Path


HANDS = ("auto", "mps", "stereo_mediapipe")


def ingest(recording, simulate, out, *, rate_hz: float, max_frames: int | None, rgb_scale: float, hands: str):
    kind = recording.get("kind")
    if hands not in HANDS:
        raise ValueError(f"recording {recording['id']}: unknown ingest.hands={hands!r} (available: {', '.join(HANDS)})")
    if kind == "aria_vrs":
        _ingest_aria(recording, out, rate_hz=rate_hz, max_frames=max_frames, rgb_scale=rgb_scale, hands=hands)
    elif kind == "sim_wild":
        _ingest_sim_wild(simulate.files("recording"), out, recording["id"], hands=hands)
    elif kind == "sim_scene":
        _ingest_sim_scene(simulate.files("recording"), out)
    elif kind == "rgbd_folder":
        _ingest_rgbd(Path(recording["path"]), out, rate_hz=rate_hz, max_frames=max_frames)
    else:
        raise ValueError(f"recording {recording['id']}: unknown kind {kind!r} "
                         "(ingest reads: aria_vrs, rgbd_folder, sim_wild, sim_scene)")


def _ingest_sim_wild(folder, out, rid: str, *, hands: str) -> None:
    """A simulated Aria folder: the same arrays as a real recording (frames at the simulator's rate)."""
    import cv2
    import numpy as np

    from aina_pipe.sources.simulated import read_png, read_sim_wild

    rec = read_sim_wild(folder)
    T = len(rec["timestamps_ns"])
    streams = [out.stream(side, (T, calib.height, calib.width), np.uint8, frame=label, units="intensity")
               for side, label, calib in (("slam_left", rec["left_label"], rec["calib_left"]),
                                          ("slam_right", rec["right_label"], rec["calib_right"]))]
    pairs = ((read_png(folder, row[rec["left_label"]], cv2.IMREAD_GRAYSCALE),
              read_png(folder, row[rec["right_label"]], cv2.IMREAD_GRAYSCALE)) for row in rec["rows"])
    stereo = _hands_from_images(hands, True, _streamed(pairs, *streams), rec["calib_left"], rec["calib_right"])
    if rec["calib_rgb"] is not None:
        c = rec["calib_rgb"]
        rgb = out.stream("rgb", (T, c.height, c.width, 3), np.uint8, frame=rec["rgb_label"], units="rgb")
        for row in rec["rows"]:
            rgb.append(read_png(folder, row[rec["rgb_label"]], cv2.IMREAD_COLOR)[..., ::-1])
    out.write("timestamps_ns", rec["timestamps_ns"], units="ns", clock="device")
    out.write("T_world_device", rec["T_world_device"], frame="world<-device", units="m", source="mps")
    out.write("pose_valid", rec["pose_valid"])
    if stereo is not None:
        _write_stereo_hands(out, stereo)
    else:
        out.write("hand_landmarks", rec["hand_landmarks"], frame="device", units="m", hand="right", order="aria-21",
                  source="mps")
        out.write("hand_valid", rec["hand_valid"])
    out.set_attrs(**rec["attrs"], cameras=[rec["left_label"], rec["right_label"]], units="m",
                  hand_source="stereo_mediapipe" if stereo is not None else "mps", **_report(rid, rec["warnings"], []))


def _ingest_sim_scene(folder, out) -> None:
    """A simulated in-scene RGB-D folder: per camera RGB, depth (m, NaN invalid), K, T_base_camera."""
    import cv2
    import numpy as np

    from aina_pipe.sources.simulated import read_png, read_sim_scene

    rec = read_sim_scene(folder)
    T = len(rec["timestamps_ns"])
    for cam in rec["cameras"]:
        first = read_png(folder, rec["rows"][0][f"{cam}_rgb"], cv2.IMREAD_COLOR)
        h, w = first.shape[:2]
        rgb = out.stream(f"rgb_{cam}", (T, h, w, 3), np.uint8, frame=cam, units="rgb")
        depth = out.stream(f"depth_{cam}", (T, h, w), np.float32, frame=cam, units="m", invalid="nan")
        for row in rec["rows"]:
            rgb.append(read_png(folder, row[f"{cam}_rgb"], cv2.IMREAD_COLOR)[..., ::-1])
            d = read_png(folder, row[f"{cam}_depth"], cv2.IMREAD_UNCHANGED).astype(np.float32) * 1e-3
            d[d == 0] = np.nan
            depth.append(d)
        out.write(f"K_{cam}", rec["K"][cam], frame=cam, units="px")
        out.write(f"T_base_{cam}", rec["T_base_camera"][cam], frame=f"robot_base<-{cam}", units="m")
    out.write("timestamps_ns", rec["timestamps_ns"], units="ns")
    out.write("hands2d", rec["hands2d"], frame="image", units="px", cameras=rec["cameras"], order="aria-21",
              missing="nan")
    out.write("hands2d_score", rec["hands2d_score"], cameras=rec["cameras"])
    out.set_attrs(**rec["attrs"], cameras=rec["cameras"], frame="robot_base")


def _ingest_rgbd(folder: Path, out, *, rate_hz: float, max_frames: int | None) -> None:
    """A real in-scene RGB-D folder (aina_pipe.sources.rgbd, docs/rgbd-recordings.md): the arrays of
    a simulated in-scene recording, frames at ``rate_hz`` (or every frame of a slower recording)."""
    import numpy as np

    from aina_pipe.sources.rgbd import read_color, read_depth, read_rgbd_recording

    rec = read_rgbd_recording(folder, rate_hz=rate_hz, max_frames=max_frames)
    T = len(rec["timestamps_ns"])
    for cam in rec["cameras"]:
        w, h = rec["size"][cam]
        rgb = out.stream(f"rgb_{cam}", (T, h, w, 3), np.uint8, frame=cam, units="rgb")
        depth = out.stream(f"depth_{cam}", (T, h, w), np.float32, frame=cam, units="m", invalid="nan")
        for k in range(T):
            rgb.append(read_color(rec, folder, cam, k))
            depth.append(read_depth(rec, folder, cam, k))
        out.write(f"K_{cam}", rec["K"][cam], frame=cam, units="px")
        out.write(f"T_base_{cam}", rec["T_base_camera"][cam], frame=f"robot_base<-{cam}", units="m")
    out.write("timestamps_ns", rec["timestamps_ns"], units="ns", clock=f"camera {rec['cameras'][0]}")
    out.write("frame_offsets_ns", rec["offsets_ns"], units="ns", columns=rec["cameras"],
              note="each camera's frame time minus the frame time")
    if rec["hands2d"] is not None:
        kp, score = rec["hands2d"]
        out.write("hands2d", kp, frame="image", units="px", cameras=rec["cameras"], order="aria-21", missing="nan")
        out.write("hands2d_score", score, cameras=rec["cameras"])
    out.set_attrs(**rec["attrs"], cameras=rec["cameras"], frame="robot_base", rate_hz=rate_hz)


def _ingest_aria(recording, out, *, rate_hz: float, max_frames: int | None, rgb_scale: float, hands: str) -> None:
    import numpy as np

    from aina_pipe.sources.aria import iter_aria_stereo_frames, read_aria_recording, read_aria_rgb

    mps = recording.get("mps_dir")
    rec = read_aria_recording(recording["path"], rate_hz=rate_hz, max_frames=max_frames, load_images=False,
                              mps_dir=Path(mps) if mps else None)
    T = len(rec)
    h, w = rec.calib_left.height, rec.calib_left.width
    left = out.stream("slam_left", (T, h, w), np.uint8, frame=rec.left_label, units="intensity")
    right = out.stream("slam_right", (T, rec.calib_right.height, rec.calib_right.width), np.uint8,
                       frame=rec.right_label, units="intensity")
    pairs = ((img_l, img_r) for _, img_l, img_r in iter_aria_stereo_frames(
        recording["path"], rec.left_frame_indices, rec.right_frame_indices, left_label=rec.left_label,
        right_label=rec.right_label, check_integrity=False))
    stereo = _hands_from_images(hands, rec.right_hand_landmarks_device is not None, _streamed(pairs, left, right),
                                rec.calib_left, rec.calib_right)
    extra = {}
    found = read_aria_rgb(recording["path"], rec.timestamps_ns, scale=rgb_scale) if rgb_scale > 0 else None
    if found is not None:
        calib, offsets, frames = found
        rgb = out.stream("rgb", (T, calib.height, calib.width, 3), np.uint8, frame=calib.label, units="rgb")
        for _, img in frames:
            rgb.append(img)
        out.write("rgb_offsets_ns", offsets, units="ns", note="RGB capture time minus the frame time")
        extra = {"calib_rgb": calib.to_dict(), "max_abs_rgb_offset_ns": int(np.abs(offsets).max())}
    out.write("timestamps_ns", rec.timestamps_ns, units="ns", clock="device")
    out.write("frame_offsets_ns", np.stack([rec.left_offsets_ns, rec.right_offsets_ns], axis=1), units="ns",
              columns=["left", "right"])
    if rec.T_world_device is not None:
        out.write("T_world_device", rec.T_world_device, frame="world<-device", units="m",
                  source=rec.trajectory_source, world=rec.trajectory_frame)
        out.write("pose_valid", rec.pose_valid)
    warnings = list(rec.warnings)
    if rec.trajectory_missing_reason:
        warnings.append(f"{recording['path']}: no trajectory ({rec.trajectory_missing_reason}): segment and the "
                        "stages after it need camera poses")
    if stereo is not None and "landmarks" in stereo:
        _write_stereo_hands(out, stereo)
        rec.hand_source, rec.hand_missing_reason = "stereo_mediapipe", None
        if not stereo["valid"].any():
            seen = (stereo["score"] > 0).sum(axis=0)
            rec.hand_missing_reason = (f"MediaPipe saw the right hand in {seen[0]} left and {seen[1]} right SLAM "
                                       f"frames of {len(stereo['valid'])}, in both in none it could triangulate")
    elif rec.right_hand_landmarks_device is not None:
        out.write("hand_landmarks", rec.right_hand_landmarks_device, frame="device", units="m", hand="right",
                  order="aria-21", source=rec.hand_source)
        out.write("hand_valid", rec.right_hand_valid)
    elif stereo is not None:
        rec.hand_missing_reason += f"; {stereo['missing']}"
    out.set_attrs(**rec.attrs(), **extra, **_report(recording["id"], warnings, _rate_notes(rec.frame_rate, rate_hz)))


def _rate_notes(rate: dict, rate_hz: float | None) -> list[str]:
    """A note when ``rate_hz`` keeps fewer frames than the cameras recorded."""
    if not rate["stride"] or rate["stride"] < 1.05:
        return []
    return [f"kept {rate['kept_rate_hz']:g} Hz of the cameras' {rate['source_rate_hz']:.3g} Hz, 1 frame in "
            f"{rate['stride']:.3g} (ingest.rate_hz={rate_hz:g}; null keeps every frame)"]


def _report(rid: str, warnings: list[str], notes: list[str]) -> dict:
    """Print what ingest assumed (warnings) or left out (notes) to the job log, and return them as
    entry attrs: the run summary repeats ``warnings``, `aina show` both."""
    for w in warnings:
        print(f"ingest {rid}: warning: {w}", flush=True)
    for n in notes:
        print(f"ingest {rid}: {n}", flush=True)
    return {k: v for k, v in (("warnings", warnings), ("notes", notes)) if v}


def _streamed(pairs, left, right):
    """The (left, right) images of ``pairs``, each appended to its stream as it passes."""
    for img_l, img_r in pairs:
        left.append(img_l)
        right.append(img_r)
        yield img_l, img_r


def _hands_from_images(hands: str, tracked: bool, pairs, calib_left, calib_right) -> dict | None:
    """MediaPipe's stereo hands when ``hands`` asks for them (``auto``: only without tracked
    hands); None when the tracked hands are used. Every pair is read either way. ``auto``
    without MediaPipe gives {"missing": why} instead of failing."""
    from aina_pipe.perception.backends import BackendUnavailable
    from aina_pipe.perception.stereo_hands import stereo_mediapipe_hands

    if hands == "mps" or (hands == "auto" and tracked):
        for _ in pairs:
            pass
        return None
    try:
        return stereo_mediapipe_hands(pairs, calib_left, calib_right, setting=f"ingest.hands={hands}")
    except BackendUnavailable as exc:
        if hands != "auto":
            raise
        for _ in pairs:
            pass
        return {"missing": f"no hands from the SLAM images either: {exc}"}


def _write_stereo_hands(out, stereo: dict) -> None:
    import numpy as np

    out.write("hand_landmarks", stereo["landmarks"], frame="device", units="m", hand="right", order="aria-21",
              source="stereo_mediapipe", missing="nan")
    out.write("hand_valid", stereo["valid"])
    out.write("hand_keypoints_slam", stereo["keypoints"], frame="image", units="px", cameras=["left", "right"],
              order="aria-21", missing="nan", note="MediaPipe's 2D landmarks in each front SLAM image")
    out.write("hand_score_slam", stereo["score"], cameras=["left", "right"])
    out.write("hand_reprojection_px", stereo["reprojection_px"].astype(np.float32), units="px")
    out.set_attrs(mediapipe_version=stereo["mediapipe_version"], stereo_hand_frames=int(stereo["valid"].sum()))


def visualize(rec, entry, simulate=None):
    """Images per frame (SLAM pair, or each RGB-D view), the device trajectory and the right
    hand's skeleton in the world frame, and — for simulated recordings — the ground-truth
    object point clouds."""
    import numpy as np
    import rerun as rr

    from aina_pipe.world.hand_topology import BONES

    base = "ingest"
    images = [n for n in entry.keys() if n.startswith(("slam_", "rgb_"))]
    poses = np.asarray(entry["T_world_device"]) if "T_world_device" in entry else None
    hands = np.asarray(entry["hand_landmarks"]) if "hand_landmarks" in entry else None
    gt = None
    if simulate is not None and "recording" in simulate.manifest.get("file_dirs", []):
        import zarr

        gt = zarr.open_group(str(simulate.files("recording") / "gt.zarr"), mode="r")
    written = {f"{base}/{n}" for n in images}
    for t, ts in enumerate(np.asarray(entry["timestamps_ns"])):
        rec.set_time("frame", sequence=t)
        rec.set_time("device_time", duration=float(ts) * 1e-9)
        for n in images:
            rec.log(f"{base}/{n}", rr.Image(np.asarray(entry[n][t])))
        if poses is not None and np.isfinite(poses[t]).all():
            rec.log(f"{base}/world/device", rr.Transform3D(translation=poses[t][:3, 3], mat3x3=poses[t][:3, :3]))
            written.add(f"{base}/world/device")
            if hands is not None and np.isfinite(hands[t]).all():
                rec.log(f"{base}/world/device/right_hand", rr.Points3D(hands[t], radii=0.004))
                rec.log(f"{base}/world/device/right_hand/bones",
                        rr.LineStrips3D([hands[t][[a, b]] for a, b in BONES]))
                written |= {f"{base}/world/device/right_hand", f"{base}/world/device/right_hand/bones"}
        if gt is not None:
            pts = np.asarray(gt["object_points"][t])
            rec.log(f"{base}/world/gt_object_points", rr.Points3D(pts, radii=0.002))
            written.add(f"{base}/world/gt_object_points")
    if poses is not None:
        valid = np.isfinite(poses[:, :3, 3]).all(axis=1)
        rec.log(f"{base}/world/trajectory", rr.LineStrips3D([poses[valid, :3, 3]]), static=True)
        written.add(f"{base}/world/trajectory")
    return sorted(written)
