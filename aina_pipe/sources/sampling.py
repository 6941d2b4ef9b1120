"""Resampling sensor streams on a grid of target times (int64 ns on the device clock): the samples
around or nearest to each target, and device poses (4x4 ``T_world_device``, m) interpolated between
trajectory samples.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from aina_pipe.geometry.rotations import so3_exp, so3_log

from .errors import RecordingError


def interpolate_pose(Ta: np.ndarray, Tb: np.ndarray, alpha: float) -> np.ndarray:
    """Rotation by geodesic (slerp), translation linear, alpha in [0, 1]."""
    out = np.eye(4)
    Ra, Rb = Ta[:3, :3], Tb[:3, :3]
    out[:3, :3] = Ra @ so3_exp(alpha * so3_log(Ra.T @ Rb))
    out[:3, 3] = (1 - alpha) * Ta[:3, 3] + alpha * Tb[:3, 3]
    return out


def bracket(ts: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices (lo, hi) of the samples at or around each target (lo == hi on an exact hit)."""
    n = len(ts)
    hi = np.searchsorted(ts, targets, side="left").clip(0, n - 1)
    lo = np.where(ts[hi] > targets, hi - 1, hi).clip(0, n - 1)
    hi = np.where(ts[lo] == targets, lo, hi)
    return lo, hi


def nearest(ts: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the nearest sample per target (ties go to the earlier one) and the signed offset."""
    lo, hi = bracket(ts, targets)
    pick = np.where(np.abs(ts[hi] - targets) < np.abs(ts[lo] - targets), hi, lo)
    return pick.astype(np.int64), (ts[pick] - targets).astype(np.int64)


def check_overlap(src_path: str | Path, what: str, ts: np.ndarray, targets: np.ndarray, vrs: Path) -> None:
    """Raise RecordingError naming ``src_path`` when its samples ``ts`` do not overlap the frames'
    ``targets`` of the recording ``vrs`` at all (a file from another recording)."""
    if ts.size == 0 or ts[-1] < targets[0] or ts[0] > targets[-1]:
        span = "no samples" if ts.size == 0 else f"device time [{ts[0] / 1e9:.3f} s, {ts[-1] / 1e9:.3f} s]"
        raise RecordingError(
            src_path,
            f"{what} covers {span} but the frames of {vrs} span "
            f"[{targets[0] / 1e9:.3f} s, {targets[-1] / 1e9:.3f} s]: no overlap "
            "(is it from another recording?)",
        )


def sample_poses(
    ts: np.ndarray, get_pose, targets: np.ndarray, max_gap_ns: int, get_session=None
) -> tuple[np.ndarray, np.ndarray]:
    """(T, 4, 4) poses at ``targets`` (NaN outside the samples ``ts``, across a gap over
    ``max_gap_ns`` or a change of session) and (T,) validity; ``get_pose(i)`` (4, 4) and
    ``get_session(i)`` are called once per sample used."""
    lo, hi = bracket(ts, targets)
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
            out[k] = interpolate_pose(Ta, pose(b), alpha)
        valid[k] = np.all(np.isfinite(out[k]))
    return out, valid
