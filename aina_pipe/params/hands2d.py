"""The hands2d stage's parameters (in scene: 2D hand keypoints per view)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import StageParams, param


@dataclass(frozen=True)
class Hands2dParams(StageParams):
    stage = "hands2d"

    backend: str = param("auto", choices=("auto", "recording", "mediapipe", "hamer"))  # recording (the detector
    # output stored with it) | mediapipe (MediaPipe's hand landmarker, models from its wheel) | auto (recording
    # when it has detections, else mediapipe) | hamer (needs the three paths below)
    min_score: float = param(0.3, ge=0, le=1)  # detections below this confidence are dropped
    weights_path: str | None = param(None)  # hamer: the checkpoint's state dict (aina_pipe/perception/neural.py)
    code_path: str | None = param(None)  # hamer: a checkout of geopavlakos/hamer
    data_path: str | None = param(None)  # hamer: its _DATA folder (model_config.yaml, MANO_RIGHT.pkl)
    box_margin: float = param(0.0, ge=0)  # hamer: hand boxes = the detections' bounding box grown by this
    # (HaMeR scales it x2)
