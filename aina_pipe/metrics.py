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
