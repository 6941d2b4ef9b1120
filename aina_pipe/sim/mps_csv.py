"""The MPS files an in-the-wild recording carries, in Project Aria's CSV formats:
``closed_loop_trajectory.csv`` (device poses, velocities) and ``hand_tracking_results.csv`` v2
(21 landmarks, wrist poses, palm and wrist normals, in the device frame). Metres, microseconds."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from aina_pipe.geometry.rotations import so3_log

from aina_pipe.sim.transforms import quat_xyzw

_TRAJ_COLUMNS = (
    "graph_uid", "tracking_timestamp_us", "utc_timestamp_ns",
    "tx_world_device", "ty_world_device", "tz_world_device",
    "qx_world_device", "qy_world_device", "qz_world_device", "qw_world_device",
    "device_linear_velocity_x_device", "device_linear_velocity_y_device", "device_linear_velocity_z_device",
    "angular_velocity_x_device", "angular_velocity_y_device", "angular_velocity_z_device",
    "gravity_x_world", "gravity_y_world", "gravity_z_world", "quality_score",
)


def mps_trajectory_header() -> str:
    """The MPS ``closed_loop_trajectory.csv`` header (without the optional geo columns)."""
    return ",".join(_TRAJ_COLUMNS)


def mps_hand_tracking_header() -> str:
    """The MPS ``hand_tracking_results.csv`` v2 header (landmarks, wrist poses, palm/wrist normals)."""
    cols = ["tracking_timestamp_us"]
    for side in ("left", "right"):
        cols.append(f"{side}_tracking_confidence")
        for i in range(21):
            cols += [f"{a}_{side}_landmark_{i}_device" for a in ("tx", "ty", "tz")]
    for side in ("left", "right"):
        cols += [f"{a}_{side}_device_wrist" for a in ("tx", "ty", "tz", "qx", "qy", "qz", "qw")]
    for side in ("left", "right"):
        for what in ("palm", "wrist"):
            cols += [f"{a}_{side}_{what}_device" for a in ("nx", "ny", "nz")]
    return ",".join(cols)


def write_trajectory_csv(path: Path, ts_ns: np.ndarray, utc0_ns: int, T: np.ndarray, graph_uid: str) -> None:
    n = len(ts_ns)
    t = ts_ns.astype(np.float64) * 1e-9
    p = T[:, :3, 3]
    R = T[:, :3, :3]
    if n > 1:
        v_world = np.gradient(p, t, axis=0)
        w = np.zeros((n, 3))
        for k in range(n):
            a, b = max(k - 1, 0), min(k + 1, n - 1)
            w[k] = so3_log(R[a].T @ R[b]) / (t[b] - t[a])  # body-frame angular velocity
    else:
        v_world, w = np.zeros((n, 3)), np.zeros((n, 3))
    v_dev = np.einsum("kji,kj->ki", R, v_world)
    q = quat_xyzw(R)
    lines = [mps_trajectory_header()]
    for k in range(n):
        us = int(ts_ns[k]) // 1000
        vals = [graph_uid, str(us), str(int(utc0_ns) + int(ts_ns[k]))]
        vals += [f"{x:.9f}" for x in p[k]] + [f"{x:.9f}" for x in q[k]]
        vals += [f"{x:.6f}" for x in v_dev[k]] + [f"{x:.6f}" for x in w[k]]
        vals += ["0.000000", "0.000000", "-9.810000", "1.000000"]
        lines.append(",".join(vals))
    path.write_text("\n".join(lines) + "\n")


def write_hand_csv(path: Path, ts_ns: np.ndarray, tracked: np.ndarray, conf: np.ndarray,
                    lm_dev: np.ndarray, T_dev_wrist: np.ndarray, palm_n: np.ndarray, wrist_n: np.ndarray) -> None:
    lines = [mps_hand_tracking_header()]
    zeros63 = ",".join(["0"] * 63)
    missing_wrist = "0,0,0,0,0,0,1"
    for k in range(len(ts_ns)):
        vals = [str(int(ts_ns[k]) // 1000), "-1", zeros63]
        if tracked[k]:
            vals.append(f"{conf[k]:.6f}")
            vals.append(",".join(f"{x:.7f}" for x in lm_dev[k].reshape(-1)))
        else:
            vals += ["-1", zeros63]
        vals.append(missing_wrist)
        if tracked[k]:
            q = quat_xyzw(T_dev_wrist[k][:3, :3])[0]
            vals.append(",".join(f"{x:.7f}" for x in (*T_dev_wrist[k][:3, 3], *q)))
        else:
            vals.append(missing_wrist)
        vals.append("0,0,0,0,0,0")
        if tracked[k]:
            vals.append(",".join(f"{x:.7f}" for x in (*palm_n[k], *wrist_n[k])))
        else:
            vals.append("0,0,0,0,0,0")
        lines.append(",".join(vals))
    path.write_text("\n".join(lines) + "\n")
