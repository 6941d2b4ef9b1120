"""Aria camera and device calibrations, read from a VRS file through ``projectaria_tools``: camera
models are never re-implemented here, projection and unprojection call the library's
``CameraCalibration`` objects (imported inside the functions, so importing this module is cheap).

Frames: ``T_device_camera`` maps points in the camera frame (OpenCV: x right, y down, z forward,
also Aria's camera convention) to the device frame, whose origin is the left front SLAM camera
(``slam-front-left`` on Gen 2, ``camera-slam-left`` on Gen 1); metres.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import RecordingError
from .vrs import open_vrs

# Front SLAM camera pairs (left, right) by device generation, most recent first.
FRONT_SLAM_LABELS: dict[str, tuple[str, str]] = {
    "Gen2": ("slam-front-left", "slam-front-right"),
    "Gen1": ("camera-slam-left", "camera-slam-right"),
}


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


class FrontStereoPair:
    """The geometry of a front SLAM pair, for classes with ``slam_left`` / ``slam_right``
    :class:`AriaCameraCalibration` s."""

    @property
    def T_left_right(self) -> np.ndarray:
        """(4, 4): maps points in the right front SLAM camera frame to the left one."""
        return np.linalg.inv(self.slam_left.T_device_camera) @ self.slam_right.T_device_camera

    @property
    def baseline_m(self) -> float:
        """Distance between the front SLAM camera centres, metres."""
        return float(np.linalg.norm(self.T_left_right[:3, 3]))


@dataclass(frozen=True, eq=False)
class AriaDeviceCalibration(FrontStereoPair):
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



def device_calibration(provider, path: Path) -> AriaDeviceCalibration:
    """The device calibration of the open VRS ``provider`` (read from ``path``)."""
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
    return device_calibration(open_vrs(path, check_integrity), path)


def read_front_slam_calibrations(
    vrs_path: str | os.PathLike[str], *, check_integrity: bool = True
) -> tuple[AriaCameraCalibration, AriaCameraCalibration]:
    """(left, right) front SLAM camera calibrations of a recording.

    Raises:
        RecordingError: as :func:`read_aria_device_calibration`, or no front SLAM pair.
    """
    dev = read_aria_device_calibration(vrs_path, check_integrity=check_integrity)
    return dev.slam_left, dev.slam_right
