"""The depth stage's parameters (disparity -> metric depth of the rectified left view)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import ParamError, StageParams, param


@dataclass(frozen=True)
class DepthParams(StageParams):
    stage = "depth"

    min_depth_m: float = param(0.2, gt=0)  # depths outside [min, max] are invalid
    max_depth_m: float = param(2.5, gt=0)  # m

    def check(self) -> None:
        if self.max_depth_m <= self.min_depth_m:
            raise ParamError(f"depth.max_depth_m={self.max_depth_m}: must be > min_depth_m ({self.min_depth_m})")
