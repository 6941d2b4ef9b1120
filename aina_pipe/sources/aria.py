"""Readers for real Project Aria recordings (VRS files and MPS outputs).

Everything goes through ``projectaria_tools`` (PyPI ``projectaria-tools``, tested
with 2.3.0): camera models are never re-implemented here, projection and
unprojection call the library's ``CameraCalibration`` objects. The library is
imported inside the functions that use it, so importing this module is cheap.

Conventions (see DESIGN.md): metres, int64 nanosecond timestamps on the
*device* clock, 4x4 float64 transforms ``T_a_b`` mapping points from frame b
to frame a, camera frames as in OpenCV (x right, y down, z forward; this is
also Aria's camera convention). ``device`` is Aria's device frame, whose
origin is the left front SLAM camera (``slam-front-left`` on Gen 2,
``camera-slam-left`` on Gen 1).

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

Truncated files: VRS itself silently drops records past the end of a cut file
(it logs "N records are beyond the end of the file" to stderr and carries on),
so a truncated recording would otherwise just look shorter. Before opening a
VRS file we therefore walk its record chain (every record header stores its
own size and its predecessor's size, see vrs/FileFormat.h) and refuse files
whose last record runs past the end or whose chain is broken. Limitation: a
file cut exactly on a record boundary is indistinguishable from a shorter
complete recording by this check.
"""

from __future__ import annotations

import csv
import math
import mmap
import os
import struct
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from aina_pipe.world.hand_topology import LANDMARK_NAMES, NUM_LANDMARKS

from .errors import RecordingError
from .gravity import level_world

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
    "iter_aria_stereo_frames",
    "read_mps_hand_tracking",
    "read_mps_trajectory",
]

RGB_LABEL = "camera-rgb"
# Front SLAM camera pairs (left, right) by device generation, most recent first.
FRONT_SLAM_LABELS: dict[str, tuple[str, str]] = {
    "Gen2": ("slam-front-left", "slam-front-right"),
    "Gen1": ("camera-slam-left", "camera-slam-right"),
}
HAND_TRACKING_LABEL = "handtracking"
VIO_HIGH_FREQ_LABEL = "vio_high_frequency"
VIO_LABEL = "vio"

# Aria's 21-landmark order (projectaria_tools.core.mps.hand_tracking.HandLandmark).
HAND_LANDMARK_NAMES, NUM_HAND_LANDMARKS = LANDMARK_NAMES, NUM_LANDMARKS
FINGERTIP_INDICES: tuple[int, ...] = (0, 1, 2, 3, 4)  # thumb, index, middle, ring, pinky
WRIST_INDEX = 5
PALM_CENTER_INDEX = 20


# --------------------------------------------------------------------------------------
# VRS container check
# --------------------------------------------------------------------------------------

_VRS_MAGIC = (b"Visi", b"onRe", b"cord")  # FileHeader.magicHeader1/2/3
_VRS_MIN_HEADER = 80  # sizeof(vrs::FileFormat::FileHeader) in format version 2/3


def check_vrs_file(vrs_path: str | os.PathLike[str]) -> int:
    """Check that ``vrs_path`` is a complete VRS container; return its record count.

    Reads only the record headers (the linked list of record sizes), not the
    payloads, so this costs one pass over the record headers and no decoding.

    Raises:
        RecordingError: file missing, empty, not a VRS file, truncated, or with
            a broken record chain.
    """
    path = Path(vrs_path)
    if not path.exists():
        raise RecordingError(path, "file not found")
    if not path.is_file():
        raise RecordingError(path, "not a regular file")
    size = path.stat().st_size
    if size == 0:
        raise RecordingError(path, "file is empty (0 bytes), not a VRS recording")
    if size < _VRS_MIN_HEADER:
        raise RecordingError(
            path, f"file is {size} bytes, too short for a VRS file header ({_VRS_MIN_HEADER} bytes)"
        )
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as m:
        if (m[0:4], m[4:8], m[72:76]) != _VRS_MAGIC:
            raise RecordingError(path, "not a VRS file (bad magic bytes in the file header)")
        header_size, record_header_size = struct.unpack_from("<II", m, 16)
        index_offset, description_offset = struct.unpack_from("<qq", m, 24)
        if header_size < _VRS_MIN_HEADER or record_header_size < 8 or header_size > size:
            raise RecordingError(
                path,
                f"corrupt VRS file header (header size {header_size}, "
                f"record header size {record_header_size}, file size {size})",
            )
        for name, off in (("index", index_offset), ("description", description_offset)):
            if off >= size:
                raise RecordingError(
                    path,
                    f"VRS file is truncated: its {name} record should be at byte {off:,} "
                    f"but the file ends at byte {size:,}",
                )
        offset, previous, count = header_size, 0, 0
        unpack = struct.Struct("<II").unpack_from
        while offset < size:
            if offset + record_header_size > size:
                raise RecordingError(
                    path,
                    f"VRS file is truncated: record #{count} at byte {offset:,} has only "
                    f"{size - offset} of its {record_header_size} header bytes",
                )
            record_size, previous_size = unpack(m, offset)
            if previous_size != previous or record_size < record_header_size:
                raise RecordingError(
                    path,
                    f"VRS file is corrupt: the record chain is broken at byte {offset:,} "
                    f"(record #{count}: size {record_size}, previous size {previous_size}, "
                    f"expected previous size {previous})",
                )
            if offset + record_size > size:
                missing = offset + record_size - size
                raise RecordingError(
                    path,
                    f"VRS file is truncated: record #{count} at byte {offset:,} needs "
                    f"{record_size:,} bytes but the file ends at byte {size:,} "
                    f"({missing:,} bytes missing)",
                )
            previous = record_size
            offset += record_size
            count += 1
    return count


