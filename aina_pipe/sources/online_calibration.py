"""MPS online calibration (``slam/online_calibration.jsonl``): the SLAM cameras' calibration as
MPS re-estimates it over a recording, read with projectaria_tools' MPS reader.

Time: ``timestamps_ns`` are the samples' ``tracking_timestamp`` (device clock, ns), the clock of
the recording's frames. Frames: ``T_device_camera`` (4, 4) maps each camera's frame (OpenCV
axes) to the device frame, as in the factory calibration. The file has no image size or valid
radius; :func:`calibration_at` takes those from the factory calibration of the same camera.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path

import numpy as np

from .errors import RecordingError

STANDARD_PATHS = ("slam/online_calibration.jsonl", "online_calibration.jsonl")


@dataclass(eq=False)
class OnlineCalibration:
    """Per sample and camera label: projection parameters (N, P) and ``T_device_camera`` (N, 4, 4)."""

    path: str
    timestamps_ns: np.ndarray
    params: dict[str, np.ndarray]
    T_device_camera: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.timestamps_ns)


def find_online_calibration(mps_dir: str | os.PathLike[str] | None) -> Path | None:
    """The online-calibration file of an MPS folder (its standard place first), or None."""
    if not mps_dir or not Path(mps_dir).is_dir():
        return None
    root = Path(mps_dir)
    for rel in STANDARD_PATHS:
        if (root / rel).is_file():
            return root / rel
    found = sorted(p for p in root.rglob("online_calibration*.jsonl") if p.is_file())
    return found[-1] if found else None


def read_online_calibration(path: str | os.PathLike[str], labels: tuple[str, ...]) -> OnlineCalibration:
    """The samples of ``labels`` (e.g. the front SLAM pair), sorted by time.

    Raises:
        RecordingError: the file is empty, not the JSON lines MPS writes, or lacks a camera.
    """
    from projectaria_tools.core import mps

    path = Path(path)
    if not path.is_file() or path.stat().st_size == 0:
        raise RecordingError(path, "MPS online calibration file is missing or empty")
    try:
        samples = mps.read_online_calibration(str(path))
    except RuntimeError as exc:  # the library's JSON parser names line and column
        raise RecordingError(path, f"MPS online calibration could not be read by projectaria_tools ({exc})") from None
    if not samples:
        raise RecordingError(path, "MPS online calibration has no sample")
    ts = np.array([s.tracking_timestamp // timedelta(microseconds=1) for s in samples], dtype=np.int64) * 1000
    params, T = {}, {}
    for label in labels:
        cams = [s.get_camera_calib(label) for s in samples]
        missing = [i for i, c in enumerate(cams) if c is None]
        if missing:
            raise RecordingError(path, f"MPS online calibration has no camera {label!r} in sample {missing[0]} "
                                       f"(of {len(samples)})")
        params[label] = np.stack([np.asarray(c.get_projection_params(), np.float64) for c in cams])
        T[label] = np.stack([np.asarray(c.get_transform_device_camera().to_matrix(), np.float64) for c in cams])
    order = np.argsort(ts, kind="stable")
    return OnlineCalibration(str(path), ts[order], {k: v[order] for k, v in params.items()},
                             {k: v[order] for k, v in T.items()})


def calibration_at(factory, params: np.ndarray, T_device_camera: np.ndarray):
    """The factory :class:`~aina_pipe.sources.aria.AriaCameraCalibration` with online parameters
    and extrinsics (image size, valid radius and model from the factory)."""
    from .aria import camera_calibration_from_dict

    d = factory.to_dict()
    if len(params) != len(d["params"]):
        raise ValueError(f"camera {factory.label}: the online calibration has {len(params)} projection parameters, "
                         f"its {d['model']} factory calibration {len(d['params'])}")
    d["params"] = [float(v) for v in params]
    d["T_device_camera"] = np.asarray(T_device_camera, np.float64).tolist()
    return camera_calibration_from_dict(d)
