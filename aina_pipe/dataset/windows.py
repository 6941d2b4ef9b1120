"""Training windows from aligned demos: per-recording episodes of object points and fingertips in
the robot base frame, and the (observation, target) windows cut from them.

An episode holds ``objects`` (T, N, 3) — N points chosen once per recording (all of a recording's
frames use the same points, so a point's history is one physical point) — with a per-episode
``mask`` (N,) (False = padding when the recording has fewer than N points), and ``fingertips``
(T, 5, 3). The window at frame t observes frames t−To … t−1 and targets t … t+Tp−1, indices
clamped to the episode (padding with its first / last frame), as AINA does.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Episode:
    objects: np.ndarray     # (T, N, 3) float32, m
    mask: np.ndarray        # (N,) bool
    fingertips: np.ndarray  # (T, 5, 3) float32, m
    filled_fingertip_frames: int
    point_index: np.ndarray  # (N,) int64: each point's index into the recording's points, -1 = padding


def fill_gaps(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Linear interpolation over time (axis 0) of the frames where ``valid`` (T,) is False; frames
    before the first / after the last valid one take its value. Needs one valid frame."""
    idx = np.flatnonzero(valid)
    if not idx.size:
        raise ValueError("no valid frame to fill from")
    t = np.arange(len(x))
    flat = x.reshape(len(x), -1)
    out = np.stack([np.interp(t, idx, flat[idx, j]) for j in range(flat.shape[1])], axis=1)
    return out.reshape(x.shape)


def make_episode(points: np.ndarray, visible: np.ndarray, fingertips: np.ndarray, n_points: int,
                 rng: np.random.Generator) -> Episode:
    """Episode of one recording: ``points`` (T, M, 3) with ``visible`` (T, M) (a point keeps its
    last position while unseen; NaN before its first sighting, which takes the first-seen
    position), ``fingertips`` (T, 5, 3) NaN where the hand is not tracked (interpolated).
    ``n_points`` of the points ever seen are drawn without replacement; with fewer, all are kept
    and the rest is padding (mask False, zeros)."""
    T, M, _ = points.shape
    seen = (visible & np.isfinite(points).all(axis=2)).any(axis=0)
    ids = np.flatnonzero(seen)
    if not ids.size:
        raise ValueError("no object point is ever seen")
    chosen = np.sort(rng.choice(ids, size=min(n_points, ids.size), replace=False))
    P = points[:, chosen].astype(np.float64)
    known = np.isfinite(P).all(axis=2)
    for j in range(P.shape[1]):  # before the first sighting: the first-seen position
        first = int(np.argmax(known[:, j]))
        P[:first, j] = P[first, j]
        gaps = ~known[first:, j]
        if gaps.any():  # NaN holes later on (should not happen after unproject): hold the previous
            P[first:, j] = fill_gaps(P[first:, j], ~gaps)
    objects = np.zeros((T, n_points, 3), np.float32)
    objects[:, :P.shape[1]] = P
    mask = np.zeros(n_points, bool)
    mask[:P.shape[1]] = True
    tip_ok = np.isfinite(fingertips).all(axis=(1, 2))
    if not tip_ok.any():
        raise ValueError("the fingertips are never known")
    F = fill_gaps(np.asarray(fingertips, np.float64), tip_ok).astype(np.float32)
    index = np.full(n_points, -1, np.int64)
    index[:len(chosen)] = chosen
    return Episode(objects, mask, F, int((~tip_ok).sum()), index)


def window_frames(t: int, length: int, obs_frames: int, pred_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame indices (To,) observed and (Tp,) predicted by the window at ``t`` in an episode of
    ``length`` frames (clamped: padding with the first / last frame)."""
    obs = np.clip(np.arange(t - obs_frames, t), 0, length - 1)
    tgt = np.clip(np.arange(t, t + pred_frames), 0, length - 1)
    return obs, tgt


def window_index(lengths: np.ndarray) -> np.ndarray:
    """(W, 2) (episode, t) of every window: one per frame of every episode."""
    return np.concatenate([np.stack([np.full(n, e), np.arange(n)], axis=1)
                           for e, n in enumerate(np.asarray(lengths, int))]).astype(np.int64) \
        if len(lengths) else np.zeros((0, 2), np.int64)
