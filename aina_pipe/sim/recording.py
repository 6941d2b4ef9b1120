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
2. The scene settles for :data:`SETTLE_S` with the hand parked; then the task's
   ``interaction_targets`` feed the motion planner (:func:`aina_pipe.sim.motion.plan_task`, the
   person on the side of the head), and the physics runs at the scene's timestep with the proxy
   targets interpolated from the planned motion (fingertips linearly, palm rotation by slerp), so
   object motion comes only from contacts.  Task progress/success are sampled every
   :data:`PROGRESS_EVERY` physics steps (a press shorter than a frame interval still counts).
3. At ``rate_hz`` the visible hand is set to the planned landmarks and the cameras render
   (:func:`aina_pipe.sim.cameras.render_fisheye` / :class:`~aina_pipe.sim.cameras.RGBDCamera`).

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

Determinism: every random draw comes from ``numpy.random.SeedSequence((seed, crc32(task)))``
spawned per purpose; nothing reads the clock; PNG/zarr/csv writers are deterministic, so the same
(task, seed, arguments) gives byte-identical folders (on the same software stack: MuJoCo,
Mesa/llvmpipe and OpenCV versions enter the pixels).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
import uuid
import zlib
from pathlib import Path
from typing import Any, Sequence

import numpy as np

# MuJoCo reads MUJOCO_GL at its first import, which may happen below: headless EGL unless told otherwise
os.environ.setdefault("MUJOCO_GL", "egl")

from aina_pipe.geometry.rotations import so3_log  # noqa: E402
from aina_pipe.sim import hand as H  # noqa: E402
from aina_pipe.sim.cameras import renderers_freed  # noqa: E402

__all__ = [
    "simulate_wild_recording",
    "simulate_scene_recording",
    "mps_trajectory_header",
    "mps_hand_tracking_header",
    "add_visible_hand",
    "VisibleHand",
    "instance_lut",
    "WILD_FORMAT",
    "SCENE_FORMAT",
]

WILD_FORMAT = "aina-sim-aria/1"
SCENE_FORMAT = "aina-sim-rgbd/1"
SETTLE_S = 0.3
PROGRESS_EVERY = 5
PLAN_RATE_HZ = 50.0
VISIBILITY_TOL_M = 0.015
DEPTH_MANTISSA_BITS = 14  # GT depth stored to a relative precision of 3e-5 (0.03 mm at 1 m)
SKIN_RGBA = (0.87, 0.68, 0.58, 1.0)
HAND_INSTANCE = -1
DISTRACTOR_BASE = 100

# visible-hand geometry (m)
JOINT_RADIUS = 0.0085
TIP_RADIUS = 0.0075
BONE_RADIUS = 0.0075
PALM_SEMI = (0.048, 0.040, 0.014)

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
# small helpers
# --------------------------------------------------------------------------------------


def _rngs(seed: int, task: str, role: str, names: Sequence[str]) -> dict[str, np.random.Generator]:
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(zlib.crc32(task.encode()), zlib.crc32(role.encode())))
    return {n: np.random.default_rng(s) for n, s in zip(names, ss.spawn(len(names)))}


def _rot_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(np.asarray(R, float)).as_quat()  # x, y, z, w
    q = np.atleast_2d(q)
    q[q[:, 3] < 0] *= -1
    return q


def _inv(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, float)
    out = np.zeros_like(T)
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def _apply(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    return P @ T[:3, :3].T + T[:3, 3]


def _rot_axis(axis, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    a = np.asarray(axis, float)
    return Rotation.from_rotvec(a / np.linalg.norm(a) * angle).as_matrix()


def _dir_size(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def _prepare_out(out_dir: Path) -> Path:
    """Create ``out_dir``; an existing one is replaced only if it is empty or a previous recording
    (has ``recording.json`` or ``gt.zarr``), never an unrelated folder."""
    out = Path(out_dir)
    if out.exists():
        if not out.is_dir():
            raise FileExistsError(f"{out}: exists and is not a directory")
        if any(out.iterdir()) and not ((out / "recording.json").exists() or (out / "gt.zarr").exists()):
            raise FileExistsError(f"{out}: not empty and not a simulated recording; refusing to overwrite")
        shutil.rmtree(out)
    out.mkdir(parents=True)
    return out


def _write_json(path: Path, doc: Any) -> None:
    path.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _imwrite(path: Path, img: np.ndarray) -> None:
    import cv2

    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"{path}: cv2.imwrite failed")


# --------------------------------------------------------------------------------------
# visible hand
# --------------------------------------------------------------------------------------


class VisibleHand:
    """Primitive-geom rendering of the 21-landmark hand: mocap bodies set every frame.

    Built into the MJCF with :func:`add_visible_hand`; :meth:`set` places spheres at the landmarks,
    capsules along :data:`aina_pipe.sim.hand.BONES` (their half-lengths are model fields updated
    per frame; they never collide, so this touches only rendering) and an ellipsoid palm.
    """

    PREFIX = "vhand"

    def __init__(self, model):
        import mujoco

        self._mj = mujoco
        self.model = model
        bid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        gid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        self.joint_mocap = np.array([model.body_mocapid[bid(f"{self.PREFIX}_lm{i}")] for i in range(21)])
        self.bone_mocap = np.array([model.body_mocapid[bid(f"{self.PREFIX}_bone{k}")] for k in range(len(H.BONES))])
        self.bone_geom = np.array([gid(f"{self.PREFIX}_bone{k}_geom") for k in range(len(H.BONES))])
        self.palm_mocap = int(model.body_mocapid[bid(f"{self.PREFIX}_palm")])
        self.body_ids = np.array(
            [bid(f"{self.PREFIX}_lm{i}") for i in range(21)]
            + [bid(f"{self.PREFIX}_bone{k}") for k in range(len(H.BONES))]
            + [bid(f"{self.PREFIX}_palm")])

    def set(self, data, landmarks_world: np.ndarray, T_world_palm: np.ndarray) -> None:
        L = np.asarray(landmarks_world, float).reshape(21, 3)
        P = L.copy()
        # fingertip spheres sit one radius inside the tip, so the visible surface ends at the landmark
        for f in H.FINGER_NAMES:
            chain = H.FINGER_LANDMARKS[f]
            tip, prev = chain[-1], chain[-2]
            d = L[tip] - L[prev]
            n = np.linalg.norm(d)
            if n > 1e-9:
                P[tip] = L[tip] - d / n * min(TIP_RADIUS, 0.5 * n)
        data.mocap_pos[self.joint_mocap] = P
        for k, (a, b) in enumerate(H.BONES):
            pa, pb = P[a], P[b]
            d = pb - pa
            n = float(np.linalg.norm(d))
            data.mocap_pos[self.bone_mocap[k]] = 0.5 * (pa + pb)
            data.mocap_quat[self.bone_mocap[k]] = _quat_z_to(d / n if n > 1e-9 else np.array([0.0, 0.0, 1.0]))
            self.model.geom_size[self.bone_geom[k], 1] = max(0.5 * n, 1e-4)
        from aina_pipe.sim.scenes.base import mat2quat

        data.mocap_pos[self.palm_mocap] = T_world_palm[:3, 3]
        data.mocap_quat[self.palm_mocap] = mat2quat(T_world_palm[:3, :3])


def _quat_z_to(d: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) rotating +z onto unit vector ``d``."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    if c < -1 + 1e-9:
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, d)
    q = np.array([1.0 + c, *axis])
    return q / np.linalg.norm(q)


def add_visible_hand(mjcf: str) -> str:
    """Insert the visible-hand mocap bodies (see :class:`VisibleHand`) into a scene MJCF string."""
    from aina_pipe.sim.scenes.base import fmt

    skin = fmt(*SKIN_RGBA)
    skin2 = fmt(*(np.array(SKIN_RGBA) * np.array([0.93, 0.9, 0.9, 1.0])))
    common = 'contype="0" conaffinity="0" group="1" density="0"'
    xml = []
    park = "0 0 -5"  # below the floor until the first frame sets them
    for i in range(21):
        r = TIP_RADIUS if i in H.FINGERTIP_INDICES else JOINT_RADIUS
        xml.append(f'<body name="{VisibleHand.PREFIX}_lm{i}" mocap="true" pos="{park}">'
                   f'<geom name="{VisibleHand.PREFIX}_lm{i}_geom" type="sphere" size="{fmt(r)}" '
                   f'rgba="{skin}" {common}/></body>')
    for k, (a, b) in enumerate(H.BONES):
        r = BONE_RADIUS * (1.15 if a == H.WRIST_INDEX or (a, b) in ((8, 11), (11, 14), (14, 17)) else 1.0)
        xml.append(f'<body name="{VisibleHand.PREFIX}_bone{k}" mocap="true" pos="{park}">'
                   f'<geom name="{VisibleHand.PREFIX}_bone{k}_geom" type="capsule" size="{fmt(r, 0.02)}" '
                   f'rgba="{skin2}" {common}/></body>')
    xml.append(f'<body name="{VisibleHand.PREFIX}_palm" mocap="true" pos="{park}">'
               f'<geom name="{VisibleHand.PREFIX}_palm_geom" type="ellipsoid" size="{fmt(*PALM_SEMI)}" '
               f'pos="-0.004 0 0" rgba="{skin}" {common}/></body>')
    marker = "</worldbody>"
    if mjcf.count(marker) != 1:
        raise ValueError("scene MJCF must contain exactly one </worldbody>")
    return mjcf.replace(marker, "\n".join(xml) + "\n" + marker)


def instance_lut(model, spec, prompts: Sequence[str]) -> np.ndarray:
    """(nbody,) int16 body id -> instance id (0 background, 1..K prompts, -1 hand, 100+i distractor i)."""
    import mujoco

    nb = model.nbody
    lut = np.zeros(nb, dtype=np.int16)
    roots = np.asarray(model.body_rootid)
    name = lambda i: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) or ""  # noqa: E731
    for k, pr in enumerate(prompts, start=1):
        main = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.object_bodies[pr])
        lut[roots == roots[main]] = k
        # parts whose surface is sampled for this prompt count too (e.g. a lever child body)
        for body, _ in spec.surface_points_local.get(pr, []):
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
            if j >= 0:
                lut[j] = k
    for i in range(nb):
        n = name(i)
        if n.startswith(VisibleHand.PREFIX) or n.startswith("hand_"):
            lut[i] = HAND_INSTANCE
        elif n.startswith("distractor_"):
            lut[roots == roots[i]] = DISTRACTOR_BASE + int(n.split("_")[1])
    lut[0] = 0
    return lut


