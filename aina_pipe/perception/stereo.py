"""Stereo matching on a rectified pair: disparity in pixels of the left image, NaN = no match.

Default: OpenCV semi-global matching (SGBM, 3-way mode) with its left–right consistency
check, optional scanline hole filling (SGM's own interpolation: occlusions take the background's
disparity, gaps within one surface are interpolated), and an optional weighted-least-squares
edge-aware filter (opencv-contrib ximgproc) that fills holes along image edges. FoundationStereo
is an adapter over local weights (:mod:`aina_pipe.perception.backends`).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from aina_pipe.params.disparity import DisparityParams as _DSP  # the disparity stage's parameters: the defaults here


def disparity_range(f_px: float, baseline_m: float, min_depth_m: float, max_depth_m: float) -> tuple[int, int]:
    """(min_disparity, num_disparities) for SGBM covering depths [min_depth_m, max_depth_m]:
    d = f·B/Z, min rounded down, the count rounded up to a multiple of 16 (SGBM's rule)."""
    if not (0 < min_depth_m < max_depth_m):
        raise ValueError(f"need 0 < min_depth_m < max_depth_m, got {min_depth_m}, {max_depth_m}")
    d_max = f_px * baseline_m / min_depth_m
    d_min = f_px * baseline_m / max_depth_m
    lo = max(0, int(math.floor(d_min)) - 1)
    num = 16 * int(math.ceil((d_max + 1 - lo) / 16.0))
    return lo, num


@dataclass(frozen=True)
class SGBMParams:
    """OpenCV StereoSGBM settings: those the disparity stage exposes default to its parameters
    (aina_pipe.params.disparity, documented there), the rest are the matcher's own.

    ``p1_factor`` / ``p2_factor``: SGBM's smoothness penalties per block area, P = factor · block².
    ``lr_check``: the right view is matched too (SGBM on the mirrored pair) and left pixels whose
    disparity the right view does not confirm within ``lr_max_diff_px`` (full-resolution px) are
    invalid (occlusions, mismatches). OpenCV's own ``disp12MaxDiff`` is not applied in 3-way mode.
    ``lr_check_scale`` < 1 matches the right view on the pair downscaled by that factor (0.5: one
    image pyramid level; search range and block scaled with it), so the check costs a fraction of
    the full pass; its disparities, scaled back, carry that factor's coarser error, so pair it
    with a tolerance of about 1 / scale px.
    ``fill_holes``: after the check, each row's runs of invalid pixels are filled
    (:func:`fill_disparity_holes`), runs touching the image's side from their one neighbour.
    """

    min_disparity: int = 0           # the search range, px (the stage sizes it from its depth range)
    num_disparities: int = 64
    block_size: int = _DSP.block_size
    p1_factor: int = _DSP.p1_factor
    p2_factor: int = _DSP.p2_factor
    uniqueness_ratio: int = _DSP.uniqueness_ratio
    speckle_window_size: int = _DSP.speckle_window_size
    speckle_range: int = _DSP.speckle_range
    pre_filter_cap: int = 63
    lr_check: bool = _DSP.lr_check
    lr_max_diff_px: float = _DSP.lr_max_diff_px
    lr_check_scale: float = _DSP.lr_check_scale
    fill_holes: bool = _DSP.fill_holes
    fill_same_surface_px: float = _DSP.fill_same_surface_px
    wls: bool = _DSP.wls
    wls_lambda: float = _DSP.wls_lambda
    wls_sigma: float = _DSP.wls_sigma
    wls_min_confidence: float = _DSP.wls_min_confidence
    normalize: str = _DSP.normalize
    clahe_clip: float = _DSP.clahe_clip
    denoise_sigma_px: float = _DSP.denoise_sigma_px

    def __post_init__(self):
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValueError(f"num_disparities must be a positive multiple of 16, got {self.num_disparities}")
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and ≥ 1, got {self.block_size}")
        if self.min_disparity < 0:
            raise ValueError(f"min_disparity must be ≥ 0, got {self.min_disparity}")
        if self.lr_check_scale not in (1.0, 0.5):
            raise ValueError(f"lr_check_scale must be 1 (full resolution) or 0.5, got {self.lr_check_scale}")
        if self.fill_holes and self.wls:
            raise ValueError("fill_holes and wls both fill the invalid pixels: choose one")
        if self.normalize not in ("none", "clahe", "equalize"):
            raise ValueError(f"normalize must be none, clahe or equalize, got {self.normalize!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def of_stage(cls, params: dict, **values) -> SGBMParams:
        """The settings of the disparity stage's ``params`` (the fields they share by name; e.g.
        ``stage_params("disparity")``, composed as `aina run` does), ``values`` over them."""
        names = {f.name for f in fields(cls)}
        return cls(**{**{k: v for k, v in params.items() if k in names}, **values})


class SGBMMatcher:
    """Disparity of rectified uint8 pairs (left reference), float32 px, NaN invalid.

    Both images are padded on the left by min + num disparities (edge replicated) before
    matching and cropped after, so the left band that SGBM cannot search is still matched
    where the scene allows it (on Middlebury Motorcycle this alone takes bad-2.0 from 19% to 13%).
    With ``wls`` the right view is matched too (ximgproc right matcher) and the weighted-
    least-squares filter fills the holes along image edges (dense output). ``normalize`` and
    ``denoise_sigma_px`` prepare each image first: the two cameras expose independently, and
    SGBM's cost is not invariant to a gain difference.
    """

    def __init__(self, params: SGBMParams):
        import cv2

        self.params = p = params
        self._pad = p.min_disparity + p.num_disparities
        def sgbm(lo: int, num: int, block: int, speckle_window: int):
            """SGBM 3-way with these search and window settings, P1/P2 per block area as ``p`` says."""
            area = block * block
            return cv2.StereoSGBM_create(
                minDisparity=lo, numDisparities=num, blockSize=block, P1=p.p1_factor * area, P2=p.p2_factor * area,
                disp12MaxDiff=-1, preFilterCap=p.pre_filter_cap, uniquenessRatio=p.uniqueness_ratio,
                speckleWindowSize=speckle_window, speckleRange=p.speckle_range, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)

        self._left = sgbm(p.min_disparity, p.num_disparities, p.block_size, p.speckle_window_size)
        self._mirror, self._mirror_lo = self._left, p.min_disparity
        if p.lr_check_scale != 1.0:
            lo = int(math.floor(p.min_disparity * p.lr_check_scale))
            hi = int(math.ceil((p.min_disparity + p.num_disparities) * p.lr_check_scale)) + 1
            block = max(3, int(round(p.block_size * p.lr_check_scale)) | 1)
            self._mirror = sgbm(lo, 16 * int(math.ceil((hi - lo) / 16.0)), block,
                                max(1, int(p.speckle_window_size * p.lr_check_scale ** 2)))
            self._mirror_lo = lo
        self._right = self._wls = None
        if p.wls:
            if not hasattr(cv2, "ximgproc"):
                raise RuntimeError("disparity.wls=true needs OpenCV's ximgproc module (opencv-contrib-python-headless)")
            self._right = cv2.ximgproc.createRightMatcher(self._left)
            self._wls = cv2.ximgproc.createDisparityWLSFilter(self._left)
            self._wls.setLambda(p.wls_lambda)
            self._wls.setSigmaColor(p.wls_sigma)

    def _prepare(self, img: np.ndarray) -> np.ndarray:
        import cv2

        p = self.params
        if p.denoise_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), p.denoise_sigma_px)
        if p.normalize == "clahe":
            img = cv2.createCLAHE(p.clahe_clip, (8, 8)).apply(img)
        elif p.normalize == "equalize":
            img = cv2.equalizeHist(img)
        return img

    def compute(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """(H, W) float32 disparity of ``left``, NaN where invalid. ``right`` is (H, W + m): m ≥ 0
        extra columns on its left (rectification margin), so left pixel x matches right column
        x − d + m."""
        import cv2

        if left.ndim != 2 or right.ndim != 2 or left.shape[0] != right.shape[0] or right.shape[1] < left.shape[1] \
                or left.dtype != np.uint8 or right.dtype != np.uint8:
            raise ValueError(f"need two uint8 grey images of one height, the right at least as wide, got "
                             f"{left.shape} {left.dtype} and {right.shape} {right.dtype}")
        p = self.params
        left, right = self._prepare(left), self._prepare(right)
        margin = right.shape[1] - left.shape[1]
        P = max(self._pad, margin)
        lp = cv2.copyMakeBorder(left, 0, 0, P, 0, cv2.BORDER_REPLICATE)
        rp = cv2.copyMakeBorder(right, 0, 0, P - margin, 0, cv2.BORDER_REPLICATE)   # same columns as lp
        raw = self._left.compute(lp, rp)  # int16, 16 × disparity, invalid < 16 · min_disparity
        conf = None
        if self._wls is not None:
            raw = self._wls.filter(raw, lp, disparity_map_right=self._right.compute(rp, lp))
            conf = self._wls.getConfidenceMap()
        d = raw.astype(np.float32) / 16.0
        d[d < p.min_disparity] = np.nan
        if conf is not None and p.wls_min_confidence > 0:
            d[conf < p.wls_min_confidence] = np.nan
        if p.lr_check and self._wls is None:
            d[~lr_consistent(d, self._right_view_disparity(lp, rp), p.lr_max_diff_px)] = np.nan
        d = d[:, P:]
        if p.fill_holes:
            d = fill_disparity_holes(d, p.fill_same_surface_px)
        return d

    def _right_view_disparity(self, lp: np.ndarray, rp: np.ndarray) -> np.ndarray:
        """(H, W) float32 disparity of the padded right image ``rp`` in full-resolution px (NaN
        invalid): SGBM on the mirrored pair, at ``lr_check_scale`` of the resolution."""
        import cv2

        h, w = rp.shape
        if self.params.lr_check_scale != 1.0:
            lp, rp = cv2.pyrDown(lp), cv2.pyrDown(rp)
        m = self._mirror
        q = m.getMinDisparity() + m.getNumDisparities()
        mirrored = m.compute(cv2.copyMakeBorder(cv2.flip(rp, 1), 0, 0, q, 0, cv2.BORDER_REPLICATE),
                             cv2.copyMakeBorder(cv2.flip(lp, 1), 0, 0, q, 0, cv2.BORDER_REPLICATE))
        d = cv2.flip(np.ascontiguousarray(mirrored[:, q:]), 1).astype(np.float32) / 16.0
        d[d < self._mirror_lo] = np.nan
        if self.params.lr_check_scale != 1.0:
            d = cv2.resize(d / np.float32(self.params.lr_check_scale), (w, h),
                           interpolation=cv2.INTER_NEAREST)
        return d


def lr_consistent(d_left: np.ndarray, d_right: np.ndarray, max_diff_px: float) -> np.ndarray:
    """(H, W) bool: left disparities the right view confirms, |d_L(x) − d_R(x − d_L(x))| ≤ max_diff_px.
    Both maps are float px with NaN invalid; ``d_right`` is indexed by right-image x (rounded)."""
    import cv2

    h, w = d_left.shape
    xr = np.rint(np.arange(w, dtype=np.float32)[None, :] - d_left)  # NaN stays NaN: sampled as the border
    rows = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    seen = cv2.remap(np.asarray(d_right, np.float32), xr, np.ascontiguousarray(rows), cv2.INTER_NEAREST,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
    with np.errstate(invalid="ignore"):
        return np.abs(d_left - seen) <= max_diff_px


def fill_disparity_holes(disparity: np.ndarray, same_surface_px: float = 1.0) -> np.ndarray:
    """(H, W) float32 disparity with each row's runs of NaN filled from the valid pixels either
    side, a (left) and b (right): linearly from a to b when |a − b| ≤ ``same_surface_px`` (one
    surface, e.g. a textureless wall), else with min(a, b), the farther surface (an occlusion
    shows the background; Hirschmüller 2008, §2.4). A run touching the row's end takes its one
    neighbour; a row with no valid pixel stays NaN."""
    d = np.asarray(disparity, dtype=np.float32)
    h, w = d.shape
    ok = np.isfinite(d)
    cols = np.arange(w)[None, :]
    left = np.maximum.accumulate(np.where(ok, cols, -1), axis=1)             # last valid column ≤ x, −1 none
    right = np.minimum.accumulate(np.where(ok, cols, w)[:, ::-1], axis=1)[:, ::-1]  # first valid ≥ x, w none
    rows = np.arange(h)[:, None]
    a = np.where(left >= 0, d[rows, np.clip(left, 0, w - 1)], np.nan)
    b = np.where(right < w, d[rows, np.clip(right, 0, w - 1)], np.nan)
    with np.errstate(invalid="ignore"):
        t = (cols - left) / np.maximum(right - left, 1).astype(np.float32)
        fill = np.where(np.abs(a - b) <= same_surface_px, a + t * (b - a), np.fmin(a, b))
    fill = np.where(np.isnan(a), b, np.where(np.isnan(b), a, fill))
    return np.where(ok, d, fill).astype(np.float32)


def depth_from_disparity(disparity: np.ndarray, f_px: float, baseline_m: float, *, min_disparity_px: float = 0.5,
                         max_depth_m: float | None = None, doffs_px: float = 0.0) -> np.ndarray:
    """Z = f·B / (d + doffs) in metres (float32), NaN where d is missing, ≤ min_disparity_px, or Z > max_depth_m."""
    d = np.asarray(disparity, dtype=np.float32) + np.float32(doffs_px)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.isfinite(d) & (d > min_disparity_px)
        z = np.where(ok, np.float32(f_px * baseline_m) / np.where(ok, d, 1.0), np.nan).astype(np.float32)
        if max_depth_m is not None:
            z[z > max_depth_m] = np.nan
    return z


MATCHERS = ("sgbm", "foundation_stereo")


def make_matcher(backend: str, *, recording: str, weights_path: str | None = None, code_path: str | None = None,
                 **sgbm):
    """The stereo matcher named by ``backend`` (see MATCHERS); SGBM settings as SGBMParams fields."""
    if backend == "sgbm":
        return SGBMMatcher(SGBMParams(**sgbm))
    if backend == "foundation_stereo":
        from aina_pipe.perception.backends import FoundationStereoMatcher

        return FoundationStereoMatcher(weights_path, code_path,
                                       max_disparity=sgbm["min_disparity"] + sgbm["num_disparities"])
    raise ValueError(f"recording {recording}: unknown stereo backend {backend!r} (choose one of {list(MATCHERS)})")
