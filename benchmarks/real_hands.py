"""Real hand detection and real RGB-D recordings (`make bench`, perception.real_hands):

- ``rgbd_scene``: the simulator's in-scene toaster demo written as an ``aina-rgbd/1`` folder
  (aina_pipe.sources.rgbd) goes through ingest → hands2d → triangulate → segment → track →
  unproject; fingertips and object points against the same chain on the simulator's own folder
  (they must agree to < 1 mm: the format carries the same pixels), and with MediaPipe instead of
  the simulator's detections (fingertips against the ground truth: the simulated hand is a
  ball-and-stick model, so MediaPipe finds it in few frames; a figure of the plumbing, not of
  MediaPipe).
- ``aria_mediapipe``: the real Aria Gen 2 sample: MediaPipe's 2D landmarks against the on-device
  hand tracking projected into the same image (front SLAM pair and RGB; median px), and the
  MPS-free 3D hands (ingest.hands=stereo_mediapipe: both SLAM images, triangulated) against the
  on-device 3D hands (median cm over landmarks; target <= 3 cm), per hand.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from stage_params import stage_params, task_config

from aina_pipe.sources.shared import GEN2_SAMPLE_VRS, aria_sample

REPO = Path(__file__).resolve().parents[1]
VRS = aria_sample(*GEN2_SAMPLE_VRS)


def _mediapipe_missing() -> str | None:
    from aina_pipe.perception.backends import BackendUnavailable
    from aina_pipe.perception.mediapipe_hands import MediaPipeHands

    try:
        MediaPipeHands(setting="bench").close()
    except BackendUnavailable as exc:
        return str(exc)
    return None


class _Simulated:
    """The simulate entry as ingest sees it: its recording folder."""

    def __init__(self, folder: Path):
        self._folder = folder

    def files(self, name: str) -> Path:
        return self._folder


def sim_scene_as_rgbd(sim_folder: Path, out: Path, *, detections: bool) -> Path:
    """The simulator's in-scene folder rewritten as an aina-rgbd/1 folder (same pixels; the
    simulator's 2D detections as hands2d.csv when ``detections``)."""
    import cv2

    from aina_pipe.sources.rgbd import write_rgbd_recording
    from aina_pipe.sources.simulated import _read_json, read_png, read_sim_scene

    rec = read_sim_scene(sim_folder)
    calib = _read_json(sim_folder / "calibration.json")["cameras"]
    cams = {c: {"K": rec["K"][c], "T_base_camera": rec["T_base_camera"][c], "width": calib[c]["width"],
                "height": calib[c]["height"]} for c in rec["cameras"]}
    frames = ({c: (read_png(sim_folder, row[f"{c}_rgb"], cv2.IMREAD_COLOR)[..., ::-1],
                   read_png(sim_folder, row[f"{c}_depth"], cv2.IMREAD_UNCHANGED)) for c in rec["cameras"]}
              for row in rec["rows"])
    return write_rgbd_recording(out, cams, rec["timestamps_ns"], frames,
                                hands2d=(rec["hands2d"], rec["hands2d_score"]) if detections else None,
                                source="the simulator's in-scene demo")


def _scene_chain(recording: dict, simulate, wd: Path, task: dict, hands2d_backend: str) -> dict:
    on_task = (f"task={task['name']}",)
    sys.path.insert(0, str(REPO / "tests"))
    sys.path.insert(0, str(REPO))
    from stereo_fixtures import run_stage

    from stages.hands2d import hands2d
    from stages.ingest import ingest
    from stages.segment import segment
    from stages.track import track
    from stages.triangulate import triangulate
    from stages.unproject import unproject

    out, t = {}, time.perf_counter()
    out["ingest"], _ = run_stage(ingest, wd / "i", recording=recording, simulate=simulate, **stage_params("ingest", on_task))
    out["hands2d"], out["hands2d_attrs"] = run_stage(hands2d, wd / "h", recording=recording, ingest=out["ingest"],
                                                     **{**stage_params("hands2d", on_task), "backend": hands2d_backend})
    out["triangulate"], out["triangulate_attrs"] = run_stage(triangulate, wd / "t", recording=recording,
                                                             ingest=out["ingest"], hands2d=out["hands2d"],
                                                             **stage_params("triangulate", on_task))
    try:
        out["segment"], _ = run_stage(segment, wd / "s", recording=recording, task=task, ingest=out["ingest"],
                                      triangulate=out["triangulate"], **stage_params("segment", on_task))
    except ValueError as exc:  # e.g. fingertips too sparse to pick the object
        out["error"] = str(exc)
        return out
    out["track"], _ = run_stage(track, wd / "k", recording=recording, ingest=out["ingest"], segment=out["segment"],
                                triangulate=out["triangulate"], **stage_params("track", on_task))
    out["unproject"], _ = run_stage(unproject, wd / "u", recording=recording, ingest=out["ingest"],
                                    track=out["track"], triangulate=out["triangulate"], **stage_params("unproject", on_task))
    out["seconds"] = time.perf_counter() - t
    return out


