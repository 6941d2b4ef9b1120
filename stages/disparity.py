"""disparity: stereo matching of every rectified pair (per in-the-wild recording).

Output: disparity (T, H, W) float32 px in ``rect_left`` (x_right = x_left − d), NaN = no
match / outside the overlap / a frame rectify flagged; density (T,) = valid fraction of the
overlap. The SGBM search range comes from the expected depth range (d = f·B/Z). Backends:
``sgbm`` (OpenCV, default) and ``foundation_stereo`` (local weights, see
aina_pipe.perception.backends).
"""
from __future__ import annotations


def disparity(recording, rectify, out, *, backend: str, min_depth_m: float, max_depth_m: float, block_size: int,
              p1_factor: int, p2_factor: int, uniqueness_ratio: int, speckle_window_size: int, speckle_range: int,
              lr_check: bool, lr_max_diff_px: float, lr_check_scale: float, fill_holes: bool,
              fill_same_surface_px: float, normalize: str, clahe_clip: float, denoise_sigma_px: float, wls: bool,
              wls_lambda: float, wls_sigma: float, wls_min_confidence: float, weights_path: str | None,
              code_path: str | None):
    import numpy as np

    from aina_pipe.perception.stereo import disparity_range, make_matcher

    f, B = float(rectify.attrs["f_px"]), float(rectify.attrs["baseline_m"])
    lo, num = disparity_range(f, B, min_depth_m, max_depth_m)
    matcher = make_matcher(backend, min_disparity=lo, num_disparities=num, block_size=block_size,
                           p1_factor=p1_factor, p2_factor=p2_factor, normalize=normalize, clahe_clip=clahe_clip,
                           denoise_sigma_px=denoise_sigma_px, uniqueness_ratio=uniqueness_ratio, speckle_window_size=speckle_window_size,
                           speckle_range=speckle_range, lr_check=lr_check, lr_max_diff_px=lr_max_diff_px,
                           lr_check_scale=lr_check_scale, fill_holes=fill_holes,
                           fill_same_surface_px=fill_same_surface_px, wls=wls,
                           wls_lambda=wls_lambda, wls_sigma=wls_sigma, wls_min_confidence=wls_min_confidence,
                           weights_path=weights_path, code_path=code_path,
                           recording=recording["id"])
    left, right = rectify["rect_left"], rectify["rect_right"]
    overlap = np.asarray(rectify["overlap"])
    ok = np.asarray(rectify["frame_ok"])
    T, H, W = left.shape
    disp = out.stream("disparity", (T, H, W), np.float32, frame="rect_left", units="px", invalid="nan")
    density = np.zeros(T, dtype=np.float32)
    empty = np.full((H, W), np.nan, dtype=np.float32)
    for t in range(T):
        if not ok[t]:
            disp.append(empty)
            continue
        d = matcher.compute(np.asarray(left[t]), np.asarray(right[t]))
        d[~overlap] = np.nan
        density[t] = np.isfinite(d[overlap]).mean() if overlap.any() else 0.0
        disp.append(d)
    if not (density > 0).any():
        raise ValueError(f"recording {recording['id']}: stereo matching found no valid disparity in any frame")
    out.write("density", density, units="fraction of the overlap")
    out.set_attrs(backend=backend, min_disparity=lo, num_disparities=num, f_px=f, baseline_m=B,
                  depth_range_m=[min_depth_m, max_depth_m], frame="rect_left")


def visualize(rec, entry, rectify=None):
    """Disparity per frame (as a depth-like image, px) over the rectified left image."""
    import numpy as np
    import rerun as rr

    written = ["disparity/disparity"]
    for t in range(entry["disparity"].shape[0]):
        rec.set_time("frame", sequence=t)
        rec.log("disparity/disparity", rr.DepthImage(np.nan_to_num(np.asarray(entry["disparity"][t]), nan=0.0),
                                                     meter=1.0, colormap="turbo"))
        rec.log("disparity/density", rr.Scalars(float(entry["density"][t])))
        if rectify is not None:
            rec.log("disparity/rect_left", rr.Image(np.asarray(rectify["rect_left"][t])))
    written.append("disparity/density")
    if rectify is not None:
        written.append("disparity/rect_left")
    return written
