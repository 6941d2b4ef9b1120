"""Rigid transforms of the recording simulator: 4x4 float64 ``T_a_b`` maps points in frame b to
frame a; metres, radians."""
from __future__ import annotations

import numpy as np


def quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Rotation(s) (..., 3, 3) -> (K, 4) quaternions (x, y, z, w), w >= 0."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(np.asarray(R, float)).as_quat()  # x, y, z, w
    q = np.atleast_2d(q)
    q[q[:, 3] < 0] *= -1
    return q


def invert_transform(T: np.ndarray) -> np.ndarray:
    """The inverse of rigid transform(s) (..., 4, 4)."""
    T = np.asarray(T, float)
    out = np.zeros_like(T)
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def transform_points(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Points (N, 3) in frame b -> frame a by ``T_a_b`` (4, 4)."""
    return P @ T[:3, :3].T + T[:3, 3]


def axis_angle_rotation(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` about ``axis`` (any length)."""
    from scipy.spatial.transform import Rotation

    a = np.asarray(axis, float)
    return Rotation.from_rotvec(a / np.linalg.norm(a) * angle).as_matrix()
