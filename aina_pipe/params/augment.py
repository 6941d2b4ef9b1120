"""The augment stage's parameters (the training set of one variant: episodes in the robot base frame)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import ParamError, StageParams, param

VARIANTS = ("aina", "in_scene_only", "wild_only", "scene_transform_wild", "scene_train_wild")  # Table I


@dataclass(frozen=True)
class AugmentParams(StageParams):
    stage = "augment"

    variant: str = param("aina", choices=VARIANTS)  # the training-set variant (pipeline.yaml links it to the
    # top-level `variant`)
    fingertips: str = param("robot", choices=("robot", "human"))  # robot (retarget: what the Ability Hand can
    # reach) | human (AINA: the person's as they are)
    num_points: int = param(500, ge=1)  # N object points per frame (fewer: padded with a mask)
    obs_frames: int = param(10, ge=1)  # To
    pred_frames: int = param(30, ge=1)  # Tp
    val_fraction: float = param(0.1, ge=0, lt=1)  # of the in-the-wild recordings, held out whole (at least one)
    seed: int = param(0)  # the split
    translate_m: list[float] = param([0.3, 0.3, 0.3], each_ge=0)  # augmentation (train split, at load time):
    # U(-a, a) per axis, m
    scale: list[float] = param([0.8, 1.2], each_ge=0)  # U(lo, hi)
    yaw_deg: float = param(60.0, ge=0)  # U(-a, a) about gravity
    fingertip_noise_m: float = param(0.02, ge=0)  # U(-a, a) on the observed fingertips only
    drop_doubtful: bool = param(True)  # leave out the demos whose alignment the align stage doubts
    wild_view: str = param("scene", choices=("scene", "glasses"))  # aligned wild demos' objects as the in-scene
    # cameras see them (the robot's view) | as the glasses saw them

    def check(self) -> None:
        if len(self.translate_m) != 3:
            raise ParamError(f"augment.translate_m={self.translate_m!r}: must be 3 numbers (x, y, z)")
        if len(self.scale) != 2 or self.scale[0] > self.scale[1]:
            raise ParamError(f"augment.scale={self.scale!r}: must be [lo, hi] with lo <= hi")
