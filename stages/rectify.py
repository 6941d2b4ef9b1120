"""rectify: the front SLAM fisheye pair → one common rectified pinhole pair (per in-the-wild recording).

Outputs (frame ``rect_left``: the rectified left camera, OpenCV axes, centre = left SLAM camera):
rect_left (T, H, W) and rect_right (T, H, W + margin) uint8 (the right image extends
``right_margin_px`` = f·B/min_depth_m columns further left, so that near points at the left
edge stay matchable; its principal point is cx + margin), K (3, 3) px, T_device_rect (4, 4) and T_left_rect
(4, 4) (rect → device / → left fisheye), T_world_rect (T, 4, 4) (NaN where the device pose is
unknown), overlap (H, W) bool (pixels both fisheyes see), frame_ok (T,) bool (False for
black, saturated or featureless frames: downstream stages leave them empty). Attrs: f_px,
baseline_m, width, height, focal_scale, extrinsics (which calibration rectified the pair: the factory's or the
MPS online calibration — one robust estimate for the recording or per frame, when it varies more than
``online_max_spread_deg`` — and the right camera's refinement from matched features, with its
diagnostics). With a per-frame online calibration T_device_rect_frames (T, 4, 4) gives each frame's pose.
"""
from __future__ import annotations

FRONT_PAIRS = {("slam-front-left", "slam-front-right"), ("camera-slam-left", "camera-slam-right")}


REAL_KINDS = ("aria_vrs",)   # recordings whose calibration may be off (rectify.refine_extrinsics=auto)


def rectify(recording, ingest, out, *, focal_scale: float, width: int, height: int, min_depth_m: float,
            min_overlap: float, dark_level: float, saturated_level: float, min_contrast: float,
            online_calibration: bool, online_max_spread_deg: float, refine_extrinsics, refine_frames: int,
            refine_detector: str, refine_ratio: float, refine_inlier_px: float, refine_min_matches: int,
            refine_max_deg: float, refine_focal: bool):
    import numpy as np

    from aina_pipe.geometry.rectify import build_stereo_rectification, right_margin_for

    rid = recording["id"]
    attrs = ingest.attrs
    cl, cr = _factory_calibrations(rid, ingest)
    img_l, img_r = ingest["slam_left"], ingest["slam_right"]
    T = img_l.shape[0]
    groups, extrinsics = _calibration_groups(rid, recording, ingest, cl, cr, online_calibration, online_max_spread_deg)
    cl0, cr0 = extrinsics.pop("reference")
    margin = right_margin_for(cl0, cr0, focal_scale=focal_scale, min_depth_m=min_depth_m)
    f_px = focal_scale * float(cl0.focal_lengths[0])
    if _refine_wanted(rid, refine_extrinsics, recording, extrinsics["calibration"] != "factory"):
        refinement = _refine(rid, img_l, img_r, cl0, cr0, (f_px, width, height, margin), dict(
            frames=refine_frames, detector=refine_detector, ratio=refine_ratio, inlier_px=refine_inlier_px,
            min_matches=refine_min_matches, max_deg=refine_max_deg, fit_focal=refine_focal),
            (dark_level, saturated_level, min_contrast))
        extrinsics["refinement"] = refinement.pop("diagnostics")
        if refinement["fit"] is not None:
            from aina_pipe.geometry.extrinsics import corrected_calibration

            groups = [(frames, l, corrected_calibration(r, refinement["fit"])) for frames, l, r in groups]
            cr0 = corrected_calibration(cr0, refinement["fit"])
    else:
        extrinsics["refinement"] = {"status": "off"}
    rects = [build_stereo_rectification(l, r, focal_scale=focal_scale, width=width, height=height,
                                        right_margin_px=margin, focal_px=f_px) for _, l, r in groups]
    rect = build_stereo_rectification(cl0, cr0, focal_scale=focal_scale, width=width, height=height,
                                      right_margin_px=margin, focal_px=f_px)
    _check_rendered_pixels(rid, attrs, rect, cl0, cr0, dict(focal_scale=focal_scale, width=width, height=height,
                                                             min_depth_m=min_depth_m))
    overlap = np.logical_and.reduce([r.overlap() for r in rects])
    if overlap.mean() < min_overlap:
        raise ValueError(f"recording {rid}: the rectified views of {cl.label} and {cr.label} overlap on "
                         f"{100 * overlap.mean():.1f}% of the image (< {100 * min_overlap:.0f}%): no stereo pair")
    rect_of = np.zeros(T, dtype=int)
    for g, (frames, _, _) in enumerate(groups):
        rect_of[frames] = g
    out_l = out.stream("rect_left", (T, height, width), np.uint8, frame="rect_left", units="intensity")
    out_r = out.stream("rect_right", (T, height, width + margin), np.uint8, frame="rect_right", units="intensity",
                       margin_px=margin)
    ok = np.zeros(T, dtype=bool)
    reasons = []
    for t in range(T):
        rl, rr_ = rects[rect_of[t]].rectify_pair(np.asarray(img_l[t]), np.asarray(img_r[t]))
        out_l.append(rl)
        out_r.append(rr_)
        reason = frame_problem(rl[overlap], rr_[:, margin:][overlap], dark_level, saturated_level, min_contrast)
        ok[t] = reason is None
        if reason:
            reasons.append(f"frame {t}: {reason}")
    if not ok.any():
        raise ValueError(f"recording {rid}: no usable stereo frame ({reasons[0]}; all {T} frames)")
    T_wd = np.asarray(ingest["T_world_device"]) if "T_world_device" in ingest else np.full((T, 4, 4), np.nan)
    T_dr = np.stack([r.T_device_rect for r in rects])[rect_of]
    out.write("K", rect.K, frame="rect_left", units="px")
    out.write("T_device_rect", rect.T_device_rect, frame="device<-rect_left", units="m")
    out.write("T_left_rect", rect.T_left_rect, frame=f"{cl.label}<-rect_left", units="m")
    if len(rects) > 1:
        out.write("T_device_rect_frames", T_dr, frame="device<-rect_left", units="m",
                  note="per frame: the online calibration varies over the recording")
    out.write("T_world_rect", T_wd @ T_dr, frame="world<-rect_left", units="m", missing="nan")
    out.write("overlap", overlap, frame="rect_left")
    out.write("frame_ok", ok, bad_frames=reasons[:50])
    out.set_attrs(f_px=rect.f_px, baseline_m=rect.baseline_m, width=width, height=height, focal_scale=focal_scale,
                  right_margin_px=margin, left_label=cl.label, right_label=cr.label, frame="rect_left",
                  bad_frames=int((~ok).sum()), extrinsics=extrinsics)