def _diff(a: np.ndarray, b: np.ndarray) -> dict:
    d = np.linalg.norm(np.asarray(a, float) - np.asarray(b, float), axis=-1)
    both = np.isfinite(d)
    same_missing = bool((np.isfinite(np.asarray(a)).all(-1) == np.isfinite(np.asarray(b)).all(-1)).all())
    return {"compared": int(both.sum()), "max_m": float(d[both].max()) if both.any() else None,
            "median_m": float(np.median(d[both])) if both.any() else None, "same_missing": same_missing}


def bench_rgbd_scene(workdir: Path, frames: int | None = 25, task_name: str = "toaster", seed: int = 1000) -> dict:
    import zarr

    from aina_pipe.sim.recording import simulate_scene_recording

    task = task_config(task_name)
    sim = workdir / "sim-scene"
    simulate_scene_recording(task_name, seed, sim, max_frames=frames)
    gt = zarr.open_group(str(sim / "gt.zarr"), mode="r")
    F_gt = np.asarray(gt["fingertips"])[:frames]
    base = {"role": "in_scene"}
    ref = _scene_chain({**base, "id": "sim", "kind": "sim_scene"}, _Simulated(sim), workdir / "c-sim", task, "auto")
    rgbd = sim_scene_as_rgbd(sim, workdir / "rgbd", detections=True)
    got = _scene_chain({**base, "id": "rgbd", "kind": "rgbd_folder", "path": str(rgbd)}, None, workdir / "c-rgbd",
                       task, "auto")
    res = {"task": task_name, "seed": seed, "frames": int(F_gt.shape[0]), "tolerance_m": 1e-3,
           "rgbd_vs_sim": {"fingertips": _diff(got["triangulate"]["fingertips"], ref["triangulate"]["fingertips"]),
                           "object_points": _diff(got["unproject"]["object_points"], ref["unproject"]["object_points"]),
                           "object_visible_equal": bool(np.array_equal(got["unproject"]["object_visible"],
                                                                       ref["unproject"]["object_visible"]))},
           "chain_seconds": {"sim": ref["seconds"], "rgbd": got["seconds"]}}
    missing = _mediapipe_missing()
    if missing:
        res["mediapipe"] = {"skipped": missing}
        return res
    bare = sim_scene_as_rgbd(sim, workdir / "rgbd-bare", detections=False)
    try:
        mp = _scene_chain({**base, "id": "rgbd-mp", "kind": "rgbd_folder", "path": str(bare)}, None,
                          workdir / "c-mp", task, "auto")
    except ValueError as exc:
        res["mediapipe"] = {"error": str(exc)}
        return res
    hands = {"backend": mp["hands2d_attrs"]["backend"], "detections_per_view": mp["hands2d_attrs"]["detections_per_view"],
             "triangulated_frames": mp["triangulate_attrs"]["triangulated_frames"]}
    ok = mp["triangulate"]["valid"] & ~mp["triangulate"]["interpolated"]
    err = np.linalg.norm(mp["triangulate"]["fingertips"] - F_gt, axis=-1)[ok]
    hands["fingertip_error_m"] = {"median": float(np.median(err)) if err.size else None,
                                  "p90": float(np.percentile(err, 90)) if err.size else None}
    if "error" in mp:
        hands["error"] = mp["error"]
    else:
        hands["object_points_vs_sim"] = _diff(mp["unproject"]["object_points"], ref["unproject"]["object_points"])
        hands["chain_seconds"] = mp["seconds"]
    res["mediapipe"] = hands
    return res


def _median_px(kp: np.ndarray, uv: np.ndarray) -> float | None:
    d = np.linalg.norm(kp - uv, axis=-1)
    return float(np.nanmedian(d)) if np.isfinite(d).any() else None


