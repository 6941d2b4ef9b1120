"""Looking at rollouts: mp4 videos (MuJoCo offscreen rendering) and Rerun logging.

Rendering is headless through EGL: ``MUJOCO_GL`` and ``PYOPENGL_PLATFORM`` are set to ``egl``
(unless already set) before MuJoCo is first imported, which is why this module sets them at
import.  Shadows are off (robot.md: ~45-60 against ~10 frames/s on llvmpipe).  Videos are written with OpenCV's
``VideoWriter`` and the ``mp4v`` (MPEG-4 part 2) codec, which works without an H.264 encoder.

Overlays drawn into each video frame (small spheres, not part of the physics): the fingertip
targets given to the IK (green) and the IK's own solution (blue); the robot's real fingertips
are its red tip sites (drawn too).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

from aina_pipe.evaluation.rollout import Policy, RolloutConfig, RolloutResult, run_episode  # noqa: E402

TARGET_RGBA = (0.1, 0.9, 0.2, 0.8)
IK_RGBA = (0.2, 0.4, 1.0, 0.8)


class _Recorder:
    """``on_step`` callback rendering one frame per control step into an mp4 writer."""

    def __init__(self, path: Path, width: int, height: int, fps: float, camera: dict):
        import cv2
        import mujoco

        self.mj, self.cv2 = mujoco, cv2
        self.width, self.height = width, height
        self.writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
        if not self.writer.isOpened():
            raise OSError(f"{path}: OpenCV could not open an mp4v VideoWriter")
        self.camera_args = camera
        self.renderer = None
        self.frames = 0

    def _camera(self, sim):
        cam = self.mj.MjvCamera()
        cam.type = self.mj.mjtCamera.mjCAMERA_FREE
        cx, cy, cz = sim.config.layout.table_center_base
        look = self.camera_args.get("lookat", (cx * 0.9, cy, cz + 0.1))
        cam.lookat[:] = (sim.T_world_base @ np.array([*look, 1.0]))[:3]
        cam.distance = self.camera_args.get("distance", 1.3)
        cam.azimuth = self.camera_args.get("azimuth", 25.0)
        cam.elevation = self.camera_args.get("elevation", -45.0)
        return cam

    def __call__(self, sim, step: int, row: dict) -> None:
        mj = self.mj
        if self.renderer is None:
            self.renderer = mj.Renderer(sim.model, self.height, self.width)
            self.cam = self._camera(sim)
            self.option = mj.MjvOption()
            self.option.sitegroup[4] = 1  # the fingertip sites
        r = self.renderer
        r.update_scene(sim.data, camera=self.cam, scene_option=self.option)
        r.scene.flags[mj.mjtRndFlag.mjRND_SHADOW] = False
        for pts, rgba in ((row["targets"], TARGET_RGBA), (row["ik_fingertips"], IK_RGBA)):
            for p in pts:
                _add_sphere(mj, r.scene, sim.T_world_base[:3, :3] @ p + sim.T_world_base[:3, 3], 0.006, rgba)
        frame = r.render()
        self.writer.write(self.cv2.cvtColor(frame, self.cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
        self.writer.release()


def _add_sphere(mj, scene, pos, radius: float, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0], float), np.asarray(pos, float),
                    np.eye(3).ravel(), np.asarray(rgba, np.float32))
    scene.ngeom += 1


def record_rollout_video(task: str, policy: Policy, seed: int, path: Path, config: RolloutConfig | None = None, *,
                         placement: dict | None = None, width: int = 640, height: int = 480,
                         camera: dict | None = None) -> RolloutResult:
    """Run one episode (as :func:`~aina_pipe.evaluation.rollout.run_episode`) and write an mp4 of
    it to ``path``, one frame per control step at the control rate.  ``camera``: ``lookat``
    (3,) base frame (m; default above the table between the base and the table centre),
    ``distance`` (m), ``azimuth``/``elevation`` (deg) of a free camera."""
    cfg = config or RolloutConfig()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = _Recorder(path, width, height, cfg.control_hz, camera or {})

    try:
        return run_episode(task, policy, seed, cfg, placement=placement, on_step=rec)
    finally:
        rec.close()


def write_videos(task: str, policy_factory, seeds, out_dir: Path, config: RolloutConfig | None = None,
                 **kwargs) -> list[dict]:
    """One mp4 per seed (``<out_dir>/<task>_seed<seed>.mp4``) with a fresh policy from
    ``policy_factory(seed)``; returns each episode's summary with its ``video`` path."""
    out = []
    for seed in seeds:
        p = Path(out_dir) / f"{task}_seed{seed}.mp4"
        r = record_rollout_video(task, policy_factory(seed), seed, p, config, **kwargs)
        out.append({**r.summary(), "video": str(p)})
    return out


def log_rollout_rerun(rec, result: RolloutResult, prefix: str = "rollout", *, plans_every: int = 1) -> None:
    """Log ``result`` to the Rerun RecordingStream ``rec`` on a ``step`` timeline (and ``time``
    in s), base frame, m: the observed object points, the predicted (policy) and executed
    (IK-target) fingertips, the achieved fingertips, each policy call's full predicted
    trajectory (every ``plans_every``-th call) as line strips, and scalars (task progress,
    worst IK residual, worst tracking error)."""
    import rerun as rr

    colors = {"predicted": (40, 200, 60), "targets": (250, 200, 40), "achieved": (230, 40, 40)}
    rec.log(f"{prefix}/info", rr.TextDocument(
        f"task {result.task} seed {result.seed}: success {result.success} ({result.reason}) {result.detail}"),
        static=True)
    plan_at = {int(s): k for k, s in enumerate(result.plan_steps)}
    tracking = np.linalg.norm(result.achieved - result.targets, axis=-1).max(axis=1) if result.n_steps else []
    for s in range(result.n_steps):
        rec.set_time("step", sequence=s)
        rec.set_time("time", duration=float(result.t[s]))
        rec.log(f"{prefix}/object_points", rr.Points3D(result.object_points[s], radii=0.002,
                                                       class_ids=result.point_prompt))
        for name, color in colors.items():
            rec.log(f"{prefix}/fingertips/{name}", rr.Points3D(getattr(result, name)[s], radii=0.006, colors=color))
        k = plan_at.get(s)
        if k is not None and k % plans_every == 0:
            strips = np.transpose(result.plans[k], (1, 0, 2))  # one strip per fingertip
            rec.log(f"{prefix}/plan", rr.LineStrips3D(strips, colors=colors["predicted"], radii=0.001))
        rec.log(f"{prefix}/progress", rr.Scalars(float(result.progress[s])))
        rec.log(f"{prefix}/ik_residual_worst_m", rr.Scalars(float(result.ik_residual[s].max())))
        rec.log(f"{prefix}/tracking_error_worst_m", rr.Scalars(float(tracking[s])))
