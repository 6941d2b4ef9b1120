"""Contact from fingertip trajectories: targets pushed past the contact along the motion.

A position-controlled hand presses on an object only as hard as its targets lie inside it: the
servos' force is their stiffness times the error.  A demonstrated trajectory stops where the
person's finger stopped, on the surface, so replayed as it is the robot touches the lever,
handle or toy and barely pushes (a toaster lever needs ~8 N at the bottom of its travel).  What
impedance control does on a real hand, :func:`push_past_contact` does on the targets: every
fingertip whose target is within ``radius_m`` of the observed object points is moved ``push_m``
further along the direction its target last travelled (the approach: down for a press, back
for a pull, inwards for a grasp), so the contact force no longer hinges on a few mm of the
trajectory.  A fingertip that has never moved (``min_motion_m`` over the window) is not pushed.

Frames: any one frame for every argument (the rollout uses the robot base frame), metres;
fingertips thumb..pinky.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from aina_pipe.params.rollout import RolloutParams as _STAGE  # the push's defaults: the rollout's


def motion_directions(recent_targets, *, min_motion_m: float = 0.005) -> np.ndarray:
    """Unit directions (5, 3) from the oldest to the newest of ``recent_targets`` (K, 5, 3),
    zero for fingertips that moved less than ``min_motion_m``."""
    R = np.asarray(recent_targets, float)
    if R.ndim != 3 or R.shape[1:] != (5, 3):
        raise ValueError(f"recent_targets must have shape (K, 5, 3), got {R.shape}")
    step = R[-1] - R[0]
    norm = np.linalg.norm(step, axis=1, keepdims=True)
    return np.where(norm >= min_motion_m, step / np.maximum(norm, 1e-12), 0.0)


def fingertips_in_contact(F, object_points, radius_m: float) -> np.ndarray:
    """(5,) bool: fingertip ``F`` (5, 3) within ``radius_m`` of one of ``object_points`` (N, 3)
    (non-finite points ignored)."""
    P = np.asarray(object_points, float).reshape(-1, 3)
    P = P[np.isfinite(P).all(axis=1)]
    if not len(P):
        return np.zeros(5, bool)
    d2 = ((np.asarray(F, float)[:, None, :] - P[None]) ** 2).sum(-1).min(axis=1)
    return d2 <= radius_m ** 2


class ContactPush:
    """Pushes each step's fingertip targets past the contact (see the module docstring), one
    rollout at a time: it remembers the last ``window`` targets and, per fingertip, the last
    direction it travelled at least ``min_motion_m`` in over them, so a press held at the bottom
    keeps pushing down until the plan moves the fingertip elsewhere."""

    def __init__(self, *, push_m: float = _STAGE.push_m, radius_m: float = _STAGE.push_radius_m, window: int = 5,
                 min_motion_m: float = 0.005):
        if not (push_m >= 0 and radius_m > 0 and min_motion_m >= 0 and int(window) >= 1):
            raise ValueError(f"push_m and min_motion_m must be >= 0, radius_m > 0 and window >= 1, got "
                             f"{push_m}, {radius_m}, {min_motion_m}, {window}")
        self.push_m, self.radius_m, self.min_motion_m = float(push_m), float(radius_m), float(min_motion_m)
        self.recent: deque[np.ndarray] = deque(maxlen=int(window) + 1)
        self.direction = np.zeros((5, 3))

    def __call__(self, targets, object_points) -> tuple[np.ndarray, np.ndarray]:
        """``(pushed targets (5, 3), in contact (5,) bool)`` for this step's ``targets`` (5, 3)
        and the observed ``object_points`` (N, 3); ``targets`` is not modified."""
        T = np.asarray(targets, float)
        if T.shape != (5, 3) or not np.isfinite(T).all():
            raise ValueError(f"targets must be finite (5, 3) fingertips, got shape {T.shape}")
        self.recent.append(T.copy())
        moved = motion_directions(np.stack(self.recent), min_motion_m=self.min_motion_m)
        fresh = np.abs(moved).sum(axis=1) > 0
        self.direction[fresh] = moved[fresh]
        touching = fingertips_in_contact(T, object_points, self.radius_m)
        return T + self.push_m * touching[:, None] * self.direction, touching