def bench_aria_mediapipe() -> dict:
    if not VRS.is_file():
        return {"skipped": f"{VRS} not found"}
    missing = _mediapipe_missing()
    if missing:
        return {"skipped": missing}
    from aina_pipe.perception.mediapipe_hands import MediaPipeHands
    from aina_pipe.perception.stereo_hands import stereo_mediapipe_hands
    from aina_pipe.sources.aria import project_points, read_aria_recording, read_aria_rgb, vrs_hand_tracking
    from aina_pipe.sources.sampling import nearest
    from aina_pipe.sources.vrs import open_vrs

    rec = read_aria_recording(VRS, rate_hz=None)                         # every frame (the sample is 0.3 s)
    hands, _ = vrs_hand_tracking(open_vrs(VRS, check_integrity=False), rec.timestamps_ns)
    idx, _ = nearest(hands.timestamps_ns, rec.timestamps_ns)
    calib_rgb, _, rgb = read_aria_rgb(VRS, rec.timestamps_ns, scale=0.5)
    rgb = [img for _, img in rgb]
    det = MediaPipeHands(setting="bench")
    images = {"slam_left": (rec.slam_left, rec.calib_left), "slam_right": (rec.slam_right, rec.calib_right),
              "rgb": (rgb, calib_rgb)}
    out = {"frames": len(rec), "image_sizes": {k: [int(c.width), int(c.height)] for k, (_, c) in images.items()},
           "px_2d": {}, "cm_3d": {}}
    for side in ("right", "left"):
        lm_dev = getattr(hands, f"{side}_landmarks_device")[idx]
        ok_dev = getattr(hands, f"{side}_valid")[idx]
        for name, (imgs, calib) in images.items():
            T_cd = np.linalg.inv(calib.T_device_camera)
            d, found = [], 0
            for t in range(len(rec)):
                kp, score = det.hand(np.asarray(imgs[t]), side)
                if score == 0 or not ok_dev[t]:
                    continue
                found += 1
                uv = project_points(calib, lm_dev[t] @ T_cd[:3, :3].T + T_cd[:3, 3], checks=True)
                d.append(np.linalg.norm(kp - uv, axis=-1))
            d = np.concatenate(d) if d else np.zeros(0)
            out["px_2d"][f"{side}/{name}"] = {"frames_detected": found,
                                               "median_px": float(np.nanmedian(d)) if np.isfinite(d).any() else None}
        st = stereo_mediapipe_hands(zip(rec.slam_left, rec.slam_right), rec.calib_left, rec.calib_right, side=side,
                                    detector=det)
        e = np.linalg.norm(st["landmarks"] - lm_dev, axis=-1)[ok_dev]
        per = np.nanmedian(np.where(np.isfinite(e).any(0), e, np.nan), axis=0) if np.isfinite(e).any() else None
        out["cm_3d"][side] = {"frames_both_views": int(st["score"].all(axis=1).sum()),
                              "frames_valid": int(st["valid"].sum()), "landmarks_compared": int(np.isfinite(e).sum()),
                              "median_cm": float(100 * np.nanmedian(e)) if np.isfinite(e).any() else None,
                              "per_landmark_median_cm": None if per is None else [round(100 * float(x), 2) for x in per],
                              "median_reprojection_px": float(np.nanmedian(st["reprojection_px"]))
                              if np.isfinite(st["reprojection_px"]).any() else None}
    det.close()
    out["target_cm"] = 3.0
    out["note"] = ("MediaPipe handedness un-mirrored; the right hand is outside the left SLAM camera's view in this "
                   "sample, so only the left hand is triangulated; on-device tracking is the reference, not truth")
    return out


def bench_real_hands(workdir: Path, scene_frames: int | None = 25) -> dict:
    return {"rgbd_scene": bench_rgbd_scene(workdir / "rgbd-scene", scene_frames), "aria_mediapipe": bench_aria_mediapipe()}


if __name__ == "__main__":
    import json
    import os
    import tempfile

    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.path.insert(0, str(REPO))
    with tempfile.TemporaryDirectory() as tmp:
        res = bench_real_hands(Path(tmp), int(sys.argv[1]) if len(sys.argv) > 1 else 25)
    print(json.dumps(res, indent=1, default=str))