def _open_vrs(vrs_path: str | os.PathLike[str], check_integrity: bool = True):
    """Open a VRS file with projectaria_tools, turning every failure into RecordingError."""
    path = Path(vrs_path)
    if check_integrity:
        check_vrs_file(path)
    elif not path.is_file():
        raise RecordingError(path, "file not found")
    from projectaria_tools.core import data_provider

    try:
        provider = data_provider.create_vrs_data_provider(str(path))
    except Exception as exc:  # pybind raises RuntimeError for unreadable configuration records
        raise RecordingError(path, f"projectaria_tools cannot read it: {exc}") from exc
    if provider is None:
        raise RecordingError(path, "projectaria_tools cannot open it as a VRS recording")
    return provider


def _stream_labels(provider) -> list[str]:
    return sorted(
        lab for sid in provider.get_all_streams() if (lab := provider.get_label_from_stream_id(sid))
    )


# --------------------------------------------------------------------------------------
# Calibration
# --------------------------------------------------------------------------------------


def _as_points(a: Any, dim: int, what: str) -> tuple[np.ndarray, bool]:
    arr = np.asarray(a, dtype=np.float64)
    single = arr.ndim == 1
    arr = np.atleast_2d(arr)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(f"{what} must have shape ({dim},) or (N, {dim}), got {np.shape(a)}")
    return arr, single


def project_points(calib: Any, points_camera: Any, *, checks: bool = True) -> np.ndarray:
    """Project 3D points in the camera frame to pixels with a projectaria_tools calibration.

    Args:
        calib: an :class:`AriaCameraCalibration` or a projectaria_tools ``CameraCalibration``.
        points_camera: (3,) or (N, 3) points in the camera frame, metres.
        checks: use ``project`` (points behind the camera, outside the model's
            max solid angle or outside the valid image radius give NaN) rather
            than ``project_no_checks``.

    Returns:
        (2,) or (N, 2) float64 pixel coordinates (x, y), NaN where invalid.
    """
    cc = getattr(calib, "calib", calib)
    pts, single = _as_points(points_camera, 3, "points_camera")
    fn = cc.project if checks else cc.project_no_checks
    out = np.full((len(pts), 2), np.nan)
    for i in np.flatnonzero(np.isfinite(pts).all(axis=1)):  # the finiteness test once, not per point
        px = fn(pts[i])
        if px is not None:
            out[i] = px
    return out[0] if single else out


def unproject_pixels(calib: Any, pixels: Any, *, checks: bool = True) -> np.ndarray:
    """Unproject pixels to unit-norm ray directions in the camera frame.

    Args:
        calib: an :class:`AriaCameraCalibration` or a projectaria_tools ``CameraCalibration``.
        pixels: (2,) or (N, 2) pixel coordinates (x, y).
        checks: use ``unproject`` (pixels outside the valid radius give NaN)
            rather than ``unproject_no_checks``.

    Returns:
        (3,) or (N, 3) float64 unit vectors (z > 0 for valid pixels), NaN where invalid.
    """
    cc = getattr(calib, "calib", calib)
    pix, single = _as_points(pixels, 2, "pixels")
    fn = cc.unproject if checks else cc.unproject_no_checks
    out = np.full((len(pix), 3), np.nan)
    for i in np.flatnonzero(np.isfinite(pix).all(axis=1)):
        ray = fn(pix[i])
        if ray is not None:
            out[i] = ray / np.linalg.norm(ray)
    return out[0] if single else out


