"""Perception figures for `make bench` (issue 5): stereo accuracy and speed.

- Middlebury Motorcycle (skimage, real ground truth): bad-2.0 with missing counted as error,
  bad-2.0 on the estimated pixels, density, EPE and time, for the matcher variants;
- simulated in-the-wild recordings of each task: the rectify → disparity → depth stages (the
  pipeline.yaml defaults) against the simulator's ground-truth depth: median / p90 absolute
  relative error and density on pixels whose true depth is 0.3–1.0 m; frames/s of each stage;
- the real Aria Gen 2 sample: the chain runs, and stereo depth at the on-device hand landmarks'
  pixels is compared with the landmarks' own depth, with the refined and the factory calibration;
- a simulated recording whose calibration is turned by 0.3–1.0° (issue 26): depth with the turned
  calibration as given and refined from the images, against the unperturbed figures.
"""
from __future__ import annotations

import contextlib
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from stage_params import stage_params, task_config

from aina_pipe.sources.shared import GEN2_SAMPLE_VRS, aria_sample

REPO = Path(__file__).resolve().parents[1]
VRS = aria_sample(*GEN2_SAMPLE_VRS)


def _timed(fn, repeats: int = 5) -> tuple[object, float]:
    out, times = None, []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, statistics.median(times)


def bench_motorcycle() -> dict:
    from dataclasses import replace

    import cv2
    from skimage import data

    from aina_pipe.metrics import stereo_bad_rate
    from aina_pipe.perception.stereo import SGBMMatcher, SGBMParams

    l, r, gt = data.stereo_motorcycle()
    L, R = cv2.cvtColor(l, cv2.COLOR_RGB2GRAY), cv2.cvtColor(r, cv2.COLOR_RGB2GRAY)
    # sgbm_block3_*: OpenCV's customary settings (block 3, P2 = 32·b², uniqueness 10, no normalisation,
    # the check at full resolution within 1 px); pipeline_defaults*: the disparity stage's, composed as `aina run` does
    block3 = SGBMParams.of_stage(stage_params("disparity"), num_disparities=64, block_size=3, p1_factor=8,
                                 p2_factor=32, uniqueness_ratio=10, normalize="none", lr_check_scale=1.0,
                                 lr_max_diff_px=1.0)
    variants = {
        "sgbm_block3_no_lr_check": replace(block3, lr_check=False),
        "sgbm_block3_lr_check": block3,
        "sgbm_block3_half_resolution_lr_check": replace(block3, lr_check_scale=0.5, lr_max_diff_px=2.0),
        "sgbm_block3_wls": replace(block3, wls=True),
        "sgbm_block3_lr_check_fill_holes": replace(block3, fill_holes=True),
    }
    pipeline = SGBMParams.of_stage(stage_params("disparity"), num_disparities=64)
    variants["pipeline_defaults"] = pipeline
    # disparity.lr_check_scale=1: the pipeline's settings (its 2 px tolerance) with the right view matched at full resolution
    variants["pipeline_defaults_full_lr_check"] = replace(pipeline, lr_check_scale=1.0)
    variants["pipeline_defaults_full_lr_check_1px"] = replace(pipeline, lr_check_scale=1.0, lr_max_diff_px=1.0)
    variants["pipeline_defaults_blur_1.5px"] = replace(pipeline, denoise_sigma_px=1.5)
    variants["pipeline_defaults_fill_holes"] = replace(pipeline, fill_holes=True)
    out = {"image": "Middlebury 2014 Motorcycle, quarter resolution 741x500 (skimage)", "threshold_px": 2.0}
    for name, params in variants.items():
        m = SGBMMatcher(params)
        d, dt = _timed(lambda: m.compute(L, R))
        out[name] = {**stereo_bad_rate(d, gt), "ms_per_pair": 1e3 * dt}
    return out


def _sim_ingest_entry(folder: Path):
    import cv2

    sys.path.insert(0, str(REPO / "tests"))
    from stereo_fixtures import FakeEntry

    from aina_pipe.sources.simulated import read_png, read_sim_wild

    rec = read_sim_wild(folder)
    imgs = {side: np.stack([read_png(folder, row[label], cv2.IMREAD_GRAYSCALE) for row in rec["rows"]])
            for side, label in (("slam_left", rec["left_label"]), ("slam_right", rec["right_label"]))}
    return FakeEntry({**imgs, "T_world_device": rec["T_world_device"], "hand_landmarks": rec["hand_landmarks"],
                      "hand_valid": rec["hand_valid"]}, rec["attrs"],
                     {"slam_left": {"frame": rec["left_label"]}, "slam_right": {"frame": rec["right_label"]}})


