"""The simulate stage's parameters (simulated recordings: kind sim_wild | sim_scene)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import StageParams, checked_layout, param
from aina_pipe.world.layout import SceneLayout


@dataclass(frozen=True)
class SimulateParams(StageParams):
    stage = "simulate"

    rate_hz: float = param(10.0, gt=0)  # frames per second of the simulated recording
    render_rgb: bool = param(False)  # the Aria RGB camera: no stage reads it, and it is a third of a wild
    # simulation's time under -j 2 (docs/perception.md); true records it (for viewing, or your own stages)
    render_for_rectify: dict | None = param(None)  # in the wild: render only the SLAM pixels this rectification
    # reads ({focal_scale, width, height, min_depth_m}: pipeline.yaml links it to rectify's); null = all pixels
    layout: dict = param(SceneLayout().as_dict())  # in scene: where the robot, its table and the task stand
    # (aina_pipe.world.layout.SceneLayout; pipeline.yaml links it to the top-level `layout:` block)

    def check(self) -> None:
        object.__setattr__(self, "layout", checked_layout(self.stage, self.layout))
