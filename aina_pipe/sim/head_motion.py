"""The head of a person wearing the glasses: the device's forward / up axes and a smooth,
low-frequency motion around a pose that looks at the object. World frame z up, metres, radians."""
from __future__ import annotations

import math

import numpy as np

from aina_pipe.sim.transforms import axis_angle_rotation


def device_axes(rig) -> tuple[np.ndarray, np.ndarray]:
    """(forward, up) of the glasses in the device frame: bisector of the front SLAM optical axes,
    and the mean of their image-up (-y) axes made orthogonal to it."""
    zl = rig.slam_left.T_device_camera[:3, 2]
    zr = rig.slam_right.T_device_camera[:3, 2]
    f = zl + zr
    f /= np.linalg.norm(f)
    up = -(rig.slam_left.T_device_camera[:3, 1] + rig.slam_right.T_device_camera[:3, 1])
    up -= f * np.dot(up, f)
    return f, up / np.linalg.norm(up)


def _R_world_device(fwd_dev, up_dev, fwd_world, up_world=(0.0, 0.0, 1.0)) -> np.ndarray:
    def frame(f, u):
        f = np.asarray(f, float) / np.linalg.norm(f)
        u = np.asarray(u, float) - f * np.dot(u, f)
        u /= np.linalg.norm(u)
        return np.stack([f, u, np.cross(f, u)], axis=1)

    return frame(fwd_world, up_world) @ frame(fwd_dev, up_dev).T


class HeadMotion:
    """Smooth, low-frequency head motion around a base pose that looks at the object.

    Position drift: 3 sinusoids per axis (0.05-0.35 Hz), ~1-3 cm each; gaze: the look-at point
    follows the hand's palm with a small weight through a critically damped first-order lag
    (tau ~0.6 s), plus yaw/pitch/roll wobble of 1-3 degrees at 0.05-0.3 Hz."""

    def __init__(self, rng: np.random.Generator, eye: np.ndarray, target: np.ndarray, fwd_dev, up_dev):
        self.eye, self.target = np.asarray(eye, float), np.asarray(target, float)
        self.fwd_dev, self.up_dev = fwd_dev, up_dev
        self.pos_amp = rng.uniform(0.004, 0.012, (3, 3))
        self.pos_f = rng.uniform(0.05, 0.35, (3, 3))
        self.pos_ph = rng.uniform(0, 2 * np.pi, (3, 3))
        self.rot_amp = np.radians(rng.uniform(0.4, 1.2, (3, 2)))
        self.rot_f = rng.uniform(0.05, 0.3, (3, 2))
        self.rot_ph = rng.uniform(0, 2 * np.pi, (3, 2))
        self.follow = float(rng.uniform(0.1, 0.3))
        self.tau = float(rng.uniform(0.5, 0.9))
        self.roll0 = float(np.radians(rng.uniform(-4, 4)))
        self._gaze = None
        self._t = None

    def pose(self, t: float, hand_point: np.ndarray) -> np.ndarray:
        want = self.target + self.follow * (np.asarray(hand_point, float) - self.target)
        if self._gaze is None:
            self._gaze = want.copy()
        else:
            a = 1.0 - math.exp(-(t - self._t) / self.tau)
            self._gaze = self._gaze + a * (want - self._gaze)
        self._t = t
        drift = (self.pos_amp * np.sin(2 * np.pi * self.pos_f * t + self.pos_ph)).sum(axis=1)
        eye = self.eye + drift
        R = _R_world_device(self.fwd_dev, self.up_dev, self._gaze - eye)
        ang = (self.rot_amp * np.sin(2 * np.pi * self.rot_f * t + self.rot_ph)).sum(axis=1)
        # wobble about the device's own axes: yaw about up, pitch about right, roll about forward
        fwd_w, up_w = R @ self.fwd_dev, R @ self.up_dev
        right_w = np.cross(fwd_w, up_w)
        dR = axis_angle_rotation(up_w, ang[0]) @ axis_angle_rotation(right_w, ang[1]) \
            @ axis_angle_rotation(fwd_w, ang[2] + self.roll0)
        T = np.eye(4)
        T[:3, :3] = dR @ R
        T[:3, 3] = eye
        return T