def _run_chain(ingest, workdir: Path, rid: str, overrides: dict | None = None, task: dict | None = None,
               kind: str = "sim_wild") -> dict:
    sys.path.insert(0, str(REPO / "tests"))
    sys.path.insert(0, str(REPO))
    from stereo_fixtures import run_stage

    from stages.depth import depth
    from stages.disparity import disparity
    from stages.rectify import rectify

    rec = {"id": rid, "kind": kind}
    times = {}
    over = overrides or {}
    names = ("rectify", "disparity", "depth") + (("segment", "track", "unproject") if task else ())
    on_task = (f"task={task['name']}",) if task else ()
    params = {n: {**stage_params(n, on_task), **over.get(n, {})} for n in names}
    t = time.perf_counter()
    r, _ = run_stage(rectify, workdir / "rectify", recording=rec, ingest=ingest, **params["rectify"])
    times["rectify"] = time.perf_counter() - t
    t = time.perf_counter()
    d, _ = run_stage(disparity, workdir / "disparity", recording=rec, rectify=r, **params["disparity"])
    times["disparity"] = time.perf_counter() - t
    t = time.perf_counter()
    z, _ = run_stage(depth, workdir / "depth", recording=rec, rectify=r, disparity=d, **params["depth"])
    times["depth"] = time.perf_counter() - t
    out = {"rectify": r, "disparity": d, "depth": z, "seconds": times, "ingest": ingest, "params": params}
    if task:
        from stages.segment import segment
        from stages.track import track
        from stages.unproject import unproject

        t = time.perf_counter()
        out["segment"], _ = run_stage(segment, workdir / "segment", recording=rec, task=task, ingest=ingest,
                                      rectify=r, depth=z, **params["segment"])
        times["segment"] = time.perf_counter() - t
        t = time.perf_counter()
        out["track"], _ = run_stage(track, workdir / "track", recording=rec, ingest=ingest, rectify=r,
                                    segment=out["segment"], **params["track"])
        times["track"] = time.perf_counter() - t
        t = time.perf_counter()
        out["unproject"], _ = run_stage(unproject, workdir / "unproject", recording=rec, ingest=ingest, rectify=r,
                                        depth=z, track=out["track"], **params["unproject"])
        times["unproject"] = time.perf_counter() - t
    return out


WILD_000_SEEDS = {"toaster": 1001, "drawer": 2001, "toy": 3001}  # the registries' wild-k has seed wild-000's + k


def bench_sim_depth(workdir: Path, frames: dict[str, int | None], overrides: dict | None = None,
                    demo: int = 0) -> dict:
    """The perception chain on wild-``demo`` of each task in ``frames`` (its frame count, None =
    the whole demo), simulated afresh, against the simulator's ground truth."""
    import zarr

    from aina_pipe.geometry.rectify import fisheye_depth_to_rectified, seen_by_both
    from aina_pipe.metrics import depth_accuracy
    from aina_pipe.sim.recording import simulate_wild_recording

    seeds = {task: seed + demo for task, seed in WILD_000_SEEDS.items()}
    rect_params = {**stage_params("rectify"), **(overrides or {}).get("rectify", {})}
    render_for = {k: rect_params[k] for k in ("focal_scale", "width", "height", "min_depth_m")}  # as stages/simulate
    out = {}
    for task, n in frames.items():
        folder = workdir / f"sim-{task}"
        simulate_wild_recording(task, seeds[task], folder, render_rgb=False, max_frames=n,
                                render_for_rectification=render_for)
        ingest = _sim_ingest_entry(folder)
        n = len(ingest["slam_left"])
        registry = task_config(task)
        tables_s = _time_rectification_tables(ingest, rect_params)
        try:  # the tables are cached now, as in a worker after its first recording from these glasses
            chain = _run_chain(ingest, workdir / f"chain-{task}", f"{task}-wild-{demo:03d}", overrides, task=registry)
        except ValueError as exc:  # a per-recording failure is a finding to report, not a crash
            out[task] = {"frames": n, "seed": seeds[task], "error": str(exc)}
            continue
        r = chain["rectify"]
        rect = _rectification_of(ingest, r)
        gt = zarr.open_group(str(folder / "gt.zarr"), mode="r")
        overlap = r["overlap"]
        rows, both = [], []
        for t in range(n):
            z_gt = fisheye_depth_to_rectified(rect, np.asarray(gt["cameras/slam-front-left/depth"][t]))
            z = chain["depth"]["depth"][t]
            rows.append(depth_accuracy(z, z_gt, overlap, min_m=0.3, max_m=1.0))
            # the pixels stereo can measure: the right camera sees their point too (at its true depth)
            seen = seen_by_both(rect, z_gt, np.asarray(gt["cameras/slam-front-right/depth"][t]))
            both.append(depth_accuracy(z, z_gt, overlap & seen, min_m=0.3, max_m=1.0))
        T = n
        stereo_s = sum(chain["seconds"][k] for k in ("rectify", "disparity", "depth"))
        out[task] = {
            "frames": T, "seed": seeds[task],
            "median_abs_rel": float(np.median([x["median_abs_rel"] for x in rows])),
            "p90_abs_rel": float(np.median([x["p90_abs_rel"] for x in rows])),
            "density_gt_0.3_1.0m": float(np.mean([x["density"] for x in rows])),
            "seen_by_both": {"density": float(np.mean([x["density"] for x in both])),
                             "median_abs_rel": float(np.median([x["median_abs_rel"] for x in both])),
                             "p90_abs_rel": float(np.median([x["p90_abs_rel"] for x in both])),
                             "fraction_of_the_overlap_pixels": float(np.sum([x["pixels"] for x in both])
                                                                     / max(np.sum([x["pixels"] for x in rows]), 1))},
            "valid_fraction_of_overlap": float(np.mean(chain["depth"]["valid_fraction"])),
            "stage_frames_per_s": {k: T / v for k, v in chain["seconds"].items()},
            "rectify_tables_s": tables_s,
            "stereo_frames_per_s": T / stereo_s,
            "stereo_frames_per_s_with_tables": T / (stereo_s + tables_s),
            "chain_frames_per_s": T / sum(chain["seconds"].values()),
            "chain_seconds": sum(chain["seconds"].values()) + tables_s,
            **_score_objects(chain, gt, rect, T),
        }
    return out


