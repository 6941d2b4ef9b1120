"""Hand motions as keyframes joined by minimum-jerk segments (Flash & Hogan 1985), sampled into
frames: ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵``, τ = t / duration, so velocity and acceleration are zero at
both ends of every segment; positions and finger joints interpolate linearly in ``s``,
orientations by slerp in ``s``. The task planners that make the keyframes are
:mod:`aina_pipe.sim.motion`. World frame, z up, metres, seconds.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from aina_pipe.sim import hand as H

PHASES: tuple[str, ...] = ("approach", "contact", "act", "release", "retreat")


# ----------------------------------------------------------------------------- minimum jerk
def min_jerk(tau) -> np.ndarray:
    """Minimum-jerk time scaling s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (τ clipped to [0, 1])."""
    t = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    return t ** 3 * (10.0 - 15.0 * t + 6.0 * t * t)


def min_jerk_velocity(tau, duration: float = 1.0) -> np.ndarray:
    """ds/dt of :func:`min_jerk` for a segment of ``duration`` seconds."""
    t = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    return 30.0 * t ** 2 * (1.0 - t) ** 2 / duration


def min_jerk_acceleration(tau, duration: float = 1.0) -> np.ndarray:
    """d²s/dt² of :func:`min_jerk` for a segment of ``duration`` seconds."""
    t = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    return 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t) / duration ** 2


def min_jerk_segment(p0, p1, duration: float, t) -> np.ndarray:
    """Positions (N, D) of a rest-to-rest minimum-jerk move p0 → p1 at times ``t`` (s from start)."""
    p0, p1 = np.atleast_1d(np.asarray(p0, float)), np.atleast_1d(np.asarray(p1, float))
    s = min_jerk(np.asarray(t, float) / duration)
    return p0 + s[:, None] * (p1 - p0)


def _segment_index(times: np.ndarray, durations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment index and normalised time τ for each sample time (last sample in the last segment)."""
    ends = np.cumsum(durations)
    starts = ends - durations
    k = np.clip(np.searchsorted(ends, times, side="right"), 0, len(durations) - 1)
    tau = (times - starts[k]) / durations[k]
    return k, np.clip(tau, 0.0, 1.0)


def min_jerk_path(waypoints, durations, t) -> np.ndarray:
    """Multi-segment minimum-jerk path through ``waypoints`` (K+1, D) with ``durations`` (K,).

    The hand is at rest at every waypoint (zero velocity and acceleration at all segment
    ends). ``t`` are sample times in seconds from the first waypoint; returns (N, D).
    """
    W = np.asarray(waypoints, float)
    d = np.asarray(durations, float)
    if W.ndim == 1:
        W = W[:, None]
    if len(W) != len(d) + 1:
        raise ValueError("need one more waypoint than durations")
    if np.any(d <= 0):
        raise ValueError("segment durations must be positive")
    k, tau = _segment_index(np.asarray(t, float), d)
    s = min_jerk(tau)
    return W[k] + s[:, None] * (W[k + 1] - W[k])


def slerp_min_jerk(R0, R1, duration: float, t) -> Rotation:
    """Orientations from R0 to R1 by slerp with minimum-jerk time scaling (scipy Rotations)."""
    r = Rotation.concatenate([_as_rot(R0), _as_rot(R1)])
    return Slerp([0.0, 1.0], r)(min_jerk(np.asarray(t, float) / duration))


def _as_rot(R) -> Rotation:
    return R if isinstance(R, Rotation) else Rotation.from_matrix(np.asarray(R, float)[:3, :3])


# ----------------------------------------------------------------------------- keyframes -> frames
@dataclass
class Keyframe:
    """A rest pose of the hand, reached from the previous keyframe in ``duration`` s."""

    T_world_wrist: np.ndarray
    q: np.ndarray            # (20,) joint vector (hand.JOINT_NAMES)
    duration: float          # 0 for the first keyframe
    phase: str


