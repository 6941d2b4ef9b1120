"""The in-scene RGB-D pair's colour images of a robot execution, re-rendered from its recorded states.

A rollout keeps MuJoCo's whole ``qpos`` at the start of every control step (the replay stage's
``rollout_qpos``); the scene of (task, seed, RolloutConfig) is rebuilt exactly as the rollout built
it (:class:`~aina_pipe.evaluation.rollout.RobotScene`, the episode's seeded streams), each state is
set and the two cameras of :func:`~aina_pipe.sim.rgbd_camera.make_table_rgbd_pair` (front_left,
front_right: the in-scene recordings' cameras, extrinsics in the robot base frame) render it, with
their sensor noise, at ``width`` x ``height`` px (the intrinsics scaled from 640 x 480).
Rendering is headless through EGL, as :mod:`aina_pipe.evaluation.video`'s, and takes the colour
pass alone: :class:`~aina_pipe.sim.rgbd_camera.RGBDCamera` also renders the id/depth pass, twice the
time, and an RGB-only method there would change the key of every simulation cached.
"""
from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

CAMERAS = ("front_left", "front_right")


def rollout_config(config: dict):
    """The RolloutConfig from its JSON form (lists back to the nested tuples it holds)."""
    from aina_pipe.evaluation.rollout import RolloutConfig

    def frozen(v):
        return tuple(frozen(x) for x in v) if isinstance(v, list) else v

    return RolloutConfig(**{k: frozen(v) for k, v in config.items()})


def render_execution(task: str, seed: int, config, qpos: np.ndarray, *, width: int, height: int) -> dict:
    """{camera: (T, height, width, 3) uint8} of the execution whose states are ``qpos`` (T, nq); the
    rebuilt scene's GL context is freed on return (one per model: they would pile up)."""
    from aina_pipe.sim.cameras import renderers_freed

    with renderers_freed():
        return _render(task, seed, config, qpos, width, height)


def _render(task: str, seed: int, config, qpos: np.ndarray, width: int, height: int) -> dict:
    import mujoco

    from aina_pipe.evaluation.rollout import RobotScene, episode_rngs
    from aina_pipe.sim.rgbd_camera import make_table_rgbd_pair

    rngs = episode_rngs(task, seed)
    sim = RobotScene(task, rngs["scene"], config, start_rng=rngs["start"])
    m, d = sim.model, sim.data
    if qpos.shape[1:] != (m.nq,):
        raise ValueError(f"task {task} seed {seed}: recorded states have {qpos.shape[1:]} coordinates, "
                         f"the rebuilt scene {m.nq}")
    cams = [_scaled(c, width, height) for c in
            make_table_rgbd_pair(config.layout.table_center_base)]
    frames = {c.name: np.zeros((len(qpos), height, width, 3), np.uint8) for c in cams}
    noise = np.random.default_rng(seed)
    for t, state in enumerate(qpos):
        d.qpos[:] = state
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        for c in cams:
            frames[c.name][t] = _colour(c, m, d, noise, sim.T_world_base)
    return frames


def _colour(cam, model, data, rng, T_world_base) -> np.ndarray:
    """``cam.render(...).rgb`` without the id/depth pass: (H, W, 3) uint8, sensor noise included."""
    import mujoco

    from aina_pipe.sim import cameras as C
    from aina_pipe.sim.sensor_noise import add_sensor_noise

    T = np.asarray(T_world_base, float) @ cam.T_base_camera
    rgb = np.empty((cam.height, cam.width, 3), np.uint8)
    with C._RENDER_LOCK:
        r = C._renderer(model, cam.width, cam.height)
        r.gl.make_current()
        mujoco.mjv_updateScene(model, data, C._default_scene_option(), None, r.camera, mujoco.mjtCatBit.mjCAT_ALL,
                               r.scene)
        C._set_gl_camera(r.scene, model, T, cam.K, cam.width, cam.height)
        mujoco.mjr_render(r.rect, r.scene, r.ctx)
        mujoco.mjr_readPixels(rgb, None, r.rect, r.ctx)
    return add_sensor_noise(np.ascontiguousarray(rgb[::-1]), rng, vignetting=0.1) if cam.rgb_noise else rgb[::-1]


def _scaled(cam, width: int, height: int):
    """``cam`` at another image size, its intrinsics scaled with it."""
    if (width, height) == (cam.width, cam.height):
        return cam
    K, sx, sy = cam.K.copy(), width / cam.width, height / cam.height
    K[0, 0], K[1, 1] = K[0, 0] * sx, K[1, 1] * sy
    K[0, 2], K[1, 2] = (K[0, 2] + 0.5) * sx - 0.5, (K[1, 2] + 0.5) * sy - 0.5  # pixel centres at integers
    return replace(cam, width=int(width), height=int(height), K=K)
