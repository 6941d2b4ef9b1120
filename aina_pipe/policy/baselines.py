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


def contact_errors(pred, target, objects, mask, *, radius_m: float = _RETARGET.contact_radius_m):
    """The prediction errors where the target touches the object: the press, the hook, the grasp.

    ``pred`` / ``target`` (W, Tp, 5, 3) fingertips, ``objects`` (W, N, 3) each window's object
    points (the last observed frame), ``mask`` (W, N) the real ones; metres, one frame.  A contact
    is a (window, frame, fingertip) whose target lies within
    :func:`~aina_pipe.robot.retarget.contact_reach` of an object point: ``radius_m``, or the
    closest target's distance plus its slack when that is farther (a drawer's hook on the handle
    the in-scene cameras do not see).
    Returns ``(errors (C, 3) pred − target in m, frames (C,) each contact's horizon frame k,
    0-based from the first predicted frame)``."""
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
    touching = dist <= reach
    frames = np.broadcast_to(np.arange(target.shape[1])[None, :, None], touching.shape)[touching]
    return (pred - target)[touching], frames.astype(np.int32)


def summarize_contact_errors(errors, frames, *, first_frames: int | None = None) -> dict:
    """``contacts`` (count), ``median_cm`` (median error norm), ``bias_cm`` (the mean error vector,
    x / y / z), ``abs_bias_cm`` (its norm) of :func:`contact_errors`' output, over the contacts in
    the first ``first_frames`` predicted frames (None: all; the closed loop executes the first
    ``evaluate.execute_steps`` of each plan); NaN figures without contacts."""
    E, k = np.asarray(errors, np.float64).reshape(-1, 3), np.asarray(frames).reshape(-1)
    if first_frames is not None:
        E = E[k < int(first_frames)]
    if not len(E):
        return {"contacts": 0, "median_cm": float("nan"), "bias_cm": [float("nan")] * 3, "abs_bias_cm": float("nan")}
    bias = 100.0 * E.mean(axis=0)
    return {"contacts": int(len(E)), "median_cm": float(100.0 * np.median(np.linalg.norm(E, axis=1))),
            "bias_cm": [round(float(b), 3) for b in bias], "abs_bias_cm": float(np.linalg.norm(bias))}


def contact_error_cm(pred, target, objects, mask, *, radius_m: float = _RETARGET.contact_radius_m,
                     first_frames: int | None = None) -> dict:
    """:func:`summarize_contact_errors` of :func:`contact_errors` (arguments as theirs)."""
    return summarize_contact_errors(*contact_errors(pred, target, objects, mask, radius_m=radius_m),
                                    first_frames=first_frames)


def held_out_contact_error(train_entry, first_frames: int | None = None) -> dict | None:
    """:func:`summarize_contact_errors` of a `train` entry's held-out contacts (its
    ``val_contact_errors`` / ``val_contact_frames``) over the first ``first_frames`` predicted
    frames (None: all); None for an entry without them."""
    if "val_contact_errors" not in train_entry.keys():
        return None
    return summarize_contact_errors(np.asarray(train_entry["val_contact_errors"]),
                                    np.asarray(train_entry["val_contact_frames"]), first_frames=first_frames)
