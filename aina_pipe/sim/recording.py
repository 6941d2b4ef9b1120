"""The recording simulator: Aria-like in-the-wild demos and in-scene RGB-D demos, with ground truth.

Two entry points write one recording folder each:

- :func:`simulate_wild_recording` — a person wearing Aria Gen 2 glasses does the task at a random
  table somewhere in a gravity-aligned world of random yaw: front SLAM pair (Fisheye624 512x512,
  grey) + RGB (reduced size) PNG streams, ``calibration.json``, MPS-format
  ``mps/slam/closed_loop_trajectory.csv`` and ``mps/hand_tracking/hand_tracking_results.csv``
  (v2 layout), ``frames.csv`` and ``gt.zarr``.
- :func:`simulate_scene_recording` — the in-scene demo: the same task at the robot's table (fixed
  height, robot base frame), two RealSense-like RGB-D cameras with known ``T_base_camera``: 640x480
  RGB PNG + 16-bit depth PNG (mm, 0 = invalid), ``calibration.json``, ``hands2d.csv`` (2D hand
  keypoints as a detector would give them) and ``gt.zarr`` in the robot base frame.

How a recording is made
-----------------------
1. The task scene (:mod:`aina_pipe.sim.scenes`) is built with the recording's random placement,
   appearance and distractors; a visible 21-landmark hand (spheres at the landmarks, capsules for
   the bones of :data:`aina_pipe.sim.hand.BONES`, a flat ellipsoid palm; mocap bodies,
   ``contype=conaffinity=0``, skin colour) is added to the MJCF before compiling.  The scene's
   physical hand proxy (:class:`~aina_pipe.sim.scenes.HandProxy`, hidden) is what touches things.
2. The scene settles for :data:`~aina_pipe.sim.episode.SETTLE_S` with the hand parked; then the task's
   ``interaction_targets`` feed the motion planner (:func:`aina_pipe.sim.motion.plan_task`, the
   person on the side of the head), and the physics runs at the scene's timestep with the proxy
   targets interpolated from the planned motion (fingertips linearly, palm rotation by slerp), so
   object motion comes only from contacts.  Task progress/success are sampled every
   :data:`~aina_pipe.sim.episode.PROGRESS_EVERY` physics steps (a press shorter than a frame interval still counts).
3. At ``rate_hz`` the visible hand is set to the planned landmarks and the cameras render
   (:func:`aina_pipe.sim.cameras.render_fisheye` / :class:`~aina_pipe.sim.rgbd_camera.RGBDCamera`).

Ground truth (``gt.zarr``, a zarr v3 group; every array has ``frame``/``units`` attrs)
------------------------------------------------------------------------------------
``timestamps_ns`` (T,) int64 device clock; ``T_world_device`` (T,4,4) (wild) or ``T_base_camera``
in attrs (scene); ``object_points`` (T,N,3) float64 surface points of all prompts (N = 500 split
over the prompts, ``point_instance`` (N,) says which: 1..K), ``object_visible`` (T,N) bool (seen by
at least one camera); per camera ``cameras/<label>/tracks_2d`` (T,N,2) float64 pixels (NaN where
not projectable), ``in_image`` / ``visible`` (T,N) bool (visible = in the image and not occluded:
the GT depth at the point's pixel is within :data:`VISIBILITY_TOL_M` of its camera z), ``depth``
(T,H,W) float32 metres along the camera's z (NaN = nothing), ``mask`` (T,H,W) int16 instance ids,
``hand_2d`` (T,21,2) true landmark projections; ``hand_landmarks`` (T,21,3), ``fingertips``
(T,5,3) (the planned human hand, which is what is rendered), ``proxy_fingertips`` (T,5,3) (where
the physical fingertips really were; they stop at surfaces), ``hand_tracked`` (T,) bool (wild:
rows of the MPS csv that have the right hand), ``progress`` (T,) float32, ``success_frame`` (T,)
bool, ``phase`` (T,) int8 (index into the ``phases`` attr).  Root attrs: task, seed, prompts,
success (any time during the demo), success_final, progress_max, table height, yaw, placement,
appearance, instance id legend, the motion's variation parameters.

Instance ids in the masks: 0 background (sky, floor, table), 1..K the task prompts in order,
-1 the human hand, 100 + i distractor i.

Where the parts live: the physical episode in :mod:`aina_pipe.sim.episode`, the visible hand in
:mod:`aina_pipe.sim.visible_hand`, the head in :mod:`aina_pipe.sim.head_motion`, the files in
:mod:`aina_pipe.sim.recording_files` (gt.zarr) and :mod:`aina_pipe.sim.mps_csv`; here, the two
simulators, one function per phase.

Determinism: every random draw comes from ``numpy.random.SeedSequence((seed, crc32(task)))``
spawned per purpose; nothing reads the clock; PNG/zarr/csv writers are deterministic, so the same
(task, seed, arguments) gives byte-identical folders (on the same software stack: MuJoCo,
Mesa/llvmpipe and OpenCV versions enter the pixels).
"""

from __future__ import annotations

import math
import os
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# MuJoCo reads MUJOCO_GL at its first import, which may happen below: headless EGL unless told otherwise
os.environ.setdefault("MUJOCO_GL", "egl")

