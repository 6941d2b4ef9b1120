"""The align stage's parameters (in the wild -> robot base: the initial hand's yaw, refined with the
offset on the object clouds)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import ParamError, StageParams, param


@dataclass(frozen=True)
class AlignParams(StageParams):
    stage = "align"

    keypoints: str = param("landmarks", choices=("landmarks", "fingertips"))  # landmarks: all 21 both demos
    # know at their first hand frame
    centroid_frames: int = param(3, ge=1)  # object centroid = mean over the first frames that see the object
    refine_search_deg: float = param(90.0, ge=0, le=180)  # refine the hand's yaw within +-this on the object
    # clouds (0 = AINA exactly); the hand alone is up to 78 deg off with true inputs (drawer; toaster 65)
    object_fit: str = param("hull", choices=("hull", "yaw_xy", "yaw", "yaw_then_xy"))  # hull: the wild cloud
    # registered onto the faces of the in-scene object's visual hull (its measured pixels' footprint extruded
    # from its table) | yaw_xy (yaw + offset on the upward faces) | yaw (clouds centred on their centroids) |
    # yaw_then_xy (the yaw of `yaw`, then yaw_xy's offset at it); docs/alignment-and-policy.md
    height_from: str = param("support_plane", choices=("support_plane", "centroid"))  # z offset: the two demos'
    # table planes (segment), each read under its object | centroid (AINA)
    fit_prompts: str = param("anchor", choices=("anchor", "all"))  # centroids and object fit from the registry's
    # anchor_prompt (default: the first prompt), e.g. the toy task's fixed bowl | all
    head_in_base_m: list[float] = param([0.15, 0.0, 0.48])  # the fixed head-to-workspace offset of the
    # non-aligned variants (table top at z = 0), m
    doubt_min_yaw_contrast: float = param(0.1, ge=0)  # attrs.doubts when the shape barely picks the yaw
    # ((median - min) / min cost over yaw)
    doubt_max_object_fit_m: float = param(0.015, gt=0)  # ... or the fitted cloud stays this far from the
    # in-scene object (mean capped distance)
    doubt_max_plane_tilt_deg: float = param(2.0, gt=0)  # ... or a demo's support plane is this far off level
    press_weight: float = param(0.1, ge=0)  # press tasks (contact style press: the toaster): the hull fit also
    # weighs the press landing where the in-scene demo's does, m of face distance per m of press offset (capped
    # at 3 cm); it decides the slide along a box the glasses saw only the long side of; 0 = the object alone
    doubt_max_press_m: float = param(0.02, gt=0)  # attrs.doubts when the aligned press lands this far (m,
    # horizontally) from the in-scene demo's
    contact_style: dict[str, str] = param({})  # {task: style}: the retarget stage's (pipeline.yaml); press weighs in
    contact_radius_m: float = param(0.03, gt=0)  # fingertip-to-object contact distance: the retarget stage's

    def check(self) -> None:
        if len(self.head_in_base_m) != 3:
            raise ParamError(f"align.head_in_base_m={self.head_in_base_m!r}: must be 3 numbers (x, y, z)")
