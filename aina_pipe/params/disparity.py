"""The disparity stage's parameters (rectified pair -> left disparity)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import ParamError, StageParams, param


@dataclass(frozen=True)
class DisparityParams(StageParams):
    stage = "disparity"

    backend: str = param("sgbm", choices=("sgbm", "foundation_stereo"))  # foundation_stereo needs weights_path
    # + code_path
    min_depth_m: float = param(0.25, gt=0)  # the SGBM search range is sized from this depth range
    max_depth_m: float = param(2.5, gt=0)  # the far end of that range, m
    block_size: int = param(7, ge=1)  # SGBM block (odd); defaults chosen on simulated toaster/drawer/toy
    # recordings (docs/benchmarks.md)
    p1_factor: int = param(8, ge=0)  # SGBM smoothness P1 = p1_factor * block_size^2, P2 likewise
    p2_factor: int = param(64, ge=0)  # P2 = p2_factor * block_size^2
    uniqueness_ratio: int = param(5, ge=0)  # SGBM: the best cost beats the second by this percentage
    speckle_window_size: int = param(100, ge=0)  # SGBM speckle filter: blobs up to this many px ...
    speckle_range: int = param(2, ge=0)  # ... whose disparity varies by at most this are removed
    lr_check: bool = param(True)  # left-right consistency (the right view matched on the mirrored pair)
    lr_max_diff_px: float = param(2.0, gt=0)  # full-resolution px
    lr_check_scale: float = param(0.5, choices=(0.5, 1.0))  # the right view matched at half resolution: 0.6x
    # the time of a full check, same accuracy (docs/perception.md)
    normalize: str = param("clahe", choices=("clahe", "equalize", "none"))  # per-image photometric normalisation: the
    # cameras expose independently
    clahe_clip: float = param(4.0, gt=0)  # CLAHE contrast limit
    denoise_sigma_px: float = param(0.0, ge=0)  # Gaussian pre-smoothing, px: it widens small objects' depth
    # edges (docs/perception.md)
    fill_holes: bool = param(False)  # SGM's scanline hole filling (occlusions take the background): dense, but
    # it glues objects to the table (docs/perception.md)
    fill_same_surface_px: float = param(1.0, ge=0)  # a gap whose two sides differ by at most this is
    # interpolated as one surface
    wls: bool = param(False)  # edge-aware WLS hole filling (dense output; see docs/perception.md for its accuracy)
    wls_lambda: float = param(2000.0, gt=0)  # WLS smoothness
    wls_sigma: float = param(0.8, gt=0)  # WLS edge sensitivity
    wls_min_confidence: float = param(0.0, ge=0, le=255)  # WLS pixels below this confidence stay invalid (0 = dense)
    weights_path: str | None = param(None)  # foundation_stereo: the checkpoint
    code_path: str | None = param(None)  # foundation_stereo: a checkout of NVlabs/FoundationStereo

    def check(self) -> None:
        if self.max_depth_m <= self.min_depth_m:
            raise ParamError(f"disparity.max_depth_m={self.max_depth_m}: must be > min_depth_m ({self.min_depth_m})")