@contextlib.contextmanager
def _stdout_to_stderr():
    """File descriptor 1 goes to stderr inside the block: projectaria_tools' readers print to it
    from C++, and the command's stdout is to carry only its JSON."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


# the figures the issue sets targets for, as paths into a bench_sim_depth result
DEMO_FIGURES = {"depth_median_abs_rel": ("median_abs_rel",), "density": ("density_gt_0.3_1.0m",),
                "density_seen_by_both": ("seen_by_both", "density"),
                "track_delta_avg": ("tracking_tapvid", "delta_avg"),
                "track_occlusion_accuracy": ("tracking_tapvid", "occlusion_accuracy"),
                "unproject_median_m": ("unproject_error_m", "median")}


def bench_sim_demos(workdir: Path, demos: int, overrides: dict | None = None) -> dict:
    """:func:`bench_sim_depth` on wild-000 .. wild-(demos - 1) of every task, each demo's folders
    deleted once scored. One demo's IoU or δ_avg moves by about 0.1 from seed to seed, more than
    most changes being judged, so each figure is summarised over the demos (median, min, max)."""
    import shutil

    per: dict[str, list[dict]] = {task: [] for task in WILD_000_SEEDS}
    for k in range(demos):
        res = bench_sim_depth(workdir / f"demo-{k:03d}", {task: None for task in WILD_000_SEEDS}, overrides, demo=k)
        shutil.rmtree(workdir / f"demo-{k:03d}", ignore_errors=True)
        for task, r in res.items():
            per[task].append(r)
            line = r.get("error") or ", ".join(f"{name} {v:.3f}" for name, v in _demo_figures(r).items())
            print(f"{task} wild-{k:03d}: {line}", file=sys.stderr, flush=True)
    summary = {}
    for task, results in per.items():
        figures = [_demo_figures(r) for r in results]
        names = sorted({n for f in figures for n in f})
        summary[task] = {"demos": len(results), "failed": [r["seed"] for r in results if "error" in r]}
        for n in names:
            v = [f[n] for f in figures if n in f]
            summary[task][n] = {"median": float(np.median(v)), "min": float(np.min(v)), "max": float(np.max(v)),
                                "values": v}
    return {"summary": summary, "per_demo": per}


def _demo_figures(result: dict) -> dict[str, float]:
    """The DEMO_FIGURES of one bench_sim_depth result, and its segment IoU per prompt."""
    out = {}
    for name, path in DEMO_FIGURES.items():
        v = result
        for key in path:
            v = v.get(key) if isinstance(v, dict) else None
        if isinstance(v, (int, float)):
            out[name] = float(v)
    for prompt, iou in (result.get("segment_iou") or {}).items():
        out[f"segment_iou {prompt}"] = float(iou)
    return out


def _time_rectification_tables(ingest, params: dict) -> float:
    """Seconds to build the rectify stage's remap tables for this recording's calibrations from
    nothing (one projectaria_tools ``project`` per pixel); they stay cached in the process."""
    from aina_pipe.geometry import rectify as rectify_lib
    from aina_pipe.sources.aria import camera_calibration_from_dict

    cl, cr = (camera_calibration_from_dict(ingest.attrs[k]) for k in ("calib_left", "calib_right"))
    rectify_lib._CACHE.clear()
    t = time.perf_counter()
    margin = rectify_lib.right_margin_for(cl, cr, focal_scale=params["focal_scale"], min_depth_m=params["min_depth_m"])
    rectify_lib.build_stereo_rectification(cl, cr, focal_scale=params["focal_scale"], width=params["width"],
                                           height=params["height"], right_margin_px=margin)
    return time.perf_counter() - t


def _rectification_of(ingest, rectify):
    """The rectification a wild recording's rectify entry used (remap tables included)."""
    from aina_pipe.geometry.rectify import build_stereo_rectification
    from aina_pipe.sources.aria import camera_calibration_from_dict

    cl, cr = (camera_calibration_from_dict(ingest.attrs[k]) for k in ("calib_left", "calib_right"))
    a = rectify.attrs
    return build_stereo_rectification(cl, cr, focal_scale=a["focal_scale"], width=a["width"], height=a["height"],
                                      right_margin_px=a["right_margin_px"])


