"""The triangulate stage's parameters (in scene: DLT over the views -> hand landmarks, base frame)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import StageParams, param


@dataclass(frozen=True)
class TriangulateParams(StageParams):
    stage = "triangulate"

    max_gap_frames: int = param(3, ge=0)  # frames seen by < 2 views are interpolated across gaps up to this,
    # else dropped
    max_reprojection_px: float = param(15.0, gt=0)  # a view farther than this from the triangulated point is
    # left out of it
