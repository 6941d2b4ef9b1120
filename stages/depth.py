"""depth: metric depth of the rectified left view, Z = f·B/d (per in-the-wild recording).

Outputs: depth (T, H, W) float32 m along the rect_left z axis, NaN where invalid; invalid
(T, H, W) uint8 reason per pixel (0 valid, 1 outside the overlap, 2 no stereo match, 3
beyond max_depth_m, 4 closer than min_depth_m, 5 frame unusable); valid_fraction (T,) of
the overlap.
"""
from __future__ import annotations

VALID, OUTSIDE_OVERLAP, NO_MATCH, TOO_FAR, TOO_NEAR, BAD_FRAME = range(6)
REASONS = ["valid", "outside overlap", "no stereo match", "beyond max range", "nearer than min range", "frame unusable"]


def depth(recording, rectify, disparity, out, *, min_depth_m: float, max_depth_m: float):
    import numpy as np

    from aina_pipe.perception.stereo import depth_from_disparity

    f, B = float(rectify.attrs["f_px"]), float(rectify.attrs["baseline_m"])
    overlap = np.asarray(rectify["overlap"])
    ok = np.asarray(rectify["frame_ok"])
    disp = disparity["disparity"]
    T, H, W = disp.shape
    z_out = out.stream("depth", (T, H, W), np.float32, frame="rect_left", units="m", invalid="nan")
    why_out = out.stream("invalid", (T, H, W), np.uint8, frame="rect_left", codes=REASONS)
    frac = np.zeros(T, dtype=np.float32)
    for t in range(T):
        d = np.asarray(disp[t])
        z = depth_from_disparity(d, f, B)
        why = np.full((H, W), VALID, dtype=np.uint8)
        why[~np.isfinite(d)] = NO_MATCH
        with np.errstate(invalid="ignore"):
            why[np.isfinite(z) & (z > max_depth_m)] = TOO_FAR
            why[np.isfinite(z) & (z < min_depth_m)] = TOO_NEAR
        why[~overlap] = OUTSIDE_OVERLAP
        if not ok[t]:
            why[:] = BAD_FRAME
        z[why != VALID] = np.nan
        frac[t] = (why[overlap] == VALID).mean() if overlap.any() else 0.0
        z_out.append(z)
        why_out.append(why)
    out.write("valid_fraction", frac, units="fraction of the overlap")
    out.set_attrs(f_px=f, baseline_m=B, min_depth_m=min_depth_m, max_depth_m=max_depth_m, frame="rect_left",
                  units="m")


def visualize(rec, entry, rectify=None, disparity=None):
    """The depth image under the rectified left camera, placed in the world by the device pose,
    with the rectified image on the same camera so the 3D view shows the coloured cloud."""
    import numpy as np
    import rerun as rr

    cam = "world/rect_left"
    written = [f"{cam}/depth", "depth/valid_fraction"]
    K = np.asarray(rectify["K"]) if rectify is not None else None
    T_wr = np.asarray(rectify["T_world_rect"]) if rectify is not None else None
    H, W = entry["depth"].shape[1:]
    for t in range(entry["depth"].shape[0]):
        rec.set_time("frame", sequence=t)
        if K is not None:
            rec.log(cam, rr.Pinhole(image_from_camera=K, width=W, height=H))
            if np.isfinite(T_wr[t]).all():
                rec.log(cam, rr.Transform3D(translation=T_wr[t][:3, 3], mat3x3=T_wr[t][:3, :3]))
            rec.log(f"{cam}/image", rr.Image(np.asarray(rectify["rect_left"][t])))
        rec.log(f"{cam}/depth", rr.DepthImage(np.nan_to_num(np.asarray(entry["depth"][t]), nan=0.0), meter=1.0))
        rec.log("depth/valid_fraction", rr.Scalars(float(entry["valid_fraction"][t])))
    if K is not None:
        written += [cam, f"{cam}/image"]
    return written