@dataclass(frozen=True, eq=False)
class AriaCameraCalibration:
    """One camera's factory calibration, as numpy arrays plus the projectaria_tools object.

    ``params`` are in projectaria_tools' order for ``model`` (for FISHEYE624:
    ``f, cx, cy, k0..k5, p0, p1, s0..s3``). ``calib`` is the library's
    ``CameraCalibration``; use :meth:`project` / :meth:`unproject` (or pass
    ``calib`` to ``projectaria_tools.core.calibration.distort_by_calibration``
    for rectification). It pickles, and :meth:`to_dict` / :func:`camera_calibration_from_dict`
    round-trip it through JSON-able attrs.
    """

    label: str
    model: str  # projectaria_tools CameraModelType name: FISHEYE624, KANNALA_BRANDT_K3, LINEAR, ...
    params: np.ndarray  # (n,) float64
    width: int
    height: int
    T_device_camera: np.ndarray  # (4, 4) float64, camera -> device
    valid_radius_px: float | None
    max_solid_angle_rad: float
    serial: str
    time_offset_s: float  # mid-exposure minus capture timestamp, seconds
    readout_time_s: float | None
    calib: Any = field(repr=False)

    @classmethod
    def from_projectaria(cls, calib: Any) -> "AriaCameraCalibration":
        w, h = (int(v) for v in np.asarray(calib.get_image_size()).reshape(2))
        radius = calib.get_valid_radius()
        readout = calib.get_readout_time_sec()
        return cls(
            label=str(calib.get_label()),
            model=calib.get_model_name().name,
            params=np.asarray(calib.get_projection_params(), dtype=np.float64).reshape(-1).copy(),
            width=w,
            height=h,
            T_device_camera=np.asarray(
                calib.get_transform_device_camera().to_matrix(), dtype=np.float64
            ).reshape(4, 4).copy(),
            valid_radius_px=None if radius is None else float(radius),
            max_solid_angle_rad=float(calib.get_max_solid_angle()),
            serial=str(calib.get_serial_number()),
            time_offset_s=float(calib.get_time_offset_sec_device_camera()),
            readout_time_s=None if readout is None else float(readout),
            calib=calib,
        )

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return (self.width, self.height)

    @property
    def focal_lengths(self) -> np.ndarray:
        return np.asarray(self.calib.get_focal_lengths(), dtype=np.float64).reshape(2)

    @property
    def principal_point(self) -> np.ndarray:
        return np.asarray(self.calib.get_principal_point(), dtype=np.float64).reshape(2)

    def project(self, points_camera: Any, *, checks: bool = True) -> np.ndarray:
        """See :func:`project_points`."""
        return project_points(self.calib, points_camera, checks=checks)

    def unproject(self, pixels: Any, *, checks: bool = True) -> np.ndarray:
        """See :func:`unproject_pixels`."""
        return unproject_pixels(self.calib, pixels, checks=checks)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description (for stage attrs); inverse of :func:`camera_calibration_from_dict`."""
        return {
            "label": self.label,
            "model": self.model,
            "params": [float(v) for v in self.params],
            "width": self.width,
            "height": self.height,
            "T_device_camera": [[float(v) for v in row] for row in self.T_device_camera],
            "valid_radius_px": self.valid_radius_px,
            "max_solid_angle_rad": self.max_solid_angle_rad,
            "serial": self.serial,
            "time_offset_s": self.time_offset_s,
            "readout_time_s": self.readout_time_s,
        }


def camera_calibration_from_dict(d: dict[str, Any]) -> AriaCameraCalibration:
    """Rebuild an :class:`AriaCameraCalibration` (with a live projectaria_tools
    ``CameraCalibration``) from :meth:`AriaCameraCalibration.to_dict` output."""
    from projectaria_tools.core import calibration, sophus

    model = getattr(calibration.CameraModelType, d["model"])
    T = sophus.SE3.from_matrix(np.asarray(d["T_device_camera"], dtype=np.float64))
    args = [
        d["label"], model, np.asarray(d["params"], dtype=np.float64), T,
        int(d["width"]), int(d["height"]), d["valid_radius_px"], float(d["max_solid_angle_rad"]),
        d["serial"], float(d["time_offset_s"]),
    ]
    if d.get("readout_time_s") is not None:
        args.append(float(d["readout_time_s"]))
    return AriaCameraCalibration.from_projectaria(calibration.CameraCalibration(*args))


def find_front_slam_labels(labels: Sequence[str]) -> tuple[str, str] | None:
    """The (left, right) front SLAM labels present in ``labels`` (Gen 2 first, then Gen 1)."""
    present = set(labels)
    for pair in FRONT_SLAM_LABELS.values():
        if pair[0] in present and pair[1] in present:
            return pair
    return None


@dataclass(frozen=True, eq=False)
class AriaDeviceCalibration:
    """The device calibration of one recording: every camera, plus the front SLAM pair."""

    vrs_path: str
    device_version: str  # "Gen1" / "Gen2"
    device_subtype: str
    origin_label: str  # sensor whose frame is the device frame (slam-front-left on Gen 2)
    cameras: dict[str, AriaCameraCalibration]
    front_slam_labels: tuple[str, str] | None

    def _front(self, i: int) -> AriaCameraCalibration:
        if self.front_slam_labels is None:
            raise RecordingError(
                self.vrs_path,
                "no front SLAM camera pair in the device calibration "
                f"(looked for {list(FRONT_SLAM_LABELS.values())}; cameras: {sorted(self.cameras)})",
            )
        return self.cameras[self.front_slam_labels[i]]

    @property
    def slam_left(self) -> AriaCameraCalibration:
        return self._front(0)

    @property
    def slam_right(self) -> AriaCameraCalibration:
        return self._front(1)

    @property
    def T_left_right(self) -> np.ndarray:
        """(4, 4): maps points in the right front SLAM camera frame to the left one."""
        return np.linalg.inv(self.slam_left.T_device_camera) @ self.slam_right.T_device_camera

    @property
    def baseline_m(self) -> float:
        """Distance between the front SLAM camera centres, metres."""
        return float(np.linalg.norm(self.T_left_right[:3, 3]))


def _device_calibration(provider, path: Path) -> AriaDeviceCalibration:
    dc = provider.get_device_calibration()
    if dc is None:
        raise RecordingError(path, "the VRS file has no device calibration")
    cameras = {}
    for label in dc.get_camera_labels():
        cc = dc.get_camera_calib(label)
        if cc is not None:
            cameras[str(label)] = AriaCameraCalibration.from_projectaria(cc)
    return AriaDeviceCalibration(
        vrs_path=str(path),
        device_version=dc.get_device_version().name,
        device_subtype=str(dc.get_device_subtype()),
        origin_label=str(dc.get_origin_label()),
        cameras=cameras,
        front_slam_labels=find_front_slam_labels(list(cameras)),
    )


def read_aria_device_calibration(
    vrs_path: str | os.PathLike[str], *, check_integrity: bool = True
) -> AriaDeviceCalibration:
    """Read the factory device calibration stored in a VRS recording.

    Raises:
        RecordingError: the file is missing/corrupt/truncated or has no calibration.
    """
    path = Path(vrs_path)
    return _device_calibration(_open_vrs(path, check_integrity), path)


def read_front_slam_calibrations(
    vrs_path: str | os.PathLike[str], *, check_integrity: bool = True
) -> tuple[AriaCameraCalibration, AriaCameraCalibration]:
    """(left, right) front SLAM camera calibrations of a recording.

    Raises:
        RecordingError: as :func:`read_aria_device_calibration`, or no front SLAM pair.
    """
    dev = read_aria_device_calibration(vrs_path, check_integrity=check_integrity)
    return dev.slam_left, dev.slam_right


# --------------------------------------------------------------------------------------
# Small SE(3) helpers (pose interpolation between trajectory samples)
# --------------------------------------------------------------------------------------


def _so3_log(R: np.ndarray) -> np.ndarray:
    cos = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = math.acos(cos)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return 0.5 * w
    return w * (angle / (2.0 * math.sin(angle)))


def _so3_exp(w: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(w))
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if angle < 1e-9:
        return np.eye(3) + K
    K = K / angle
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def _interpolate_pose(Ta: np.ndarray, Tb: np.ndarray, alpha: float) -> np.ndarray:
    """Rotation by geodesic (slerp), translation linear, alpha in [0, 1]."""
    out = np.eye(4)
    Ra, Rb = Ta[:3, :3], Tb[:3, :3]
    out[:3, :3] = Ra @ _so3_exp(alpha * _so3_log(Ra.T @ Rb))
    out[:3, 3] = (1 - alpha) * Ta[:3, 3] + alpha * Tb[:3, 3]
    return out


def _bracket(ts: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices (lo, hi) of the samples at or around each target (lo == hi on an exact hit)."""
    n = len(ts)
    hi = np.searchsorted(ts, targets, side="left").clip(0, n - 1)
    lo = np.where(ts[hi] > targets, hi - 1, hi).clip(0, n - 1)
    hi = np.where(ts[lo] == targets, lo, hi)
    return lo, hi


