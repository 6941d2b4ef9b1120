"""rectify: the front SLAM fisheye pair → one common rectified pinhole pair (per in-the-wild recording).

Outputs (frame ``rect_left``: the rectified left camera, OpenCV axes, centre = left SLAM camera):
rect_left (T, H, W) and rect_right (T, H, W + margin) uint8 (the right image extends
``right_margin_px`` = f·B/min_depth_m columns further left, so that near points at the left
edge stay matchable; its principal point is cx + margin), K (3, 3) px, T_device_rect (4, 4) and T_left_rect
(4, 4) (rect → device / → left fisheye), T_world_rect (T, 4, 4) (NaN where the device pose is
unknown), overlap (H, W) bool (pixels both fisheyes see), frame_ok (T,) bool (False for
black, saturated or featureless frames: downstream stages leave them empty). Attrs: f_px,
baseline_m, width, height, focal_scale.
"""
from __future__ import annotations

FRONT_PAIRS = {("slam-front-left", "slam-front-right"), ("camera-slam-left", "camera-slam-right")}


def rectify(recording, ingest, out, *, focal_scale: float = 1.25, width: int = 512, height: int = 512,
            min_depth_m: float = 0.25, min_overlap: float = 0.2, dark_level: float = 8.0, saturated_level: float = 247.0,
            min_contrast: float = 2.0):
    import numpy as np

    from aina_pipe.geometry.rectify import build_stereo_rectification, right_margin_for
    from aina_pipe.sources.aria import camera_calibration_from_dict

    rid = recording["id"]
    attrs = ingest.attrs
    if "calib_left" not in attrs or "calib_right" not in attrs:
        raise ValueError(f"recording {rid}: ingest has no front SLAM calibrations (calib_left/calib_right)")
    cl, cr = camera_calibration_from_dict(attrs["calib_left"]), camera_calibration_from_dict(attrs["calib_right"])
    frames = (ingest.array_attrs("slam_left").get("frame"), ingest.array_attrs("slam_right").get("frame"))
    if (cl.label, cr.label) not in FRONT_PAIRS or frames != (cl.label, cr.label):
        raise ValueError(f"recording {rid}: the calibrations are for cameras {cl.label!r}/{cr.label!r} but rectify "
                         f"needs the front SLAM pair of the image streams {frames}")
    img_l, img_r = ingest["slam_left"], ingest["slam_right"]
    for img, c in ((img_l, cl), (img_r, cr)):
        if tuple(img.shape[1:]) != (c.height, c.width):
            raise ValueError(f"recording {rid}: images of {c.label} are {img.shape[2]}x{img.shape[1]} but its "
                             f"calibration is {c.width}x{c.height} (a calibration for another camera or resolution)")
    margin = right_margin_for(cl, cr, focal_scale=focal_scale, min_depth_m=min_depth_m)
    rect = build_stereo_rectification(cl, cr, focal_scale=focal_scale, width=width, height=height,
                                      right_margin_px=margin)
    _check_rendered_pixels(rid, attrs, rect, cl, cr, dict(focal_scale=focal_scale, width=width, height=height,
                                                           min_depth_m=min_depth_m))
    overlap = rect.overlap()
    if overlap.mean() < min_overlap:
        raise ValueError(f"recording {rid}: the rectified views of {cl.label} and {cr.label} overlap on "
                         f"{100 * overlap.mean():.1f}% of the image (< {100 * min_overlap:.0f}%): no stereo pair")
    T = img_l.shape[0]
    out_l = out.stream("rect_left", (T, height, width), np.uint8, frame="rect_left", units="intensity")
    out_r = out.stream("rect_right", (T, height, width + margin), np.uint8, frame="rect_right", units="intensity",
                       margin_px=margin)
    ok = np.zeros(T, dtype=bool)
    reasons = []
    for t in range(T):
        rl, rr_ = rect.rectify_pair(np.asarray(img_l[t]), np.asarray(img_r[t]))
        out_l.append(rl)
        out_r.append(rr_)
        reason = frame_problem(rl[overlap], rr_[:, margin:][overlap], dark_level, saturated_level, min_contrast)
        ok[t] = reason is None
        if reason:
            reasons.append(f"frame {t}: {reason}")
    if not ok.any():
        raise ValueError(f"recording {rid}: no usable stereo frame ({reasons[0]}; all {T} frames)")
    T_wd = np.asarray(ingest["T_world_device"]) if "T_world_device" in ingest else np.full((T, 4, 4), np.nan)
    out.write("K", rect.K, frame="rect_left", units="px")
    out.write("T_device_rect", rect.T_device_rect, frame="device<-rect_left", units="m")
    out.write("T_left_rect", rect.T_left_rect, frame=f"{cl.label}<-rect_left", units="m")
    out.write("T_world_rect", T_wd @ rect.T_device_rect, frame="world<-rect_left", units="m", missing="nan")
    out.write("overlap", overlap, frame="rect_left")
    out.write("frame_ok", ok, bad_frames=reasons[:50])
    out.set_attrs(f_px=rect.f_px, baseline_m=rect.baseline_m, width=width, height=height, focal_scale=focal_scale,
                  right_margin_px=margin,
                  left_label=cl.label, right_label=cr.label, frame="rect_left", bad_frames=int((~ok).sum()))


