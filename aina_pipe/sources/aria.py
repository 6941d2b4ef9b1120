"""Readers for real Project Aria recordings (VRS files and MPS outputs): the front-SLAM stereo
pair of a recording resampled on the device clock, with its device poses and right-hand landmarks.

Everything goes through ``projectaria_tools`` (PyPI ``projectaria-tools``, tested with 2.3.0),
imported inside the functions that use it, so importing this module is cheap. This module is the
readers' public API; the parts live beside it: the VRS container check (:mod:`.vrs`), camera and
device calibrations (:mod:`.aria_calibration`), the MPS csv readers (:mod:`.mps`) and resampling
on target times (:mod:`.sampling`).

Conventions: metres, int64 nanosecond timestamps on the *device* clock, 4x4 float64 transforms
``T_a_b`` mapping points from frame b to frame a, camera frames as in OpenCV (x right, y down,
z forward; this is also Aria's camera convention). ``device`` is Aria's device frame, whose
origin is the left front SLAM camera (``slam-front-left`` on Gen 2, ``camera-slam-left`` on Gen 1).

What the Gen 2 sample (``aria_gen2_unit_test_sequence.vrs``) contains, read
with projectaria-tools 2.3.0:

- SLAM streams ``slam-front-left`` (1201-1), ``slam-front-right`` (1201-2),
  ``slam-side-left`` (1201-3), ``slam-side-right`` (1201-4): 9 frames each at
  30 Hz, 512x512 grey8 (H.265), Fisheye624 calibration with 15 parameters
  ``f, cx, cy, k0..k5, p0, p1, s0..s3`` (one focal length), valid radius 300 px.
  The two front cameras are hardware-synchronised (their capture timestamps
  differ by < 1 ms) and 0.1362 m apart, optical axes ~36.5 deg apart.
- ``handtracking`` (371-1): on-device hand tracking at 30 Hz, read with
  ``get_hand_pose_data_by_index`` as the same ``HandTrackingResult`` type MPS
  uses (21 landmarks per hand in the device frame, Aria's landmark order).
- ``vio`` (371-2, 10 Hz, ``FrontendOutput`` with ``transform_odometry_bodyimu``
  and ``transform_bodyimu_device``, float32) and ``vio_high_frequency``
  (371-3, ~800 Hz, ``OpenLoopTrajectoryPose`` with ``transform_odometry_device``,
  float64). The odometry frame is gravity aligned (``gravity_odometry`` =
  (0, 0, -9.81)), so it serves as ``world``; it is per VIO session, not the
  MPS world frame.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from .aria_calibration import (FRONT_SLAM_LABELS, AriaCameraCalibration, AriaDeviceCalibration,
                               camera_calibration_from_dict, device_calibration, find_front_slam_labels,
                               project_points, read_aria_device_calibration, read_front_slam_calibrations,
                               unproject_pixels)
from .errors import RecordingError
from .gravity import level_world
from .mps import (FINGERTIP_INDICES, HAND_LANDMARK_NAMES, PALM_CENTER_INDEX, WRIST_INDEX, MpsHandTracking,
                  MpsTrajectory, find_mps_file, hands_to_arrays, read_mps_hand_tracking, read_mps_trajectory)
from .sampling import check_overlap, nearest, sample_poses
from .vrs import check_vrs_file, image_stream, measured_rate, open_vrs, stream_labels


__all__ = [
    "FRONT_SLAM_LABELS",
    "HAND_LANDMARK_NAMES",
    "FINGERTIP_INDICES",
    "WRIST_INDEX",
    "PALM_CENTER_INDEX",
    "AriaCameraCalibration",
    "AriaDeviceCalibration",
    "AriaRecording",
    "MpsHandTracking",
    "MpsTrajectory",
    "check_vrs_file",
    "find_front_slam_labels",
    "read_aria_device_calibration",
    "read_front_slam_calibrations",
    "camera_calibration_from_dict",
    "project_points",
    "unproject_pixels",
    "read_aria_recording",
    "vrs_hand_tracking",
    "iter_aria_stereo_frames",
    "read_mps_hand_tracking",
    "read_mps_trajectory",
]

RGB_LABEL = "camera-rgb"
HAND_TRACKING_LABEL = "handtracking"
VIO_HIGH_FREQ_LABEL = "vio_high_frequency"
VIO_LABEL = "vio"


@dataclass(eq=False)
class AriaRecording:
    """Front-SLAM stereo frames of one recording, resampled on the device clock.

    Time: ``timestamps_ns`` is the target grid (start = the later of the two
    cameras' first frames, step 1/rate_hz); for every target the nearest frame
    of each camera is taken, and ``left_offsets_ns``/``right_offsets_ns`` say
    how far (capture time minus target time) the frame actually is.

    Poses and hands are sampled at the target times (poses interpolated between
    trajectory samples, hands from the nearest hand-tracking sample). Where a
    source is unavailable the arrays are None and ``*_missing_reason`` says why.
    """

    vrs_path: str
    rate_hz: float | None
    timestamps_ns: np.ndarray  # (T,) int64 target times, device clock
    left_label: str
    right_label: str
    slam_left: np.ndarray | None  # (T, H, W) uint8
    slam_right: np.ndarray | None  # (T, H, W) uint8
    left_frame_indices: np.ndarray  # (T,) int64 index into the VRS stream
    right_frame_indices: np.ndarray
    left_timestamps_ns: np.ndarray  # (T,) capture timestamps of the chosen frames
    right_timestamps_ns: np.ndarray
    left_offsets_ns: np.ndarray  # (T,) capture - target
    right_offsets_ns: np.ndarray
    native_rate_hz: dict[str, float]  # measured frame rate per stream
    device_calibration: AriaDeviceCalibration
    calib_left: AriaCameraCalibration
    calib_right: AriaCameraCalibration
    T_world_device: np.ndarray | None = None  # (T, 4, 4) float64, NaN where invalid
    pose_valid: np.ndarray | None = None  # (T,) bool
    trajectory_source: str | None = None
    trajectory_frame: str | None = None
    trajectory_missing_reason: str | None = None
    gravity: dict | None = None  # how the trajectory's world was turned z up (gravity.WorldLeveling.attrs)
    warnings: list[str] = field(default_factory=list)  # what the reader assumed, naming the file
    right_hand_landmarks_device: np.ndarray | None = None  # (T, 21, 3) float64, NaN where invalid
    right_hand_valid: np.ndarray | None = None  # (T,) bool
    right_hand_confidence: np.ndarray | None = None  # (T,) float64
    right_hand_offsets_ns: np.ndarray | None = None  # (T,) sample time - target
    hand_source: str | None = None
    hand_missing_reason: str | None = None

    def __len__(self) -> int:
        return len(self.timestamps_ns)

    @property
    def right_fingertips_device(self) -> np.ndarray | None:
        """(T, 5, 3) fingertips thumb, index, middle, ring, pinky (device frame, m)."""
        if self.right_hand_landmarks_device is None:
            return None
        return self.right_hand_landmarks_device[:, list(FINGERTIP_INDICES)]

    @property
    def frame_rate(self) -> dict[str, Any]:
        """The cameras' rate (the slower of the pair), the rate kept and the stride between them
        (1 frame kept in ``stride``), Hz."""
        source = min(self.native_rate_hz.values())
        kept = source if self.rate_hz is None else float(self.rate_hz)
        return {"source_rate_hz": source, "kept_rate_hz": kept,
                "stride": source / kept if math.isfinite(source) else None, "kept_frames": len(self)}

    def attrs(self) -> dict[str, Any]:
        """JSON-able summary for stage attrs: sources, frames, units, calibration."""
        off = np.concatenate([self.left_offsets_ns, self.right_offsets_ns])
        return {
            "source": "aria_vrs",
            "vrs_path": self.vrs_path,
            "device_version": self.device_calibration.device_version,
            "rate_hz": self.rate_hz,
            "native_rate_hz": dict(self.native_rate_hz),
            "num_frames": len(self),
            "time_units": "ns",
            "time_domain": "device",
            "cameras": [self.left_label, self.right_label],
            "max_abs_frame_offset_ns": int(np.abs(off).max()) if off.size else 0,
            "calib_left": self.calib_left.to_dict(),
            "calib_right": self.calib_right.to_dict(),
            "baseline_m": self.device_calibration.baseline_m,
            "trajectory_source": self.trajectory_source,
            "trajectory_frame": self.trajectory_frame,
            "trajectory_missing_reason": self.trajectory_missing_reason,
            "gravity": self.gravity,
            "frame_rate": self.frame_rate,
            "hand_source": self.hand_source,
            "hand_missing_reason": self.hand_missing_reason,
            "hand_frame": "device",
            "hand_landmark_order": list(HAND_LANDMARK_NAMES),
            "units": "m",
        }


def iter_aria_stereo_frames(
    vrs_path: str | os.PathLike[str],
    left_indices: Sequence[int],
    right_indices: Sequence[int],
    *,
    left_label: str | None = None,
    right_label: str | None = None,
    provider: Any = None,
    check_integrity: bool = True,
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Yield ``(k, left_image, right_image)`` (uint8 (H, W)) for the given frame indices.

    Use with ``read_aria_recording(..., load_images=False)`` to stream a long
    recording frame by frame instead of holding all images in memory.

    Raises:
        RecordingError: a frame cannot be decoded or has an unexpected shape.
    """
    path = Path(vrs_path)
    if provider is None:
        provider = open_vrs(path, check_integrity)
    if left_label is None or right_label is None:
        pair = find_front_slam_labels(stream_labels(provider))
        if pair is None:
            raise RecordingError(path, "no front SLAM camera streams in the VRS file")
        left_label, right_label = pair
    calib = device_calibration(provider, path)
    sids = [image_stream(provider, path, lab)[0] for lab in (left_label, right_label)]
    shapes = [(calib.cameras[lab].height, calib.cameras[lab].width) if lab in calib.cameras else None
              for lab in (left_label, right_label)]
    if len(left_indices) != len(right_indices):
        raise ValueError("left_indices and right_indices must have the same length")
    for k, (il, ir) in enumerate(zip(left_indices, right_indices)):
        imgs = []
        for lab, sid, idx, shape in zip((left_label, right_label), sids, (il, ir), shapes):
            try:
                image, _record = provider.get_image_data_by_index(sid, int(idx))
                ok = image.is_valid()
                arr = image.to_numpy_array() if ok else None
            except Exception as exc:
                raise RecordingError(path, f"cannot decode frame {idx} of '{lab}': {exc}") from exc
            if arr is None or arr.size == 0:
                raise RecordingError(path, f"frame {idx} of '{lab}' could not be decoded")
            if arr.ndim == 3 and arr.shape[2] == 1:
                arr = arr[:, :, 0]
            if arr.dtype != np.uint8 or arr.ndim != 2 or (shape is not None and arr.shape != shape):
                raise RecordingError(
                    path,
                    f"frame {idx} of '{lab}' is {arr.dtype} {arr.shape}, expected uint8 {shape} "
                    "(the calibrated image size)",
                )
            imgs.append(arr)
        yield k, imgs[0], imgs[1]


def read_aria_rgb(vrs_path: str | os.PathLike[str], targets_ns: np.ndarray, *, scale: float = 0.25,
                  provider: Any = None, check_integrity: bool = False):
    """The RGB camera at the given device times (nearest frame), downscaled by ``scale``.

    Returns None when the VRS has no ``camera-rgb`` stream, else (calibration rescaled to the
    output size, per-target offsets to the frame used (ns), an iterator of (k, (h, w, 3) uint8)).

    Raises:
        RecordingError: no calibration for the RGB camera, or a frame that cannot be decoded.
    """
    import cv2

    path = Path(vrs_path)
    if provider is None:
        provider = open_vrs(path, check_integrity)
    if RGB_LABEL not in stream_labels(provider):
        return None
    sid, ts = image_stream(provider, path, RGB_LABEL)
    device = device_calibration(provider, path)
    if RGB_LABEL not in device.cameras:
        raise RecordingError(path, f"no calibration for camera '{RGB_LABEL}' in the VRS file")
    full = device.cameras[RGB_LABEL]
    w, h = int(round(full.width * scale)), int(round(full.height * scale))
    calib = AriaCameraCalibration.from_projectaria(full.calib.rescale(np.array([w, h], dtype=np.int32), float(scale)))
    idx, off = nearest(ts, np.asarray(targets_ns, dtype=np.int64))

    def frames():
        for k, i in enumerate(idx):
            try:
                image, _ = provider.get_image_data_by_index(sid, int(i))
                arr = image.to_numpy_array() if image.is_valid() else None
            except Exception as exc:
                raise RecordingError(path, f"cannot decode frame {i} of '{RGB_LABEL}': {exc}") from exc
            if arr is None or arr.ndim != 3 or arr.shape[2] != 3:
                raise RecordingError(path, f"frame {i} of '{RGB_LABEL}' could not be decoded as RGB")
            yield k, cv2.resize(arr, (w, h), interpolation=cv2.INTER_AREA)

    return calib, off, frames()

def _vrs_trajectory(provider, path: Path, targets: np.ndarray):
    """(T_world_device, valid, source, frame, gravity (n, 3) of the samples read, odometry frame
    m/s²) from on-device VIO, or None if the VRS has none."""
    from projectaria_tools.core.sensor_data import TimeDomain

    sid = provider.get_stream_id_from_label(VIO_HIGH_FREQ_LABEL)
    if sid is not None and provider.get_num_data(sid) > 0:
        ts = np.asarray(provider.get_timestamps_ns(sid, TimeDomain.DEVICE_TIME), dtype=np.int64)
        records: dict[int, Any] = {}

        def rec(i: int):
            if i not in records:
                records[i] = provider.get_vio_high_freq_data_by_index(sid, i)
            return records[i]

        max_gap = max(int(5 * np.median(np.diff(ts))) if ts.size > 1 else 0, 5_000_000)
        T, valid = sample_poses(
            ts,
            lambda i: np.asarray(rec(i).transform_odometry_device.to_matrix(), dtype=np.float64),
            targets,
            max_gap,
            get_session=lambda i: rec(i).session_uid,
        )
        gravity = np.array([np.asarray(r.gravity_odometry, dtype=np.float64) for r in records.values()])
        return T, valid, f"vrs:{VIO_HIGH_FREQ_LABEL}", "vio_odometry", gravity
    sid = provider.get_stream_id_from_label(VIO_LABEL)
    if sid is not None and provider.get_num_data(sid) > 0:
        ts = np.asarray(provider.get_timestamps_ns(sid, TimeDomain.DEVICE_TIME), dtype=np.int64)
        from projectaria_tools.core.sensor_data import VioStatus

        frontend: dict[int, Any] = {}

        def pose(i: int) -> np.ndarray:
            if i not in frontend:
                frontend[i] = provider.get_vio_data_by_index(sid, i)
            v = frontend[i]
            if v.status != VioStatus.VALID:
                return np.full((4, 4), np.nan)
            return (np.asarray(v.transform_odometry_bodyimu.to_matrix(), dtype=np.float64)
                    @ np.asarray(v.transform_bodyimu_device.to_matrix(), dtype=np.float64))

        max_gap = max(int(1.5 * np.median(np.diff(ts))) if ts.size > 1 else 0, 5_000_000)
        T, valid = sample_poses(
            ts, pose, targets, max_gap,
            get_session=lambda i: provider.get_vio_data_by_index(sid, i).frontend_session_uid,
        )
        gravity = np.array([np.asarray(v.gravity_in_odometry, dtype=np.float64) for v in frontend.values()
                            if v.status == VioStatus.VALID])
        return T, valid, f"vrs:{VIO_LABEL}", "vio_odometry", gravity
    return None


def vrs_hand_tracking(provider, targets: np.ndarray):
    """On-device hand tracking samples nearest to ``targets`` (only those are decoded) and the
    stream's median sample period in ns; None if the VRS has no hand tracking."""
    from projectaria_tools.core.sensor_data import TimeDomain

    sid = provider.get_stream_id_from_label(HAND_TRACKING_LABEL)
    if sid is None or provider.get_num_data(sid) == 0:
        return None
    ts = np.asarray(provider.get_timestamps_ns(sid, TimeDomain.DEVICE_TIME), dtype=np.int64)
    wanted = np.unique(nearest(ts, targets)[0])
    results = [provider.get_hand_pose_data_by_index(sid, int(i)) for i in wanted]
    period = int(np.median(np.diff(ts))) if ts.size > 1 else 0
    return hands_to_arrays(results, f"vrs:{HAND_TRACKING_LABEL}"), period



def read_aria_recording(
    vrs_path: str | os.PathLike[str],
    *,
    rate_hz: float | None = 10.0,
    mps_dir: str | os.PathLike[str] | None = None,
    max_frames: int | None = None,
    camera_labels: tuple[str, str] | None = None,
    load_images: bool = True,
    prefer_mps: bool = True,
    hand_max_dt_ns: int | None = None,
    check_integrity: bool = True,
) -> AriaRecording:
    """Read the front-SLAM stereo pair of an Aria recording, with poses and right-hand landmarks.

    Args:
        vrs_path: the ``.vrs`` recording.
        rate_hz: output rate on the device clock; frames are the nearest ones
            to each target time. ``None`` keeps every left-camera frame. Must
            not exceed the cameras' own rate (frames would repeat).
        mps_dir: an MPS output folder. If it holds a closed-loop trajectory
            (``slam/closed_loop_trajectory.csv`` or any ``closed_loop_trajectory*.csv``
            below it) or hand tracking (``hand_tracking/hand_tracking_results.csv``
            or any ``hand_tracking_results*.csv``), those are used (when
            ``prefer_mps``) instead of the on-device VIO / hand tracking: MPS is
            the more accurate, loop-closed, offline result.
        max_frames: keep at most this many output frames (from the start).
        camera_labels: (left, right) stream labels; default the front SLAM pair
            (Gen 2 ``slam-front-left/right``, Gen 1 ``camera-slam-left/right``).
        load_images: if False, ``slam_left``/``slam_right`` are None; stream
            them with :func:`iter_aria_stereo_frames` and the frame indices.
        prefer_mps: with ``mps_dir``, prefer MPS results over on-device ones.
        hand_max_dt_ns: a hand sample further than this from a target time
            counts as missing (default 0.6 x the hand tracking sample period).
        check_integrity: walk the VRS record chain first (see :func:`check_vrs_file`).

    Raises:
        RecordingError: missing/truncated/corrupt file, missing front SLAM
            streams or calibration, undecodable frames, or MPS files that do
            not overlap the recording in time.
        ValueError: invalid arguments.
    """
    path = Path(vrs_path)
    mps_path = _check_arguments(rate_hz, max_frames, mps_dir)
    provider = open_vrs(path, check_integrity)
    device = device_calibration(provider, path)
    (left_label, right_label), (ts_l, ts_r), native = _camera_streams(provider, path, device, camera_labels)
    targets = _target_times(ts_l, ts_r, native, rate_hz, max_frames, path, (left_label, right_label))
    idx_l, off_l = nearest(ts_l, targets)
    idx_r, off_r = nearest(ts_r, targets)
    images_l = images_r = None
    if load_images:
        images_l, images_r = _load_stereo_images(provider, path, device, (left_label, right_label), idx_l, idx_r)
    rec = AriaRecording(
        vrs_path=str(path),
        rate_hz=rate_hz,
        timestamps_ns=targets,
        left_label=left_label,
        right_label=right_label,
        slam_left=images_l,
        slam_right=images_r,
        left_frame_indices=idx_l,
        right_frame_indices=idx_r,
        left_timestamps_ns=ts_l[idx_l],
        right_timestamps_ns=ts_r[idx_r],
        left_offsets_ns=off_l,
        right_offsets_ns=off_r,
        native_rate_hz=native,
        device_calibration=device,
        calib_left=device.cameras[left_label],
        calib_right=device.cameras[right_label],
    )
    _attach_trajectory(rec, provider, path, mps_path if prefer_mps else None, mps_path)
    _attach_right_hand(rec, provider, path, mps_path if prefer_mps else None, mps_path, hand_max_dt_ns)
    return rec


def _check_arguments(rate_hz: float | None, max_frames: int | None, mps_dir) -> Path | None:
    """The MPS folder as a Path (None without one), after checking the arguments of
    :func:`read_aria_recording`."""
    if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number or None, got {rate_hz!r}")
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames!r}")
    mps_path = None if mps_dir is None else Path(mps_dir)
    if mps_path is not None and not mps_path.is_dir():
        raise RecordingError(mps_path, "MPS folder not found")
    return mps_path


