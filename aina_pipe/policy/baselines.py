"""Reference predictors and fingertip metrics (numpy; positions in metres, any frame)."""
from __future__ import annotations

import numpy as np


def constant_velocity(obs_fingertips, pred_frames: int = 30) -> np.ndarray:
    """Extrapolate the last observed step: obs_fingertips (..., To, 5, 3) with To ≥ 2 →
    (..., pred_frames, 5, 3), frame k (0-based, k = 0 is frame t) = F[-1] + (k + 1)(F[-1] − F[-2])."""
    obs = np.asarray(obs_fingertips, dtype=np.float64)
    if obs.shape[-3] < 2:
        raise ValueError(f"constant velocity needs at least 2 observed frames, got {obs.shape[-3]}")
    last, velocity = obs[..., -1, :, :], obs[..., -1, :, :] - obs[..., -2, :, :]
    steps = np.arange(1, pred_frames + 1, dtype=np.float64).reshape(pred_frames, 1, 1)
    return (last[..., None, :, :] + steps * velocity[..., None, :, :]).astype(np.float32)


def ade_fde_cm(pred, target) -> tuple[float, float]:
    """Average and final displacement errors in cm for (..., Tp, 5, 3) predictions and targets
    in metres: ADE = mean Euclidean error over all frames and fingertips, FDE = the same on
    the last frame only."""
    pred, target = np.asarray(pred, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if pred.shape != target.shape:
        raise ValueError(f"prediction shape {pred.shape} != target shape {target.shape}")
    error_cm = 100.0 * np.linalg.norm(pred - target, axis=-1)
    return float(error_cm.mean()), float(error_cm[..., -1, :].mean())
