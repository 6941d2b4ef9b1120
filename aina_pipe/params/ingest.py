"""The ingest stage's parameters (a recording -> the cache's frames, poses, hands, calibration)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import StageParams, param


@dataclass(frozen=True)
class IngestParams(StageParams):
    stage = "ingest"

    rate_hz: float = param(10.0, gt=0)  # frames per second kept
    max_frames: int | None = param(None, ge=1)  # at most this many frames (null = all)
    rgb_scale: float = param(0.25, ge=0, le=1)  # Aria RGB (2016x1512) -> 504x378, calibration rescaled; 0 = no RGB
    hands: str = param("auto", choices=("auto", "mps", "stereo_mediapipe"))  # Aria right hand: mps (MPS hand
    # tracking, else the on-device one) | stereo_mediapipe (MediaPipe on both front SLAM images, triangulated:
    # no MPS) | auto (mps when the recording has hand tracking, else stereo_mediapipe). MediaPipe's version is
    # in the entry's attrs, not its key (a machine without it keys the simulated demos alike)
