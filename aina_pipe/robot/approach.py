"""The grasp approach of a pick: the predicted grip centred on the picked object as it comes down.

A pick's fingertip trajectory puts the grip where the demo's hand closed relative to the object's
observed cloud.  An in-the-wild demo's cloud is the side the glasses saw (its centre 2–3 cm off
the robot cameras' view of the same object), so its grip lands 2–3 cm off the object: the thumb
comes down on the toy's top, the hand rests on it 1–2 cm above its commanded height, the pads
close above the toy's equator and press it into the table.  :class:`GripCentring` moves the
predicted fingertips in the table plane so that the **grip centre** — the midpoint of the thumb
and the mean of the index and middle fingertips, the pair that opposes it — lies over the
object's **centre** (the centre of its points' 2nd–98th percentile box in x and y: the mean and
median of a one-sided view sit 0.5–1.2 cm towards the cameras, the box centre 0.2–0.3 cm):

- **arm**: the grip centre is more than 2 ``band_m`` above the object's top (its points' 98th
  percentile height), or the rollout has just begun (it starts from the demos' approach): the hand
  comes to the object from above or beside it, not holding it;
- **centre**: once armed, the fingertips move by ``w · s · (centre − grip centre)`` in x and y,
  ``w = clip((top + 2 band_m − z) / band_m, 0, 1)`` from the grip centre's height ``z`` (0 above
  the band, 1 within ``band_m`` of the top and below) and ``s`` from its distance ``d`` to the
  centre in the table plane: 1 within the object's half-extent ``r`` (half its box's diagonal),
  ``(2 r − d) / d`` out to ``2 r``, 0 beyond (the commanded grip's offset ``2 (d − r)`` grows
  with the predicted one: a hand passing by is not pulled in);
- **hold**: once the object's observed centre or top has moved ``MOVED_M`` from where it lay when
  the centring began, it is touched and moves with the hand: the shift is held (its height
  weight still follows ``z``);
- **end**: the grip centre back above 2 ``band_m`` over that top (the hand lifted the object, or
  left it): the shift is gone and the rule re-arms.

Frames: one frame for every argument (the rollout's robot base frame, z up), metres; fingertips
thumb..pinky.
"""

from __future__ import annotations

import numpy as np

from aina_pipe.params.rollout import RolloutParams as _STAGE  # the band's default: the rollout's

GRIP_FINGERS = (1, 2)  # index and middle: the fingertips the grip centre opposes to the thumb
MOVED_M = 0.01  # the object's observed centre or top this far from where it lay: touched (noise moves them <= 4.4 mm)


def grip_centre(F) -> np.ndarray:
    """(3,) the midpoint of the thumb and the mean of the index and middle fingertips of ``F`` (5, 3)."""
    F = np.asarray(F, float)
    return (F[0] + F[list(GRIP_FINGERS)].mean(axis=0)) / 2


def object_box(points) -> tuple[np.ndarray, float, float]:
    """(xy centre (2,), top height, half-extent in the table plane) of ``points`` (N, 3): the
    centre of the 2nd–98th percentile box in x and y, its 98th percentile z, half the box's diagonal."""
    lo, hi = np.percentile(np.asarray(points, float), [2.0, 98.0], axis=0)
    return (lo[:2] + hi[:2]) / 2, float(hi[2]), float(np.linalg.norm(hi[:2] - lo[:2]) / 2)


class GripCentring:
    """Centres a pick's predicted grip on the picked object (see the module docstring), one
    rollout at a time: it remembers whether it is armed, where the object lay when the centring
    began (``rest``: xy centre and top) and, once the object is touched, the shift it holds."""

    def __init__(self, *, band_m: float = _STAGE.grip_centring_m, min_points: int = 10):
        if not (band_m > 0 and int(min_points) >= 1):
            raise ValueError(f"band_m must be > 0 and min_points >= 1, got {band_m}, {min_points}")
        self.band_m, self.min_points = float(band_m), int(min_points)
        self.armed = True  # a rollout starts from the demos' approach, above or beside the object
        self.rest = None   # (xy centre (2,), top) of the object when the centring began
        self.shift = np.zeros(3)  # the last (unweighted) table-plane shift, m
        self.held = False  # the object was touched: the shift is held

    def weight(self, z: float, top: float) -> float:
        """The shift's height weight at grip-centre height ``z`` over an object whose top is at ``top``."""
        return float(np.clip((top + 2 * self.band_m - z) / self.band_m, 0.0, 1.0))

    def __call__(self, predicted, object_points) -> np.ndarray:
        """This step's fingertips (5, 3): ``predicted`` (5, 3) moved in the table plane (see the
        module docstring); ``object_points`` (N, 3) the picked object's observed points (non-finite
        ones ignored; fewer than ``min_points``: a held shift stays, else none)."""
        F = np.asarray(predicted, float)
        if F.shape != (5, 3) or not np.isfinite(F).all():
            raise ValueError(f"predicted must be finite (5, 3) fingertips, got shape {F.shape}")
        g = grip_centre(F)
        if self.rest is not None and g[2] > self.rest[1] + 2 * self.band_m:  # lifted or left: end
            self.rest, self.held, self.armed, self.shift = None, False, True, np.zeros(3)
        P = np.asarray(object_points, float).reshape(-1, 3)
        P = P[np.isfinite(P).all(axis=1)]
        if not self.held and len(P) >= self.min_points:
            c, top, r = object_box(P)
            if self.rest is None:
                self.armed = self.armed or g[2] > top + 2 * self.band_m
                if not self.armed or g[2] > top + 2 * self.band_m:
                    return F.copy()
                self.rest, self.armed = (c, top), False
            if np.linalg.norm([*(c - self.rest[0]), top - self.rest[1]]) > MOVED_M:
                self.held = True
            else:
                d = float(np.linalg.norm(c - g[:2]))
                s = 1.0 if d <= r else max(0.0, (2 * r - d) / d)
                self.shift = np.array([*(s * (c - g[:2])), 0.0])
        if self.rest is None:
            return F.copy()
        return F + self.weight(g[2], self.rest[1]) * self.shift
