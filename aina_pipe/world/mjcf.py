"""MuJoCo conventions the task scenes (:mod:`aina_pipe.sim.scenes`) and the robot model
(:mod:`aina_pipe.robot.model`) share: collision bits, the hand's contact parameters, the
timestep, and deterministic MJCF number formatting."""
from __future__ import annotations

import math

import numpy as np

# collision bits: world/objects touch everything; hands (the human proxy and the robot's) touch the
# world and objects but not each other's pieces
OBJ_CONTYPE, OBJ_CONAFF = 1, 3
HAND_CONTYPE, HAND_CONAFF = 2, 1

# hand contacts are stiffer than the proxy's weld (and dominate the mix), so a pressing fingertip
# stops at the surface and the weld stretches instead of the fingertip tunnelling into the object
HAND_CONTACT = 'solref="0.004 1" solimp="0.95 0.99 0.001" solmix="10"'
HAND_FRICTION = (1.2, 0.02, 0.001)

TIMESTEP = 0.002  # s, the physics step of every scene


def fmt(*xs: float) -> str:
    """Canonical float formatting for the MJCF (deterministic strings)."""
    out = []
    for x in np.asarray(xs, dtype=float).ravel():
        v = float(x)
        if abs(v) < 1e-12:
            v = 0.0
        out.append(f"{v:.9g}")
    return " ".join(out)


def mat2quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> MuJoCo quaternion (w, x, y, z)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q
