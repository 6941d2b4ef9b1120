"""Closure on a picked object, decided from the predicted fingertips and the object's observed points.

AINA's grasp heuristic (:mod:`aina_pipe.robot.grasp`) closes a thumb–finger pair when their tips
come within a fixed gap (5 cm); a grip on a 6.4 cm toy leaves 5.8–7.5 cm, so it never fires, and
whether a grasp holds hinges on a few mm of the prediction.  :class:`ObjectClosure` closes a pair
when it straddles the object instead:

- **engage**: the object's centre ``c`` (median of its observed points) projects between the
  thumb and the finger (0 < lambda < 1 along their axis), lies within the object's half-width of
  that axis, the pair's midpoint is no higher than ``c`` (z up: a hand still coming down onto the
  object does not close above it and push it into the table), and the pair's surplus — half of
  its separation less the object's width along its axis (the 2nd–98th percentile extent of the
  points projected on it) — is at most ``reach_m``;
- **close**: an engaged pair is commanded about its predicted midpoint to the object's width
  (taken when it engaged) less 2 ``squeeze_m``: each fingertip ``squeeze_m`` inside the observed
  surface, as the person's pads press in, so the grip force does not hinge on the prediction;
- **let go**: when the prediction opens (the surplus exceeds its smallest since the pair
  engaged by ``release_m``) or the pair no longer straddles the object (lambda outside (0, 1), or
  the axis farther than the half-width plus ``reach_m`` from ``c``).

Frames: one frame for every argument (the rollout's robot base frame), metres; fingertips
thumb..pinky.
"""

from __future__ import annotations

import numpy as np

from aina_pipe.params.rollout import RolloutParams as _STAGE  # the closure's lengths: the rollout's


def straddle(thumb, finger, points) -> tuple[float, float, float, np.ndarray]:
    """``(lambda, distance of the centre from the axis, width along the axis, unit axis (3,))`` of
    the pair ``thumb`` (3,) -> ``finger`` (3,) about ``points`` (N, 3) (finite points, N >= 1)."""
    axis = np.asarray(finger, float) - np.asarray(thumb, float)
    L = float(np.linalg.norm(axis))
    if L < 1e-9:
        return float("nan"), float("inf"), 0.0, np.zeros(3)
    u = axis / L
    c = np.median(points, axis=0)
    along = float((c - thumb) @ u)
    perp = float(np.linalg.norm(c - thumb - along * u))
    lo, hi = np.percentile(points @ u, [2.0, 98.0])
    return along / L, perp, float(hi - lo), u


class ObjectClosure:
    """Closes the predicted fingertips on a picked object (see the module docstring), one rollout
    at a time: it remembers per finger (index..pinky) whether its pair with the thumb is engaged,
    the object's width along the pair's axis when it engaged and the pair's smallest surplus since."""

    def __init__(self, *, reach_m: float = _STAGE.closure_reach_m, squeeze_m: float = _STAGE.closure_squeeze_m,
                 release_m: float = _STAGE.closure_release_m, min_points: int = 10):
        if not (reach_m > 0 and squeeze_m >= 0 and release_m > 0 and int(min_points) >= 1):
            raise ValueError(f"reach_m and release_m must be > 0, squeeze_m >= 0 and min_points >= 1, got "
                             f"{reach_m}, {squeeze_m}, {release_m}, {min_points}")
        self.reach_m, self.squeeze_m, self.release_m = float(reach_m), float(squeeze_m), float(release_m)
        self.min_points = int(min_points)
        self.width = np.full(4, np.nan)    # the object's width along each engaged pair's axis (m)
        self.surplus = np.full(4, np.nan)  # each engaged pair's smallest surplus since it engaged (m)
        self.shift = None                  # (3,) the grip's offset onto the object, taken when it engaged (m)

    @property
    def engaged(self) -> np.ndarray:
        """(4,) bool: which fingers (index..pinky) are closed with the thumb on the object."""
        return np.isfinite(self.width)

    def __call__(self, predicted, object_points) -> np.ndarray:
        """This step's targets (5, 3) from the ``predicted`` fingertips (5, 3) and the picked
        object's observed ``object_points`` (N, 3; non-finite ones ignored); ``predicted`` is not
        modified.  Fewer than ``min_points`` finite points: every pair lets go."""
        F = np.asarray(predicted, float)
        if F.shape != (5, 3) or not np.isfinite(F).all():
            raise ValueError(f"predicted must be finite (5, 3) fingertips, got shape {F.shape}")
        P = np.asarray(object_points, float).reshape(-1, 3)
        P = P[np.isfinite(P).all(axis=1)]
        out = F.copy()
        if len(P) < self.min_points:
            self.width[:], self.surplus[:], self.shift = np.nan, np.nan, None
            return out
        thumbs, centre = [], np.median(P, axis=0)
        for i in range(4):
            lam, perp, width, u = straddle(F[0], F[i + 1], P)
            surplus = (float(np.linalg.norm(F[i + 1] - F[0])) - (width if np.isnan(self.width[i]) else self.width[i])) / 2
            if self.engaged[i]:
                self.surplus[i] = min(self.surplus[i], surplus)
                if not (0.0 < lam < 1.0 and perp <= self.width[i] / 2 + self.reach_m
                        and surplus <= self.surplus[i] + self.release_m):
                    self.width[i] = self.surplus[i] = np.nan
            elif (0.0 < lam < 1.0 and perp <= width / 2 and surplus <= self.reach_m
                  and (F[0, 2] + F[i + 1, 2]) / 2 <= centre[2]):
                self.width[i], self.surplus[i] = width, surplus
            if self.engaged[i]:
                mid = (F[0] + F[i + 1]) / 2
                half = min(max(self.width[i] / 2 - self.squeeze_m, 0.0), float(np.linalg.norm(F[i + 1] - mid)))
                out[i + 1] = mid + half * u
                thumbs.append(mid - half * u)
        if not thumbs:
            self.shift = None
            return out
        out[0] = np.mean(thumbs, axis=0)
        if self.shift is None:
            self.shift = np.median(P, axis=0) - out[[0, *(1 + np.flatnonzero(self.engaged))]].mean(axis=0)
            self.shift[2] = 0.0
        return out + self.shift