def _segment_iou(seg, gt, rect) -> dict:
    """IoU per prompt of a wild segment entry's masks against the simulator's masks of the left
    SLAM camera at the segment's frame, resampled into rect_left (nearest pixel)."""
    import cv2

    t0 = int(seg.attrs["frame"])
    masks = np.asarray(seg["masks"][0])  # (prompts, H, W): the one view in the wild
    gm = cv2.remap(np.asarray(gt["cameras/slam-front-left/mask"][t0]).astype(np.float32), rect.map_left[..., 0],
                   rect.map_left[..., 1], cv2.INTER_NEAREST, borderValue=-1).astype(int)
    return {prompt: float(((gm == k + 1) & masks[k]).sum() / max(((gm == k + 1) | masks[k]).sum(), 1))
            for k, prompt in enumerate(seg.attrs["prompts"])}


def bench_cached_segmentation(task: str, overrides: tuple[str, ...] = ()) -> dict:
    """Segment IoU of every simulated in-the-wild recording of ``task`` whose segment entry for the
    current code and params is in the cache (after ``make dataset TASK=...``; ``overrides`` as
    given to it, e.g. ``cache.dir=...``): one demo's IoU moves by ±0.1 from seed to seed, so
    settings are judged on the registry, not on wild-000. Nothing is computed; missing entries
    are skipped."""
    import zarr

    from aina_pipe.engine.project import Context

    ctx = Context([f"task={task}", *overrides])
    per = {}
    for rid, rec in ctx.pipeline.recordings.items():
        if rec.get("kind") != "sim_wild":
            continue
        seg, r, ingest, sim = (ctx.entry(s, rid) for s in ("segment", "rectify", "ingest", "simulate"))
        if seg is None or r is None:
            continue
        gt = zarr.open_group(str(sim.files("recording") / "gt.zarr"), mode="r")
        per[rid] = _segment_iou(seg, gt, _rectification_of(ingest, r))
    ious = sorted((v, f"{rid}/{p}") for rid, d in per.items() for p, v in d.items())
    summary = {"recordings": len(per), "min": ious[0][0] if ious else None,
               "median": float(np.median([v for v, _ in ious])) if ious else None,
               "mean": float(np.mean([v for v, _ in ious])) if ious else None,
               "below_0.85": [name for v, name in ious if v < 0.85]}
    return {"summary": summary, "per_recording": per}


def _score_objects(chain: dict, gt, rect, T: int) -> dict:
    """Segment IoU per prompt (GT masks seen from rect_left); TAP-Vid metrics of the tracker run
    from the ground-truth points' first-frame projections; 3D error of those tracks lifted by our
    depth and the (noisy, MPS-like) device poses, against the true 3D points."""
    from aina_pipe.geometry.unproject import unproject_tracks
    from aina_pipe.metrics import tapvid_metrics
    from aina_pipe.perception.track import HandSilhouette, LKTracker, lk_params
    from aina_pipe.perception.views import hand_in_frame

    seg, r = chain["segment"], chain["rectify"]
    t0 = int(seg.attrs["frame"])
    iou = _segment_iou(seg, gt, rect)
    K, T_dr = r["K"], r["T_device_rect"]
    O, T_wd = np.asarray(gt["object_points"])[:T], np.asarray(gt["T_world_device"])[:T]
    T_rw = np.linalg.inv(T_wd @ T_dr)
    P = np.einsum("tij,tnj->tni", T_rw[:, :3, :3], O) + T_rw[:, None, :3, 3]
    uv = (P @ K.T)[..., :2] / P[..., 2:3]
    W, H = r.attrs["width"], r.attrs["height"]
    inside = (P[..., 2] > 0) & (uv[..., 0] >= 0) & (uv[..., 0] <= W - 1) & (uv[..., 1] >= 0) & (uv[..., 1] <= H - 1)
    gvis = np.asarray(gt["cameras/slam-front-left/visible"])[:T] & inside
    q = np.flatnonzero(gvis[t0])
    tp = chain["params"]["track"]
    tracker = LKTracker(lk_params(tp))
    inst = np.asarray(gt["point_instance"])[q]
    landmarks = hand_in_frame(chain["ingest"])[1] if tp["hand_occlusion"] else None
    hand = None if landmarks is None else HandSilhouette.in_view(landmarks, r["T_world_rect"], K, (W, H))
    tracks, vis = tracker.track(r["rect_left"], uv[t0, q].astype(np.float32), t0, groups=inst, hand=hand)
    tap = tapvid_metrics(tracks, vis, uv[:, q], gvis[:, q], (W, H), query_frame=t0)
    up = chain["params"]["unproject"]
    P3, v3, _, counts = unproject_tracks(tracks, vis, chain["depth"]["depth"], K, r["T_world_rect"],
                                         fill_radius_px=up["fill_radius_px"], max_gap=up["max_gap_frames"],
                                         occlusion_margin_m=up["occlusion_margin_m"])
    both = v3 & gvis[:, q]
    both[: t0 + 1] = False
    err = np.linalg.norm(P3 - O[:, q], axis=-1)[both]
    return {"segment_iou": iou, "segment_objects": seg.attrs["objects"], "tracking_tapvid": tap,
            "unproject_error_m": {"median": float(np.median(err)) if err.size else None,
                                  "p90": float(np.percentile(err, 90)) if err.size else None,
                                  "points_frames": int(err.size), "fill_counts": counts},
            "stage_visible_fraction": float(chain["unproject"].attrs["visible_fraction"])}


