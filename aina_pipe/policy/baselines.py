"""Reference predictors and fingertip metrics (numpy; positions in metres, any frame)."""
from __future__ import annotations

import numpy as np

from aina_pipe.params.augment import AugmentParams as _AUG  # Tp: the training windows' prediction length
from aina_pipe.params.retarget import RetargetParams as _RETARGET  # what counts as contact


def constant_velocity(obs_fingertips, pred_frames: int = _AUG.pred_frames) -> np.ndarray:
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


def contact_error_cm(pred, target, objects, mask, *, radius_m: float = _RETARGET.contact_radius_m) -> dict:
    """Fingertip error where the target touches the object: the press, the hook, the grasp.

    ``pred`` / ``target`` (W, Tp, 5, 3) fingertips, ``objects`` (W, N, 3) each window's object
    points (the last observed frame), ``mask`` (W, N) the real ones; metres, one frame.  A contact
    is a (window, frame, fingertip) whose target lies within
    :func:`~aina_pipe.robot.retarget.contact_reach` of an object point: ``radius_m``, or the
    closest target's distance plus its slack when that is farther (a drawer's hook on the handle
    the in-scene cameras do not see).
    Returns ``contacts`` (their count), ``median_cm`` (median error norm), ``bias_cm`` (the mean
    error vector, x / y / z), ``abs_bias_cm`` (its norm); NaN figures without contacts."""
    from aina_pipe.robot.retarget import contact_reach

    pred, target = np.asarray(pred, np.float64), np.asarray(target, np.float64)
    P, M = np.asarray(objects, np.float64), np.asarray(mask, bool)
    dist = np.full(target.shape[:3], np.inf)  # (W, Tp, 5)
    for w in range(len(target)):
        pts = P[w][M[w]]
        if len(pts):
            dist[w] = np.sqrt(((target[w][:, :, None, :] - pts[None, None]) ** 2).sum(-1).min(axis=-1))
    closest = float(dist.min()) if dist.size else np.inf
    reach = contact_reach(closest, radius_m) if np.isfinite(closest) else radius_m
    E = (pred - target)[dist <= reach]
    if not len(E):
        return {"contacts": 0, "median_cm": float("nan"), "bias_cm": [float("nan")] * 3, "abs_bias_cm": float("nan")}
    bias = 100.0 * E.mean(axis=0)
    return {"contacts": int(len(E)), "median_cm": float(100.0 * np.median(np.linalg.norm(E, axis=1))),
            "bias_cm": [round(float(b), 3) for b in bias], "abs_bias_cm": float(np.linalg.norm(bias))}