def _nearest(ts: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the nearest sample per target (ties go to the earlier one) and the signed offset."""
    lo, hi = _bracket(ts, targets)
    pick = np.where(np.abs(ts[hi] - targets) < np.abs(ts[lo] - targets), hi, lo)
    return pick.astype(np.int64), (ts[pick] - targets).astype(np.int64)


# --------------------------------------------------------------------------------------
# MPS readers
# --------------------------------------------------------------------------------------


def _td_ns(td: timedelta) -> int:
    return (td // timedelta(microseconds=1)) * 1000


def _csv_precheck(path: Path, what: str) -> None:
    if not path.exists():
        raise RecordingError(path, f"{what} file not found")
    if not path.is_file():
        raise RecordingError(path, f"{what} path is not a regular file")
    if path.stat().st_size == 0:
        raise RecordingError(path, f"{what} file is empty")


@dataclass(eq=False)
class MpsTrajectory:
    """An MPS closed-loop trajectory: device poses in MPS's gravity-aligned world frame."""

    csv_path: str
    timestamps_ns: np.ndarray  # (N,) int64, device clock (tracking_timestamp)
    T_world_device: np.ndarray  # (N, 4, 4) float64
    utc_timestamps_ns: np.ndarray  # (N,) int64; microsecond resolution (the library returns timedelta)
    quality_score: np.ndarray  # (N,) float64
    graph_uids: list[str]
    gravity_world: np.ndarray | None = None  # (N, 3) float64 m/s², world frame; None: the csv has none

    def __len__(self) -> int:
        return len(self.timestamps_ns)


_GRAVITY_COLUMNS = ("gravity_x_world", "gravity_y_world", "gravity_z_world")
_POSE_COLUMNS = ("tracking_timestamp_us", "tx_world_device", "ty_world_device", "tz_world_device",
                 "qx_world_device", "qy_world_device", "qz_world_device", "qw_world_device")


def read_mps_trajectory(csv_path: str | os.PathLike[str]) -> MpsTrajectory:
    """Read an MPS ``closed_loop_trajectory.csv`` with ``projectaria_tools.core.mps``; a csv
    without the gravity columns (which the library requires) is read by :func:`_read_poses_csv`.

    Raises:
        RecordingError: the file is missing, empty, or yields no pose.
    """
    path = Path(csv_path)
    _csv_precheck(path, "MPS closed-loop trajectory")
    with path.open(newline="") as fh:
        header = next(csv.reader(fh), [])
    if not set(_GRAVITY_COLUMNS) <= set(header) and set(_POSE_COLUMNS) <= set(header):
        return _read_poses_csv(path)
    from projectaria_tools.core import mps

    poses = mps.read_closed_loop_trajectory(str(path))  # returns [] (and prints) on failure
    if not poses:
        raise RecordingError(
            path, "no pose could be read from this MPS closed-loop trajectory csv "
            "(wrong file or columns?)"
        )
    ts = np.array([_td_ns(p.tracking_timestamp) for p in poses], dtype=np.int64)
    T = np.stack([np.asarray(p.transform_world_device.to_matrix(), dtype=np.float64) for p in poses])
    order = np.argsort(ts, kind="stable")
    return MpsTrajectory(
        csv_path=str(path),
        timestamps_ns=ts[order],
        T_world_device=T[order],
        utc_timestamps_ns=np.array([_td_ns(p.utc_timestamp) for p in poses], dtype=np.int64)[order],
        quality_score=np.array([p.quality_score for p in poses], dtype=np.float64)[order],
        graph_uids=[str(poses[i].graph_uid) for i in order],
        gravity_world=np.array([np.asarray(p.gravity_world, dtype=np.float64) for p in poses])[order],
    )


def _read_poses_csv(path: Path) -> MpsTrajectory:
    """The poses of a closed-loop trajectory csv that has no gravity columns (device clock, world
    frame, m; quaternions x, y, z, w); ``gravity_world`` is None."""
    from scipy.spatial.transform import Rotation

    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    try:
        v = {c: np.array([float(r[c]) for r in rows]) for c in _POSE_COLUMNS}
    except (TypeError, ValueError) as exc:
        raise RecordingError(path, f"a pose of this MPS closed-loop trajectory csv is not a number ({exc})") from None
    if not rows:
        raise RecordingError(path, "this MPS closed-loop trajectory csv has a header but no pose")
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[:, :3, :3] = Rotation.from_quat(np.stack([v[f"q{a}_world_device"] for a in "xyzw"], axis=1)).as_matrix()
    T[:, :3, 3] = np.stack([v[f"t{a}_world_device"] for a in "xyz"], axis=1)
    ts = np.round(v["tracking_timestamp_us"]).astype(np.int64) * 1000
    order = np.argsort(ts, kind="stable")
    utc = np.array([int(r.get("utc_timestamp_ns") or 0) for r in rows], dtype=np.int64)
    quality = np.array([float(r.get("quality_score") or "nan") for r in rows])
    return MpsTrajectory(csv_path=str(path), timestamps_ns=ts[order], T_world_device=T[order],
                         utc_timestamps_ns=utc[order], quality_score=quality[order],
                         graph_uids=[str(rows[i].get("graph_uid", "")) for i in order], gravity_world=None)


@dataclass(eq=False)
class MpsHandTracking:
    """Hand tracking results (MPS csv or the Gen 2 on-device stream) as arrays.

    Landmarks are (N, 21, 3) float64 in the device frame, metres, Aria order
    (:data:`HAND_LANDMARK_NAMES`); rows where the hand is missing are NaN and
    ``*_valid`` is False (MPS writes confidence -1 for a missing hand; the
    reader then gives no hand at all, and the confidence here is NaN).
    """

    source: str
    timestamps_ns: np.ndarray  # (N,) int64, device clock
    right_landmarks_device: np.ndarray  # (N, 21, 3)
    right_confidence: np.ndarray  # (N,) float64
    right_valid: np.ndarray  # (N,) bool
    right_T_device_wrist: np.ndarray  # (N, 4, 4), NaN where missing
    left_landmarks_device: np.ndarray
    left_confidence: np.ndarray
    left_valid: np.ndarray
    left_T_device_wrist: np.ndarray

    def __len__(self) -> int:
        return len(self.timestamps_ns)


def _hands_to_arrays(results: Sequence[Any], source: str) -> MpsHandTracking:
    n = len(results)
    ts = np.array([_td_ns(r.tracking_timestamp) for r in results], dtype=np.int64)
    arrays: dict[str, np.ndarray] = {}
    for side in ("right", "left"):
        lm = np.full((n, NUM_HAND_LANDMARKS, 3), np.nan)
        conf = np.full(n, np.nan)
        wrist = np.full((n, 4, 4), np.nan)
        for i, r in enumerate(results):
            hand = getattr(r, f"{side}_hand")
            if hand is None:
                continue
            conf[i] = float(hand.confidence)
            pts = np.asarray(hand.landmark_positions_device, dtype=np.float64)
            if pts.shape == (NUM_HAND_LANDMARKS, 3):
                lm[i] = pts
            wrist[i] = np.asarray(hand.transform_device_wrist.to_matrix(), dtype=np.float64)
        valid = np.isfinite(conf) & (conf > 0) & np.all(np.isfinite(lm), axis=(1, 2))
        lm[~valid] = np.nan
        arrays[f"{side}_landmarks_device"] = lm
        arrays[f"{side}_confidence"] = conf
        arrays[f"{side}_valid"] = valid
        arrays[f"{side}_T_device_wrist"] = wrist
    order = np.argsort(ts, kind="stable")
    return MpsHandTracking(
        source=source, timestamps_ns=ts[order], **{k: v[order] for k, v in arrays.items()}
    )


def read_mps_hand_tracking(csv_path: str | os.PathLike[str]) -> MpsHandTracking:
    """Read an MPS ``hand_tracking_results.csv`` (v1 or v2 layout) with
    ``projectaria_tools.core.mps.hand_tracking.read_hand_tracking_results``.

    Raises:
        RecordingError: the file is missing, empty, or yields no row.
    """
    path = Path(csv_path)
    _csv_precheck(path, "MPS hand tracking")
    from projectaria_tools.core.mps import hand_tracking

    results = hand_tracking.read_hand_tracking_results(str(path))  # [] on failure
    if not results:
        raise RecordingError(
            path, "no row could be read from this MPS hand tracking csv (wrong file or columns?)"
        )
    return _hands_to_arrays(results, f"mps:{path}")


# --------------------------------------------------------------------------------------
# Recording
# --------------------------------------------------------------------------------------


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


def _image_stream(provider, path: Path, label: str):
    from projectaria_tools.core.sensor_data import SensorDataType, TimeDomain

    sid = provider.get_stream_id_from_label(label)
    if sid is None:
        raise RecordingError(
            path, f"no '{label}' stream in the VRS file (streams: {', '.join(_stream_labels(provider))})"
        )
    if provider.get_sensor_data_type(sid) != SensorDataType.IMAGE:
        raise RecordingError(path, f"stream '{label}' is not an image stream")
    ts = np.asarray(provider.get_timestamps_ns(sid, TimeDomain.DEVICE_TIME), dtype=np.int64)
    if ts.size == 0:
        raise RecordingError(path, f"stream '{label}' has no frames")
    if np.any(np.diff(ts) <= 0):
        raise RecordingError(path, f"stream '{label}' has non-increasing capture timestamps")
    return sid, ts


def _measured_rate(ts: np.ndarray) -> float:
    return float(1e9 / np.median(np.diff(ts))) if ts.size > 1 else float("nan")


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
        provider = _open_vrs(path, check_integrity)
    if left_label is None or right_label is None:
        pair = find_front_slam_labels(_stream_labels(provider))
        if pair is None:
            raise RecordingError(path, "no front SLAM camera streams in the VRS file")
        left_label, right_label = pair
    calib = _device_calibration(provider, path)
    sids = [_image_stream(provider, path, lab)[0] for lab in (left_label, right_label)]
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
        provider = _open_vrs(path, check_integrity)
    if RGB_LABEL not in _stream_labels(provider):
        return None
    sid, ts = _image_stream(provider, path, RGB_LABEL)
    device = _device_calibration(provider, path)
    if RGB_LABEL not in device.cameras:
        raise RecordingError(path, f"no calibration for camera '{RGB_LABEL}' in the VRS file")
    full = device.cameras[RGB_LABEL]
    w, h = int(round(full.width * scale)), int(round(full.height * scale))
    calib = AriaCameraCalibration.from_projectaria(full.calib.rescale(np.array([w, h], dtype=np.int32), float(scale)))
    idx, off = _nearest(ts, np.asarray(targets_ns, dtype=np.int64))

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


def _find_mps_file(mps_dir: Path, standard: Sequence[str], pattern: str) -> Path | None:
    for rel in standard:
        if (mps_dir / rel).is_file():
            return mps_dir / rel
    found = sorted(p for p in mps_dir.rglob(pattern) if p.is_file())
    return found[-1] if found else None  # e.g. prefer *_v2.csv over *_v1.csv


def _check_overlap(src_path: str | Path, what: str, ts: np.ndarray, targets: np.ndarray, vrs: Path) -> None:
    if ts.size == 0 or ts[-1] < targets[0] or ts[0] > targets[-1]:
        span = "no samples" if ts.size == 0 else f"device time [{ts[0] / 1e9:.3f} s, {ts[-1] / 1e9:.3f} s]"
        raise RecordingError(
            src_path,
            f"{what} covers {span} but the frames of {vrs} span "
            f"[{targets[0] / 1e9:.3f} s, {targets[-1] / 1e9:.3f} s]: no overlap "
            "(is it from another recording?)",
        )


def _sample_poses(
    ts: np.ndarray, get_pose, targets: np.ndarray, max_gap_ns: int, get_session=None
) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = _bracket(ts, targets)
    inside = (targets >= ts[0]) & (targets <= ts[-1]) & ((ts[hi] - ts[lo]) <= max_gap_ns)
    cache: dict[int, np.ndarray] = {}
    sessions: dict[int, Any] = {}

    def pose(i: int) -> np.ndarray:
        if i not in cache:
            cache[i] = get_pose(i)
        return cache[i]

    def session(i: int):
        if get_session is None:
            return None
        if i not in sessions:
            sessions[i] = get_session(i)
        return sessions[i]

    out = np.full((len(targets), 4, 4), np.nan)
    valid = np.zeros(len(targets), dtype=bool)
    for k, t in enumerate(targets):
        if not inside[k]:
            continue
        a, b = int(lo[k]), int(hi[k])
        if a != b and session(a) != session(b):
            continue  # VIO reset between the samples: two different odometry frames
        Ta = pose(a)
        if a == b:
            out[k] = Ta
        else:
            alpha = float(t - ts[a]) / float(ts[b] - ts[a])
            out[k] = _interpolate_pose(Ta, pose(b), alpha)
        valid[k] = np.all(np.isfinite(out[k]))
    return out, valid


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
        T, valid = _sample_poses(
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
        T, valid = _sample_poses(
            ts, pose, targets, max_gap,
            get_session=lambda i: provider.get_vio_data_by_index(sid, i).frontend_session_uid,
        )
        gravity = np.array([np.asarray(v.gravity_in_odometry, dtype=np.float64) for v in frontend.values()
                            if v.status == VioStatus.VALID])
        return T, valid, f"vrs:{VIO_LABEL}", "vio_odometry", gravity
    return None


def _vrs_hands(provider, targets: np.ndarray):
    """On-device hand tracking samples nearest to ``targets`` (only those are decoded) and the
    stream's median sample period in ns; None if the VRS has no hand tracking."""
    from projectaria_tools.core.sensor_data import TimeDomain

    sid = provider.get_stream_id_from_label(HAND_TRACKING_LABEL)
    if sid is None or provider.get_num_data(sid) == 0:
        return None
    ts = np.asarray(provider.get_timestamps_ns(sid, TimeDomain.DEVICE_TIME), dtype=np.int64)
    wanted = np.unique(_nearest(ts, targets)[0])
    results = [provider.get_hand_pose_data_by_index(sid, int(i)) for i in wanted]
    period = int(np.median(np.diff(ts))) if ts.size > 1 else 0
    return _hands_to_arrays(results, f"vrs:{HAND_TRACKING_LABEL}"), period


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
    if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number or None, got {rate_hz!r}")
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames!r}")
    mps_path = None if mps_dir is None else Path(mps_dir)
    if mps_path is not None and not mps_path.is_dir():
        raise RecordingError(mps_path, "MPS folder not found")

    provider = _open_vrs(path, check_integrity)
    device = _device_calibration(provider, path)
    if camera_labels is None:
        camera_labels = find_front_slam_labels(_stream_labels(provider))
        if camera_labels is None:
            raise RecordingError(
                path,
                "no front SLAM camera streams in the VRS file (looked for "
                f"{' / '.join('+'.join(p) for p in FRONT_SLAM_LABELS.values())}; "
                f"streams: {', '.join(_stream_labels(provider))})",
            )
    left_label, right_label = camera_labels
    sid_l, ts_l = _image_stream(provider, path, left_label)
    sid_r, ts_r = _image_stream(provider, path, right_label)
    for lab in camera_labels:
        if lab not in device.cameras:
            raise RecordingError(path, f"no calibration for camera '{lab}' in the VRS file")
    native = {left_label: _measured_rate(ts_l), right_label: _measured_rate(ts_r)}

    # Common time span of the two cameras, widened by half a frame so that a pair whose
    # last right frame is a fraction of a millisecond before the last left one still counts.
    half_frame = int(0.5 * 1e9 / min(native.values())) if all(map(math.isfinite, native.values())) else 0
    start, end = max(ts_l[0], ts_r[0]), min(ts_l[-1], ts_r[-1])
    if end + half_frame < start:
        raise RecordingError(path, f"streams '{left_label}' and '{right_label}' do not overlap in time")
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
    targets = np.asarray(targets, dtype=np.int64)

    idx_l, off_l = _nearest(ts_l, targets)
    idx_r, off_r = _nearest(ts_r, targets)

    images_l = images_r = None
    if load_images:
        cl, cr = device.cameras[left_label], device.cameras[right_label]
        images_l = np.empty((len(targets), cl.height, cl.width), dtype=np.uint8)
        images_r = np.empty((len(targets), cr.height, cr.width), dtype=np.uint8)
        for k, a, b in iter_aria_stereo_frames(
            path, idx_l, idx_r, left_label=left_label, right_label=right_label, provider=provider
        ):
            images_l[k], images_r[k] = a, b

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

    # ---- trajectory
    mps_traj = None
    if mps_path is not None and prefer_mps:
        mps_traj = _find_mps_file(mps_path, ["slam/closed_loop_trajectory.csv", "closed_loop_trajectory.csv"],
                                  "closed_loop_trajectory*.csv")
    traj = None
    if mps_traj is not None:
        mt = read_mps_trajectory(mps_traj)
        _check_overlap(mps_traj, "MPS closed-loop trajectory", mt.timestamps_ns, targets, path)
        gaps = np.diff(mt.timestamps_ns)
        max_gap = max(int(5 * np.median(gaps)) if gaps.size else 0, 5_000_000)
        T, valid = _sample_poses(mt.timestamps_ns, lambda i: mt.T_world_device[i], targets, max_gap,
                                 get_session=lambda i: mt.graph_uids[i])
        traj = (T, valid, f"mps:{mps_traj}", "mps_world", mt.gravity_world)
    else:
        traj = _vrs_trajectory(provider, path, targets)
    if traj is not None:
        T, rec.pose_valid, rec.trajectory_source, world, gravity = traj
        leveling = level_world(gravity, mps_traj if mps_traj is not None else path)
        rec.T_world_device, rec.gravity, rec.warnings = leveling.apply(T), leveling.attrs(), leveling.warnings
        rec.trajectory_frame = (f"{world} turned {leveling.rotation_deg:.1f}° to put its gravity at -z (z up)"
                                if leveling.rotation_deg else f"{world} (gravity-aligned, z up)")
    else:
        rec.trajectory_missing_reason = (
            f"the VRS file has no '{VIO_HIGH_FREQ_LABEL}' or '{VIO_LABEL}' stream"
            + ("" if mps_path is None else f" and {mps_path} has no closed_loop_trajectory*.csv")
            + ("" if mps_path is not None else " and no mps_dir was given")
        )

    # ---- right hand
    hands, hand_period_ns = None, 0
    if mps_path is not None and prefer_mps:
        mps_hands = _find_mps_file(
            mps_path, ["hand_tracking/hand_tracking_results.csv", "hand_tracking_results.csv"],
            "hand_tracking_results*.csv",
        )
        if mps_hands is not None:
            hands = read_mps_hand_tracking(mps_hands)
            _check_overlap(mps_hands, "MPS hand tracking", hands.timestamps_ns, targets, path)
            d = np.diff(hands.timestamps_ns)
            hand_period_ns = int(np.median(d)) if d.size else 0
    if hands is None and (found := _vrs_hands(provider, targets)) is not None:
        hands, hand_period_ns = found
    if hands is not None:
        idx, off = _nearest(hands.timestamps_ns, targets)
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
    else:
        rec.hand_missing_reason = (
            f"the VRS file has no '{HAND_TRACKING_LABEL}' stream"
            + ("" if mps_path is None else f" and {mps_path} has no hand_tracking_results*.csv")
            + ("" if mps_path is not None else " and no mps_dir was given")
        )
    return rec
