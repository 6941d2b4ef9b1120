"""Rotation helpers shared by the readers, the simulator and the alignment: the rotation about z,
and the SO(3) logarithm and exponential (rotation vectors in rad, about the axis they point along)."""
from __future__ import annotations

import math

import numpy as np


def rot_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation by ``yaw`` (rad) about z."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def so3_log(R: np.ndarray) -> np.ndarray:
    """(3,) rotation vector of the (3, 3) rotation ``R`` (accurate up to angles of π)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def so3_exp(w: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of the (3,) rotation vector ``w`` (Rodrigues' formula)."""
    angle = float(np.linalg.norm(w))
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if angle < 1e-9:
        return np.eye(3) + K
    K = K / angle
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)
