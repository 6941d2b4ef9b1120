"""Gravity-aligned worlds: the rotation that turns a trajectory's world frame z up.

A trajectory stores gravity in its world frame (MPS ``gravity_x/y/z_world``, VIO
``gravity_odometry``), pointing down, m/s². The pipeline's ``world`` is z up, so
the world is turned by the smallest rotation taking gravity onto -z: a y-up world with gravity
(0, -9.81, 0) becomes z up, a z-up one is left exactly as it is (identity, no arithmetic).

Checks: no gravity at all → z up is assumed, with a warning; a sample's direction more than
``MAX_SPREAD_DEG`` from the recording's mean → RecordingError (no single rotation levels it); a
magnitude far from 9.81 m/s² → a warning (the direction is still used).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from .errors import RecordingError

STANDARD_GRAVITY = 9.81       # m/s²
MAX_SPREAD_DEG = 2.0          # largest angle between one sample's gravity and the recording's mean
MAGNITUDE_TOLERANCE = 0.5     # m/s² around STANDARD_GRAVITY
_MEASURED = 1e-6              # m/s²: shorter vectors (zeros) are no measurement


@dataclass
class WorldLeveling:
    """The rotation ``R_zup_world`` (3, 3) applied to a trajectory's world, and why."""

    R_zup_world: np.ndarray
    source: str                       # "trajectory" (measured) or "assumed" (no gravity stored)
    gravity_world: list[float] | None = None   # mean gravity in the original world, m/s²
    spread_deg: float | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def rotation_deg(self) -> float:
        return math.degrees(math.acos(np.clip((np.trace(self.R_zup_world) - 1) / 2, -1.0, 1.0)))

    def apply(self, T_world_device: np.ndarray) -> np.ndarray:
        """(T, 4, 4) poses in the z-up world; the same array when the rotation is the identity."""
        if np.array_equal(self.R_zup_world, np.eye(3)):
            return T_world_device
        R = np.eye(4)
        R[:3, :3] = self.R_zup_world
        return R @ T_world_device

    def attrs(self) -> dict:
        """JSON-able record for the entry's attrs."""
        return {"source": self.source, "gravity_world_m_s2": self.gravity_world, "spread_deg": self.spread_deg,
                "R_zup_world": self.R_zup_world.tolist(), "rotation_deg": self.rotation_deg}


def level_world(gravity_world: np.ndarray | None, path: str | os.PathLike[str]) -> WorldLeveling:
    """The leveling of the trajectory read from ``path`` given its (N, 3) gravity samples
    (world frame, m/s²; None, NaN or zero rows: not stored).

    Raises:
        RecordingError: the gravity direction varies by more than ``MAX_SPREAD_DEG``.
    """
    g = np.empty((0, 3)) if gravity_world is None else np.asarray(gravity_world, dtype=np.float64).reshape(-1, 3)
    norm = np.linalg.norm(g, axis=1)
    measured = np.isfinite(norm) & (norm > _MEASURED)
    if not measured.any():
        return WorldLeveling(np.eye(3), "assumed", warnings=[
            f"{os.fspath(path)}: the trajectory stores no gravity (gravity_x/y/z_world): its world is assumed z up"])
    g, norm = g[measured], norm[measured]
    mean = (g / norm[:, None]).mean(axis=0)
    mean /= np.linalg.norm(mean)
    spread = float(np.degrees(np.arccos(np.clip((g / norm[:, None]) @ mean, -1.0, 1.0))).max())
    if spread > MAX_SPREAD_DEG:
        raise RecordingError(path, f"the trajectory's gravity direction strays up to {spread:.1f}° from its mean "
                                   f"over the recording (more than {MAX_SPREAD_DEG}°): no single rotation makes its "
                                   "world z up")
    magnitude = float(np.median(norm))
    out = WorldLeveling(_rotation_onto_down(mean), "trajectory", (mean * magnitude).tolist(), spread)
    if abs(magnitude - STANDARD_GRAVITY) > MAGNITUDE_TOLERANCE:
        out.warnings.append(f"{os.fspath(path)}: the trajectory's gravity is {magnitude:.3g} m/s², not "
                            f"~{STANDARD_GRAVITY} (other units?): only its direction is used")
    return out


def _rotation_onto_down(direction: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the unit vector ``direction`` onto (0, 0, -1); exactly the
    identity when it is (0, 0, -1) already."""
    down = np.array([0.0, 0.0, -1.0])
    if np.array_equal(direction, down):
        return np.eye(3)
    c = float(direction @ down)
    if c < -1 + 1e-12:                        # gravity along +z: half a turn about x
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(direction, down)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1 + c)
