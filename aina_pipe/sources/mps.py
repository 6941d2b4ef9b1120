"""Readers of Aria's Machine Perception Services outputs through ``projectaria_tools.core.mps``:
the closed-loop trajectory (device poses in MPS's gravity-aligned world frame) and hand tracking
(21 landmarks per hand in the device frame, Aria's landmark order). Metres, int64 nanosecond
timestamps on the device clock; ``projectaria_tools`` is imported inside the functions.
"""
from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from aina_pipe.world.hand_topology import (FINGERTIP_INDICES, LANDMARK_NAMES, NUM_LANDMARKS,  # noqa: F401
                                          PALM_CENTER_INDEX, WRIST_INDEX)

from .errors import RecordingError

# Aria's 21-landmark order (projectaria_tools.core.mps.hand_tracking.HandLandmark): one home, world/.
HAND_LANDMARK_NAMES, NUM_HAND_LANDMARKS = LANDMARK_NAMES, NUM_LANDMARKS


def _td_ns(td: timedelta) -> int:
    """A timedelta as integer nanoseconds (microsecond resolution)."""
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


def hands_to_arrays(results: Sequence[Any], source: str) -> MpsHandTracking:
    """projectaria_tools ``HandTrackingResult`` s (MPS csv rows or on-device samples) as arrays, by time."""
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
    return hands_to_arrays(results, f"mps:{path}")


def find_mps_file(mps_dir: Path, standard: Sequence[str], pattern: str) -> Path | None:
    """The first of the ``standard`` paths below ``mps_dir`` that exists, else the last file matching
    ``pattern`` anywhere below it; None if there is none."""
    for rel in standard:
        if (mps_dir / rel).is_file():
            return mps_dir / rel
    found = sorted(p for p in mps_dir.rglob(pattern) if p.is_file())
    return found[-1] if found else None  # e.g. prefer *_v2.csv over *_v1.csv
