"""The track stage's parameters (query points on the masks, tracked through the recording).
The closed loop's perception (``evaluate.perception``) reads the same values."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import StageParams, param


@dataclass(frozen=True)
class TrackParams(StageParams):
    stage = "track"

    backend: str = param("lk", choices=("lk", "cotracker"))  # lk: pyramidal Lucas-Kanade + forward-backward
    # check + template check + re-detection | cotracker (CoTracker 3 offline; needs weights_path + code_path)
    num_points: int = param(500, ge=1)  # N, spread evenly over the prompts
    grid_px: int = param(4, ge=1)  # query points on this grid inside each mask (AINA)
    seed: int = param(0)  # query sampling
    window_px: int = param(51, ge=3)  # LK window; large windows resist the aperture problem on weak texture
    levels: int = param(3, ge=0)  # LK pyramid levels
    fb_max_px: float = param(1.0, gt=0)  # forward-backward disagreement above this = lost
    patch_px: int = param(15, ge=3)  # appearance template side (normalised cross-correlation check)
    ncc_min: float = param(0.6, ge=-1, le=1)  # template match needed to stay / become visible again
    redetect_radius_px: int = param(24, ge=0)  # search radius around the neighbour-predicted position
    motion_model: bool = param(True)  # each object's points follow one motion from the query frame (RANSAC
    # homography / affine): drifted points dropped, lost ones predicted through it
    motion_ransac_px: float = param(3.0, gt=0)  # a visible point further than this from its object's motion
    # has drifted
    hand_occlusion: bool = param(True)  # the tracked hand's silhouette occludes points; a held object follows
    # the hand
    min_visible_fraction: float = param(0.05, ge=0, le=1)  # below this after the query frame: "all tracks
    # lost", an error
    weights_path: str | None = param(None)  # cotracker: scaled_offline.pth
    code_path: str | None = param(None)  # cotracker: a checkout of facebookresearch/co-tracker