def _factory_calibrations(rid, ingest):
    """The front SLAM pair's calibrations from ingest, checked against its image streams."""
    from aina_pipe.sources.aria import camera_calibration_from_dict

    attrs = ingest.attrs
    if "calib_left" not in attrs or "calib_right" not in attrs:
        raise ValueError(f"recording {rid}: ingest has no front SLAM calibrations (calib_left/calib_right)")
    cl, cr = camera_calibration_from_dict(attrs["calib_left"]), camera_calibration_from_dict(attrs["calib_right"])
    frames = (ingest.array_attrs("slam_left").get("frame"), ingest.array_attrs("slam_right").get("frame"))
    if (cl.label, cr.label) not in FRONT_PAIRS or frames != (cl.label, cr.label):
        raise ValueError(f"recording {rid}: the calibrations are for cameras {cl.label!r}/{cr.label!r} but rectify "
                         f"needs the front SLAM pair of the image streams {frames}")
    for img, c in ((ingest["slam_left"], cl), (ingest["slam_right"], cr)):
        if tuple(img.shape[1:]) != (c.height, c.width):
            raise ValueError(f"recording {rid}: images of {c.label} are {img.shape[2]}x{img.shape[1]} but its "
                             f"calibration is {c.width}x{c.height} (a calibration for another camera or resolution)")
    return cl, cr


def _calibration_groups(rid, recording, ingest, cl, cr, use_online: bool, max_spread_deg: float):
    """[(frame indices, left calibration, right calibration)] and the entry's ``extrinsics`` attr
    (with a ``reference`` pair: the one recording-wide calibration, popped by the caller).

    Factory calibration, or the MPS online calibration at each frame's time: one robust estimate
    for the recording when its right → left rotation varies by at most ``max_spread_deg`` (p90),
    otherwise per frame (consecutive frames within that spread share one rectification)."""
    import numpy as np

    from aina_pipe.sources.online_calibration import find_online_calibration

    T = ingest["slam_left"].shape[0]
    path = find_online_calibration(recording.get("mps_dir")) if use_online else None
    if path is None:
        return [(np.arange(T), cl, cr)], {"calibration": "factory", "reference": (cl, cr)}
    return _online_groups(rid, path, np.asarray(ingest["timestamps_ns"]), cl, cr, max_spread_deg)


