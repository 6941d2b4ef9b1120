"""The unproject stage's parameters (tracked pixels + depth + poses -> object points and fingertips).
The closed loop's perception (``evaluate.perception``) reads the same values."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import StageParams, param


@dataclass(frozen=True)
class UnprojectParams(StageParams):
    stage = "unproject"

    fill_radius_px: int = param(3, ge=0)  # invalid depth at a point: median of valid depths this close
    max_gap_frames: int = param(3, ge=0)  # or its previous position, for up to this many frames
    occlusion_margin_m: float = param(0.03, ge=0)  # depth this much in front of the point = occluded (the hand)
    min_visible_fraction: float = param(0.05, ge=0, le=1)  # fewer lifted points than this: an error
