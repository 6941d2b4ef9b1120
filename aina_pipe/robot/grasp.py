"""The AINA grasp heuristic on predicted fingertips (any frame, metres; thumb..pinky).

A position-controlled hand only presses on an object if its fingertip targets lie inside it.
When the thumb tip is within ``threshold_m`` of another fingertip, the thumb and every finger
within that distance of it are pulled towards their common centroid by the fraction ``gain``
of their distance to it; the other fingertips are left alone.
"""

from __future__ import annotations

import numpy as np


def grasp_engaged(F, threshold_m: float = 0.05) -> np.ndarray:
    """Which fingers (index..pinky) are within ``threshold_m`` of the thumb: bool (..., 4)."""
    F = _check(F)
    if not threshold_m > 0:
        raise ValueError(f"threshold_m must be > 0 m, got {threshold_m}")
    return np.linalg.norm(F[..., 1:, :] - F[..., :1, :], axis=-1) < threshold_m


def apply_grasp_heuristic(F, *, threshold_m: float = 0.05, gain: float = 0.3, touching=None) -> np.ndarray:
    """``F`` (..., 5, 3) with engaged fingertips moved ``gain`` (0..1) of the way to their
    centroid (a new array; ``F`` is unchanged). ``touching`` ((..., 5) bool, thumb..pinky; None:
    not used): a finger engages only while it or the thumb touches something."""
    if not 0.0 <= gain <= 1.0:
        raise ValueError(f"gain must be in [0, 1], got {gain}")
    F = _check(F)
    engaged = grasp_engaged(F, threshold_m)
    if touching is not None:
        touching = np.asarray(touching, bool)
        engaged = engaged & (touching[..., 1:] | touching[..., :1])
    members = np.concatenate([engaged.any(axis=-1, keepdims=True), engaged], axis=-1)  # (..., 5)
    w = members[..., None].astype(float)
    count = np.maximum(w.sum(axis=-2, keepdims=True), 1.0)
    centroid = (F * w).sum(axis=-2, keepdims=True) / count
    return F + gain * w * (centroid - F)


def _check(F) -> np.ndarray:
    F = np.asarray(F, dtype=float)
    if F.ndim < 2 or F.shape[-2:] != (5, 3):
        raise ValueError(f"fingertips must have shape (..., 5, 3) (thumb..pinky), got {F.shape}")
    if not np.all(np.isfinite(F)):
        raise ValueError("fingertips have non-finite values")
    return F