def _online_groups(rid, path, frame_ts, cl, cr, max_spread_deg: float, max_gap_s: float = 1.0):
    import numpy as np

    from aina_pipe.geometry.extrinsics import (group_frames, relative_rotations, robust_pose, robust_rotation,
                                               rotation_spread_deg)
    from aina_pipe.sources.errors import RecordingError
    from aina_pipe.sources.online_calibration import calibration_at, read_online_calibration

    try:
        oc = read_online_calibration(path, (cl.label, cr.label))
    except RecordingError as exc:
        raise ValueError(f"recording {rid}: {exc}. Fix or remove the file, or set rectify.online_calibration=false "
                         f"to rectify with the factory calibration") from None
    idx = np.abs(oc.timestamps_ns[None, :] - frame_ts[:, None]).argmin(axis=1)
    gap = np.abs(oc.timestamps_ns[idx] - frame_ts)
    if gap.max() > max_gap_s * 1e9:
        t = int(gap.argmax())
        raise ValueError(f"recording {rid}: the MPS online calibration {path} has no sample within {max_gap_s} s of "
                         f"frame {t} (device time {frame_ts[t] / 1e9:.3f} s; it covers "
                         f"{oc.timestamps_ns[0] / 1e9:.3f}-{oc.timestamps_ns[-1] / 1e9:.3f} s): from another recording?")
    used = np.unique(idx)
    R_lr = relative_rotations(oc.T_device_camera[cl.label][used], oc.T_device_camera[cr.label][used])
    spread = rotation_spread_deg(R_lr, robust_rotation(R_lr))

    def pair(samples):
        return tuple(calibration_at(c, np.median(oc.params[c.label][samples], axis=0),
                                    robust_pose(oc.T_device_camera[c.label][samples])) for c in (cl, cr))

    reference = pair(used)
    per_frame = float(np.percentile(spread, 90)) > max_spread_deg
    if per_frame:
        R_frames = relative_rotations(oc.T_device_camera[cl.label][idx], oc.T_device_camera[cr.label][idx])
        groups = [(frames, *pair(np.unique(idx[frames]))) for frames in group_frames(R_frames, max_spread_deg)]
    else:
        groups = [(np.arange(len(frame_ts)), *reference)]
    return groups, {"calibration": "mps_online_calibration", "reference": reference, "online_calibration": {
        "file": str(path), "samples_used": int(len(used)), "mode": "per_frame" if per_frame else "per_recording",
        "rotation_spread_deg": {"median": float(np.median(spread)), "p90": float(np.percentile(spread, 90)),
                                "max": float(spread.max())},
        "rectifications": len(groups), "max_sample_gap_s": float(gap.max() / 1e9)}}


def _refine_wanted(rid, setting, recording, has_online: bool) -> bool:
    """rectify.refine_extrinsics: auto (real recordings without online calibration; the simulator's
    calibration is exact), true or false."""
    if setting in (True, "true", "on"):
        return True
    if setting in (False, "false", "off", None):
        return False
    if setting == "auto":
        return recording.get("kind") in REAL_KINDS and not has_online
    raise ValueError(f"recording {rid}: rectify.refine_extrinsics must be auto, true or false, got {setting!r}")


def _refine(rid, img_l, img_r, cl, cr, view, opts: dict, levels) -> dict:
    """The right camera's correction from features of frames sampled across the recording:
    ``fit`` (a :class:`~aina_pipe.geometry.extrinsics.Refinement`, None when refused) and its
    ``diagnostics``. A refusal (too few matches, a correction above ``max_deg``, a rotation the
    matches do not pin down) warns, naming the recording, and the calibration stays as it was."""
    import sys
    import time

    import numpy as np

    from aina_pipe.geometry.extrinsics import RectifiedView, refine_right_camera, sample_frames

    t0 = time.perf_counter()
    T = img_l.shape[0]
    candidates = sample_frames(T, np.ones(T, bool), 2 * opts["frames"])
    usable = [t for t in candidates
              if frame_problem(np.asarray(img_l[t]).ravel(), np.asarray(img_r[t]).ravel(), *levels) is None]
    frames = [usable[i] for i in sample_frames(len(usable), np.ones(len(usable), bool), opts["frames"])]
    fit = refine_right_camera([(img_l[t], img_r[t]) for t in frames], cl, cr, RectifiedView(*view),
                              detector=opts["detector"], ratio=opts["ratio"], inlier_px=opts["inlier_px"],
                              fit_focal=opts["fit_focal"])
    diag = {**fit.diagnostics(), "frames": [int(t) for t in frames], "detector": opts["detector"]}
    problem = None
    if fit.inliers < opts["min_matches"]:
        problem = (f"{fit.inliers} matches support a fit ({fit.matches} found in {len(frames)} frames), fewer than "
                   f"rectify.refine_min_matches={opts['min_matches']}")
    elif fit.rotation_deg > opts["max_deg"]:
        problem = f"the fitted correction is {fit.rotation_deg:.2f}° (> rectify.refine_max_deg={opts['max_deg']}°): implausible"
    elif not np.all(fit.std_deg < 0.25 * opts["max_deg"]):
        problem = f"the matches do not pin the rotation down (standard errors {np.round(fit.std_deg, 3).tolist()}°)"
    diag["seconds"] = time.perf_counter() - t0
    if problem:
        print(f"warning: recording {rid}: stereo extrinsic refinement refused: {problem}; rectifying with the "
              f"calibration as given", file=sys.stderr)
        return {"fit": None, "diagnostics": {**diag, "status": "refused", "reason": problem}}
    return {"fit": fit, "diagnostics": {**diag, "status": "applied"}}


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
