"""The simulated Aria Gen 2 cameras: the front SLAM pair (512x512 Fisheye624) and the RGB camera
(reduced resolution, intrinsics rescaled by projectaria_tools' ``CameraCalibration.rescale``) of
the real Gen 2 sample, with their ``T_device_camera``. Read from the sample VRS with the project's
reader (:func:`aina_pipe.sources.aria.read_aria_device_calibration`) when it is there, else from
the embedded snapshot ``data/aria_gen2_calibration.json`` (an exact JSON copy of the same numbers;
:func:`write_calibration_snapshot` regenerates it). Metres; ``T_a_b`` maps frame b to frame a."""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aina_pipe.sources.aria import AriaCameraCalibration, camera_calibration_from_dict
from aina_pipe.sources.aria_calibration import FrontStereoPair
from aina_pipe.sources.shared import GEN2_SAMPLE_VRS, aria_sample

SNAPSHOT_PATH = Path(__file__).resolve().parent / "data" / "aria_gen2_calibration.json"
#: The Gen 2 sample in the shared data (:mod:`aina_pipe.sources.shared`); optional.
DEFAULT_GEN2_VRS = aria_sample(*GEN2_SAMPLE_VRS)
GEN2_LABELS = {"slam_left": "slam-front-left", "slam_right": "slam-front-right", "rgb": "camera-rgb"}
#: 2016x1512 / 3: keeps the full field of view and the 4:3 aspect.
DEFAULT_RGB_SIZE = (672, 504)


@dataclass(frozen=True, eq=False)
class AriaRig(FrontStereoPair):
    """The simulated Aria Gen 2 cameras: calibrations (with live projectaria_tools objects)."""

    slam_left: AriaCameraCalibration
    slam_right: AriaCameraCalibration
    rgb: AriaCameraCalibration
    source: str  # the VRS path or the snapshot path the numbers came from

    @property
    def cameras(self) -> dict[str, AriaCameraCalibration]:
        return {"slam_left": self.slam_left, "slam_right": self.slam_right, "rgb": self.rgb}

    def T_device_camera(self, name: str) -> np.ndarray:
        """(4, 4) camera -> device for ``slam_left`` / ``slam_right`` / ``rgb``."""
        return self.cameras[name].T_device_camera.copy()

    @property
    def stereo_axis_angle_deg(self) -> float:
        """Angle between the two front SLAM cameras' optical axes, degrees."""
        zl = self.slam_left.T_device_camera[:3, 2]
        zr = self.slam_right.T_device_camera[:3, 2]
        return math.degrees(math.acos(float(np.clip(zl @ zr, -1.0, 1.0))))


def write_calibration_snapshot(
    vrs_path: str | os.PathLike[str] = DEFAULT_GEN2_VRS,
    out_path: str | os.PathLike[str] = SNAPSHOT_PATH,
) -> Path:
    """Regenerate the embedded calibration snapshot from a Gen 2 VRS file.

    Writes the front SLAM pair and the RGB camera at full resolution, each as
    :meth:`AriaCameraCalibration.to_dict` (model, params, size,
    T_device_camera, valid radius, ...). Python's JSON float repr round-trips
    float64 exactly, so the snapshot gives the same numbers as the VRS.
    """
    from aina_pipe.sources.aria import read_aria_device_calibration

    dev = read_aria_device_calibration(vrs_path)
    missing = [lab for lab in GEN2_LABELS.values() if lab not in dev.cameras]
    if missing:
        raise ValueError(f"{vrs_path}: no calibration for {missing} (cameras: {sorted(dev.cameras)})")
    try:
        from importlib.metadata import version

        pat_version = version("projectaria-tools")
    except Exception:  # pragma: no cover - metadata missing
        pat_version = "unknown"
    doc = {
        "description": "Aria Gen 2 factory calibration (front SLAM pair + RGB) of the projectaria_tools "
        "sample aria_gen2_unit_test_sequence.vrs, as AriaCameraCalibration.to_dict(); regenerate with "
        "aina_pipe.sim.aria_rig.write_calibration_snapshot().",
        "source": Path(vrs_path).name,
        "projectaria_tools": pat_version,
        "device_version": dev.device_version,
        "origin_label": dev.origin_label,
        "cameras": {lab: dev.cameras[lab].to_dict() for lab in GEN2_LABELS.values()},
    }
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    return out


def read_calibration_snapshot(path: str | os.PathLike[str] = SNAPSHOT_PATH) -> dict[str, AriaCameraCalibration]:
    """Label -> calibration from a snapshot written by :func:`write_calibration_snapshot`."""
    doc = json.loads(Path(path).read_text())
    return {lab: camera_calibration_from_dict(d) for lab, d in doc["cameras"].items()}


def rescale_calibration(calib: AriaCameraCalibration, width: int, height: int) -> AriaCameraCalibration:
    """The calibration for the image resized to ``width`` x ``height`` (same aspect ratio).

    Uses projectaria_tools' ``CameraCalibration.rescale``, which scales focal
    length, principal point (pixel-centre convention: ``(c + 0.5) s - 0.5``)
    and valid radius consistently.
    """
    if (width, height) == (calib.width, calib.height):
        return calib
    sx, sy = width / calib.width, height / calib.height
    if abs(sx - sy) * max(calib.width, calib.height) > 1.0:
        raise ValueError(
            f"{calib.label}: {width}x{height} does not keep the aspect ratio of {calib.width}x{calib.height}"
        )
    scaled = calib.calib.rescale(np.array([width, height], dtype=np.int32), float(sx))
    return AriaCameraCalibration.from_projectaria(scaled)


def load_aria_gen2_rig(
    vrs_path: str | os.PathLike[str] | None = None,
    *,
    rgb_size: tuple[int, int] | None = DEFAULT_RGB_SIZE,
    snapshot_path: str | os.PathLike[str] = SNAPSHOT_PATH,
    snapshot_only: bool = False,
) -> AriaRig:
    """The Aria Gen 2 front SLAM pair and RGB camera of the real sample recording.

    Args:
        vrs_path: a Gen 2 VRS file to read the calibration from. ``None``: the
            shared sample (:data:`DEFAULT_GEN2_VRS`) if it exists, else
            the embedded snapshot (same numbers).
        rgb_size: (width, height) of the simulated RGB camera (default 672x504 =
            full 2016x1512 / 3); ``None`` keeps the full resolution.
        snapshot_path: the snapshot to fall back on.
        snapshot_only: ignore any VRS file and use the snapshot.
    """
    if snapshot_only:
        vrs_path = None
    elif vrs_path is None and DEFAULT_GEN2_VRS.is_file():
        vrs_path = DEFAULT_GEN2_VRS
    if vrs_path is not None:
        from aina_pipe.sources.aria import read_aria_device_calibration

        cams = read_aria_device_calibration(vrs_path).cameras
        source = str(vrs_path)
    else:
        cams = read_calibration_snapshot(snapshot_path)
        source = str(snapshot_path)
    missing = [lab for lab in GEN2_LABELS.values() if lab not in cams]
    if missing:
        raise ValueError(f"{source}: no calibration for {missing} (cameras: {sorted(cams)})")
    rgb = cams[GEN2_LABELS["rgb"]]
    if rgb_size is not None:
        rgb = rescale_calibration(rgb, *rgb_size)
    return AriaRig(
        slam_left=cams[GEN2_LABELS["slam_left"]],
        slam_right=cams[GEN2_LABELS["slam_right"]],
        rgb=rgb,
        source=source,
    )