def _sim_scene_ingest_entry(folder: Path):
    import cv2

    sys.path.insert(0, str(REPO / "tests"))
    from stereo_fixtures import FakeEntry

    from aina_pipe.sources.simulated import read_png, read_sim_scene

    rec = read_sim_scene(folder)
    arrays = {"hands2d": rec["hands2d"], "hands2d_score": rec["hands2d_score"]}
    for c in rec["cameras"]:
        arrays[f"rgb_{c}"] = np.stack([read_png(folder, r[f"{c}_rgb"], cv2.IMREAD_COLOR)[..., ::-1] for r in rec["rows"]])
        d = np.stack([read_png(folder, r[f"{c}_depth"], cv2.IMREAD_UNCHANGED) for r in rec["rows"]]).astype(np.float32)
        d *= 1e-3
        d[d == 0] = np.nan
        arrays[f"depth_{c}"] = d
        arrays[f"K_{c}"], arrays[f"T_base_{c}"] = rec["K"][c], rec["T_base_camera"][c]
    return FakeEntry(arrays, {**rec["attrs"], "cameras": rec["cameras"]}, {"hands2d": {"cameras": rec["cameras"]}})


def bench_sim_scene(workdir: Path, frames: int | None = None) -> dict:
    """The in-scene chain on simulated RGB-D demos: triangulated fingertips, segment IoU per view,
    tracking and 3D object points (tracked from the ground-truth points in each view, lifted by
    the measured depth) against the ground truth in the robot base frame."""
    import cv2
    import zarr

    sys.path.insert(0, str(REPO / "tests"))
    from stereo_fixtures import run_stage

    from aina_pipe.geometry.unproject import unproject_tracks
    from aina_pipe.metrics import tapvid_metrics
    from aina_pipe.perception.track import HandSilhouette, LKTracker, lk_params
    from aina_pipe.perception.views import hand_in_frame, recording_views
    from aina_pipe.sim.recording import simulate_scene_recording
    from stages.hands2d import hands2d
    from stages.segment import segment
    from stages.track import track
    from stages.triangulate import triangulate
    from stages.unproject import unproject

    out = {}
    for task, seed in (("toaster", 1000), ("drawer", 2000), ("toy", 3100)):  # scene-000 of each registry
        folder = workdir / f"scene-{task}"
        simulate_scene_recording(task, seed, folder, max_frames=frames)
        ingest = _sim_scene_ingest_entry(folder)
        registry = task_config(task)
        on_task = (f"task={task}",)
        rec, wd = {"id": f"{task}-scene-000"}, workdir / f"scene-chain-{task}"
        t = time.perf_counter()
        h, _ = run_stage(hands2d, wd / "h", recording=rec, ingest=ingest, **stage_params("hands2d", on_task))
        try:
            tri, tattrs = run_stage(triangulate, wd / "t", recording=rec, ingest=ingest, hands2d=h,
                                    **stage_params("triangulate", on_task))
        except ValueError as exc:
            out[task] = {"seed": seed, "error": str(exc)}
            continue
        t_tri = time.perf_counter() - t
        gt = zarr.open_group(str(folder / "gt.zarr"), mode="r")
        F_gt = np.asarray(gt["fingertips"])[:frames]
        F = tri["fingertips"]
        tri_ok = tri["valid"] & ~tri["interpolated"]
        ferr = np.linalg.norm(F - F_gt, axis=-1)[tri_ok]
        res = {"frames": int(F.shape[0]), "seed": seed,
               "fingertip_error_m": {"median": float(np.median(ferr)), "p90": float(np.percentile(ferr, 90))},
               "triangulated_frames": tattrs["triangulated_frames"], "interpolated_frames": tattrs["interpolated_frames"],
               "dropped_frames": tattrs["dropped_frames"], "median_reprojection_px": tattrs["median_reprojection_px"],
               "triangulate_s": t_tri}
        try:
            seg, sattrs = run_stage(segment, wd / "s", recording=rec, task=registry, ingest=ingest, triangulate=tri,
                                    **stage_params("segment", on_task))
        except ValueError as exc:
            res["segment_error"] = str(exc)
            out[task] = res
            continue
        views, _ = recording_views(ingest)
        t0 = int(sattrs["frame"])
        iou, taps, errs = {}, {}, []
        tp, up = stage_params("track", on_task), stage_params("unproject", on_task)
        landmarks = hand_in_frame(ingest, tri)[1] if tp["hand_occlusion"] else None
        O = np.asarray(gt["object_points"])[:frames]
        for vi, v in enumerate(views):
            gm = np.asarray(gt[f"cameras/{v.name}/mask"][t0])
            for k, prompt in enumerate(sattrs["prompts"]):
                g, m = gm == k + 1, seg["masks"][vi, k]
                iou[f"{v.name}/{prompt}"] = float((g & m).sum() / max((g | m).sum(), 1))
            uv = np.asarray(gt[f"cameras/{v.name}/tracks_2d"])[:frames]
            gvis = np.asarray(gt[f"cameras/{v.name}/visible"])[:frames]
            q = np.flatnonzero(gvis[t0])
            hand = None if landmarks is None else HandSilhouette.in_view(landmarks, v.T_frame_cam, v.K, v.size)
            tracks, vis = LKTracker(lk_params(tp)).track(v.grey, uv[t0, q].astype(np.float32), t0,
                                                         groups=np.asarray(gt["point_instance"])[q], hand=hand)
            taps[v.name] = tapvid_metrics(tracks, vis, uv[:, q], gvis[:, q], v.size, query_frame=t0)["delta_avg"]
            P3, v3, _, _ = unproject_tracks(tracks, vis, v.depth, v.K, v.T_frame_cam, fill_radius_px=up["fill_radius_px"],
                                            max_gap=up["max_gap_frames"], occlusion_margin_m=up["occlusion_margin_m"])
            both = v3 & gvis[:, q]
            both[: t0 + 1] = False
            errs.append(np.linalg.norm(P3 - O[:, q], axis=-1)[both])
        err = np.concatenate(errs)
        tr_entry, _ = run_stage(track, wd / "k", recording=rec, ingest=ingest, segment=seg, triangulate=tri, **tp)
        un, uattrs = run_stage(unproject, wd / "u", recording=rec, ingest=ingest, track=tr_entry, triangulate=tri, **up)
        res.update({"segment_iou": iou, "tracking_delta_avg": taps,
                    "unproject_error_m": {"median": float(np.median(err)), "p90": float(np.percentile(err, 90))},
                    "stage_visible_fraction": uattrs["visible_fraction"]})
        out[task] = res
    return out


