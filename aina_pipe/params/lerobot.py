"""The LeRobot export stages' parameters (written by LeRobot in .venv-lerobot)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import ParamError, StageParams, param

VCODECS = ("libsvtav1", "h264", "hevc")


@dataclass(frozen=True)
class LerobotTrainingParams(StageParams):
    stage = "lerobot_training"

    glasses_view: str = param("rect_left", choices=("rect_left", "rgb", "none"))  # in the wild: rect_left (the
    # rectified left SLAM image, grey as RGB) | rgb (the Aria RGB image, where ingested: real recordings, or
    # simulate.render_rgb=true) | none
    scene_cameras: bool = param(True)  # in scene: each RGB-D camera's colour image as a video
    vcodec: str = param("libsvtav1", choices=VCODECS)  # LeRobot's video codec


@dataclass(frozen=True)
class LerobotRobotParams(StageParams):
    stage = "lerobot_robot"

    cameras: bool = param(True)  # the in-scene RGB-D pair's colour (front_left, front_right) re-rendered per step
    camera_px: list[int] = param([320, 240], each_ge=16)  # their video size (width, height; the in-scene
    # recordings' 640 x 480 scaled)
    vcodec: str = param("libsvtav1", choices=VCODECS)  # pipeline.yaml links it to lerobot_training's

    def check(self) -> None:
        if len(self.camera_px) != 2:
            raise ParamError(f"lerobot_robot.camera_px={self.camera_px!r}: must be [width, height]")