def _check_rendered_pixels(rid, attrs, rect, cl, cr, params: dict) -> None:
    """A simulated recording rendered only the SLAM pixels some rectification reads
    (``slam_rendered_for_rectification`` in recording.json): this one must read no others."""
    from aina_pipe.geometry.rectify import fisheye_pixels_read, sampled_fisheye_pixels

    rendered = (attrs.get("recording") or {}).get("slam_rendered_for_rectification")
    if not rendered or {k: float(rendered.get(k, -1)) for k in params} == {k: float(v) for k, v in params.items()}:
        return
    have = fisheye_pixels_read(cl, cr, **{k: rendered[k] for k in params})
    need = dict(zip((cl.label, cr.label), sampled_fisheye_pixels(rect, cl, cr, grow_px=0)))
    missing = {lab: int((need[lab] & ~have[lab]).sum()) for lab in need}
    if any(missing.values()):
        raise ValueError(f"recording {rid}: its SLAM images were rendered only for a rectification with {rendered}; "
                         f"this one ({params}) reads {missing} pixels outside them. Simulate it again with "
                         f"simulate.render_for_rectify matching rectify (the default follows it) or null")


def frame_problem(left, right, dark_level: float, saturated_level: float, min_contrast: float) -> str | None:
    """Why a rectified pair (pixels inside the overlap) cannot be matched, or None."""
    for side, px in (("left", left), ("right", right)):
        mean, std = float(px.mean()), float(px.std())
        if mean < dark_level:
            return f"{side} image is black (mean {mean:.1f})"
        if mean > saturated_level:
            return f"{side} image is saturated (mean {mean:.1f})"
        if std < min_contrast:
            return f"{side} image has no texture (std {std:.2f})"
    return None


def visualize(rec, entry, ingest=None):
    """The rectified pair side by side per frame, with a few epipolar rows drawn across both."""
    import numpy as np
    import rerun as rr

    H, W = entry["rect_left"].shape[1:]
    rows = np.linspace(H * 0.1, H * 0.9, 9)
    lines = [np.array([[0, y], [2 * W, y]]) for y in rows]
    ok = np.asarray(entry["frame_ok"])
    for t in range(entry["rect_left"].shape[0]):
        rec.set_time("frame", sequence=t)
        m = int(entry["rect_right"].shape[2] - W)
        pair = np.concatenate([np.asarray(entry["rect_left"][t]), np.asarray(entry["rect_right"][t])[:, m:]], axis=1)
        rec.log("rectify/pair", rr.Image(pair))
        rec.log("rectify/pair/epipolar_rows", rr.LineStrips2D(lines, colors=[0, 255, 0] if ok[t] else [255, 0, 0]))
    rec.log("rectify/overlap", rr.SegmentationImage(np.asarray(entry["overlap"]).astype(np.uint8)), static=True)
    return ["rectify/pair", "rectify/pair/epipolar_rows", "rectify/overlap"]