def _turned_right_camera(ingest, P: np.ndarray):
    """The ingest entry with its right camera's calibration turned by ``P`` (its own frame)."""
    from stereo_fixtures import FakeEntry

    calib = dict(ingest.attrs["calib_right"])
    T = np.asarray(calib["T_device_camera"], dtype=np.float64)
    T[:3, :3] = T[:3, :3] @ P
    calib["T_device_camera"] = T.tolist()
    return FakeEntry({k: ingest[k] for k in ingest.keys()}, {**ingest.attrs, "calib_right": calib},
                     {k: ingest.array_attrs(k) for k in ingest.keys()})


def _depth_vs_truth(chain: dict, ingest, gt, fit_rotvec_deg=None) -> dict:
    """Median |relative error| and density of the chain's depth on the true 0.3–1.0 m pixels, the
    truth seen through the rectification the chain used (its right camera refined or not)."""
    from aina_pipe.geometry.rectify import build_stereo_rectification, fisheye_depth_to_rectified
    from aina_pipe.metrics import depth_accuracy
    from aina_pipe.sources.aria import camera_calibration_from_dict

    cl, cr = (camera_calibration_from_dict(ingest.attrs[k]) for k in ("calib_left", "calib_right"))
    if fit_rotvec_deg is not None:
        from aina_pipe.geometry.extrinsics import Refinement, corrected_calibration

        w = np.radians(fit_rotvec_deg)
        cr = corrected_calibration(cr, Refinement(w, 1.0, 0, 0, np.zeros(0), np.zeros(0), np.zeros(3)))
    a = chain["rectify"].attrs
    rect = build_stereo_rectification(cl, cr, focal_scale=a["focal_scale"], width=a["width"], height=a["height"],
                                      right_margin_px=a["right_margin_px"])
    assert np.allclose(rect.R_left_rect, chain["rectify"]["T_left_rect"][:3, :3], atol=1e-9)
    rows = [depth_accuracy(chain["depth"]["depth"][t],
                           fisheye_depth_to_rectified(rect, np.asarray(gt["cameras/slam-front-left/depth"][t])),
                           chain["rectify"]["overlap"], min_m=0.3, max_m=1.0)
            for t in range(len(chain["depth"]["depth"]))]
    return {"median_abs_rel": float(np.median([x["median_abs_rel"] for x in rows])),
            "density_gt_0.3_1.0m": float(np.mean([x["density"] for x in rows]))}