@dataclass
class HandMotion:
    """A sampled hand motion: per-frame poses, landmarks and phase labels.

    ``landmarks`` (T, 21, 3) and ``fingertips`` (T, 5, 3) are world-frame metres in
    Aria's order (thumb..pinky for fingertips); ``times`` (T,) seconds from the start;
    ``phases`` (T,) strings from :data:`PHASES`. ``contact_fingers`` are the fingertip
    indices (0 = thumb … 4 = pinky) that touch the object; ``effector`` (T, 3) is the
    task's effector point (pressing fingertip(s) mean, or the grip centre); ``info``
    records every sampled variation parameter.
    """

    times: np.ndarray
    poses: list
    landmarks: np.ndarray
    fingertips: np.ndarray
    phases: np.ndarray
    rate: float
    task: str = ""
    contact_fingers: tuple[int, ...] = ()
    effector: np.ndarray | None = None
    shape: H.HandShape | None = None
    keyframes: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.times)

    @property
    def T_world_wrist(self) -> np.ndarray:
        """(T, 4, 4) wrist poses."""
        return np.stack([p.T_world_wrist for p in self.poses])

    @property
    def joints(self) -> np.ndarray:
        """(T, 20) joint angles (hand.JOINT_NAMES order)."""
        return np.stack([p.joint_vector() for p in self.poses])

    def phase_mask(self, phase: str) -> np.ndarray:
        if phase not in PHASES:
            raise ValueError(f"unknown phase {phase!r}; phases are {PHASES}")
        return self.phases == phase

    def phase_span(self, phase: str) -> tuple[int, int]:
        """(first, last+1) frame indices of a phase (phases are contiguous)."""
        idx = np.nonzero(self.phase_mask(phase))[0]
        if len(idx) == 0:
            return (0, 0)
        return int(idx[0]), int(idx[-1]) + 1

    def speeds(self) -> np.ndarray:
        """(T-1, 21) frame-to-frame landmark speeds, m/s."""
        return np.linalg.norm(np.diff(self.landmarks, axis=0), axis=-1) / np.diff(self.times)[:, None]


def _tremor(times: np.ndarray, params: dict | None) -> np.ndarray:
    if not params:
        return np.zeros((len(times), 3))
    out = np.zeros((len(times), 3))
    for amp, f, phi, u in zip(params["amp"], params["freq"], params["phase"], params["dir"]):
        out += amp * np.sin(2 * np.pi * f * times + phi)[:, None] * np.asarray(u)[None, :]
    return out


def synthesize(keyframes: list[Keyframe], rate: float = 30.0, shape: H.HandShape | None = None,
               tremor: dict | None = None) -> tuple[np.ndarray, list, np.ndarray]:
    """Sample keyframes at ``rate`` Hz: (times (T,), poses list[HandPose], phases (T,) str)."""
    if len(keyframes) < 2:
        raise ValueError("a motion needs at least two keyframes")
    shape = H.DEFAULT_SHAPE if shape is None else shape
    d = np.array([k.duration for k in keyframes[1:]], float)
    total = float(d.sum())
    n = int(np.floor(total * rate + 1e-9)) + 1
    times = np.arange(n) / rate
    k, tau = _segment_index(times, d)
    s = min_jerk(tau)
    P = np.stack([kf.T_world_wrist[:3, 3] for kf in keyframes])
    Q = np.stack([np.asarray(kf.q, float) for kf in keyframes])
    pos = P[k] + s[:, None] * (P[k + 1] - P[k]) + _tremor(times, tremor)
    q = Q[k] + s[:, None] * (Q[k + 1] - Q[k])
    rots = np.empty((n, 3, 3))
    for j in range(len(d)):
        m = k == j
        if np.any(m):
            r = Rotation.from_matrix(np.stack([keyframes[j].T_world_wrist[:3, :3],
                                               keyframes[j + 1].T_world_wrist[:3, :3]]))
            rots[m] = Slerp([0.0, 1.0], r)(s[m]).as_matrix()
    poses = []
    for i in range(n):
        T = H.make_T(rots[i], pos[i])
        poses.append(H.HandPose.from_vector(q[i], T, shape))
    phases = np.array([keyframes[j + 1].phase for j in k], dtype="<U8")
    return times, poses, phases
