"""The in-scene RGB-D pair's colour images of a robot execution, re-rendered from its recorded states.

A rollout keeps MuJoCo's whole ``qpos`` at the start of every control step (the replay stage's
``rollout_qpos``); the scene of (task, seed, RolloutConfig) is rebuilt exactly as the rollout built
it (:class:`~aina_pipe.evaluation.rollout.RobotScene`, the episode's seeded streams), each state is
set and the two cameras of :func:`~aina_pipe.sim.cameras.make_table_rgbd_pair` (front_left,
front_right: the in-scene recordings' cameras, extrinsics in the robot base frame) render it, with
their sensor noise, at ``width`` x ``height`` px (the intrinsics scaled from 640 x 480).
Rendering is headless through EGL, as :mod:`aina_pipe.evaluation.video`'s.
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
    """{camera: (T, height, width, 3) uint8} of the execution whose states are ``qpos`` (T, nq)."""
    import mujoco

    from aina_pipe.evaluation.rollout import RobotScene, episode_rngs
    from aina_pipe.sim.cameras import make_table_rgbd_pair

    rngs = episode_rngs(task, seed)
    sim = RobotScene(task, rngs["scene"], config, start_rng=rngs["start"])
    m, d = sim.model, sim.data
    if qpos.shape[1:] != (m.nq,):
        raise ValueError(f"task {task} seed {seed}: recorded states have {qpos.shape[1:]} coordinates, "
                         f"the rebuilt scene {m.nq}")
    cams = [_scaled(c, width, height) for c in
            make_table_rgbd_pair((*config.table_center_xy, config.table_height_m))]
    frames = {c.name: np.zeros((len(qpos), height, width, 3), np.uint8) for c in cams}
    noise = np.random.default_rng(seed)
    for t, state in enumerate(qpos):
        d.qpos[:] = state
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        for c in cams:
            frames[c.name][t] = c.render(m, d, noise, T_world_base=sim.T_world_base).rgb
    return frames


def _scaled(cam, width: int, height: int):
    """``cam`` at another image size, its intrinsics scaled with it."""
    if (width, height) == (cam.width, cam.height):
        return cam
    K, sx, sy = cam.K.copy(), width / cam.width, height / cam.height
    K[0, 0], K[1, 1] = K[0, 0] * sx, K[1, 1] * sy
    K[0, 2], K[1, 2] = (K[0, 2] + 0.5) * sx - 0.5, (K[1, 2] + 0.5) * sy - 0.5  # pixel centres at integers
    return replace(cam, width=int(width), height=int(height), K=K)