def bench_perturbed_calibration(workdir: Path, task: str = "toaster", frames: int = 10, perturbations: int = 5,
                                seed: int = 26) -> dict:
    """Issue 26: a simulated wild-000 rendered with the true calibration, its recording's right camera
    turned by 0.3–1.0° about seeded random axes; depth with the turned calibration as given and
    refined from the images (rectify.refine_extrinsics=true), against the unperturbed figures."""
    import zarr
    from scipy.spatial.transform import Rotation

    from aina_pipe.sim.recording import simulate_wild_recording

    folder = workdir / f"sim-perturbed-{task}"
    simulate_wild_recording(task, WILD_000_SEEDS[task], folder, render_rgb=False, max_frames=frames,
                            render_for_rectification=None)  # whole images: a refined rectification reads other pixels
    ingest = _sim_ingest_entry(folder)
    gt = zarr.open_group(str(folder / "gt.zarr"), mode="r")
    rid = f"{task}-wild-000"
    true = _depth_vs_truth(_run_chain(ingest, workdir / "chain-true", rid), ingest, gt)
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(perturbations):
        axis = rng.normal(size=3)
        angle = rng.uniform(0.3, 1.0)
        P = Rotation.from_rotvec(np.radians(angle) * axis / np.linalg.norm(axis)).as_matrix()
        bad = _turned_right_camera(ingest, P)
        given = _run_chain(bad, workdir / f"chain-given-{k}", rid, {"rectify": {"refine_extrinsics": False}})
        refined = _run_chain(bad, workdir / f"chain-refined-{k}", rid, {"rectify": {"refine_extrinsics": True}})
        ref = refined["rectify"].attrs["extrinsics"]["refinement"]
        row = {"turn_deg": angle, "axis": [float(v) for v in axis / np.linalg.norm(axis)],
               "refinement": ref, "as_given": _depth_vs_truth(given, bad, gt)}
        if ref["status"] == "applied":
            fit = Rotation.from_rotvec(np.radians(ref["rotvec_deg"])).as_matrix()
            row["rotation_error_deg"] = float(Rotation.from_matrix(P @ fit).magnitude() * 180 / np.pi)
            row["refined"] = _depth_vs_truth(refined, bad, gt, ref["rotvec_deg"])
        rows.append(row)
    done = [r for r in rows if "refined" in r]

    def med(key, which):
        have = rows if which == "as_given" else done
        return float(np.median([r[which][key] for r in have])) if have else None
    return {"task": task, "frames": frames, "seed": seed, "true_calibration": true, "perturbations": rows,
            "summary": {"applied": f"{len(done)}/{len(rows)}",
                        "rotation_error_deg_median": float(np.median([r["rotation_error_deg"] for r in done]))
                        if done else None,
                        "refinement_seconds_median": float(np.median([r["refinement"]["seconds"] for r in rows])),
                        **{f"{w}_{k}": med(k, w) for w in ("as_given", "refined")
                           for k in ("median_abs_rel", "density_gt_0.3_1.0m")}}}


def bench_aria_sample(workdir: Path) -> dict:
    if not VRS.is_file():
        return {"skipped": f"{VRS} not found"}
    sys.path.insert(0, str(REPO / "tests"))
    from stereo_fixtures import FakeEntry

    from aina_pipe.sources.aria import iter_aria_stereo_frames, read_aria_recording

    rec = read_aria_recording(VRS, rate_hz=10.0, load_images=False)
    pairs = list(iter_aria_stereo_frames(VRS, rec.left_frame_indices, rec.right_frame_indices,
                                         left_label=rec.left_label, right_label=rec.right_label,
                                         check_integrity=False))
    ingest = FakeEntry({"slam_left": np.stack([p[1] for p in pairs]), "slam_right": np.stack([p[2] for p in pairs]),
                        "T_world_device": rec.T_world_device if rec.T_world_device is not None
                        else np.full((len(pairs), 4, 4), np.nan)},
                       rec.attrs(), {"slam_left": {"frame": rec.left_label}, "slam_right": {"frame": rec.right_label}})
    from aina_pipe.sources.aria import vrs_hand_tracking  # both hands of the on-device tracking
    from aina_pipe.sources.vrs import open_vrs

    hands, _ = vrs_hand_tracking(open_vrs(VRS, check_integrity=False), rec.timestamps_ns)
    out = {}
    for name, over in (("pipeline_defaults", {}), ("factory_calibration", {"rectify": {"refine_extrinsics": False}})):
        chain = _run_chain(ingest, workdir / f"chain-aria-{name}", "gen2-sample", over, kind="aria_vrs")
        out[name] = {**_hand_depth_row(chain, rec, hands, len(pairs)),
                     "extrinsics": chain["rectify"].attrs["extrinsics"], "settings": over or "pipeline defaults"}
    return {"frames": len(pairs), **out}