# --------------------------------------------------------------------------------------
# the physical episode (scene + hand motion + physics), shared by both recordings
# --------------------------------------------------------------------------------------


class _Episode:
    """Scene, hand motion and physics of one demo; :meth:`advance_to` steps to a time."""

    def __init__(self, task: str, spec, scene, rng_motion: np.random.Generator, toward_user: np.ndarray):
        import mujoco

        from aina_pipe.sim import motion as M
        from aina_pipe.sim.scenes import HandProxy

        self.mj = mujoco
        self.task, self.spec, self.scene = task, spec, scene
        self.spec_mjcf = add_visible_hand(spec.mjcf)
        self.model = mujoco.MjModel.from_xml_string(self.spec_mjcf, spec.assets)
        self.data = mujoco.MjData(self.model)
        self.proxy = HandProxy(self.model)
        self.vhand = VisibleHand(self.model)
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        for _ in range(int(round(SETTLE_S / m.opt.timestep))):
            mujoco.mj_step(m, d)
        self.t0 = float(d.time)
        self.targets = scene.interaction_targets(m, d)
        shape = H.HandShape.sample(rng_motion)
        self.motion = M.plan_task(task, self.targets, rng_motion, rate=PLAN_RATE_HZ, shape=shape,
                                  toward_user=np.asarray(toward_user, float))
        mo = self.motion
        self.times = np.asarray(mo.times, float)
        self.landmarks = np.asarray(mo.landmarks, float)
        self.T_palm = np.stack([H.palm_T_world(p) for p in mo.poses])
        self.T_wrist = np.stack([p.T_world_wrist for p in mo.poses])
        self.phase_idx = np.array([M.PHASES.index(str(p)) for p in mo.phases], dtype=np.int8)
        self.phases = tuple(M.PHASES)
        from scipy.spatial.transform import Rotation, Slerp

        self._palm_slerp = Slerp(self.times, Rotation.from_matrix(self.T_palm[:, :3, :3]))
        self._wrist_slerp = Slerp(self.times, Rotation.from_matrix(self.T_wrist[:, :3, :3]))
        F0, P0 = self.hand_targets(0.0)
        self.proxy.set_targets(d, F0, P0, teleport=True)
        mujoco.mj_forward(m, d)
        self.n_steps = 0
        self.progress_max = float(scene.progress(m, d))
        self.success_any = bool(scene.success(m, d))

    @property
    def motion_duration(self) -> float:
        return float(self.times[-1])

    def _interp(self, arr: np.ndarray, t) -> np.ndarray:
        """``arr`` (K, ...) at motion time(s) ``t`` (a float, or (n,) for (n, ...)), linearly."""
        t = np.clip(np.asarray(t, float), self.times[0], self.times[-1])
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        a = ((t - self.times[i]) / (self.times[i + 1] - self.times[i])).reshape(np.shape(t) + (1,) * (arr.ndim - 1))
        return (1 - a) * arr[i] + a * arr[i + 1]

    def hand_targets(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Proxy targets at motion time ``t`` (held at the last pose after the motion ends)."""
        F, T = self._hand_targets_at(np.array([t], float))
        return F[0], T[0]

    def _hand_targets_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertip targets (n, 5, 3) and palm poses (n, 4, 4) at motion times (n,), in one go."""
        L = self._interp(self.landmarks, times)
        T = np.repeat(np.eye(4)[None], len(times), axis=0)
        T[:, :3, :3] = self._palm_slerp(np.clip(times, self.times[0], self.times[-1])).as_matrix()
        T[:, :3, 3] = self._interp(self.T_palm[:, :3, 3], times)
        return L[:, list(H.FINGERTIP_INDICES)], T

    def hand_state(self, t: float) -> dict[str, np.ndarray]:
        tc = float(np.clip(t, self.times[0], self.times[-1]))
        L = self._interp(self.landmarks, t)
        _, T_palm = self.hand_targets(t)
        T_wrist = np.eye(4)
        T_wrist[:3, :3] = self._wrist_slerp(tc).as_matrix()
        T_wrist[:3, 3] = self._interp(self.T_wrist[:, :3, 3], t)
        i = int(np.clip(np.searchsorted(self.times, tc, side="right") - 1, 0, len(self.times) - 1))
        return {"landmarks": L, "T_palm": T_palm, "T_wrist": T_wrist, "phase": int(self.phase_idx[i])}

    def advance_to(self, t: float) -> None:
        """Step the physics until episode time ``t`` (s since the motion's start)."""
        m, d, mj = self.model, self.data, self.mj
        dt = m.opt.timestep
        target_steps = int(math.floor(t / dt + 1e-6))
        if self.n_steps >= target_steps:
            return
        Fs, Ts = self._hand_targets_at(np.arange(self.n_steps + 1, target_steps + 1) * dt)
        for F, T in zip(Fs, Ts):
            self.n_steps += 1
            self.proxy.set_targets(d, F, T)
            mj.mj_step(m, d)
            if self.n_steps % PROGRESS_EVERY == 0:
                self.progress_max = max(self.progress_max, float(self.scene.progress(m, d)))
                self.success_any = self.success_any or bool(self.scene.success(m, d))

    def show_hand(self, t: float) -> dict[str, np.ndarray]:
        hs = self.hand_state(t)
        self.vhand.set(self.data, hs["landmarks"], hs["T_palm"])
        self.mj.mj_kinematics(self.model, self.data)
        self.mj.mj_camlight(self.model, self.data)
        return hs

    def object_points(self) -> tuple[np.ndarray, np.ndarray]:
        pts = self.scene.object_points_world(self.model, self.data, self.spec)
        P = np.concatenate([pts[p] for p in self.scene.prompts], axis=0)
        inst = np.concatenate([np.full(len(pts[p]), k, np.int16) for k, p in enumerate(self.scene.prompts, 1)])
        return P, inst


# --------------------------------------------------------------------------------------
# zarr ground truth
# --------------------------------------------------------------------------------------


class _GT:
    """gt.zarr of one recording. Blosc zstd level 1: level 3 took 1.8x the CPU per image frame
    for 13% fewer bytes."""

    def __init__(self, path: Path):
        import zarr

        self.root = zarr.open_group(str(path), mode="w", zarr_format=3)
        self._streams: list[_FrameBatcher] = []

    def array(self, name: str, data=None, *, shape=None, dtype=None, chunks=None, attrs: dict | None = None):
        if data is not None:
            data = np.asarray(data)
            shape, dtype = data.shape, data.dtype
        from zarr.codecs import BloscCodec

        fill = np.nan if np.dtype(dtype).kind == "f" else 0
        a = self.root.create_array(name, shape=shape, dtype=dtype, chunks=chunks or "auto", fill_value=fill,
                                   compressors=[BloscCodec(cname="zstd", clevel=1, shuffle="shuffle")],
                                   attributes=_jsonable(attrs or {}))
        if data is not None:
            a[...] = data
        return a

    def camera_streams(self, cams: dict, n: int, depth_kind: str) -> tuple[dict, dict]:
        """Per camera label, (n, H, W) z-depth (float32 m, NaN invalid) and instance-mask (int16)
        arrays, one chunk per frame, written frame by frame through :class:`_FrameBatcher`."""
        depth, mask = {}, {}
        for lab, c in cams.items():
            shape, chunks = (n, c.height, c.width), (1, c.height, c.width)
            depth[lab] = self._stream(self.array(
                f"cameras/{lab}/depth", shape=shape, dtype=np.float32, chunks=chunks,
                attrs={"frame": lab, "units": "m", "kind": depth_kind, "mantissa_bits": DEPTH_MANTISSA_BITS,
                       "invalid": "NaN"}))
            mask[lab] = self._stream(self.array(
                f"cameras/{lab}/mask", shape=shape, dtype=np.int16, chunks=chunks,
                attrs={"frame": lab, "units": "instance id",
                       "legend": "0 background, 1..K prompts, -1 hand, 100+i distractor i"}))
        return depth, mask

    def _stream(self, array) -> "_FrameBatcher":
        s = _FrameBatcher(array)
        self._streams.append(s)
        return s

    def flush(self) -> None:
        """Write the frames the camera streams still hold."""
        for s in self._streams:
            s.flush()


class _FrameBatcher:
    """Frames 0, 1, 2, ... of a (T, H, W) zarr array, written ``batch`` at a time (a 512 x 512
    depth + mask frame: 4.4 ms of CPU against 5.1 ms one call per frame, and zarr compresses the
    batch's chunks on its threads)."""

    def __init__(self, array, batch: int = 16):
        self.array = array
        self.buffer = np.empty((min(batch, array.shape[0]), *array.shape[1:]), array.dtype)
        self.start = self.held = 0

    def __setitem__(self, k: int, frame: np.ndarray) -> None:
        if k != self.start + self.held:
            raise IndexError(f"{self.array.name}: frame {k} written out of order (next is {self.start + self.held})")
        self.buffer[self.held] = frame
        self.held += 1
        if self.held == len(self.buffer):
            self.flush()

    def flush(self) -> None:
        if self.held:
            self.array[self.start:self.start + self.held] = self.buffer[:self.held]
            self.start += self.held
            self.held = 0


def round_mantissa(x: np.ndarray, keep_bits: int = DEPTH_MANTISSA_BITS) -> np.ndarray:
    """float32 with the mantissa rounded to ``keep_bits`` bits (relative error <= 2**-(keep_bits+1)):
    GT depth maps compress ~3x better and stay far below a millimetre of error."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    b = x.view(np.uint32).copy()
    drop = 23 - int(keep_bits)
    fin = np.isfinite(x)
    b[fin] = (b[fin] + np.uint32(1 << (drop - 1))) & np.uint32((0xFFFFFFFF << drop) & 0xFFFFFFFF)
    return b.view(np.float32)


def _prompt_slices(point_inst: np.ndarray, prompts: Sequence[str]) -> dict[str, list[int]]:
    """prompt -> [start, stop) of its points along N (points are grouped by prompt, in order)."""
    out = {}
    for k, p in enumerate(prompts, 1):
        idx = np.flatnonzero(point_inst == k)
        out[p] = [int(idx[0]), int(idx[-1]) + 1] if len(idx) else [0, 0]
    return out


def _chunks_frames(shape) -> tuple:
    return (1, *shape[1:])


# --------------------------------------------------------------------------------------
# MPS csv writers
# --------------------------------------------------------------------------------------

_TRAJ_COLUMNS = (
    "graph_uid", "tracking_timestamp_us", "utc_timestamp_ns",
    "tx_world_device", "ty_world_device", "tz_world_device",
    "qx_world_device", "qy_world_device", "qz_world_device", "qw_world_device",
    "device_linear_velocity_x_device", "device_linear_velocity_y_device", "device_linear_velocity_z_device",
    "angular_velocity_x_device", "angular_velocity_y_device", "angular_velocity_z_device",
    "gravity_x_world", "gravity_y_world", "gravity_z_world", "quality_score",
)


def mps_trajectory_header() -> str:
    """The MPS ``closed_loop_trajectory.csv`` header (without the optional geo columns)."""
    return ",".join(_TRAJ_COLUMNS)


def mps_hand_tracking_header() -> str:
    """The MPS ``hand_tracking_results.csv`` v2 header (landmarks, wrist poses, palm/wrist normals)."""
    cols = ["tracking_timestamp_us"]
    for side in ("left", "right"):
        cols.append(f"{side}_tracking_confidence")
        for i in range(21):
            cols += [f"{a}_{side}_landmark_{i}_device" for a in ("tx", "ty", "tz")]
    for side in ("left", "right"):
        cols += [f"{a}_{side}_device_wrist" for a in ("tx", "ty", "tz", "qx", "qy", "qz", "qw")]
    for side in ("left", "right"):
        for what in ("palm", "wrist"):
            cols += [f"{a}_{side}_{what}_device" for a in ("nx", "ny", "nz")]
    return ",".join(cols)


def _write_trajectory_csv(path: Path, ts_ns: np.ndarray, utc0_ns: int, T: np.ndarray, graph_uid: str) -> None:
    n = len(ts_ns)
    t = ts_ns.astype(np.float64) * 1e-9
    p = T[:, :3, 3]
    R = T[:, :3, :3]
    if n > 1:
        v_world = np.gradient(p, t, axis=0)
        w = np.zeros((n, 3))
        for k in range(n):
            a, b = max(k - 1, 0), min(k + 1, n - 1)
            w[k] = so3_log(R[a].T @ R[b]) / (t[b] - t[a])  # body-frame angular velocity
    else:
        v_world, w = np.zeros((n, 3)), np.zeros((n, 3))
    v_dev = np.einsum("kji,kj->ki", R, v_world)
    q = _rot_to_quat_xyzw(R)
    lines = [mps_trajectory_header()]
    for k in range(n):
        us = int(ts_ns[k]) // 1000
        vals = [graph_uid, str(us), str(int(utc0_ns) + int(ts_ns[k]))]
        vals += [f"{x:.9f}" for x in p[k]] + [f"{x:.9f}" for x in q[k]]
        vals += [f"{x:.6f}" for x in v_dev[k]] + [f"{x:.6f}" for x in w[k]]
        vals += ["0.000000", "0.000000", "-9.810000", "1.000000"]
        lines.append(",".join(vals))
    path.write_text("\n".join(lines) + "\n")


def _write_hand_csv(path: Path, ts_ns: np.ndarray, tracked: np.ndarray, conf: np.ndarray,
                    lm_dev: np.ndarray, T_dev_wrist: np.ndarray, palm_n: np.ndarray, wrist_n: np.ndarray) -> None:
    lines = [mps_hand_tracking_header()]
    zeros63 = ",".join(["0"] * 63)
    missing_wrist = "0,0,0,0,0,0,1"
    for k in range(len(ts_ns)):
        vals = [str(int(ts_ns[k]) // 1000), "-1", zeros63]
        if tracked[k]:
            vals.append(f"{conf[k]:.6f}")
            vals.append(",".join(f"{x:.7f}" for x in lm_dev[k].reshape(-1)))
        else:
            vals += ["-1", zeros63]
        vals.append(missing_wrist)
        if tracked[k]:
            q = _rot_to_quat_xyzw(T_dev_wrist[k][:3, :3])[0]
            vals.append(",".join(f"{x:.7f}" for x in (*T_dev_wrist[k][:3, 3], *q)))
        else:
            vals.append(missing_wrist)
        vals.append("0,0,0,0,0,0")
        if tracked[k]:
            vals.append(",".join(f"{x:.7f}" for x in (*palm_n[k], *wrist_n[k])))
        else:
            vals.append("0,0,0,0,0,0")
        lines.append(",".join(vals))
    path.write_text("\n".join(lines) + "\n")


# --------------------------------------------------------------------------------------
# head motion
# --------------------------------------------------------------------------------------


def _device_axes(rig) -> tuple[np.ndarray, np.ndarray]:
    """(forward, up) of the glasses in the device frame: bisector of the front SLAM optical axes,
    and the mean of their image-up (-y) axes made orthogonal to it."""
    zl = rig.slam_left.T_device_camera[:3, 2]
    zr = rig.slam_right.T_device_camera[:3, 2]
    f = zl + zr
    f /= np.linalg.norm(f)
    up = -(rig.slam_left.T_device_camera[:3, 1] + rig.slam_right.T_device_camera[:3, 1])
    up -= f * np.dot(up, f)
    return f, up / np.linalg.norm(up)


def _R_world_device(fwd_dev, up_dev, fwd_world, up_world=(0.0, 0.0, 1.0)) -> np.ndarray:
    def frame(f, u):
        f = np.asarray(f, float) / np.linalg.norm(f)
        u = np.asarray(u, float) - f * np.dot(u, f)
        u /= np.linalg.norm(u)
        return np.stack([f, u, np.cross(f, u)], axis=1)

    return frame(fwd_world, up_world) @ frame(fwd_dev, up_dev).T


class _HeadMotion:
    """Smooth, low-frequency head motion around a base pose that looks at the object.

    Position drift: 3 sinusoids per axis (0.05-0.35 Hz), ~1-3 cm each; gaze: the look-at point
    follows the hand's palm with a small weight through a critically damped first-order lag
    (tau ~0.6 s), plus yaw/pitch/roll wobble of 1-3 degrees at 0.05-0.3 Hz."""

    def __init__(self, rng: np.random.Generator, eye: np.ndarray, target: np.ndarray, fwd_dev, up_dev):
        self.eye, self.target = np.asarray(eye, float), np.asarray(target, float)
        self.fwd_dev, self.up_dev = fwd_dev, up_dev
        self.pos_amp = rng.uniform(0.004, 0.012, (3, 3))
        self.pos_f = rng.uniform(0.05, 0.35, (3, 3))
        self.pos_ph = rng.uniform(0, 2 * np.pi, (3, 3))
        self.rot_amp = np.radians(rng.uniform(0.4, 1.2, (3, 2)))
        self.rot_f = rng.uniform(0.05, 0.3, (3, 2))
        self.rot_ph = rng.uniform(0, 2 * np.pi, (3, 2))
        self.follow = float(rng.uniform(0.1, 0.3))
        self.tau = float(rng.uniform(0.5, 0.9))
        self.roll0 = float(np.radians(rng.uniform(-4, 4)))
        self._gaze = None
        self._t = None

    def pose(self, t: float, hand_point: np.ndarray) -> np.ndarray:
        want = self.target + self.follow * (np.asarray(hand_point, float) - self.target)
        if self._gaze is None:
            self._gaze = want.copy()
        else:
            a = 1.0 - math.exp(-(t - self._t) / self.tau)
            self._gaze = self._gaze + a * (want - self._gaze)
        self._t = t
        drift = (self.pos_amp * np.sin(2 * np.pi * self.pos_f * t + self.pos_ph)).sum(axis=1)
        eye = self.eye + drift
        R = _R_world_device(self.fwd_dev, self.up_dev, self._gaze - eye)
        ang = (self.rot_amp * np.sin(2 * np.pi * self.rot_f * t + self.rot_ph)).sum(axis=1)
        # wobble about the device's own axes: yaw about up, pitch about right, roll about forward
        fwd_w, up_w = R @ self.fwd_dev, R @ self.up_dev
        right_w = np.cross(fwd_w, up_w)
        dR = _rot_axis(up_w, ang[0]) @ _rot_axis(right_w, ang[1]) @ _rot_axis(fwd_w, ang[2] + self.roll0)
        T = np.eye(4)
        T[:3, :3] = dR @ R
        T[:3, 3] = eye
        return T


# --------------------------------------------------------------------------------------
# per-camera ground truth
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


# --------------------------------------------------------------------------------------
# in-the-wild recording
# --------------------------------------------------------------------------------------


def _wild_episode(task: str, seed: int, distractors: int | None = None):
    """Random streams, scene and episode of an in-the-wild demo: random support height, world yaw
    and origin; the person stands on the task frame's -y side (where the hand parks and the
    drawer opens) at a random azimuth."""
    from aina_pipe.sim.scenes import get_scene

    r = _rngs(seed, task, "wild", ["scene", "layout", "head", "motion", "traj", "hand", "img_l", "img_r",
                                  "img_rgb", "exposure", "misc"])
    scene = get_scene(task)
    lay = r["layout"]
    table_height = float(lay.uniform(0.55, 1.05))
    world_yaw = float(lay.uniform(-math.pi, math.pi))
    origin_xy = (float(lay.uniform(-3.0, 3.0)), float(lay.uniform(-3.0, 3.0)))
    n_distr = int(lay.integers(1, 5)) if distractors is None else int(distractors)
    spec = scene.build(r["scene"], table_height=table_height, origin_xy=origin_xy, yaw=world_yaw,
                       distractors=n_distr, frame="world")
    T_world_task = np.asarray(spec.placement["T_world_task"], float)
    az = float(r["head"].uniform(-0.45, 0.45))
    toward_user = T_world_task[:3, :3] @ np.array([math.sin(az), -math.cos(az), 0.0])
    ep = _Episode(task, spec, scene, r["motion"], toward_user)
    layout = {"table_height": table_height, "world_yaw": world_yaw, "origin_xy": origin_xy,
              "toward_user": toward_user}
    return r, ep, layout


def _scene_episode(task: str, seed: int, *, T_world_base=None, table_height: float = 0.75,
                   table_center_xy=(0.55, 0.0), scene_yaw: float = -math.pi / 2,
                   distractors: int | None = None):
    """Random streams, scene and episode of an in-scene demo; the base sits at ``T_world_base``."""
    from aina_pipe.sim.scenes import get_scene

    r = _rngs(seed, task, "scene", ["scene", "layout", "motion", "cam", "det", "misc"])
    T_wb = np.eye(4) if T_world_base is None else np.asarray(T_world_base, float)
    if T_wb.shape != (4, 4) or not np.allclose(T_wb[:3, 2], [0, 0, 1], atol=1e-6):
        raise ValueError("T_world_base must be a gravity-aligned 4x4 pose (its z axis = world z)")
    base_yaw = math.atan2(T_wb[1, 0], T_wb[0, 0])
    scene = get_scene(task)
    c_world = _apply(T_wb, np.array([table_center_xy[0], table_center_xy[1], table_height]))
    n_distr = int(r["layout"].integers(0, 3)) if distractors is None else int(distractors)
    spec = scene.build(r["scene"], table_height=float(c_world[2]), origin_xy=(float(c_world[0]), float(c_world[1])),
                       yaw=base_yaw + scene_yaw, distractors=n_distr, frame="world")
    toward_user = T_wb[:3, :3] @ np.array([-1.0, 0.0, 0.0])
    return r, _Episode(task, spec, scene, r["motion"], toward_user), T_wb


def demo_outcome(task: str, seed: int, kind: str = "sim_wild", **kwargs) -> dict:
    """Physics only (no cameras) of the demo a ``sim_wild`` / ``sim_scene`` recording of ``task``
    with ``seed`` would contain: ``success`` (at any time), ``success_final``, ``progress_max``.
    The same scene, hand motion and contacts as the recording, ~20x faster than simulating it."""
    if kind == "sim_wild":
        _, ep, _ = _wild_episode(task, seed, kwargs.get("distractors"))
    elif kind == "sim_scene":
        _, ep, _ = _scene_episode(task, seed, **kwargs)
    else:
        raise ValueError(f"unknown simulated recording kind {kind!r}")
    ep.advance_to(ep.motion_duration + 0.2)
    m, d = ep.model, ep.data
    return {"success": bool(ep.success_any), "success_final": bool(ep.scene.success(m, d)),
            "progress_max": float(ep.progress_max)}


def _dim_lights(model, factor: float) -> None:
    """Scale every light of ``model`` (and its headlight) by ``factor``: rendering only, no physics."""
    for arr in (model.light_ambient, model.light_diffuse, model.light_specular,
                model.vis.headlight.ambient, model.vis.headlight.diffuse, model.vis.headlight.specular):
        arr *= factor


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
    from aina_pipe.geometry.rectify import fisheye_pixels_read
    from aina_pipe.sim.cameras import (add_sensor_noise, fisheye_remap, highlight_limited_exposure,
                                       load_aria_gen2_rig, render_fisheye)

    wall0 = time.perf_counter()
    out = _prepare_out(out_dir)
    r, ep, layout = _wild_episode(task, seed, distractors)
    _dim_lights(ep.model, 1.0 / RENDER_HEADROOM)
    scene, spec = ep.scene, ep.spec
    table_height, world_yaw, origin_xy = layout["table_height"], layout["world_yaw"], layout["origin_xy"]
    toward_user, hd = layout["toward_user"], r["head"]
    rig = load_aria_gen2_rig(snapshot_only=True, rgb_size=tuple(rgb_size))
    fwd_dev, up_dev = _device_axes(rig)
    # object centre from its surface points at rest
    P0, point_inst = ep.object_points()
    centre = P0[point_inst == 1].mean(axis=0)
    back = float(hd.uniform(0.3, 0.5))
    height = float(hd.uniform(0.35, 0.6))
    eye = np.array([centre[0], centre[1], table_height]) + back * toward_user + np.array([0, 0, height])
    look = centre + hd.normal(0.0, 0.02, 3) * np.array([1, 1, 0.5])
    head = _HeadMotion(hd, eye, look, fwd_dev, up_dev)

    # frame times on a microsecond grid of the device clock
    dur = ep.motion_duration + 0.2 if duration_s is None else float(duration_s)
    n = int(math.floor(dur * rate_hz + 1e-9)) + 1
    if max_frames is not None:
        n = min(n, int(max_frames))
    t0_ns = int(r["misc"].integers(10_000, 5_000_000)) * 1_000_000  # device clock at the first frame
    utc0_ns = 1_700_000_000_000_000_000 + int(r["misc"].integers(0, 10**8)) * 1_000_000_000
    rel_us = np.rint(np.arange(n) / rate_hz * 1e6).astype(np.int64)
    ts_ns = t0_ns + rel_us * 1000
    t_rel = rel_us * 1e-6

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
    for lab in cams:
        (out / lab).mkdir()

    gt = _GT(out / "gt.zarr")
    N = len(point_inst)
    depth_arr, mask_arr = gt.camera_streams(cams, n, "z-depth along the camera axis")
    lut = instance_lut(ep.model, spec, scene.prompts)

    T_wd = np.zeros((n, 4, 4))
    O = np.zeros((n, N, 3))
    LM = np.zeros((n, 21, 3))
    T_wrist = np.zeros((n, 4, 4))
    proxyF = np.zeros((n, 5, 3))
    progress = np.zeros(n, np.float32)
    succ = np.zeros(n, bool)
    phase = np.zeros(n, np.int8)
    tracks = {lab: np.full((n, N, 2), np.nan) for lab in cams}
    in_img = {lab: np.zeros((n, N), bool) for lab in cams}
    vis = {lab: np.zeros((n, N), bool) for lab in cams}
    hand2d = {lab: np.full((n, 21, 2), np.nan) for lab in cams}
    exposed = {lab: np.zeros(n, np.float32) for lab in cams}  # exposure after highlight protection
    hand_in_view = np.zeros(n, bool)
    render_s = 0.0
    for k in range(n):
        ep.advance_to(t_rel[k])
        hs = ep.show_hand(t_rel[k])
        LM[k], T_wrist[k], phase[k] = hs["landmarks"], hs["T_wrist"], hs["phase"]
        proxyF[k] = ep.proxy.fingertips(ep.data)
        T_wd[k] = head.pose(float(t_rel[k]), hs["T_palm"][:3, 3])
        O[k], _ = ep.object_points()
        progress[k] = scene.progress(ep.model, ep.data)
        succ[k] = scene.success(ep.model, ep.data)
        for ci, (lab, c) in enumerate(cams.items()):
            T_wc = T_wd[k] @ c.T_device_camera
            tr = time.perf_counter()
            img, depth, seg = render_fisheye(ep.model, ep.data, T_wc, c, seg="body", oversample=oversample,
                                             region=regions.get(lab))
            render_s += time.perf_counter() - tr
            drawn = RENDER_HEADROOM * exposure[lab] * (1.0 + flicker[k, ci])
            exposed[lab][k] = highlight_limited_exposure(img, drawn, gain[lab], valid_mask=valid_masks[lab])
            img = add_sensor_noise(img, img_rng[lab], exposure=float(exposed[lab][k]), gain=gain[lab],
                                   valid_mask=valid_masks[lab])
            _imwrite(out / lab / f"{k:06d}.png", img)
            depth_arr[lab][k] = round_mantissa(depth)
            mask_arr[lab][k] = _mask_from_seg(seg, lut)
            T_cw = _inv(T_wc)
            Pc = _apply(T_cw, O[k])
            uv = c.project(Pc)
            tracks[lab][k] = uv
            in_img[lab][k], vis[lab][k] = _visibility(uv, Pc[:, 2], depth, valid_masks[lab])
            Lc = _apply(T_cw, LM[k])
            huv = c.project(Lc)
            hand2d[lab][k] = huv
            if lab.startswith("slam"):
                hand_in_view[k] |= bool(np.any(np.all(np.isfinite(huv), axis=1)))
    gt.flush()

    # ---- MPS-like outputs
    tn = r["traj"]
    ph = tn.uniform(0, 2 * np.pi, (2, 6))
    fr = tn.uniform(0.05, 0.3, (2, 6))
    T_noisy = T_wd.copy()
    for k in range(n):
        s = np.sin(2 * np.pi * fr * t_rel[k] + ph).sum(axis=0) / 2.0
        T_noisy[k, :3, 3] += TRAJ_NOISE_POS_M * s[:3] + tn.normal(0, 0.0002, 3)
        T_noisy[k, :3, :3] = _rot_axis(s[3:] + 1e-12, TRAJ_NOISE_ROT_RAD * np.linalg.norm(s[3:])) @ T_noisy[k, :3, :3]
    graph_uid = str(uuid.UUID(bytes=r["misc"].bytes(16), version=4))
    (out / "mps" / "slam").mkdir(parents=True)
    _write_trajectory_csv(out / "mps" / "slam" / "closed_loop_trajectory.csv", ts_ns, utc0_ns, T_noisy, graph_uid)

    hn = r["hand"]
    drop = hn.random(n) < HAND_DROPOUT_P
    tracked = hand_in_view & ~drop
    conf = hn.uniform(0.85, 0.999, n)
    T_dw = _inv(T_wd)
    lm_dev = np.einsum("kij,knj->kni", T_dw[:, :3, :3], LM) + T_dw[:, None, :3, 3]
    lm_dev_noisy = lm_dev + hn.normal(0.0, HAND_NOISE_M, lm_dev.shape)
    T_dev_wrist = T_dw @ T_wrist
    for k in range(n):
        T_dev_wrist[k, :3, :3] = _rot_axis(hn.normal(size=3), math.radians(2.0) * abs(hn.normal())) @ T_dev_wrist[k, :3, :3]
    T_dev_wrist[:, :3, 3] = lm_dev_noisy[:, H.WRIST_INDEX]
    palm_n = -T_dev_wrist[:, :3, 2]  # the palm faces the wrist frame's -z (hand.py)
    wrist_n = palm_n.copy()
    (out / "mps" / "hand_tracking").mkdir(parents=True)
    _write_hand_csv(out / "mps" / "hand_tracking" / "hand_tracking_results.csv", ts_ns, tracked, conf,
                    lm_dev_noisy, T_dev_wrist, palm_n, wrist_n)

    # ---- calibration, frames, metadata
    _write_json(out / "calibration.json", {
        "device": "Aria Gen 2 (simulated)",
        "device_frame": "slam-front-left (OpenCV axes)",
        "source": Path(rig.source).name,
        "cameras": {lab: c.to_dict() for lab, c in cams.items()},
        "T_device_camera": {lab: c.T_device_camera.tolist() for lab, c in cams.items()},
    })
    rows = ["frame,timestamp_ns," + ",".join(cams)]
    rows += [f"{k},{int(ts_ns[k])}," + ",".join(f"{lab}/{k:06d}.png" for lab in cams) for k in range(n)]
    (out / "frames.csv").write_text("\n".join(rows) + "\n")

    success_any = bool(ep.success_any)
    meta = {
        "format": WILD_FORMAT, "role": "in_the_wild", "task": task, "seed": int(seed),
        "prompts": list(scene.prompts), "frames": n, "rate_hz": float(rate_hz),
        "duration_s": float(t_rel[-1]), "device": "Aria Gen 2 (simulated)",
        "streams": list(cams), "success": success_any,
        "slam_rendered_for_rectification": render_for_rectification,
    }
    _write_json(out / "recording.json", meta)

    # ---- ground truth arrays
    g = gt.array
    g("timestamps_ns", ts_ns, attrs={"frame": "device clock", "units": "ns"})
    g("T_world_device", T_wd, attrs={"frame": "world <- device", "units": "m",
                                      "note": "true pose; the MPS csv has small added noise"})
    g("object_points", O, chunks=_chunks_frames(O.shape), attrs={"frame": "world", "units": "m"})
    g("point_instance", point_inst, attrs={"frame": "-", "units": "instance id (1..K = prompts)"})
    g("object_visible", np.any(np.stack([vis[l] for l in cams if l.startswith("slam")]), axis=0),
      attrs={"frame": "-", "units": "bool", "note": "visible (unoccluded) in either front SLAM camera"})
    g("hand_landmarks", LM, attrs={"frame": "world", "units": "m", "order": "Aria 21 landmarks"})
    g("fingertips", LM[:, list(H.FINGERTIP_INDICES)], attrs={"frame": "world", "units": "m",
                                                              "order": "thumb, index, middle, ring, pinky"})
    g("T_world_wrist", T_wrist, attrs={"frame": "world <- wrist (hand.py wrist frame)", "units": "m"})
    g("proxy_fingertips", proxyF, attrs={"frame": "world", "units": "m",
                                         "note": "physical fingertip spheres (stop at contacts)"})
    g("hand_tracked", tracked, attrs={"frame": "-", "units": "bool",
                                      "note": "rows of the MPS hand csv with the right hand"})
    g("progress", progress, attrs={"frame": "-", "units": "fraction"})
    g("success_frame", succ, attrs={"frame": "-", "units": "bool"})
    g("phase", phase, attrs={"frame": "-", "units": "index into attrs phases", "phases": list(ep.phases)})
    for lab in cams:
        g(f"cameras/{lab}/tracks_2d", tracks[lab], attrs={"frame": lab, "units": "px",
                                                          "note": "pixel centres at integer coords; NaN = not projectable"})
        g(f"cameras/{lab}/in_image", in_img[lab], attrs={"frame": lab, "units": "bool"})
        g(f"cameras/{lab}/visible", vis[lab], attrs={"frame": lab, "units": "bool",
                                                     "tolerance_m": VISIBILITY_TOL_M})
        g(f"cameras/{lab}/hand_2d", hand2d[lab], attrs={"frame": lab, "units": "px"})
        g(f"cameras/{lab}/exposure", exposed[lab], attrs={"frame": lab, "units": "x rendered signal",
                                                          "note": "per frame, on the render (lights dimmed by RENDER_HEADROOM): "
                                                                  "the drawn exposure x RENDER_HEADROOM x flicker, "
                                                                  "lowered by highlight protection"})
        gt.root[f"cameras/{lab}"].attrs.update(_jsonable({"calibration": cams[lab].to_dict(),
                                                          "exposure": exposure[lab], "gain": gain[lab]}))
    gt.root.attrs.update(_jsonable({
        "format": WILD_FORMAT, "task": task, "seed": int(seed), "role": "in_the_wild",
        "prompts": list(scene.prompts), "rate_hz": float(rate_hz), "frames": n,
        "prompt_point_slices": _prompt_slices(point_inst, scene.prompts),
        "success": success_any, "success_final": bool(succ[-1]), "progress_max": float(ep.progress_max),
        "table_height_m": table_height, "world_yaw_rad": world_yaw, "origin_xy_m": list(origin_xy),
        "placement": spec.placement, "toward_user_world": toward_user, "head_eye_world": eye,
        "head_look_world": look, "instance_ids": {"background": 0, "hand": HAND_INSTANCE,
                                                 **{p: i for i, p in enumerate(scene.prompts, 1)},
                                                 "distractor_base": DISTRACTOR_BASE},
        "motion": {"info": ep.motion.info, "contact_fingers": list(ep.motion.contact_fingers),
                   "duration_s": ep.motion_duration},
        "frames_note": "world = gravity-aligned (z up), random yaw; device = slam-front-left (OpenCV)",
    }))
    wall = time.perf_counter() - wall0
    return {"out_dir": str(out), "task": task, "seed": int(seed), "frames": n, "seconds": float(t_rel[-1]),
            "bytes": _dir_size(out), "success": success_any, "progress_max": float(ep.progress_max),
            "wall_s": wall, "render_s": render_s, "sim_fps": n / wall if wall > 0 else float("nan")}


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
    T_world_base: Any = None,
    table_height: float = 0.75,
    table_center_xy: tuple[float, float] = (0.55, 0.0),
    scene_yaw: float = -math.pi / 2,
    duration_s: float | None = None,
    max_frames: int | None = None,
    distractors: int | None = None,
) -> dict:
    """Simulate the in-scene demo of ``task`` in the robot base frame into ``out_dir``.

    The robot's table (height ``table_height`` in the base frame, centre ``table_center_xy``,
    task frame yawed by ``scene_yaw``: the default puts the person's side of the task, e.g. the
    drawer's front, towards the robot at the origin) is simulated in a MuJoCo world where the base
    sits at ``T_world_base`` (gravity-aligned; default identity); every output is in the base
    frame.  Two RGB-D cameras from :func:`aina_pipe.sim.cameras.make_table_rgbd_pair`.

    Layout::

        recording.json  calibration.json  frames.csv  hands2d.csv  gt.zarr/
        front_left/rgb/000000.png  front_left/depth/000000.png (uint16 mm, 0 = invalid)
        front_right/...

    ``hands2d.csv``: one row per (frame, camera): ``frame,timestamp_ns,camera,score,u_0,v_0,...,
    u_20,v_20`` — true landmark projections + N(0, 2 px) per axis, whole-hand misses (score 0, all
    NaN) and single-keypoint misses (NaN), keypoints outside the image NaN.
    """
    from aina_pipe.sim.cameras import make_table_rgbd_pair

    wall0 = time.perf_counter()
    out = _prepare_out(out_dir)
    r, ep, T_wb = _scene_episode(task, seed, T_world_base=T_world_base, table_height=table_height,
                                 table_center_xy=table_center_xy, scene_yaw=scene_yaw, distractors=distractors)
    scene, spec = ep.scene, ep.spec
    T_bw = _inv(T_wb)
    cams = make_table_rgbd_pair((table_center_xy[0], table_center_xy[1], table_height))
    cams = {c.name: c for c in cams}

    dur = ep.motion_duration + 0.2 if duration_s is None else float(duration_s)
    n = int(math.floor(dur * rate_hz + 1e-9)) + 1
    if max_frames is not None:
        n = min(n, int(max_frames))
    t0_ns = int(r["misc"].integers(10_000, 5_000_000)) * 1_000_000
    rel_us = np.rint(np.arange(n) / rate_hz * 1e6).astype(np.int64)
    ts_ns = t0_ns + rel_us * 1000
    t_rel = rel_us * 1e-6

    for lab in cams:
        (out / lab / "rgb").mkdir(parents=True)
        (out / lab / "depth").mkdir(parents=True)
    gt = _GT(out / "gt.zarr")
    _, point_inst = ep.object_points()
    N = len(point_inst)
    depth_arr, mask_arr = gt.camera_streams(cams, n, "true z-depth")
    lut = instance_lut(ep.model, spec, scene.prompts)
    O = np.zeros((n, N, 3))
    LM = np.zeros((n, 21, 3))
    T_wrist = np.zeros((n, 4, 4))
    proxyF = np.zeros((n, 5, 3))
    progress = np.zeros(n, np.float32)
    succ = np.zeros(n, bool)
    phase = np.zeros(n, np.int8)
    tracks = {lab: np.full((n, N, 2), np.nan) for lab in cams}
    in_img = {lab: np.zeros((n, N), bool) for lab in cams}
    vis = {lab: np.zeros((n, N), bool) for lab in cams}
    hand2d = {lab: np.full((n, 21, 2), np.nan) for lab in cams}
    cam_rng = r["cam"]
    render_s = 0.0
    for k in range(n):
        ep.advance_to(t_rel[k])
        hs = ep.show_hand(t_rel[k])
        LM[k] = _apply(T_bw, hs["landmarks"])
        T_wrist[k] = T_bw @ hs["T_wrist"]
        phase[k] = hs["phase"]
        proxyF[k] = _apply(T_bw, ep.proxy.fingertips(ep.data))
        Pw, _ = ep.object_points()
        O[k] = _apply(T_bw, Pw)
        progress[k] = scene.progress(ep.model, ep.data)
        succ[k] = scene.success(ep.model, ep.data)
        for lab, c in cams.items():
            tr = time.perf_counter()
            fr = c.render(ep.model, ep.data, cam_rng, T_world_base=T_wb, seg="body")
            render_s += time.perf_counter() - tr
            _imwrite(out / lab / "rgb" / f"{k:06d}.png", fr.rgb)
            mm = np.clip(np.rint(fr.depth * 1000.0), 0, 65535).astype(np.uint16)
            _imwrite(out / lab / "depth" / f"{k:06d}.png", mm)
            depth_arr[lab][k] = round_mantissa(fr.depth_true)
            mask_arr[lab][k] = _mask_from_seg(fr.seg, lut)
            T_cb = _inv(c.T_base_camera)
            Pc = _apply(T_cb, O[k])
            uv = _project_pinhole(c.K, Pc)
            tracks[lab][k] = uv
            in_img[lab][k], vis[lab][k] = _visibility(uv, Pc[:, 2], fr.depth_true, None)
            hand2d[lab][k] = _project_pinhole(c.K, _apply(T_cb, LM[k]))
    gt.flush()

    # ---- simulated 2D hand detector
    det = r["det"]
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

    _write_json(out / "calibration.json", {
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
    success_any = bool(ep.success_any)
    _write_json(out / "recording.json", {
        "format": SCENE_FORMAT, "role": "in_scene", "task": task, "seed": int(seed),
        "prompts": list(scene.prompts), "frames": n, "rate_hz": float(rate_hz),
        "duration_s": float(t_rel[-1]), "cameras": list(cams), "success": success_any,
    })

    g = gt.array
    g("timestamps_ns", ts_ns, attrs={"frame": "device clock", "units": "ns"})
    g("object_points", O, chunks=_chunks_frames(O.shape), attrs={"frame": "robot_base", "units": "m"})
    g("point_instance", point_inst, attrs={"frame": "-", "units": "instance id (1..K = prompts)"})
    g("object_visible", np.any(np.stack([vis[l] for l in cams]), axis=0),
      attrs={"frame": "-", "units": "bool", "note": "visible (unoccluded) in either RGB-D camera"})
    g("hand_landmarks", LM, attrs={"frame": "robot_base", "units": "m", "order": "Aria 21 landmarks"})
    g("fingertips", LM[:, list(H.FINGERTIP_INDICES)], attrs={"frame": "robot_base", "units": "m",
                                                              "order": "thumb, index, middle, ring, pinky"})
    g("T_base_wrist", T_wrist, attrs={"frame": "robot_base <- wrist (hand.py wrist frame)", "units": "m"})
    g("proxy_fingertips", proxyF, attrs={"frame": "robot_base", "units": "m",
                                         "note": "physical fingertip spheres (stop at contacts)"})
    g("progress", progress, attrs={"frame": "-", "units": "fraction"})
    g("success_frame", succ, attrs={"frame": "-", "units": "bool"})
    g("phase", phase, attrs={"frame": "-", "units": "index into attrs phases", "phases": list(ep.phases)})
    for lab, c in cams.items():
        g(f"cameras/{lab}/tracks_2d", tracks[lab], attrs={"frame": lab, "units": "px"})
        g(f"cameras/{lab}/in_image", in_img[lab], attrs={"frame": lab, "units": "bool"})
        g(f"cameras/{lab}/visible", vis[lab], attrs={"frame": lab, "units": "bool", "tolerance_m": VISIBILITY_TOL_M})
        g(f"cameras/{lab}/hand_2d", hand2d[lab], attrs={"frame": lab, "units": "px", "note": "true projections"})
        gt.root[f"cameras/{lab}"].attrs.update(_jsonable({"K": c.K, "T_base_camera": c.T_base_camera,
                                                          "width": c.width, "height": c.height}))
    gt.root.attrs.update(_jsonable({
        "format": SCENE_FORMAT, "task": task, "seed": int(seed), "role": "in_scene",
        "prompts": list(scene.prompts), "rate_hz": float(rate_hz), "frames": n,
        "prompt_point_slices": _prompt_slices(point_inst, scene.prompts),
        "success": success_any, "success_final": bool(succ[-1]), "progress_max": float(ep.progress_max),
        "table_height_m": float(table_height), "table_center_xy_m": list(table_center_xy),
        "scene_yaw_rad": float(scene_yaw), "T_world_base": T_wb, "placement": spec.placement,
        "instance_ids": {"background": 0, "hand": HAND_INSTANCE,
                         **{p: i for i, p in enumerate(scene.prompts, 1)}, "distractor_base": DISTRACTOR_BASE},
        "motion": {"info": ep.motion.info, "contact_fingers": list(ep.motion.contact_fingers),
                   "duration_s": ep.motion_duration},
        "frames_note": "all 3D arrays in the robot base frame; placement is in the MuJoCo world (T_world_base)",
    }))
    wall = time.perf_counter() - wall0
    return {"out_dir": str(out), "task": task, "seed": int(seed), "frames": n, "seconds": float(t_rel[-1]),
            "bytes": _dir_size(out), "success": success_any, "progress_max": float(ep.progress_max),
            "wall_s": wall, "render_s": render_s, "sim_fps": n / wall if wall > 0 else float("nan")}
