"""Accuracy metrics against ground truth (definitions: ../shared/reference/metrics.md)."""
from __future__ import annotations

import numpy as np


def stereo_bad_rate(disparity: np.ndarray, disparity_gt: np.ndarray, threshold_px: float = 2.0) -> dict:
    """Middlebury bad-N over pixels with finite ground truth: ``bad`` counts missing estimates
    as errors (the honest figure), ``bad_on_estimated`` only the estimated pixels; plus density
    and end-point error (px) on the estimated pixels."""
    gt_ok = np.isfinite(disparity_gt)
    est = np.isfinite(disparity) & gt_ok
    err = np.abs(np.where(est, disparity, 0) - np.where(gt_ok, disparity_gt, 0))
    n = max(int(gt_ok.sum()), 1)
    wrong = est & (err > threshold_px)
    return {"bad": float((wrong.sum() + (gt_ok & ~est).sum()) / n),
            "bad_on_estimated": float(wrong.sum() / max(int(est.sum()), 1)),
            "density": float(est.sum() / n), "epe_px": float(err[est].mean()) if est.any() else float("nan")}


def depth_accuracy(depth: np.ndarray, depth_gt: np.ndarray, region: np.ndarray, *, min_m: float, max_m: float) -> dict:
    """Depth against ground truth on pixels of ``region`` whose true depth is in [min_m, max_m]:
    median and 90th-percentile absolute relative error on the pixels with an estimate, and the
    density (fraction of those pixels with an estimate)."""
    gt_ok = region & np.isfinite(depth_gt) & (depth_gt >= min_m) & (depth_gt <= max_m)
    est = gt_ok & np.isfinite(depth)
    rel = np.abs(depth[est] - depth_gt[est]) / depth_gt[est]
    return {"median_abs_rel": float(np.median(rel)) if rel.size else float("nan"),
            "p90_abs_rel": float(np.percentile(rel, 90)) if rel.size else float("nan"),
            "density": float(est.sum() / max(int(gt_ok.sum()), 1)), "pixels": int(gt_ok.sum())}


def tapvid_metrics(tracks: np.ndarray, visible: np.ndarray, gt_tracks: np.ndarray, gt_visible: np.ndarray,
                   image_size: tuple[int, int], query_frame: int = 0) -> dict:
    """TAP-Vid point-tracking metrics ("first" mode: frames after the query frame), with
    coordinates scaled to 256×256 and thresholds 1, 2, 4, 8, 16 px (strict <).

    δ_avg: mean over thresholds of the fraction of ground-truth-visible points predicted within it;
    OA: occlusion accuracy (visible / occluded agreement); AJ: average Jaccard.
    Shapes: tracks (T, N, 2) px (u, v), visible (T, N) bool; image_size (W, H)."""
    W, H = image_size
    scale = np.array([256.0 / W, 256.0 / H])
    ev = np.zeros(gt_visible.shape, bool)
    ev[query_frame + 1:] = True
    gv, pv = gt_visible & ev, visible & ev
    err = np.linalg.norm((np.nan_to_num(tracks, nan=1e9) - np.nan_to_num(gt_tracks, nan=0.0)) * scale, axis=-1)
    deltas, jaccards = [], []
    for thr in (1, 2, 4, 8, 16):
        close = err < thr
        deltas.append((close & gv).sum() / max(gv.sum(), 1))
        tp = (close & gv & pv).sum()
        fp = (pv & ~(gv & close)).sum()
        fn = (gv & ~(pv & close)).sum()
        jaccards.append(tp / max(tp + fp + fn, 1))
    return {"delta_avg": float(np.mean(deltas)), "average_jaccard": float(np.mean(jaccards)),
            "occlusion_accuracy": float((pv == gv)[ev].mean()) if ev.any() else float("nan"),
            "delta_by_threshold": [float(d) for d in deltas], "points": int(gt_visible.shape[1]),
            "visible_gt_fraction": float(gv.sum() / max(ev.sum(), 1))}


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval (95 % by default) of a success rate ``successes / n``."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (float(max(0.0, centre - half)), float(min(1.0, centre + half)))
