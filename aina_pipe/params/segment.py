"""The segment stage's parameters (masks of the prompted objects in the first frame, every view).
The closed loop's perception (``evaluate.perception``) reads the same values."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import StageParams, param


@dataclass(frozen=True)
class SegmentParams(StageParams):
    stage = "segment"

    backend: str = param("classical", choices=("classical", "grounded_sam2"))  # classical: support plane
    # (RANSAC) + clusters on it + which one the fingertips touch first | grounded_sam2 (the prompts as text;
    # needs code_path and the two weights)
    plane_distance_m: float = param(0.008, gt=0)  # RANSAC inlier distance of the support plane
    min_height_m: float = param(0.012, ge=0)  # object points lie this far above the plane ...
    max_height_m: float = param(0.5, gt=0)  # ... and at most this far
    cluster_eps_m: float = param(0.02, gt=0)  # DBSCAN neighbourhood
    min_cluster_points: int = param(40, ge=1)  # DBSCAN: a cluster has at least this many points
    min_object_points: int = param(120, ge=1)  # a cluster the prompts may name has at least this many depth
    # pixels (the toy, 8 cm at ~0.5 m from the glasses, has 160-250 above the table)
    min_object_extent_m: float = param(0.025, ge=0)  # ... and is at least this large
    contact_radius_m: float = param(0.04, gt=0)  # fingertip-to-object distance that counts as touching (prompt 1)
    dwell_frames: int = param(5, ge=1)  # touching / lingering must last this long (a hand passing a distractor
    # does not)
    place_radius_m: float = param(0.12, gt=0)  # hand-to-place horizontal distance for later prompts (the bowl)
    hand_exclusion_m: float = param(0.04, ge=0)  # first-frame points this close to the hand's bones are the hand
    merge_gap_m: float = param(0.04, ge=0)  # pieces of the chosen object closer than this are one object (stereo
    # holes split them)
    inner_floor_margin_m: float = param(0.025, ge=0)  # table-height points this far inside an object's footprint
    # are its floor (a bowl's)
    extent_margin_m: float = param(0.02, ge=0)  # a mask pixel's ray must meet the prism over the object's
    # footprint, grown by this
    close_px: int = param(5, ge=0)  # morphological closing of the masks, px
    grow_px: int = param(50, ge=0)  # GrabCut may grow a mask this far beyond its stereo points, px
    grabcut_iters: int = param(4, ge=0)  # 0 = masks from the stereo points only
    code_path: str | None = param(None)  # grounded_sam2: a checkout of IDEA-Research/Grounded-SAM-2
    gdino_weights_path: str | None = param(None)  # grounded_sam2: e.g. groundingdino_swint_ogc.pth
    sam2_weights_path: str | None = param(None)  # grounded_sam2: e.g. sam2.1_hiera_large.pt
    gdino_config: str = param("grounding_dino/groundingdino/config/GroundingDINO_SwinT_OGC.py")  # in code_path
    sam2_config: str = param("configs/sam2.1/sam2.1_hiera_l.yaml")  # in code_path
    box_threshold: float = param(0.35, ge=0, le=1)  # Grounding DINO box score
    text_threshold: float = param(0.25, ge=0, le=1)  # Grounding DINO text score
