"""Readers for the simulator's recording folders (aina_pipe.sim.recording): the same
canonical arrays the real-Aria reader gives, read back from the files' own formats
(PNG streams, calibration.json, MPS-format CSVs read by projectaria_tools).

- in the wild (`format: aina-sim-aria/1`): front SLAM pair, device poses from
  mps/slam/closed_loop_trajectory.csv (its world turned z up by its gravity columns),
  right-hand landmarks (device frame) from mps/hand_tracking/hand_tracking_results.csv, both
  matched to the frame times.
- in scene (`format: aina-sim-rgbd/…`): per camera RGB + depth (16-bit mm PNG, 0 =
  invalid) with K and T_base_camera, and the per-view 2D hand keypoints of hands2d.csv.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from aina_pipe.sources.errors import RecordingError
from aina_pipe.sources.gravity import level_world


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise RecordingError(path.parent, f"{path.name} is missing") from None
    except ValueError as exc:
        raise RecordingError(path.parent, f"{path.name} is not valid JSON ({exc})") from None


def read_frames_csv(folder: Path) -> tuple[np.ndarray, list[dict]]:
    path = folder / "frames.csv"
    try:
        rows = list(csv.DictReader(path.open()))
    except FileNotFoundError:
        raise RecordingError(folder, "frames.csv is missing") from None
    if not rows:
        raise RecordingError(folder, "frames.csv lists no frames")
    ts = np.array([int(r["timestamp_ns"]) for r in rows], dtype=np.int64)
    d = np.diff(ts)
    if np.any(d <= 0):
        raise RecordingError(folder, "frames.csv timestamps are not strictly increasing")
    if d.size >= 2 and d.max() > 1.5 * np.median(d):
        k = int(np.argmax(d))
        raise RecordingError(folder, f"frames.csv has a gap of {d[k] / 1e6:.0f} ms after frame {rows[k]['frame']} "
                                     f"(frames every {np.median(d) / 1e6:.0f} ms): frames are missing")
    return ts, rows


def read_png(folder: Path, rel: str, flags: int) -> np.ndarray:
    import cv2

    img = cv2.imread(str(folder / rel), flags)
    if img is None:
        raise RecordingError(folder, f"image {rel} is missing or unreadable")
    return img


def _match(ts_frames: np.ndarray, ts_rows: np.ndarray, folder: Path, what: str) -> np.ndarray:
    """Row index per frame (exact timestamps), -1 where the CSV has no row for it."""
    order = np.argsort(ts_rows)
    pos = np.searchsorted(ts_rows[order], ts_frames)
    pos = np.clip(pos, 0, len(order) - 1)
    idx = order[pos]
    idx[ts_rows[idx] != ts_frames] = -1
    if len(ts_rows) and (idx < 0).all():
        raise RecordingError(folder, f"{what} has no row at any frame time")
    return idx


def read_sim_wild(folder: str | Path) -> dict:
    """Arrays + attrs of a simulated in-the-wild recording (see module docstring)."""
    from aina_pipe.sources.aria import (RGB_LABEL, camera_calibration_from_dict, read_mps_hand_tracking,
                                        read_mps_trajectory)

    folder = Path(folder)
    calib = _read_json(folder / "calibration.json")
    ts, rows = read_frames_csv(folder)
    left_label, right_label = "slam-front-left", "slam-front-right"
    for label in (left_label, right_label):
        if label not in calib.get("cameras", {}):
            raise RecordingError(folder, f"calibration.json has no camera {label!r}")
    left = camera_calibration_from_dict(calib["cameras"][left_label])
    right = camera_calibration_from_dict(calib["cameras"][right_label])
    traj = read_mps_trajectory(folder / "mps" / "slam" / "closed_loop_trajectory.csv")
    leveling = level_world(traj.gravity_world, traj.csv_path)
    pose_idx = _match(ts, traj.timestamps_ns, folder, "closed_loop_trajectory.csv")
    T_world_device = np.full((len(ts), 4, 4), np.nan)
    T_world_device[pose_idx >= 0] = leveling.apply(traj.T_world_device)[pose_idx[pose_idx >= 0]]
    hands = read_mps_hand_tracking(folder / "mps" / "hand_tracking" / "hand_tracking_results.csv")
    hand_idx = _match(ts, hands.timestamps_ns, folder, "hand_tracking_results.csv")
    landmarks = np.full((len(ts), 21, 3), np.nan)
    valid = np.zeros(len(ts), dtype=bool)
    ok = hand_idx >= 0
    landmarks[ok] = hands.right_landmarks_device[hand_idx[ok]]
    valid[ok] = hands.right_valid[hand_idx[ok]]
    T_left_right = np.linalg.inv(left.T_device_camera) @ right.T_device_camera
    rgb = camera_calibration_from_dict(calib["cameras"][RGB_LABEL]) if RGB_LABEL in calib["cameras"] \
        and RGB_LABEL in rows[0] else None
    return {
        "calib_rgb": rgb, "rgb_label": RGB_LABEL if rgb is not None else None,
        "timestamps_ns": ts, "rows": rows, "left_label": left_label, "right_label": right_label,
        "calib_left": left, "calib_right": right,
        "T_world_device": T_world_device, "pose_valid": pose_idx >= 0,
        "hand_landmarks": landmarks, "hand_valid": valid, "warnings": leveling.warnings,
        "attrs": {"source": "sim_wild", "device": calib.get("device"), "baseline_m": float(np.linalg.norm(T_left_right[:3, 3])),
                  "calib_left": left.to_dict(), "calib_right": right.to_dict(),
                  **({"calib_rgb": rgb.to_dict()} if rgb is not None else {}),
                  "recording": _read_json(folder / "recording.json"), "gravity": leveling.attrs()},
    }


def read_hands2d_csv(folder: Path, frame_of: dict[int, int], names: list[str], n: int) -> tuple[np.ndarray, np.ndarray]:
    """``hands2d.csv`` (``frame,timestamp_ns,camera,score,u_0,v_0,...,u_20,v_20``; one row per frame and
    camera, NaN = keypoint not found) -> keypoints (n, V, 21, 2) px and scores (n, V) in ``names``
    order; ``frame_of`` maps the csv's frame numbers to output rows (others are skipped)."""
    kp = np.full((n, len(names), 21, 2), np.nan)
    score = np.zeros((n, len(names)))
    try:
        for r in csv.DictReader((folder / "hands2d.csv").open()):
            f = frame_of.get(int(r["frame"]))
            if f is None:
                continue
            v = names.index(r["camera"])
            kp[f, v] = np.array([[float(r[f"u_{j}"]), float(r[f"v_{j}"])] for j in range(21)])
            score[f, v] = float(r["score"])
    except FileNotFoundError:
        raise RecordingError(folder, "hands2d.csv is missing") from None
    except (KeyError, ValueError) as exc:
        raise RecordingError(folder, f"hands2d.csv is malformed ({exc})") from None
    return kp, score


def read_sim_scene(folder: str | Path) -> dict:
    """Arrays + attrs of a simulated in-scene RGB-D recording (see module docstring)."""
    folder = Path(folder)
    calib = _read_json(folder / "calibration.json")
    cams = calib.get("cameras") or {}
    if not cams:
        raise RecordingError(folder, "calibration.json lists no cameras")
    ts, rows = read_frames_csv(folder)
    names = sorted(cams)
    kp, score = read_hands2d_csv(folder, {int(r["frame"]): i for i, r in enumerate(rows)}, names, len(ts))
    return {"timestamps_ns": ts, "rows": rows, "cameras": names,
            "K": {n: np.asarray(cams[n]["K"], dtype=np.float64) for n in names},
            "T_base_camera": {n: np.asarray(cams[n]["T_base_camera"], dtype=np.float64) for n in names},
            "hands2d": kp, "hands2d_score": score,
            "attrs": {"source": "sim_scene", "recording": _read_json(folder / "recording.json")}}
