"""The physical episode of a simulated demo (scene + hand motion + physics), shared by both
recordings and by :func:`demo_outcome`: the task scene built with the recording's placement, the
visible hand added, the scene settled for :data:`SETTLE_S`, the task's ``interaction_targets``
fed to the motion planner (:func:`aina_pipe.sim.motion.plan_task`) and the physics stepped at the
scene's timestep with the hand proxy's targets interpolated from the planned motion (fingertips
linearly, palm rotation by slerp), so object motion comes only from contacts. Task progress and
success are sampled every :data:`PROGRESS_EVERY` physics steps. Random streams come from
``SeedSequence(seed, spawn_key=(crc32(task), crc32(role)))``, one per purpose."""
from __future__ import annotations

import math
import zlib
from typing import Sequence

import numpy as np

from aina_pipe.sim import hand as H
from aina_pipe.sim.transforms import transform_points
from aina_pipe.sim.visible_hand import VisibleHand, add_visible_hand
from aina_pipe.world.layout import SceneLayout

SETTLE_S = 0.3
PROGRESS_EVERY = 5
PLAN_RATE_HZ = 50.0


def episode_streams(seed: int, task: str, role: str, names: Sequence[str]) -> dict[str, np.random.Generator]:
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(zlib.crc32(task.encode()), zlib.crc32(role.encode())))
    return {n: np.random.default_rng(s) for n, s in zip(names, ss.spawn(len(names)))}



class Episode:
    """Scene, hand motion and physics of one demo; :meth:`advance_to` steps to a time."""

    def __init__(self, task: str, spec, scene, rng_motion: np.random.Generator, toward_user: np.ndarray):
        import mujoco

        from aina_pipe.sim import motion as M
        from aina_pipe.sim.scenes import HandProxy

        self.mj = mujoco
        self.task, self.spec, self.scene = task, spec, scene
        self.toward_user = np.asarray(toward_user, float)  # where the person stands, from the target (world)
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


def wild_episode(task: str, seed: int, distractors: int | None = None):
    """Random streams, scene and episode of an in-the-wild demo: random support height, world yaw
    and origin; the person stands on the task frame's -y side (where the hand parks and the
    drawer opens) at a random azimuth."""
    from aina_pipe.sim.scenes import get_scene

    r = episode_streams(seed, task, "wild", ["scene", "layout", "head", "motion", "traj", "hand", "img_l", "img_r",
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
    ep = Episode(task, spec, scene, r["motion"], toward_user)
    layout = {"table_height": table_height, "world_yaw": world_yaw, "origin_xy": origin_xy,
              "toward_user": toward_user}
    return r, ep, layout


def scene_episode(task: str, seed: int, *, layout: SceneLayout = SceneLayout(), T_world_base=None,
                   distractors: int | None = None):
    """Random streams, scene and episode of an in-scene demo in ``layout``; the base sits at
    ``T_world_base`` (default ``layout.T_world_base``)."""
    from aina_pipe.sim.scenes import get_scene

    r = episode_streams(seed, task, "scene", ["scene", "layout", "motion", "cam", "det", "misc"])
    T_wb = layout.T_world_base if T_world_base is None else np.asarray(T_world_base, float)
    if T_wb.shape != (4, 4) or not np.allclose(T_wb[:3, 2], [0, 0, 1], atol=1e-6):
        raise ValueError("T_world_base must be a gravity-aligned 4x4 pose (its z axis = world z)")
    base_yaw = math.atan2(T_wb[1, 0], T_wb[0, 0])
    scene = get_scene(task)
    c_world = transform_points(T_wb, np.array(layout.table_center_base))
    n_distr = int(r["layout"].integers(0, 3)) if distractors is None else int(distractors)
    spec = scene.build(r["scene"], table_height=float(c_world[2]), origin_xy=(float(c_world[0]), float(c_world[1])),
                       yaw=base_yaw + layout.scene_yaw, distractors=n_distr, frame="world")
    toward_user = T_wb[:3, :3] @ np.array([-1.0, 0.0, 0.0])
    return r, Episode(task, spec, scene, r["motion"], toward_user), T_wb


def demo_outcome(task: str, seed: int, kind: str = "sim_wild", **kwargs) -> dict:
    """Physics only (no cameras) of the demo a ``sim_wild`` / ``sim_scene`` recording of ``task``
    with ``seed`` would contain: ``success`` (at any time), ``success_final``, ``progress_max``.
    The same scene, hand motion and contacts as the recording, ~20x faster than simulating it."""
    if kind == "sim_wild":
        _, ep, _ = wild_episode(task, seed, kwargs.get("distractors"))
    elif kind == "sim_scene":
        _, ep, _ = scene_episode(task, seed, **kwargs)
    else:
        raise ValueError(f"unknown simulated recording kind {kind!r}")
    ep.advance_to(ep.motion_duration + 0.2)
    m, d = ep.model, ep.data
    return {"success": bool(ep.success_any), "success_final": bool(ep.scene.success(m, d)),
            "progress_max": float(ep.progress_max)}