def _hand_depth_row(chain: dict, rec, hands, n_frames: int) -> dict:
    """Stereo depth at the on-device hand landmarks' pixels (both hands) against their own depth."""
    r, z = chain["rectify"], chain["depth"]["depth"]
    K, T_dr = r["K"], r["T_device_rect"]
    idx = np.abs(hands.timestamps_ns[None, :] - rec.timestamps_ns[:, None]).argmin(axis=1)  # nearest sample
    diffs, per_hand, per_hand_missing = [], {}, {}
    for side in ("left", "right"):
        lm_all, valid = getattr(hands, f"{side}_landmarks_device"), getattr(hands, f"{side}_valid")
        n_side = missing = 0
        for t in range(n_frames):
            if not valid[idx[t]]:
                continue
            P = (np.c_[lm_all[idx[t]], np.ones(21)] @ np.linalg.inv(T_dr).T)[:, :3]
            uv = (P @ K.T)[:, :2] / P[:, 2:3]
            for (u, v), zz in zip(uv, P[:, 2]):
                iu, iv = int(round(u)), int(round(v))
                if zz <= 0 or not (2 <= iu < z.shape[2] - 2 and 2 <= iv < z.shape[1] - 2):
                    continue
                win = z[t, iv - 1:iv + 2, iu - 1:iu + 2]
                if np.isfinite(win).any():
                    diffs.append(float(np.nanmedian(win)) - float(zz))
                    n_side += 1
                else:
                    missing += 1
        per_hand[side] = n_side
        per_hand_missing[side] = missing
    used = len(diffs)
    return {"valid_fraction_of_overlap": float(np.mean(chain["depth"]["valid_fraction"])),
            "hand_landmarks_compared": used, "landmarks_compared_per_hand": per_hand,
            "median_abs_diff_m": float(np.median(np.abs(diffs))) if diffs else None,
            "median_signed_diff_m": float(np.median(diffs)) if diffs else None,
            "p90_abs_diff_m": float(np.percentile(np.abs(diffs), 90)) if diffs else None,
            "fraction_within_5cm": float(np.mean(np.abs(diffs) < 0.05)) if diffs else None,
            "landmarks_in_view_without_depth": per_hand_missing,
            "note": "median stereo depth of the 3x3 pixels at each projected landmark vs the landmark's own z "
                    "(rect_left frame); landmarks at the hand's edge fall on the background behind it",
            "chain_seconds": sum(chain["seconds"].values())}


def bench_perception(workdir: Path, frames: dict[str, int] | None = None, scene_frames: int | None = None) -> dict:
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.path.insert(0, str(REPO))
    out = {"motorcycle": bench_motorcycle()}
    out["sim_depth"] = bench_sim_depth(workdir, frames or {"toaster": None, "drawer": None, "toy": None})
    out["aria_sample"] = bench_aria_sample(workdir)
    out["perturbed_calibration"] = bench_perturbed_calibration(workdir)
    out["sim_scene"] = bench_sim_scene(workdir, scene_frames)
    from real_hands import bench_real_hands  # real RGB-D folders, MediaPipe on the Gen 2 sample

    out["real_hands"] = bench_real_hands(workdir / "real-hands", scene_frames)
    return out


if __name__ == "__main__":
    import argparse
    import json
    import tempfile

    ap = argparse.ArgumentParser(description="perception figures (40-frame demos); with --demos N the perception "
                                             "chain over N whole demos per task; with --cached-segment the "
                                             "segment IoU of a task's cached dataset build")
    ap.add_argument("--cached-segment", metavar="TASK", help="score the cache of `make dataset TASK=...`")
    ap.add_argument("--demos", type=int, metavar="N", help="the perception chain on wild-000 .. wild-(N-1) of every "
                                                            "task (whole demos): each figure's median / min / max")
    ap.add_argument("overrides", nargs="*", help="with --cached-segment: the build's overrides, e.g. cache.dir=...")
    args = ap.parse_args()
    if args.demos:
        with tempfile.TemporaryDirectory() as tmp, _stdout_to_stderr():
            res = bench_sim_demos(Path(tmp), args.demos)
        print(json.dumps(res, indent=1, default=str))
    elif args.cached_segment:
        with _stdout_to_stderr():
            res = bench_cached_segmentation(args.cached_segment, tuple(args.overrides))
        if not res["per_recording"]:
            sys.exit(f"task {args.cached_segment}: no segment entry of a simulated wild recording is cached for the "
                     f"current code and params (overrides {args.overrides}); run `make dataset TASK=...` first")
        print(json.dumps(res, indent=1))
    else:
        with tempfile.TemporaryDirectory() as tmp, _stdout_to_stderr():
            res = bench_perception(Path(tmp), {"toaster": 40, "drawer": 40, "toy": 40}, 25)
        print(json.dumps(res, indent=1, default=str))