def _camera_streams(provider, path: Path, device: AriaDeviceCalibration, camera_labels: tuple[str, str] | None):
    """The (left, right) labels (default: the front SLAM pair), their capture timestamps (ns) and
    their measured rates (Hz, by label), checked to be calibrated image streams."""
    if camera_labels is None:
        camera_labels = find_front_slam_labels(stream_labels(provider))
        if camera_labels is None:
            raise RecordingError(
                path,
                "no front SLAM camera streams in the VRS file (looked for "
                f"{' / '.join('+'.join(p) for p in FRONT_SLAM_LABELS.values())}; "
                f"streams: {', '.join(stream_labels(provider))})",
            )
    left_label, right_label = camera_labels
    _, ts_l = image_stream(provider, path, left_label)
    _, ts_r = image_stream(provider, path, right_label)
    for lab in camera_labels:
        if lab not in device.cameras:
            raise RecordingError(path, f"no calibration for camera '{lab}' in the VRS file")
    native = {left_label: measured_rate(ts_l), right_label: measured_rate(ts_r)}
    return (left_label, right_label), (ts_l, ts_r), native


def _target_times(ts_l: np.ndarray, ts_r: np.ndarray, native: dict[str, float], rate_hz: float | None,
                  max_frames: int | None, path: Path, labels: tuple[str, str]) -> np.ndarray:
    """(T,) int64 output times (device clock, ns): every ``1 / rate_hz`` s over the span both
    cameras cover (``rate_hz`` None: the left camera's own frames), at most ``max_frames``."""
    # Common time span of the two cameras, widened by half a frame so that a pair whose
    # last right frame is a fraction of a millisecond before the last left one still counts.
    half_frame = int(0.5 * 1e9 / min(native.values())) if all(map(math.isfinite, native.values())) else 0
    start, end = max(ts_l[0], ts_r[0]), min(ts_l[-1], ts_r[-1])
    if end + half_frame < start:
        raise RecordingError(path, f"streams '{labels[0]}' and '{labels[1]}' do not overlap in time")
    if rate_hz is None:
        targets = ts_l[(ts_l >= start - half_frame) & (ts_l <= end + half_frame)]
    else:
        slowest = min(native.values())
        if math.isfinite(slowest) and rate_hz > 1.05 * slowest:
            raise ValueError(
                f"rate_hz={rate_hz} exceeds the camera rate ({slowest:.2f} Hz) of {path}: frames would repeat"
            )
        period = 1e9 / rate_hz
        n = int(max(end + half_frame - start, 0) // period) + 1
        targets = start + np.round(np.arange(n) * period).astype(np.int64)
    if max_frames is not None:
        targets = targets[:max_frames]
    return np.asarray(targets, dtype=np.int64)


def _load_stereo_images(provider, path: Path, device: AriaDeviceCalibration, labels: tuple[str, str],
                        idx_l: np.ndarray, idx_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (T, H, W) uint8 frames ``idx_l`` / ``idx_r`` of the left and right cameras ``labels``."""
    cl, cr = device.cameras[labels[0]], device.cameras[labels[1]]
    images_l = np.empty((len(idx_l), cl.height, cl.width), dtype=np.uint8)
    images_r = np.empty((len(idx_r), cr.height, cr.width), dtype=np.uint8)
    for k, a, b in iter_aria_stereo_frames(path, idx_l, idx_r, left_label=labels[0], right_label=labels[1],
                                           provider=provider):
        images_l[k], images_r[k] = a, b
    return images_l, images_r


def _missing_reason(vrs_streams: str, mps_path: Path | None, mps_pattern: str) -> str:
    """Why a source is missing: the VRS file lacks ``vrs_streams``, and the MPS folder (if any) a
    file matching ``mps_pattern``."""
    return (f"the VRS file has no {vrs_streams} stream"
            + (" and no mps_dir was given" if mps_path is None else f" and {mps_path} has no {mps_pattern}"))


def _mps_trajectory(csv_path: Path, targets: np.ndarray, vrs: Path):
    """(T_world_device, valid, source, frame, gravity (n, 3) m/s²) at ``targets`` from an MPS
    closed-loop trajectory csv."""
    mt = read_mps_trajectory(csv_path)
    check_overlap(csv_path, "MPS closed-loop trajectory", mt.timestamps_ns, targets, vrs)
    gaps = np.diff(mt.timestamps_ns)
    max_gap = max(int(5 * np.median(gaps)) if gaps.size else 0, 5_000_000)
    T, valid = sample_poses(mt.timestamps_ns, lambda i: mt.T_world_device[i], targets, max_gap,
                            get_session=lambda i: mt.graph_uids[i])
    return T, valid, f"mps:{csv_path}", "mps_world", mt.gravity_world


def _attach_trajectory(rec: AriaRecording, provider, path: Path, mps_used: Path | None,
                       mps_path: Path | None) -> None:
    """Device poses at ``rec``'s times, z up: from MPS's closed-loop trajectory in ``mps_used``
    if there is one, else from the on-device VIO; or why there are none."""
    targets = rec.timestamps_ns
    mps_traj = None
    if mps_used is not None:
        mps_traj = find_mps_file(mps_used, ["slam/closed_loop_trajectory.csv", "closed_loop_trajectory.csv"],
                                 "closed_loop_trajectory*.csv")
    traj = _mps_trajectory(mps_traj, targets, path) if mps_traj is not None else _vrs_trajectory(provider, path, targets)
    if traj is None:
        rec.trajectory_missing_reason = _missing_reason(f"'{VIO_HIGH_FREQ_LABEL}' or '{VIO_LABEL}'", mps_path,
                                                        "closed_loop_trajectory*.csv")
        return
    T, rec.pose_valid, rec.trajectory_source, world, gravity = traj
    leveling = level_world(gravity, mps_traj if mps_traj is not None else path)
    rec.T_world_device, rec.gravity, rec.warnings = leveling.apply(T), leveling.attrs(), leveling.warnings
    rec.trajectory_frame = (f"{world} turned {leveling.rotation_deg:.1f}° to put its gravity at -z (z up)"
                            if leveling.rotation_deg else f"{world} (gravity-aligned, z up)")


def _hand_samples(provider, path: Path, mps_used: Path | None, targets: np.ndarray):
    """(hand tracking, its median sample period in ns) from MPS in ``mps_used`` if it has one,
    else from the on-device stream; None without either."""
    if mps_used is not None:
        mps_hands = find_mps_file(mps_used, ["hand_tracking/hand_tracking_results.csv", "hand_tracking_results.csv"],
                                  "hand_tracking_results*.csv")
        if mps_hands is not None:
            hands = read_mps_hand_tracking(mps_hands)
            check_overlap(mps_hands, "MPS hand tracking", hands.timestamps_ns, targets, path)
            d = np.diff(hands.timestamps_ns)
            return hands, int(np.median(d)) if d.size else 0
    return vrs_hand_tracking(provider, targets)


def _attach_right_hand(rec: AriaRecording, provider, path: Path, mps_used: Path | None, mps_path: Path | None,
                       hand_max_dt_ns: int | None) -> None:
    """The right hand's landmarks (device frame, m) nearest ``rec``'s times, NaN where missing or
    further than ``hand_max_dt_ns`` (default 0.6 x the sample period); or why there are none."""
    targets = rec.timestamps_ns
    found = _hand_samples(provider, path, mps_used, targets)
    if found is None:
        rec.hand_missing_reason = _missing_reason(f"'{HAND_TRACKING_LABEL}'", mps_path, "hand_tracking_results*.csv")
        return
    hands, hand_period_ns = found
    idx, off = nearest(hands.timestamps_ns, targets)
    if hand_max_dt_ns is None:
        hand_max_dt_ns = max(int(0.6 * hand_period_ns), 1_000_000)
    ok = hands.right_valid[idx] & (np.abs(off) <= hand_max_dt_ns)
    lm = hands.right_landmarks_device[idx].copy()
    lm[~ok] = np.nan
    rec.right_hand_landmarks_device = lm
    rec.right_hand_valid = ok
    rec.right_hand_confidence = np.where(ok, hands.right_confidence[idx], np.nan)
    rec.right_hand_offsets_ns = off
    rec.hand_source = hands.source
