"""The rectify stage's parameters (front SLAM fisheye pair -> one rectified pinhole pair)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import StageParams, param


@dataclass(frozen=True)
class RectifyParams(StageParams):
    stage = "rectify"

    focal_scale: float = param(1.25, gt=0)  # rectified focal = scale x SLAM focal
    width: int = param(512, ge=16)  # rectified image size, px
    height: int = param(512, ge=16)  # px
    min_depth_m: float = param(0.25, gt=0)  # the right image extends f*B/min_depth columns to the left (near
    # points stay matchable)
    min_overlap: float = param(0.2, ge=0, le=1)  # fraction of the rectified image both cameras must see
    dark_level: float = param(8.0, ge=0)  # frames darker / brighter (mean) or flatter (std) than this are flagged
    saturated_level: float = param(247.0, le=255)  # mean grey level above which a frame is flagged saturated
    min_contrast: float = param(2.0, ge=0)  # grey-level std below which a frame is flagged flat
    online_calibration: bool = param(True)  # rectify with the MPS folder's slam/online_calibration.jsonl when
    # there is one
    online_max_spread_deg: float = param(0.1, ge=0)  # ... one robust estimate for the recording when its
    # right->left rotation varies by at most this (p90; ~0.5 px of row at Gen 1's focal), else per frame
    refine_extrinsics: str | bool = param("auto", choices=("auto", True, False))  # the right camera's rotation
    # refined from matched features: auto = real recordings without online calibration; true / false (the
    # simulator is exact)
    refine_frames: int = param(8, ge=1)  # frames sampled across the recording for the refinement
    refine_detector: str = param("sift", choices=("sift", "akaze", "orb"))  # on the plane test: 0.012 / 0.02 /
    # 0.15 deg error
    refine_ratio: float = param(0.8, gt=0, le=1)  # Lowe's ratio test, among the candidates the factory rows
    # allow (+-30 px)
    refine_inlier_px: float = param(2.0, gt=0)  # RANSAC / final inlier threshold on the rectified vertical residual
    refine_min_matches: int = param(100, ge=1)  # fewer inliers: refused (warning), the calibration as given is used
    refine_max_deg: float = param(2.0, gt=0)  # a larger correction is implausible: refused likewise
    refine_focal: bool = param(False)  # also fit the right camera's focal scale