from aina_pipe.sim import hand as H  # noqa: E402
from aina_pipe.sim.cameras import renderers_freed  # noqa: E402
from aina_pipe.sim.episode import scene_episode, wild_episode  # noqa: E402
from aina_pipe.sim.head_motion import HeadMotion, device_axes  # noqa: E402
from aina_pipe.sim.mps_csv import write_hand_csv, write_trajectory_csv  # noqa: E402
from aina_pipe.sim.recording_files import (GroundTruth, chunks_frames, dir_size, imwrite, jsonable,  # noqa: E402
                                           prepare_out, prompt_slices, round_mantissa, write_json)
from aina_pipe.sim.transforms import axis_angle_rotation, invert_transform, transform_points  # noqa: E402
from aina_pipe.sim.visible_hand import DISTRACTOR_BASE, HAND_INSTANCE, instance_lut  # noqa: E402
from aina_pipe.world.layout import SceneLayout  # noqa: E402

__all__ = ["simulate_wild_recording", "simulate_scene_recording", "WILD_FORMAT", "SCENE_FORMAT"]

WILD_FORMAT = "aina-sim-aria/1"
SCENE_FORMAT = "aina-sim-rgbd/1"
VISIBILITY_TOL_M = 0.015

# Aria camera exposure: the wild scenes are rendered with every light dimmed by this factor and the
# sensor model's exposure raised by it, so a white surface in full light is not clipped by the 8-bit
# render itself (the white drawer lost 3-9% of each frame that way); the sensor's highlight protection
# then keeps it out of saturation (cameras.highlight_limited_exposure).
RENDER_HEADROOM = 1.5

# MPS-like tracking noise
HAND_DROPOUT_P = 0.03
HAND_NOISE_M = 0.0025  # per axis: ~4 mm 3D error
TRAJ_NOISE_POS_M = 0.001
TRAJ_NOISE_ROT_RAD = math.radians(0.1)

# in-scene 2D hand detector model
DET_NOISE_PX = 2.0  # per axis: ~2.5 px error
DET_MISS_P = 0.04   # whole hand missed in a view
DET_KP_MISS_P = 0.02



# --------------------------------------------------------------------------------------
# shared by both recordings
# --------------------------------------------------------------------------------------


