"""Test helpers for trajectories: MPS closed-loop csvs with their world turned (a y-up world) or
without their gravity columns."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

R_YUP_ZUP = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])   # z-up world -> y-up world (gravity -z -> -y)


def rotate_trajectory_csv(src: Path, dst: Path, R: np.ndarray, gravity=None) -> None:
    """Write ``src``'s closed-loop trajectory with its world turned by ``R`` (positions, device
    orientations, gravity; the device-frame velocities stay); ``gravity`` (N, 3) replaces the
    turned gravity, None keeps it."""
    from scipy.spatial.transform import Rotation

    rows = list(csv.DictReader(src.open()))
    for k, r in enumerate(rows):
        p = R @ [float(r[f"t{a}_world_device"]) for a in "xyz"]
        q = (Rotation.from_matrix(R) * Rotation.from_quat([float(r[f"q{a}_world_device"]) for a in "xyzw"])).as_quat()
        g = R @ [float(r[f"gravity_{a}_world"]) for a in "xyz"] if gravity is None else gravity[k]
        r.update({f"t{a}_world_device": repr(float(v)) for a, v in zip("xyz", p)})
        r.update({f"q{a}_world_device": repr(float(v)) for a, v in zip("xyzw", q)})
        r.update({f"gravity_{a}_world": repr(float(v)) for a, v in zip("xyz", g)})
    with dst.open("w", newline="") as fh:
        w = csv.DictWriter(fh, list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def drop_gravity_columns(src: Path, dst: Path) -> None:
    rows = list(csv.DictReader(src.open()))
    with dst.open("w", newline="") as fh:
        w = csv.DictWriter(fh, [c for c in rows[0] if not c.startswith("gravity_")], extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
