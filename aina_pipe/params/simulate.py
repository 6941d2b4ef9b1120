"""The simulate stage's parameters (simulated recordings: kind sim_wild | sim_scene)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import StageParams, param


@dataclass(frozen=True)
class SimulateParams(StageParams):
    stage = "simulate"

    rate_hz: float = param(10.0, gt=0)  # frames per second of the simulated recording
    render_rgb: bool = param(False)  # the Aria RGB camera: no stage reads it, and it is a third of a wild
    # simulation's time under -j 2 (docs/perception.md); true records it (for viewing, or your own stages)
    render_for_rectify: dict | None = param(None)  # in the wild: render only the SLAM pixels this rectification
    # reads ({focal_scale, width, height, min_depth_m}: pipeline.yaml links it to rectify's); null = all pixels
    table_height_scene: float = param(0.0)  # in scene: table top in the robot base frame (arm mounted level with it), m
    base_height_scene: float = param(0.75, gt=0)  # the robot base above the simulated floor, m