def _visibility(uv: np.ndarray, z: np.ndarray, depth: np.ndarray, valid: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    h, w = depth.shape
    fin = np.all(np.isfinite(uv), axis=1) & (z > 0)
    u = np.where(fin, np.rint(uv[:, 0]), -1).astype(np.int64)
    v = np.where(fin, np.rint(uv[:, 1]), -1).astype(np.int64)
    inside = fin & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if valid is not None:
        inside[inside] &= valid[v[inside], u[inside]]
    vis = np.zeros(len(uv), bool)
    d = depth[v[inside], u[inside]]
    vis[inside] = np.isfinite(d) & (np.abs(d - z[inside]) < VISIBILITY_TOL_M)
    return inside, vis


def _mask_from_seg(seg: np.ndarray, lut: np.ndarray) -> np.ndarray:
    return np.where(seg >= 0, lut[np.clip(seg, 0, None)], 0).astype(np.int16)


def _project_pinhole(K: np.ndarray, Pc: np.ndarray) -> np.ndarray:
    z = Pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([K[0, 0] * Pc[:, 0] / z + K[0, 2], K[1, 1] * Pc[:, 1] / z + K[1, 2]], axis=1)
    uv[~(z > 1e-6)] = np.nan
    return uv


def _dim_lights(model, factor: float) -> None:
    """Scale every light of ``model`` (and its headlight) by ``factor``: rendering only, no physics."""
    for arr in (model.light_ambient, model.light_diffuse, model.light_specular,
                model.vis.headlight.ambient, model.vis.headlight.diffuse, model.vis.headlight.specular):
        arr *= factor


def _frame_times(duration_s: float | None, motion_s: float, rate_hz: float, max_frames: int | None,
                 misc: np.random.Generator) -> tuple[int, np.ndarray, np.ndarray]:
    """(n, device-clock timestamps (n,) int64 ns, times since the motion's start (n,) s) of the
    frames, on a microsecond grid; the recording lasts ``duration_s`` (default the motion + 0.2 s)."""
    dur = motion_s + 0.2 if duration_s is None else float(duration_s)
    n = int(math.floor(dur * rate_hz + 1e-9)) + 1
    if max_frames is not None:
        n = min(n, int(max_frames))
    t0_ns = int(misc.integers(10_000, 5_000_000)) * 1_000_000  # device clock at the first frame
    rel_us = np.rint(np.arange(n) / rate_hz * 1e6).astype(np.int64)
    return n, t0_ns + rel_us * 1000, rel_us * 1e-6


@dataclass
class _Frames:
    """Per-frame ground truth of a recording being simulated (n frames, N object points; the
    recording's frame: world in the wild, robot base in scene); per camera label where a dict."""

    O: np.ndarray  # (n, N, 3) object points
    LM: np.ndarray  # (n, 21, 3) hand landmarks
    T_wrist: np.ndarray  # (n, 4, 4)
    proxyF: np.ndarray  # (n, 5, 3) physical fingertips
    progress: np.ndarray  # (n,) float32
    succ: np.ndarray  # (n,) bool
    phase: np.ndarray  # (n,) int8
    tracks: dict  # (n, N, 2) px
    in_img: dict  # (n, N) bool
    vis: dict  # (n, N) bool
    hand2d: dict  # (n, 21, 2) px
    render_s: float = 0.0

    @classmethod
    def empty(cls, n: int, N: int, cams) -> _Frames:
        return cls(O=np.zeros((n, N, 3)), LM=np.zeros((n, 21, 3)), T_wrist=np.zeros((n, 4, 4)),
                   proxyF=np.zeros((n, 5, 3)), progress=np.zeros(n, np.float32), succ=np.zeros(n, bool),
                   phase=np.zeros(n, np.int8), tracks={lab: np.full((n, N, 2), np.nan) for lab in cams},
                   in_img={lab: np.zeros((n, N), bool) for lab in cams},
                   vis={lab: np.zeros((n, N), bool) for lab in cams},
                   hand2d={lab: np.full((n, 21, 2), np.nan) for lab in cams})


def _summary(out: Path, task: str, seed: int, n: int, t_rel: np.ndarray, ep, wall0: float, render_s: float) -> dict:
    wall = time.perf_counter() - wall0
    return {"out_dir": str(out), "task": task, "seed": int(seed), "frames": n, "seconds": float(t_rel[-1]),
            "bytes": dir_size(out), "success": bool(ep.success_any), "progress_max": float(ep.progress_max),
            "wall_s": wall, "render_s": render_s, "sim_fps": n / wall if wall > 0 else float("nan")}


def _write_hand_and_task(g, fr: _Frames, ep, frame: str, wrist: str) -> None:
    """gt.zarr's per-frame hand (landmarks, fingertips, the wrist pose named ``wrist``, the physical
    fingertips) in ``frame`` ("world" | "robot_base"), and the task's progress, success and phase."""
    g("hand_landmarks", fr.LM, attrs={"frame": frame, "units": "m", "order": "Aria 21 landmarks"})
    g("fingertips", fr.LM[:, list(H.FINGERTIP_INDICES)], attrs={"frame": frame, "units": "m",
                                                                 "order": "thumb, index, middle, ring, pinky"})
    g(wrist, fr.T_wrist, attrs={"frame": f"{frame} <- wrist (hand.py wrist frame)", "units": "m"})
    g("proxy_fingertips", fr.proxyF, attrs={"frame": frame, "units": "m",
                                            "note": "physical fingertip spheres (stop at contacts)"})
    g("progress", fr.progress, attrs={"frame": "-", "units": "fraction"})
    g("success_frame", fr.succ, attrs={"frame": "-", "units": "bool"})
    g("phase", fr.phase, attrs={"frame": "-", "units": "index into attrs phases", "phases": list(ep.phases)})


def _motion_attrs(ep) -> dict:
    return {"info": ep.motion.info, "contact_fingers": list(ep.motion.contact_fingers),
            "duration_s": ep.motion_duration}


def _instance_ids(prompts) -> dict:
    return {"background": 0, "hand": HAND_INSTANCE, **{p: i for i, p in enumerate(prompts, 1)},
            "distractor_base": DISTRACTOR_BASE}


# --------------------------------------------------------------------------------------
# in-the-wild recording
# --------------------------------------------------------------------------------------


@renderers_freed()
def simulate_wild_recording(
    task: str,
    seed: int,
    out_dir: Path,
    *,
    duration_s: float | None = None,
    rate_hz: float = 10.0,
    render_rgb: bool = True,
    max_frames: int | None = None,
    rgb_size: tuple[int, int] = (336, 252),
    distractors: int | None = None,
    oversample: float = 1.0,
    render_for_rectification: dict | None = None,
) -> dict:
    """Simulate one Aria Gen 2 in-the-wild demo of ``task`` into ``out_dir`` (replaced if present).

    Args:
        duration_s: recording length; default the planned motion's length (+0.2 s).
        rate_hz: camera / MPS rate (the physics runs at the scene's timestep regardless).
        render_rgb: also render the RGB camera (``rgb_size``, Fisheye624 rescaled).
        max_frames: keep only the first frames (for tests); the physics still runs only as far as
            needed.
        distractors: number of distractor objects (default: random 1-4).
        oversample: pinhole over-sampling of the fisheye renders (<1 is faster, blurrier).
        render_for_rectification: the rectify stage's ``focal_scale``, ``width``, ``height`` and
            ``min_depth_m``: render only the front SLAM pixels that rectification reads
            (:func:`aina_pipe.geometry.rectify.fisheye_pixels_read`; half the render time), the
            rest of those images black and without ground truth, as if outside the lens. Stored
            in recording.json as ``slam_rendered_for_rectification``. None: the whole images.

    Layout::

        recording.json  calibration.json  frames.csv  gt.zarr/
        slam-front-left/000000.png ...  slam-front-right/...  camera-rgb/...
        mps/slam/closed_loop_trajectory.csv  mps/hand_tracking/hand_tracking_results.csv

    Returns a summary dict: frames, seconds, bytes, success, progress_max, sim_fps, wall_s, out_dir.
    """
    wall0 = time.perf_counter()
    out = prepare_out(out_dir)
    r, ep, layout = wild_episode(task, seed, distractors)
    _dim_lights(ep.model, 1.0 / RENDER_HEADROOM)
    head = _WildHead.place(ep, layout, r["head"], rgb_size)
    n, ts_ns, t_rel = _frame_times(duration_s, ep.motion_duration, rate_hz, max_frames, r["misc"])
    utc0_ns = 1_700_000_000_000_000_000 + int(r["misc"].integers(0, 10**8)) * 1_000_000_000
    cams = _WildCameras.draw(head.rig, r, n, render_rgb, oversample, render_for_rectification)
    for lab in cams.calib:
        (out / lab).mkdir()
    gt = GroundTruth(out / "gt.zarr")
    fr, T_wd, exposed, hand_in_view = _render_wild_frames(ep, head, cams, gt, out, t_rel, oversample)
    tracked = _write_wild_mps(out, r, ts_ns, utc0_ns, t_rel, T_wd, fr, hand_in_view)
    _write_wild_files(out, task, seed, ep, head.rig, cams.calib, ts_ns, t_rel, rate_hz, render_for_rectification)
    _write_wild_ground_truth(gt, fr, task, seed, ep, layout, head, cams, rate_hz, ts_ns, T_wd, tracked, exposed)
    return _summary(out, task, seed, n, t_rel, ep, wall0, fr.render_s)


@dataclass
class _WildHead:
    """The glasses' rig and the head's motion: the person stands ``back`` m towards the user side of
    the object and ``height`` m above the table, looking at the object's centre."""

    rig: Any
    motion: HeadMotion
    eye: np.ndarray
    look: np.ndarray
    point_inst: np.ndarray

    @classmethod
    def place(cls, ep, layout: dict, hd: np.random.Generator, rgb_size) -> _WildHead:
        from aina_pipe.sim.aria_rig import load_aria_gen2_rig

        rig = load_aria_gen2_rig(snapshot_only=True, rgb_size=tuple(rgb_size))
        fwd_dev, up_dev = device_axes(rig)
        P0, point_inst = ep.object_points()  # the object's centre from its surface points at rest
        centre = P0[point_inst == 1].mean(axis=0)
        back = float(hd.uniform(0.3, 0.5))
        height = float(hd.uniform(0.35, 0.6))
        eye = np.array([centre[0], centre[1], layout["table_height"]]) + back * layout["toward_user"] \
            + np.array([0, 0, height])
        look = centre + hd.normal(0.0, 0.02, 3) * np.array([1, 1, 0.5])
        return cls(rig, HeadMotion(hd, eye, look, fwd_dev, up_dev), eye, look, point_inst)


@dataclass
class _WildCameras:
    """The rendered cameras (label -> calibration) and their drawn exposure, gain, flicker, the
    rendered regions and valid masks."""

    calib: dict
    img_rng: dict
    exposure: dict
    gain: dict
    flicker: np.ndarray  # (n, 3)
    regions: dict
    valid_masks: dict

    @classmethod
    def draw(cls, rig, r: dict, n: int, render_rgb: bool, oversample: float, render_for_rectification) -> _WildCameras:
        from aina_pipe.geometry.rectify import fisheye_pixels_read
        from aina_pipe.sim.cameras import fisheye_remap

        cams = {"slam-front-left": rig.slam_left, "slam-front-right": rig.slam_right}
        if render_rgb:
            cams["camera-rgb"] = rig.rgb
        img_rng = {"slam-front-left": r["img_l"], "slam-front-right": r["img_r"], "camera-rgb": r["img_rgb"]}
        ex = r["exposure"]
        exposure = {c: float(ex.uniform(0.65, 1.35)) for c in ("slam-front-left", "slam-front-right", "camera-rgb")}
        gain = {c: float(ex.uniform(0.9, 1.25)) for c in exposure}
        flicker = ex.normal(0.0, 0.025, (n, 3))
        regions = {} if render_for_rectification is None else \
            fisheye_pixels_read(rig.slam_left, rig.slam_right, **render_for_rectification)
        valid_masks = {lab: fisheye_remap(c, oversample=oversample, region=regions.get(lab)).valid
                       for lab, c in cams.items()}
        return cls(cams, img_rng, exposure, gain, flicker, regions, valid_masks)


def _render_wild_frames(ep, head: _WildHead, cams: _WildCameras, gt: GroundTruth, out: Path, t_rel: np.ndarray,
                        oversample: float):
    """Step the episode to every frame and render each camera: PNGs, depth and masks into ``gt``.
    Returns (frames, T_world_device (n, 4, 4), exposure after highlight protection per camera (n,),
    whether a front SLAM camera sees the hand (n,))."""
    from aina_pipe.sim.cameras import render_fisheye
    from aina_pipe.sim.sensor_noise import add_sensor_noise, highlight_limited_exposure

    n, scene = len(t_rel), ep.scene
    depth_arr, mask_arr = gt.camera_streams(cams.calib, n, "z-depth along the camera axis")
    lut = instance_lut(ep.model, ep.spec, scene.prompts)
    fr = _Frames.empty(n, len(head.point_inst), cams.calib)
    T_wd = np.zeros((n, 4, 4))
    exposed = {lab: np.zeros(n, np.float32) for lab in cams.calib}
    hand_in_view = np.zeros(n, bool)
    for k in range(n):
        ep.advance_to(t_rel[k])
        hs = ep.show_hand(t_rel[k])
        fr.LM[k], fr.T_wrist[k], fr.phase[k] = hs["landmarks"], hs["T_wrist"], hs["phase"]
        fr.proxyF[k] = ep.proxy.fingertips(ep.data)
        T_wd[k] = head.motion.pose(float(t_rel[k]), hs["T_palm"][:3, 3])
        fr.O[k], _ = ep.object_points()
        fr.progress[k] = scene.progress(ep.model, ep.data)
        fr.succ[k] = scene.success(ep.model, ep.data)
        for ci, (lab, c) in enumerate(cams.calib.items()):
            T_wc = T_wd[k] @ c.T_device_camera
            tr = time.perf_counter()
            img, depth, seg = render_fisheye(ep.model, ep.data, T_wc, c, seg="body", oversample=oversample,
                                             region=cams.regions.get(lab))
            fr.render_s += time.perf_counter() - tr
            valid = cams.valid_masks[lab]
            drawn = RENDER_HEADROOM * cams.exposure[lab] * (1.0 + cams.flicker[k, ci])
            exposed[lab][k] = highlight_limited_exposure(img, drawn, cams.gain[lab], valid_mask=valid)
            img = add_sensor_noise(img, cams.img_rng[lab], exposure=float(exposed[lab][k]), gain=cams.gain[lab],
                                   valid_mask=valid)
            imwrite(out / lab / f"{k:06d}.png", img)
            depth_arr[lab][k] = round_mantissa(depth)
            mask_arr[lab][k] = _mask_from_seg(seg, lut)
            T_cw = invert_transform(T_wc)
            Pc = transform_points(T_cw, fr.O[k])
            uv = c.project(Pc)
            fr.tracks[lab][k] = uv
            fr.in_img[lab][k], fr.vis[lab][k] = _visibility(uv, Pc[:, 2], depth, valid)
            huv = c.project(transform_points(T_cw, fr.LM[k]))
            fr.hand2d[lab][k] = huv
            if lab.startswith("slam"):
                hand_in_view[k] |= bool(np.any(np.all(np.isfinite(huv), axis=1)))
    gt.flush()
    return fr, T_wd, exposed, hand_in_view


def _write_wild_mps(out: Path, r: dict, ts_ns: np.ndarray, utc0_ns: int, t_rel: np.ndarray, T_wd: np.ndarray,
                    fr: _Frames, hand_in_view: np.ndarray) -> np.ndarray:
    """The MPS-like outputs: the device trajectory with a small smooth drift, the right hand's
    tracking with noise and dropouts (where a front SLAM camera sees it). Returns tracked (n,)."""
    n = len(ts_ns)
    tn = r["traj"]
    ph = tn.uniform(0, 2 * np.pi, (2, 6))
    freq = tn.uniform(0.05, 0.3, (2, 6))
    T_noisy = T_wd.copy()
    for k in range(n):
        s = np.sin(2 * np.pi * freq * t_rel[k] + ph).sum(axis=0) / 2.0
        T_noisy[k, :3, 3] += TRAJ_NOISE_POS_M * s[:3] + tn.normal(0, 0.0002, 3)
        T_noisy[k, :3, :3] = axis_angle_rotation(s[3:] + 1e-12, TRAJ_NOISE_ROT_RAD * np.linalg.norm(s[3:])) \
            @ T_noisy[k, :3, :3]
    graph_uid = str(uuid.UUID(bytes=r["misc"].bytes(16), version=4))
    (out / "mps" / "slam").mkdir(parents=True)
    write_trajectory_csv(out / "mps" / "slam" / "closed_loop_trajectory.csv", ts_ns, utc0_ns, T_noisy, graph_uid)

    hn = r["hand"]
    drop = hn.random(n) < HAND_DROPOUT_P
    tracked = hand_in_view & ~drop
    conf = hn.uniform(0.85, 0.999, n)
    T_dw = invert_transform(T_wd)
    lm_dev = np.einsum("kij,knj->kni", T_dw[:, :3, :3], fr.LM) + T_dw[:, None, :3, 3]
    lm_dev_noisy = lm_dev + hn.normal(0.0, HAND_NOISE_M, lm_dev.shape)
    T_dev_wrist = T_dw @ fr.T_wrist
    for k in range(n):
        T_dev_wrist[k, :3, :3] = axis_angle_rotation(hn.normal(size=3), math.radians(2.0) * abs(hn.normal())) \
            @ T_dev_wrist[k, :3, :3]
    T_dev_wrist[:, :3, 3] = lm_dev_noisy[:, H.WRIST_INDEX]
    palm_n = -T_dev_wrist[:, :3, 2]  # the palm faces the wrist frame's -z (hand.py)
    wrist_n = palm_n.copy()
    (out / "mps" / "hand_tracking").mkdir(parents=True)
    write_hand_csv(out / "mps" / "hand_tracking" / "hand_tracking_results.csv", ts_ns, tracked, conf,
                   lm_dev_noisy, T_dev_wrist, palm_n, wrist_n)
    return tracked


def _write_wild_files(out: Path, task: str, seed: int, ep, rig, cams: dict, ts_ns: np.ndarray, t_rel: np.ndarray,
                      rate_hz: float, render_for_rectification) -> None:
    """calibration.json, frames.csv and recording.json of an in-the-wild recording."""
    n = len(ts_ns)
    write_json(out / "calibration.json", {
        "device": "Aria Gen 2 (simulated)",
        "device_frame": "slam-front-left (OpenCV axes)",
        "source": Path(rig.source).name,
        "cameras": {lab: c.to_dict() for lab, c in cams.items()},
        "T_device_camera": {lab: c.T_device_camera.tolist() for lab, c in cams.items()},
    })
    rows = ["frame,timestamp_ns," + ",".join(cams)]
    rows += [f"{k},{int(ts_ns[k])}," + ",".join(f"{lab}/{k:06d}.png" for lab in cams) for k in range(n)]
    (out / "frames.csv").write_text("\n".join(rows) + "\n")
    write_json(out / "recording.json", {
        "format": WILD_FORMAT, "role": "in_the_wild", "task": task, "seed": int(seed),
        "prompts": list(ep.scene.prompts), "frames": n, "rate_hz": float(rate_hz),
        "duration_s": float(t_rel[-1]), "device": "Aria Gen 2 (simulated)",
        "streams": list(cams), "success": bool(ep.success_any),
        "slam_rendered_for_rectification": render_for_rectification,
    })


def _write_wild_ground_truth(gt: GroundTruth, fr: _Frames, task: str, seed: int, ep, layout: dict, head: _WildHead,
                             cams: _WildCameras, rate_hz: float, ts_ns: np.ndarray, T_wd: np.ndarray,
                             tracked: np.ndarray, exposed: dict) -> None:
    """gt.zarr's arrays (world frame) and attrs of an in-the-wild recording."""
    g, scene, point_inst, labels = gt.array, ep.scene, head.point_inst, list(cams.calib)
    g("timestamps_ns", ts_ns, attrs={"frame": "device clock", "units": "ns"})
    g("T_world_device", T_wd, attrs={"frame": "world <- device", "units": "m",
                                      "note": "true pose; the MPS csv has small added noise"})
    g("object_points", fr.O, chunks=chunks_frames(fr.O.shape), attrs={"frame": "world", "units": "m"})
    g("point_instance", point_inst, attrs={"frame": "-", "units": "instance id (1..K = prompts)"})
    g("object_visible", np.any(np.stack([fr.vis[lab] for lab in labels if lab.startswith("slam")]), axis=0),
      attrs={"frame": "-", "units": "bool", "note": "visible (unoccluded) in either front SLAM camera"})
    _write_hand_and_task(g, fr, ep, "world", "T_world_wrist")
    g("hand_tracked", tracked, attrs={"frame": "-", "units": "bool",
                                      "note": "rows of the MPS hand csv with the right hand"})
    for lab in labels:
        g(f"cameras/{lab}/tracks_2d", fr.tracks[lab], attrs={"frame": lab, "units": "px",
                                                             "note": "pixel centres at integer coords; NaN = not projectable"})
        g(f"cameras/{lab}/in_image", fr.in_img[lab], attrs={"frame": lab, "units": "bool"})
        g(f"cameras/{lab}/visible", fr.vis[lab], attrs={"frame": lab, "units": "bool",
                                                        "tolerance_m": VISIBILITY_TOL_M})
        g(f"cameras/{lab}/hand_2d", fr.hand2d[lab], attrs={"frame": lab, "units": "px"})
        g(f"cameras/{lab}/exposure", exposed[lab], attrs={"frame": lab, "units": "x rendered signal",
                                                          "note": "per frame, on the render (lights dimmed by RENDER_HEADROOM): "
                                                                  "the drawn exposure x RENDER_HEADROOM x flicker, "
                                                                  "lowered by highlight protection"})
        gt.root[f"cameras/{lab}"].attrs.update(jsonable({"calibration": cams.calib[lab].to_dict(),
                                                         "exposure": cams.exposure[lab], "gain": cams.gain[lab]}))
    gt.root.attrs.update(jsonable({
        "format": WILD_FORMAT, "task": task, "seed": int(seed), "role": "in_the_wild",
        "prompts": list(scene.prompts), "rate_hz": float(rate_hz), "frames": len(ts_ns),
        "prompt_point_slices": prompt_slices(point_inst, scene.prompts),
        "success": bool(ep.success_any), "success_final": bool(fr.succ[-1]), "progress_max": float(ep.progress_max),
        "table_height_m": layout["table_height"], "world_yaw_rad": layout["world_yaw"],
        "origin_xy_m": list(layout["origin_xy"]), "placement": ep.spec.placement,
        "toward_user_world": layout["toward_user"], "head_eye_world": head.eye,
        "head_look_world": head.look, "instance_ids": _instance_ids(scene.prompts),
        "motion": _motion_attrs(ep),
        "frames_note": "world = gravity-aligned (z up), random yaw; device = slam-front-left (OpenCV)",
    }))


# --------------------------------------------------------------------------------------
# in-scene recording
# --------------------------------------------------------------------------------------


@renderers_freed()
def simulate_scene_recording(
    task: str,
    seed: int,
    out_dir: Path,
    *,
    rate_hz: float = 10.0,
    layout: SceneLayout = SceneLayout(),
    T_world_base: Any = None,
    duration_s: float | None = None,
    max_frames: int | None = None,
    distractors: int | None = None,
) -> dict:
    """Simulate the in-scene demo of ``task`` in the robot base frame into ``out_dir``.

    The robot's table and the task stand where ``layout`` (:class:`~aina_pipe.world.layout.SceneLayout`,
    the pipeline's by default) puts them, in a MuJoCo world where the base sits at ``T_world_base``
    (gravity-aligned; default ``layout.T_world_base``); every output is in the base frame.  Two
    RGB-D cameras from :func:`aina_pipe.sim.rgbd_camera.make_table_rgbd_pair`.

    Layout::

        recording.json  calibration.json  frames.csv  hands2d.csv  gt.zarr/
        front_left/rgb/000000.png  front_left/depth/000000.png (uint16 mm, 0 = invalid)
        front_right/...

    ``hands2d.csv``: one row per (frame, camera): ``frame,timestamp_ns,camera,score,u_0,v_0,...,
    u_20,v_20`` — true landmark projections + N(0, 2 px) per axis, whole-hand misses (score 0, all
    NaN) and single-keypoint misses (NaN), keypoints outside the image NaN.
    """
    from aina_pipe.sim.rgbd_camera import make_table_rgbd_pair

    wall0 = time.perf_counter()
    out = prepare_out(out_dir)
    r, ep, T_wb = scene_episode(task, seed, layout=layout, T_world_base=T_world_base, distractors=distractors)
    cams = {c.name: c for c in make_table_rgbd_pair(layout.table_center_base)}
    n, ts_ns, t_rel = _frame_times(duration_s, ep.motion_duration, rate_hz, max_frames, r["misc"])
    for lab in cams:
        (out / lab / "rgb").mkdir(parents=True)
        (out / lab / "depth").mkdir(parents=True)
    gt = GroundTruth(out / "gt.zarr")
    _, point_inst = ep.object_points()
    fr = _render_scene_frames(ep, cams, gt, out, t_rel, T_wb, r["cam"], len(point_inst))
    _write_hand_detections(out, cams, fr.hand2d, ts_ns, r["det"])
    _write_scene_files(out, task, seed, ep, cams, ts_ns, t_rel, rate_hz)
    _write_scene_ground_truth(gt, fr, task, seed, ep, layout, T_wb, cams, rate_hz, ts_ns, point_inst)
    return _summary(out, task, seed, n, t_rel, ep, wall0, fr.render_s)


def _render_scene_frames(ep, cams: dict, gt: GroundTruth, out: Path, t_rel: np.ndarray, T_wb: np.ndarray,
                         cam_rng: np.random.Generator, N: int) -> _Frames:
    """Step the episode to every frame and render both RGB-D cameras: PNGs, true depth and masks
    into ``gt``; every 3D quantity in the base frame."""
    n, scene, T_bw = len(t_rel), ep.scene, invert_transform(T_wb)
    depth_arr, mask_arr = gt.camera_streams(cams, n, "true z-depth")
    lut = instance_lut(ep.model, ep.spec, scene.prompts)
    fr = _Frames.empty(n, N, cams)
    for k in range(n):
        ep.advance_to(t_rel[k])
        hs = ep.show_hand(t_rel[k])
        fr.LM[k] = transform_points(T_bw, hs["landmarks"])
        fr.T_wrist[k] = T_bw @ hs["T_wrist"]
        fr.phase[k] = hs["phase"]
        fr.proxyF[k] = transform_points(T_bw, ep.proxy.fingertips(ep.data))
        Pw, _ = ep.object_points()
        fr.O[k] = transform_points(T_bw, Pw)
        fr.progress[k] = scene.progress(ep.model, ep.data)
        fr.succ[k] = scene.success(ep.model, ep.data)
        for lab, c in cams.items():
            tr = time.perf_counter()
            f = c.render(ep.model, ep.data, cam_rng, T_world_base=T_wb, seg="body")
            fr.render_s += time.perf_counter() - tr
            imwrite(out / lab / "rgb" / f"{k:06d}.png", f.rgb)
            mm = np.clip(np.rint(f.depth * 1000.0), 0, 65535).astype(np.uint16)
            imwrite(out / lab / "depth" / f"{k:06d}.png", mm)
            depth_arr[lab][k] = round_mantissa(f.depth_true)
            mask_arr[lab][k] = _mask_from_seg(f.seg, lut)
            T_cb = invert_transform(c.T_base_camera)
            Pc = transform_points(T_cb, fr.O[k])
            uv = _project_pinhole(c.K, Pc)
            fr.tracks[lab][k] = uv
            fr.in_img[lab][k], fr.vis[lab][k] = _visibility(uv, Pc[:, 2], f.depth_true, None)
            fr.hand2d[lab][k] = _project_pinhole(c.K, transform_points(T_cb, fr.LM[k]))
    gt.flush()
    return fr


def _write_hand_detections(out: Path, cams: dict, hand2d: dict, ts_ns: np.ndarray, det: np.random.Generator) -> None:
    """hands2d.csv: a simulated 2D hand detector's keypoints (see :func:`simulate_scene_recording`)."""
    n = len(ts_ns)
    rows = ["frame,timestamp_ns,camera,score," + ",".join(f"u_{i},v_{i}" for i in range(21))]
    det_arr = {}
    for lab, c in cams.items():
        d = hand2d[lab] + det.normal(0.0, DET_NOISE_PX, hand2d[lab].shape)
        inside = (np.all(np.isfinite(d), axis=2) & (d[..., 0] >= -0.5) & (d[..., 0] < c.width - 0.5)
                  & (d[..., 1] >= -0.5) & (d[..., 1] < c.height - 0.5))
        kp_miss = det.random(inside.shape) < DET_KP_MISS_P
        ok = inside & ~kp_miss
        miss = (det.random(n) < DET_MISS_P) | (inside.sum(axis=1) < 5)
        ok[miss] = False
        d[~ok] = np.nan
        score = np.where(miss, 0.0, det.uniform(0.6, 0.99, n) * ok.mean(axis=1))
        det_arr[lab] = (d, score)
    for k in range(n):
        for lab in cams:
            d, score = det_arr[lab]
            vals = ",".join("nan" if not np.isfinite(x) else f"{x:.3f}" for x in d[k].reshape(-1))
            rows.append(f"{k},{int(ts_ns[k])},{lab},{score[k]:.4f},{vals}")
    (out / "hands2d.csv").write_text("\n".join(rows) + "\n")


def _write_scene_files(out: Path, task: str, seed: int, ep, cams: dict, ts_ns: np.ndarray, t_rel: np.ndarray,
                       rate_hz: float) -> None:
    """calibration.json, frames.csv and recording.json of an in-scene recording."""
    n = len(ts_ns)
    write_json(out / "calibration.json", {
        "device": "RealSense-like RGB-D pair (simulated)",
        "frame": "robot_base",
        "depth_units_m": 0.001,
        "cameras": {lab: {"width": c.width, "height": c.height, "K": c.K.tolist(),
                          "T_base_camera": c.T_base_camera.tolist(), "depth_registered_to": "rgb",
                          "depth_focal_px": c.depth_focal_px, "baseline_m": c.baseline_m}
                    for lab, c in cams.items()},
    })
    frows = ["frame,timestamp_ns," + ",".join(f"{lab}_rgb,{lab}_depth" for lab in cams)]
    frows += [f"{k},{int(ts_ns[k])}," + ",".join(f"{lab}/rgb/{k:06d}.png,{lab}/depth/{k:06d}.png" for lab in cams)
              for k in range(n)]
    (out / "frames.csv").write_text("\n".join(frows) + "\n")
    write_json(out / "recording.json", {
        "format": SCENE_FORMAT, "role": "in_scene", "task": task, "seed": int(seed),
        "prompts": list(ep.scene.prompts), "frames": n, "rate_hz": float(rate_hz),
        "duration_s": float(t_rel[-1]), "cameras": list(cams), "success": bool(ep.success_any),
    })


def _write_scene_ground_truth(gt: GroundTruth, fr: _Frames, task: str, seed: int, ep, layout: SceneLayout,
                              T_wb: np.ndarray, cams: dict, rate_hz: float, ts_ns: np.ndarray,
                              point_inst: np.ndarray) -> None:
    """gt.zarr's arrays (robot base frame) and attrs of an in-scene recording."""
    g, scene = gt.array, ep.scene
    g("timestamps_ns", ts_ns, attrs={"frame": "device clock", "units": "ns"})
    g("object_points", fr.O, chunks=chunks_frames(fr.O.shape), attrs={"frame": "robot_base", "units": "m"})
    g("point_instance", point_inst, attrs={"frame": "-", "units": "instance id (1..K = prompts)"})
    g("object_visible", np.any(np.stack([fr.vis[lab] for lab in cams]), axis=0),
      attrs={"frame": "-", "units": "bool", "note": "visible (unoccluded) in either RGB-D camera"})
    _write_hand_and_task(g, fr, ep, "robot_base", "T_base_wrist")
    for lab, c in cams.items():
        g(f"cameras/{lab}/tracks_2d", fr.tracks[lab], attrs={"frame": lab, "units": "px"})
        g(f"cameras/{lab}/in_image", fr.in_img[lab], attrs={"frame": lab, "units": "bool"})
        g(f"cameras/{lab}/visible", fr.vis[lab], attrs={"frame": lab, "units": "bool",
                                                        "tolerance_m": VISIBILITY_TOL_M})
        g(f"cameras/{lab}/hand_2d", fr.hand2d[lab], attrs={"frame": lab, "units": "px", "note": "true projections"})
        gt.root[f"cameras/{lab}"].attrs.update(jsonable({"K": c.K, "T_base_camera": c.T_base_camera,
                                                         "width": c.width, "height": c.height}))
    gt.root.attrs.update(jsonable({
        "format": SCENE_FORMAT, "task": task, "seed": int(seed), "role": "in_scene",
        "prompts": list(scene.prompts), "rate_hz": float(rate_hz), "frames": len(ts_ns),
        "prompt_point_slices": prompt_slices(point_inst, scene.prompts),
        "success": bool(ep.success_any), "success_final": bool(fr.succ[-1]), "progress_max": float(ep.progress_max),
        "table_height_m": layout.table_height, "table_center_xy_m": list(layout.table_center_xy),
        "scene_yaw_rad": layout.scene_yaw, "T_world_base": T_wb, "placement": ep.spec.placement,
        "instance_ids": _instance_ids(scene.prompts),
        "motion": _motion_attrs(ep),
        "frames_note": "all 3D arrays in the robot base frame; placement is in the MuJoCo world (T_world_base)",
    }))
