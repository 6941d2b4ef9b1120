"""Closed-loop rollouts of a fingertip policy on the Kinova Gen3 + Ability Hand in MuJoCo.

Layout: the in-scene recordings' (``config.layout``, :class:`~aina_pipe.world.layout.SceneLayout`,
pipeline.yaml's `layout:` block): the robot base ``layout.base_height`` up in the MuJoCo world, the
table and the task frame where the layout puts them in the base frame.  Every array a rollout
records or hands to the policy is in the **robot base frame**, metres; joint vectors are q13 (``ACTUATED_JOINTS`` order), radians.

One episode (:func:`run_episode`):

1. the task scene is built with a placement drawn from the task's ranges by the episode's seed
   (or a given one), the robot is spliced in and the scene's human hand proxy is moved far
   behind the robot (it cannot touch the robot anyway: their collision bits never meet);
2. the robot starts at :func:`~aina_pipe.robot.workspace.start_configuration` (pre-grasp hand
   30 cm above the table centre; ``start="above_table"``) or, with ``start="demo"``, where a
   demo's hand was 1 s before its first contact relative to the object: one of
   ``start_offsets`` (fingertips relative to the anchor prompt's surface centroid, drawn in a
   seeded order from the episode's ``start`` stream, the first the IK reaches), since a
   policy trained on demos that approach from the person's side has never seen its hand start
   above the object; the scene settles for ``settle_s`` with the joints held;
3. every control step (``control_hz``, 10 Hz): observe ``n_points`` object points — with
   ``obs="perception"`` through the in-scene RGB-D pair rendered each step and the dataset's
   segment / track / lift code (:mod:`aina_pipe.evaluation.perception`; points without a 3D
   position yet are masked out), otherwise the same
   physical points every step, at their true positions plus fresh N(0, ``obs_noise_m``) noise per
   coordinate, all marked visible — chosen at the start by ``obs``: ``"oracle"`` the
   surface points the in-scene RGB-D pair (:func:`~aina_pipe.sim.rgbd_camera.make_table_rgbd_pair`,
   the cameras of the in-scene demo) sees unoccluded in its images after the settle, split
   evenly over the cameras and each camera's prompts, as the track stage splits the in-scene
   demo's query points (the training clouds are those visible sides: on the toaster their
   centroid sits 4 cm off the whole surface's); ``"oracle_surface"`` points drawn over the whole
   surface of each prompt, hidden sides included; and
   the fingertips by forward kinematics of the measured joints; keep the last ``obs_frames``
   frames (padded with the first); call the policy when due; pick this step's fingertip targets
   by receding horizon (execute predictions 0..k-1 of a call over the next k steps, then call
   again) or temporal ensembling (every step; the predictions of the calls still covering
   this step averaged with weights ``exp(-ensemble_decay * i)``, i = 0 for the oldest call, as
   ACT / Point-Policy do); apply the grasp heuristic; velocity-limited fingertip IK from the
   measured joints; the IK solution is the position actuators' set-point for 1 / control_hz s
   of physics; task progress and success are sampled every ``check_every`` physics steps.

An episode ends on success (with ``stop_on_success``), at the horizon, or as a failure with a
reason: the policy raised, returned a wrong shape or non-finite values, the IK raised, the
targets stayed out of reach (worst fingertip residual above ``unreachable_m`` for
``unreachable_s``), the physics became unstable, or perception found no object for a prompt.  None of these raises.  Success is the
scene's ``success()`` at any sampled instant (registry semantics: toaster lever >= 80 % of its
travel; drawer >= 75 % open and at rest; toy in the bowl and at rest); ``success_final`` is its
value at the end.  Everything random comes from ``SeedSequence((seed, crc32(task), 0xE7A1))``,
so an episode is a deterministic function of (task, seed, config) for a deterministic policy.

A policy is any callable ``policy(obs_objects (To, N, 3), obs_mask (N,), obs_fingertips
(To, 5, 3)) -> (Tp, 5, 3)``.  If it also has ``reset(start: EpisodeStart)`` that is called
before the episode's first step (stateful policies such as the scripted replay use it).
"""

from __future__ import annotations

import time
import zlib
from collections import deque
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from typing import Callable, Protocol

import numpy as np

from aina_pipe.params.augment import AugmentParams as _AUG  # the training windows' shape
from aina_pipe.params.rollout import GRASP_CLOSURES, OBSERVATIONS, RolloutParams
from aina_pipe.sim.cameras import renderers_freed
from aina_pipe.world.layout import SceneLayout


EVAL_STREAM = 0xE7A1  # separates evaluation seeds from the recordings' seed streams
STARTS = ("above_table", "demo")
VISIBLE_CANDIDATES = 8  # oracle: surface points sampled per observed point, before the visibility test
VISIBLE_TOL_M = 0.006   # a ray from the camera must hit within this of the point for it to count as seen

# failure / end reasons
SUCCESS, HORIZON = "success", "horizon"
POLICY_ERROR, BAD_SHAPE, NAN_PREDICTION = "policy_error", "bad_prediction_shape", "nan_prediction"
IK_ERROR, IK_UNREACHABLE, PHYSICS_UNSTABLE = "ik_error", "ik_unreachable", "physics_unstable"
PERCEPTION_ERROR = "perception_error"


_STAGE = RolloutParams  # the rollout settings the evaluate / replay stages expose: their defaults live there


@dataclass(frozen=True)
class RolloutConfig:
    """Knobs of one rollout (lengths m, times s, angles rad; see the module docstring).

    ``execution``: ``"receding"`` (execute ``execute_steps`` predictions per policy call) or
    ``"ensemble"`` (temporal ensembling, a call every step).  ``grasp_*``: the AINA grasp
    heuristic (:func:`~aina_pipe.robot.grasp.apply_grasp_heuristic`; ``grasp_heuristic=False``
    turns it off; ``grasp_on_touch``: a pair engages only while its thumb or finger touches
    something, :meth:`RobotScene.fingertips_touching`).  ``grasp_closure="object"`` with a
    ``grasp_prompt`` (a pick and place: the prompt picked, the toy) closes the hand on that prompt's observed points instead
    (:class:`~aina_pipe.robot.closure.ObjectClosure` with the ``closure_*`` lengths); ``"threshold"``
    or no ``grasp_prompt``: the heuristic.  ``park_offset_m``: where the human hand proxy waits, relative to the base.
    ``ik_weighting``: ``"uniform"`` (every fingertip's IK position cost 1) or ``"contact"``
    (:func:`contact_weights` each step, from the step's predicted fingertips, before the grasp
    heuristic, and the observed object points: the fingers within ``ik_contact_radius_m`` of the
    object weigh 1 and the rest ``far_weight``; the thumb counts as a contact finger only with
    ``contact_thumb``).  ``hand_orientation_cost`` > 0: the IK also pulls the hand base towards
    ``hand_orientation`` (3x3 nested tuple, base frame; e.g. the in-scene demo's retargeted hand at
    its press) with that cost per rad (:meth:`~aina_pipe.robot.ik.FingertipIK.set_hand_orientation`).
    ``hand_orientation_reference`` ((M, 3) nested tuple, base frame m: the anchor prompt's points
    where ``hand_orientation`` was taken, e.g. the in-scene demo's first cloud): the prior is then
    turned about gravity by the yaw that registers these points onto the first observed anchor
    points (:func:`~aina_pipe.geometry.align.register_yaw_xy`, ±60°) — the object's turn since the demo.
    ``start_prompt``: the prompt whose surface centroid ``start_offsets`` are relative to (None:
    ``anchor_prompt``; the toy's demos start relative to the toy they pick, not the bowl).
    """

    horizon_s: float = _STAGE.horizon_s
    control_hz: float = 10.0
    obs: str = "oracle"  # the fast observation; the evaluate / replay stages pass theirs
    n_points: int = _AUG.num_points  # the evaluate stage sets these two from the policy
    obs_noise_m: float = _STAGE.obs_noise_m
    obs_frames: int = _AUG.obs_frames
    execution: str = _STAGE.execution
    execute_steps: int = _STAGE.execute_steps
    ensemble_decay: float = 0.01
    grasp_heuristic: bool = _STAGE.grasp_heuristic
    grasp_threshold_m: float = _STAGE.grasp_threshold_m
    grasp_gain: float = 0.3
    grasp_on_touch: bool = _STAGE.grasp_on_touch
    grasp_closure: str = _STAGE.grasp_closure
    grasp_prompt: int | None = None
    closure_reach_m: float = _STAGE.closure_reach_m
    closure_squeeze_m: float = _STAGE.closure_squeeze_m
    closure_release_m: float = _STAGE.closure_release_m
    grip_centring_m: float = _STAGE.grip_centring_m
    push_m: float = _STAGE.push_m
    push_radius_m: float = _STAGE.push_radius_m
    push_window_s: float = 0.5
    unreachable_m: float = 0.08
    unreachable_s: float = 2.0
    stop_on_success: bool = True
    settle_s: float = 0.3
    check_every: int = 5
    distractors: int = 0
    layout: SceneLayout = SceneLayout()
    start_clearance_m: float = 0.30
    start: str = "above_table"  # needs no training episodes; the stages pass theirs ("demo" + start_offsets)
    start_offsets: tuple | None = None
    start_max_residual_m: float = 0.015
    park_offset_m: tuple[float, float, float] = (-2.0, 0.0, 0.5)
    ik_weighting: str = "uniform"
    hand_orientation_cost: float = 0.0  # off: > 0 needs hand_orientation, which the stages derive and pass
    hand_orientation: tuple | None = None
    hand_orientation_reference: tuple | None = None
    anchor_prompt: int = 0
    start_prompt: int | None = None
    ik_contact_radius_m: float = 0.04
    far_weight: float = 0.05
    contact_thumb: bool = False
    perception_reference: tuple | None = None
    perception: dict | None = None  # obs=perception: {segment, track, unproject: params}; None = their defaults
    perception_stride_px: int = _STAGE.perception_stride_px

    def __post_init__(self):
        object.__setattr__(self, "layout", SceneLayout.of(self.layout))  # its dict form (asdict, JSON) too
        if self.obs not in OBSERVATIONS:
            raise ValueError(f"obs must be one of {OBSERVATIONS}, got {self.obs!r}")
        if self.grasp_closure not in GRASP_CLOSURES:
            raise ValueError(f"grasp_closure must be one of {GRASP_CLOSURES}, got {self.grasp_closure!r}")
        if self.execution not in ("receding", "ensemble"):
            raise ValueError(f"execution must be 'receding' or 'ensemble', got {self.execution!r}")
        if self.start not in STARTS:
            raise ValueError(f"start must be one of {STARTS}, got {self.start!r}")
        if self.start == "demo" and (self.start_offsets is None or np.ndim(self.start_offsets) != 3
                                     or np.shape(self.start_offsets)[1:] != (5, 3)):
            raise ValueError("start='demo' needs start_offsets: (K, 5, 3) fingertips relative to the anchor object's "
                             f"centroid, got shape {None if self.start_offsets is None else np.shape(self.start_offsets)}")
        if self.ik_weighting not in ("uniform", "contact"):
            raise ValueError(f"ik_weighting must be 'uniform' or 'contact', got {self.ik_weighting!r}")
        if self.hand_orientation_cost < 0 or (self.hand_orientation_cost > 0 and self.hand_orientation is None):
            raise ValueError("hand_orientation_cost must be >= 0, and > 0 needs hand_orientation (3x3, base frame)")
        if self.hand_orientation_reference is not None and np.shape(self.hand_orientation_reference)[1:] != (3,):
            raise ValueError(f"hand_orientation_reference must be (M, 3) points, got shape "
                             f"{np.shape(self.hand_orientation_reference)}")
        if not (self.ik_contact_radius_m > 0 and 0 < self.far_weight <= 1):
            raise ValueError(f"ik_contact_radius_m must be > 0 and far_weight in (0, 1], got "
                             f"{self.ik_contact_radius_m}, {self.far_weight}")
        if not (self.push_m >= 0 and self.push_radius_m > 0 and self.push_window_s > 0):
            raise ValueError(f"push_m must be >= 0, push_radius_m and push_window_s > 0, got "
                             f"{self.push_m}, {self.push_radius_m}, {self.push_window_s}")
        if self.closure_squeeze_m < 0 or self.grip_centring_m < 0:
            raise ValueError(f"closure_squeeze_m and grip_centring_m must be >= 0, got {self.closure_squeeze_m}, "
                             f"{self.grip_centring_m}")
        for name in ("horizon_s", "control_hz", "unreachable_s", "unreachable_m", "grasp_threshold_m",
                     "closure_reach_m", "closure_release_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("n_points", "obs_frames", "execute_steps", "check_every"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not (self.obs_noise_m >= 0 and self.settle_s >= 0 and self.ensemble_decay >= 0):
            raise ValueError("obs_noise_m, settle_s and ensemble_decay must be >= 0")

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_hz

    @property
    def steps_per_call(self) -> int:
        """Control steps between two policy calls."""
        return self.execute_steps if self.execution == "receding" else 1

    @property
    def T_world_base(self) -> np.ndarray:
        return self.layout.T_world_base


@dataclass(frozen=True)
class EpisodeStart:
    """What a stateful policy's ``reset`` learns: the episode, its control period (s), how many
    control steps each call's first predictions cover (``steps_per_call``), which prompt each
    observed point belongs to (``point_prompt`` (N,) index into ``prompts``), the robot's start
    joints ``start_q`` (13,) rad and fingertips ``start_fingertips`` (5, 3) (base frame, m)."""

    task: str
    seed: int
    control_dt: float
    steps_per_call: int
    prompts: tuple[str, ...]
    point_prompt: np.ndarray
    start_q: np.ndarray
    start_fingertips: np.ndarray


class Policy(Protocol):
    def __call__(self, obs_objects: np.ndarray, obs_mask: np.ndarray,
                 obs_fingertips: np.ndarray) -> np.ndarray: ...


STEP_FIELDS = {  # per-step record: name -> shape of one step (N = number of object points, Q = the model's nq)
    "object_points": ("N", 3), "observed_q": (13,), "observed_fingertips": (5, 3), "sim_qpos": ("Q",),
    "predicted": (5, 3), "targets": (5, 3),
    "ik_weights": (5,), "ik_fingertips": (5, 3), "ik_residual": (5,), "q_target": (13,), "q": (13,), "achieved": (5, 3),
    "progress": (), "ms_policy": (), "ms_ik": (), "ms_physics": (), "ms_step": ()}


@dataclass
class RolloutResult:
    """One episode.  Per control step s (S steps; base frame, m, rad), ``steps[name]`` holds:
    ``object_points`` (S, N, 3) as observed (noise included) at the start of the step;
    ``observed_q`` (S, 13) the joints measured at the start of the step and
    ``observed_fingertips`` (S, 5, 3) their FK; ``sim_qpos`` (S, nq) MuJoCo's whole ``qpos`` then
    (robot, object and hand proxy: what a camera renders, e.g. the LeRobot export); ``predicted``
    (S, 5, 3) the step's fingertip targets from the policy (after receding horizon / ensembling,
    before the grasp heuristic); ``targets`` (S, 5, 3) what the IK was given; ``ik_weights``
    (S, 5) its per-fingertip weights (all 1 with ``ik_weighting="uniform"``); ``ik_fingertips``
    (S, 5, 3) and ``ik_residual`` (S, 5) the IK solution's fingertips and their distances to
    ``targets``; ``q_target`` (S, 13) the set-points; ``q`` (S, 13) and ``achieved`` (S, 5, 3) the
    joints and their FK fingertips after the step's physics; ``progress`` (S,) task progress at
    the end of the step; wall times (S,) in ms: ``ms_policy`` (0 on steps without a call),
    ``ms_ik``, ``ms_physics`` and ``ms_step`` (the whole step except the policy call).
    ``plans`` (P, Tp, 5, 3) every policy output, ``plan_steps`` (P,) the step of each call;
    ``point_prompt`` (N,) each point's index into ``prompts``; ``start_demo`` the index of the
    ``start_offsets`` candidate it started from (-1: none reachable, the above-table start; None
    with ``start="above_table"``)."""

    task: str
    seed: int
    success: bool
    success_final: bool
    progress_max: float
    reason: str
    detail: str
    control_dt: float
    placement: dict
    start_residual_m: float
    steps: dict[str, np.ndarray] = field(repr=False)
    plans: np.ndarray = field(repr=False)
    plan_steps: np.ndarray = field(repr=False)
    point_prompt: np.ndarray = field(repr=False)
    prompts: tuple[str, ...] = ()
    start_demo: int | None = None

    def __getattr__(self, name):
        steps = self.__dict__.get("steps", {})
        if name in steps:
            return steps[name]
        raise AttributeError(name)

    @property
    def n_steps(self) -> int:
        return len(self.steps["q"])

    @property
    def t(self) -> np.ndarray:
        """(S,) s since the first control step."""
        return np.arange(self.n_steps) * self.control_dt

    def summary(self) -> dict:
        """JSON-able scalars of the episode (no per-step arrays); residuals and tracking errors
        are the median over steps of the worst fingertip (m)."""
        def med(x):
            return float(np.median(x)) if np.size(x) else float("nan")

        track = np.linalg.norm(self.achieved - self.targets, axis=-1)
        return {"task": self.task, "seed": self.seed, "success": self.success, "success_final": self.success_final,
                "progress_max": self.progress_max, "reason": self.reason, "detail": self.detail,
                "steps": self.n_steps, "duration_s": self.n_steps * self.control_dt,
                "start_residual_m": self.start_residual_m, "start_demo": self.start_demo,
                "ik_residual_worst_median_m": med(self.ik_residual.max(axis=1)) if self.n_steps else float("nan"),
                "tracking_error_worst_median_m": med(track.max(axis=1)) if self.n_steps else float("nan"),
                "object_xy_task": self.placement.get("object_xy_task"),
                "object_yaw_task": self.placement.get("object_yaw_task"),
                "ms_ik_median": med(self.ms_ik), "ms_physics_median": med(self.ms_physics),
                "ms_step_median": med(self.ms_step)}


def episode_rngs(task: str, seed: int) -> dict[str, np.random.Generator]:
    """The episode's independent random streams: ``scene`` (placement, appearance, distractors,
    surface points), ``obs`` (observation noise) and ``start`` (which demo start)."""
    ss = np.random.SeedSequence((int(seed), zlib.crc32(task.encode()), EVAL_STREAM))
    scene, obs, start = ss.spawn(3)
    return {"scene": np.random.default_rng(scene), "obs": np.random.default_rng(obs),
            "start": np.random.default_rng(start)}


@lru_cache(maxsize=8)
def _start_configuration(layout: SceneLayout, clearance_m: float):
    from aina_pipe.robot.workspace import start_configuration

    return start_configuration(layout, clearance_m=clearance_m)


class RobotScene:
    """A task scene with the robot spliced in, compiled, the human proxy parked, robot at its
    start configuration and settled; ``step(q_target)`` runs one control period of physics.

    Frames: ``T_world_base`` places the base in the MuJoCo world; ``object_points_base``
    returns base-frame metres.  ``point_prompt`` (N,) says which prompt each point belongs to.
    """

    def __init__(self, task: str, rng: np.random.Generator, config: RolloutConfig = RolloutConfig(), *,
                 placement: dict | None = None, start_rng: np.random.Generator | None = None):
        import mujoco

        from aina_pipe.robot.model import (ACTUATED_JOINTS, FINGERTIP_NAMES, PIP_JOINTS, RobotConfig, pip_from_mcp,
                                           robot_fragments)
        from aina_pipe.sim.scenes import HandProxy, get_scene

        self.mj, self.config = mujoco, config
        cfg = config
        self.T_world_base = cfg.T_world_base
        self.T_base_world = np.linalg.inv(self.T_world_base)
        self.scene = get_scene(task)
        c_world = self.T_world_base @ np.array([*cfg.layout.table_center_base, 1.0])
        n_build = cfg.n_points * (VISIBLE_CANDIDATES if cfg.obs == "oracle" else 1)
        self.spec = self.scene.build(rng, table_height=float(c_world[2]), origin_xy=(float(c_world[0]), float(c_world[1])),
                                     yaw=cfg.layout.scene_yaw, distractors=cfg.distractors, frame="world",
                                     placement=placement, n_points=n_build)
        self.mjcf = robot_fragments(self.T_world_base, RobotConfig()).insert_into(self.spec.mjcf)
        m = self.model = mujoco.MjModel.from_xml_string(self.mjcf, self.spec.assets)
        d = self.data = mujoco.MjData(m)
        self.qpos_adr = np.array([m.jnt_qposadr[m.joint(j).id] for j in ACTUATED_JOINTS])
        self.pip_adr = np.array([m.jnt_qposadr[m.joint(j).id] for j in PIP_JOINTS])
        self.mcp_in_q13 = np.arange(7, 11)
        self.actuator_ids = np.array([m.actuator(j).id for j in ACTUATED_JOINTS])
        self.tip_geoms = np.array([m.geom(f"{n}_tip_geom").id for n in FINGERTIP_NAMES])
        self._pip_from_mcp = pip_from_mcp
        prompts = self.scene.prompts
        self.prompts = tuple(prompts)
        counts = [sum(len(P) for _, P in self.spec.surface_points_local[p]) for p in prompts]
        self.point_prompt = np.repeat(np.arange(len(prompts)), counts)
        self.point_index = np.arange(len(self.point_prompt))  # which surface points are observed

        mujoco.mj_forward(m, d)
        proxy = HandProxy(m)
        park = self.T_world_base[:3, 3] + np.asarray(cfg.park_offset_m, float)
        T_park = np.eye(4)
        T_park[:3, 3] = park
        proxy.set_targets(d, park + HandProxy.OPEN_TIPS_PALM, T_park, teleport=True)
        start = _start_configuration(cfg.layout, cfg.start_clearance_m)
        self.start_demo = None
        if cfg.start == "demo":
            start, self.start_demo = self._demo_start(start, start_rng or np.random.default_rng(0))
        self.start_residual_m = float(start.residual_m.max())
        self.set_joints(start.q)
        mujoco.mj_forward(m, d)
        for _ in range(int(round(cfg.settle_s / m.opt.timestep))):
            mujoco.mj_step(m, d)
        self.substeps = int(round(cfg.control_dt / m.opt.timestep))
        if self.substeps < 1 or abs(self.substeps * m.opt.timestep - cfg.control_dt) > 1e-9:
            raise ValueError(f"control period {cfg.control_dt} s is not a multiple of the physics "
                             f"timestep {m.opt.timestep} s")
        self.progress_max = float(self.scene.progress(m, d))
        self.success_any = bool(self.scene.success(m, d))
        if cfg.obs == "oracle":
            self.point_index = self._camera_visible_selection(rng)
            self.point_prompt = self.point_prompt[self.point_index]

    def _camera_visible_selection(self, rng: np.random.Generator) -> np.ndarray:
        """Indices of ``n_points`` surface points seen by the in-scene RGB-D pair now (in its image,
        first ray hit within VISIBLE_TOL_M), split as the track stage splits its queries: evenly over
        the cameras that see some prompt, each camera's share evenly over the prompts it sees
        (drawn with replacement only if a prompt shows fewer points); nothing seen at all: the
        whole surface."""
        from aina_pipe.sim.rgbd_camera import make_table_rgbd_pair

        mj, m, d, cfg = self.mj, self.model, self.data, self.config
        P = self._surface_points_world()
        groups = np.array([1, 1, 1, 0, 0, 0], np.uint8)  # what the cameras render: scene and robot visuals
        seen_by = []
        for cam in make_table_rgbd_pair(cfg.layout.table_center_base):
            T_wc = self.T_world_base @ cam.T_base_camera
            eye = T_wc[:3, 3]
            pc = (P - eye) @ T_wc[:3, :3]  # camera frame (OpenCV: z forward)
            with np.errstate(divide="ignore", invalid="ignore"):
                u = cam.K[0, 0] * pc[:, 0] / pc[:, 2] + cam.K[0, 2]
                v = cam.K[1, 1] * pc[:, 1] / pc[:, 2] + cam.K[1, 2]
            seen = (pc[:, 2] > 0.05) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
            idx = np.flatnonzero(seen)
            if len(idx):  # one ray per point in view, cast together; the first hit must be the point itself
                ray = P[idx] - eye
                length = np.linalg.norm(ray, axis=1)
                hit, geom = np.zeros(len(idx)), np.zeros(len(idx), np.int32)
                mj.mj_multiRay(m, d, eye, (ray / length[:, None]).ravel(), groups, 1, -1, geom, hit, None,
                               len(idx), np.inf)
                seen[idx] = (hit >= 0) & (np.abs(hit - length) <= VISIBLE_TOL_M)
            prompts = [np.flatnonzero(seen & (self.point_prompt == k)) for k in range(len(self.prompts))]
            if any(len(c) for c in prompts):
                seen_by.append([c for c in prompts if len(c)])
        if not seen_by:  # nothing in view: the whole surface, per prompt
            seen_by = [[np.flatnonzero(self.point_prompt == k) for k in range(len(self.prompts))]]
        n, picks = cfg.n_points, []
        for j, cands in enumerate(seen_by):
            share = n // len(seen_by) + (1 if j < n % len(seen_by) else 0)
            for k, cand in enumerate(cands):
                count = share // len(cands) + (1 if k < share % len(cands) else 0)
                picks.append(rng.choice(cand, count, replace=len(cand) < count))
        return np.concatenate(picks)

    def _demo_start(self, above_table, rng: np.random.Generator):
        """(IK result, candidate index) of a start like the demos': the candidates of
        ``start_offsets`` (fingertips relative to the surface centroid of prompt ``start_prompt``,
        the anchor prompt when None; base frame)
        in a seeded order, the first the IK reaches within ``start_max_residual_m`` from the
        above-table start; the above-table start (index -1) when none is reachable."""
        from aina_pipe.robot.ik import FingertipIK

        cfg = self.config
        pts = self.scene.object_points_world(self.model, self.data, self.spec)
        prompt = cfg.anchor_prompt if cfg.start_prompt is None else cfg.start_prompt
        anchor = self.prompts[min(prompt, len(self.prompts) - 1)]
        c = pts[anchor].mean(axis=0) @ self.T_base_world[:3, :3].T + self.T_base_world[:3, 3]
        ik = FingertipIK(dt=None, max_iterations=200)
        offsets = np.asarray(cfg.start_offsets, float)
        for k in rng.permutation(len(offsets)):
            sol = ik.solve(c + offsets[k], above_table.q)
            if float(sol.residual_m.max()) <= cfg.start_max_residual_m:
                return sol, int(k)
        return above_table, -1

    def _surface_points_world(self) -> np.ndarray:
        pts = self.scene.object_points_world(self.model, self.data, self.spec)
        return np.concatenate([pts[p] for p in self.prompts], axis=0)

    def set_joints(self, q13) -> None:
        """Place the robot at ``q13`` (PIP joints on the coupling), at rest, set-points on it."""
        q = np.asarray(q13, float)
        d = self.data
        d.qpos[self.qpos_adr] = q
        d.qpos[self.pip_adr] = self._pip_from_mcp(q[self.mcp_in_q13])
        d.qvel[:] = 0.0
        d.ctrl[self.actuator_ids] = q

    def joints(self) -> np.ndarray:
        """Measured q13 (rad)."""
        return self.data.qpos[self.qpos_adr].copy()

    def object_points_base(self) -> np.ndarray:
        """The observed surface points (N, 3) at their true positions, base frame (m)."""
        P = self._surface_points_world()[self.point_index]
        return P @ self.T_base_world[:3, :3].T + self.T_base_world[:3, 3]

    def step(self, q_target) -> bool:
        """One control period of physics with set-points ``q_target`` (13,) rad; False if the
        simulation went unstable (non-finite state or a MuJoCo instability warning)."""
        mj, m, d = self.mj, self.model, self.data
        d.ctrl[self.actuator_ids] = q_target
        for k in range(1, self.substeps + 1):
            mj.mj_step(m, d)
            if k % self.config.check_every == 0:
                self.progress_max = max(self.progress_max, float(self.scene.progress(m, d)))
                self.success_any = self.success_any or bool(self.scene.success(m, d))
        bad = int(d.warning[mj.mjtWarning.mjWARN_BADQACC].number) > 0
        return bool(np.all(np.isfinite(d.qpos)) and not bad)

    def progress(self) -> float:
        return float(self.scene.progress(self.model, self.data))

    def fingertips_touching(self) -> np.ndarray:
        """(5,) bool, thumb..pinky: that fingertip's distal geom is in contact with anything — an
        object or the table, since the robot's geoms do not collide with one another."""
        touched = self.data.contact.geom.ravel() if self.data.ncon else np.zeros(0, int)
        return np.isin(self.tip_geoms, touched)

    def success(self) -> bool:
        return bool(self.scene.success(self.model, self.data))


class _Executor:
    """Turns policy outputs into one fingertip target per control step (receding / ensemble)."""

    def __init__(self, config: RolloutConfig):
        self.config = config
        self.calls: deque[tuple[int, np.ndarray]] = deque()

    def due(self, step: int) -> bool:
        if self.config.execution == "ensemble":
            return True
        if not self.calls:
            return True
        c, plan = self.calls[-1]
        return step - c >= min(self.config.execute_steps, len(plan))

    def add(self, step: int, plan: np.ndarray) -> None:
        self.calls.append((step, plan))
        if self.config.execution == "receding":
            while len(self.calls) > 1:
                self.calls.popleft()

    def target(self, step: int) -> np.ndarray:
        while self.calls and step - self.calls[0][0] >= len(self.calls[0][1]):
            self.calls.popleft()
        if self.config.execution == "receding":
            c, plan = self.calls[-1]
            return plan[step - c]
        rows = [plan[step - c] for c, plan in self.calls]  # oldest first
        w = np.exp(-self.config.ensemble_decay * np.arange(len(rows)))
        return np.tensordot(w / w.sum(), np.stack(rows), axes=1)


def contact_weights(F, object_points, *, radius_m: float = RolloutConfig.ik_contact_radius_m,
                    far_weight: float = RolloutConfig.far_weight, thumb: bool = False) -> np.ndarray:
    """Per-fingertip IK weights (5,) for fingertips ``F`` (5, 3) and object points (N, 3), same
    frame, m: 1 for the fingers (index..pinky, and the thumb if ``thumb``) within ``radius_m``
    of some object point, ``far_weight`` for the others and the thumb; all 1 if no such finger
    (nothing near contact: fit the whole hand)."""
    F = np.asarray(F, float)
    P = np.asarray(object_points, float).reshape(-1, 3)
    w = np.ones(5)
    if not len(P):
        return w
    d2 = ((F[:, None, :] - P[None, :, :]) ** 2).sum(-1).min(axis=1)
    near = d2 <= radius_m ** 2
    if not thumb:
        near[0] = False
    if near.any():
        w[~near] = far_weight
    return w


def _check_plan(plan, tp: int | None) -> tuple[np.ndarray | None, str, str]:
    """The policy output as a float (Tp, 5, 3) array, or None with a reason and detail; ``tp``:
    the episode's first Tp (every call must predict as many frames)."""
    try:
        P = np.asarray(plan, dtype=float)
    except (TypeError, ValueError) as e:
        return None, BAD_SHAPE, f"prediction is not numeric: {e}"
    if P.ndim != 3 or P.shape[1:] != (5, 3) or P.shape[0] < 1 or (tp is not None and P.shape[0] != tp):
        return None, BAD_SHAPE, f"prediction shape {P.shape}, expected ({tp or 'Tp'}, 5, 3)"
    if not np.all(np.isfinite(P)):
        return None, NAN_PREDICTION, f"{int((~np.isfinite(P)).sum())} non-finite values in the prediction"
    return P, "", ""


def _turned_with_object(cfg: RolloutConfig, observed: np.ndarray, point_prompt: np.ndarray) -> np.ndarray:
    """``cfg.hand_orientation`` turned about z by the yaw that registers the reference anchor
    points onto the observed ones (N, 3) of prompt ``cfg.anchor_prompt`` (base frame); unturned
    when fewer than 10 anchor points are observed."""
    from aina_pipe.geometry.align import register_yaw_xy, rot_z

    R = np.asarray(cfg.hand_orientation, float)
    P = observed[(np.asarray(point_prompt) == cfg.anchor_prompt) & np.isfinite(observed).all(axis=1)]
    if len(P) < 10:
        return R
    yaw, _, _, _ = register_yaw_xy(np.asarray(cfg.hand_orientation_reference, float), P, 0.0, search_deg=60.0)
    return rot_z(yaw) @ R


@renderers_freed()
def run_episode(task: str, policy: Policy | Callable, seed: int, config: RolloutConfig | None = None, *,
                placement: dict | None = None, on_step: Callable | None = None) -> RolloutResult:
    """Roll ``policy`` out on ``task`` (episode ``seed``; ``placement`` may fix the object's
    ``xy``/``yaw`` in the task frame instead of sampling it).  ``on_step(sim, step, row)`` is
    called after each control step's physics with the :class:`RobotScene` and the step's
    record (``row``: one step of :data:`STEP_FIELDS`), e.g. to render.  Never raises for what the
    policy or the IK do: see the module docstring for the end reasons."""
    run = _EpisodeRun(task, seed, config or RolloutConfig(), placement)
    run.reset_policy(policy)
    for step in range(run.planned_steps()):
        if not run.control_step(policy, step, on_step):
            break
    return run.result()


class _EpisodeRun:
    """One episode of :func:`run_episode` in progress: the scene, the IK, the observer, the
    executor and the per-step record; ``reason`` / ``detail`` say how it ended (HORIZON while it runs)."""

    def __init__(self, task: str, seed: int, cfg: RolloutConfig, placement: dict | None):
        from aina_pipe.robot.contact import ContactPush
        from aina_pipe.robot.ik import FingertipIK

        self.task, self.seed, self.cfg = task, seed, cfg
        self.rngs = episode_rngs(task, seed)
        self.sim = RobotScene(task, self.rngs["scene"], cfg, placement=placement, start_rng=self.rngs["start"])
        self.ik = FingertipIK(dt=cfg.control_dt)
        if cfg.hand_orientation_cost > 0:
            self.ik.set_hand_orientation(np.asarray(cfg.hand_orientation, float), cfg.hand_orientation_cost)
        self.kin = self.ik.kin
        self.reason, self.detail = HORIZON, ""
        self.observer, self.point_prompt = self._open_observer()
        self.n_points = cfg.n_points if cfg.obs == "perception" else len(self.sim.point_prompt)
        self.unreachable_steps = max(1, int(round(cfg.unreachable_s * cfg.control_hz)))
        self.mask = np.ones(self.n_points, bool)
        self.hist_obj: deque[np.ndarray] = deque(maxlen=cfg.obs_frames)
        self.hist_tip: deque[np.ndarray] = deque(maxlen=cfg.obs_frames)
        self.executor = _Executor(cfg)
        self.pusher = ContactPush(push_m=cfg.push_m, radius_m=cfg.push_radius_m,
                                  window=max(1, int(round(cfg.push_window_s * cfg.control_hz))))
        self.closure = None
        if cfg.grasp_closure == "object" and cfg.grasp_prompt is not None:
            from aina_pipe.robot.closure import ObjectClosure

            self.closure = ObjectClosure(reach_m=cfg.closure_reach_m, squeeze_m=cfg.closure_squeeze_m,
                                         release_m=cfg.closure_release_m)
        self.centring = None
        if cfg.grip_centring_m > 0 and cfg.grasp_prompt is not None:
            from aina_pipe.robot.approach import GripCentring

            self.centring = GripCentring(band_m=cfg.grip_centring_m)
        self.rec = {k: [] for k in STEP_FIELDS}
        self.plans, self.plan_steps = [], []
        self.far_for = 0
        self.q = self.sim.joints()

    def end(self, reason: str, detail: str = "") -> bool:
        """End the episode with ``reason``; False (the control loop stops)."""
        self.reason, self.detail = reason, detail
        return False

    def _open_observer(self):
        """(the perception observer or None, which prompt each observed point belongs to); a
        perception failure ends the episode before its first step."""
        sim, cfg = self.sim, self.cfg
        if cfg.obs != "perception":
            return None, sim.point_prompt
        from aina_pipe.evaluation.perception import CameraObserver, PerceptionParams
        from aina_pipe.perception.segment import SegmentationError
        from aina_pipe.perception.track import TrackingError

        try:
            observer = CameraObserver(sim, cfg.n_points, self.rngs["obs"],
                                      reference=dict(cfg.perception_reference) if cfg.perception_reference else None,
                                      params=PerceptionParams.from_config(cfg.perception, cfg.perception_stride_px))
            return observer, observer.prompt_of_point
        except (SegmentationError, TrackingError, ValueError) as e:
            self.end(PERCEPTION_ERROR, f"{type(e).__name__}: {e}")
            return None, sim.point_prompt

    def reset_policy(self, policy) -> None:
        """A stateful policy's ``reset(EpisodeStart)``; a policy that raises ends the episode."""
        cfg, q = self.cfg, self.q
        try:
            if hasattr(policy, "reset") and self.reason == HORIZON:
                policy.reset(EpisodeStart(self.task, int(self.seed), cfg.control_dt, cfg.steps_per_call,
                                          self.sim.prompts, self.point_prompt.copy(), q.copy(), self.kin.fingertips(q)))
        except Exception as e:  # noqa: BLE001 - a policy bug ends the episode, not the evaluation
            self.end(POLICY_ERROR, f"reset: {type(e).__name__}: {e}")

    def planned_steps(self) -> int:
        return int(round(self.cfg.horizon_s * self.cfg.control_hz)) if self.reason == HORIZON else 0

    def control_step(self, policy, step: int, on_step: Callable | None) -> bool:
        """Observe, call the policy when due, pick the targets, solve the IK, run the physics and
        record the step; False once the episode has ended."""
        cfg, sim = self.cfg, self.sim
        t_start = time.perf_counter()
        obj = self._observe()
        q_seen, qpos_seen, tips = self.q, sim.data.qpos.copy(), self.kin.fingertips(self.q)
        if step == 0 and cfg.hand_orientation_cost > 0 and cfg.hand_orientation_reference is not None:
            self.ik.set_hand_orientation(_turned_with_object(cfg, obj, self.point_prompt), cfg.hand_orientation_cost)
        self.hist_obj.extend([obj] * (cfg.obs_frames if not self.hist_obj else 1))
        self.hist_tip.extend([tips] * (cfg.obs_frames if not self.hist_tip else 1))
        t_policy = 0.0
        if self.executor.due(step):
            t_policy = self._call_policy(policy, step)
            if t_policy is None:
                return False
        predicted = self.executor.target(step)
        target, weights = self._targets(predicted, obj)
        t0 = time.perf_counter()
        try:
            sol = self.ik.solve(target, self.q, weights=weights)
        except Exception as e:  # noqa: BLE001
            return self.end(IK_ERROR, f"step {step}: {type(e).__name__}: {e}")
        t_ik = (time.perf_counter() - t0) * 1e3
        t0 = time.perf_counter()
        stable = sim.step(sol.q)
        t_phys = (time.perf_counter() - t0) * 1e3
        self.q = q = sim.joints() if stable else sol.q
        row = {"object_points": obj, "observed_q": q_seen, "observed_fingertips": tips, "sim_qpos": qpos_seen,
               "predicted": predicted, "targets": target,
               "ik_weights": np.ones(5) if weights is None else weights, "ik_fingertips": sol.fingertips,
               "ik_residual": sol.residual_m, "q_target": sol.q, "q": q,
               "achieved": self.kin.fingertips(q), "progress": sim.progress(), "ms_policy": t_policy, "ms_ik": t_ik,
               "ms_physics": t_phys}
        row["ms_step"] = (time.perf_counter() - t_start) * 1e3 - t_policy
        for k, v in row.items():
            self.rec[k].append(v)
        if on_step is not None:
            on_step(sim, step, row)
        return self._goes_on(step, stable, sol.residual_m.max())

    def _observe(self) -> np.ndarray:
        """This step's object points (N, 3), base frame: perceived, or true + N(0, obs_noise_m)."""
        if self.observer is not None:
            obj, _ = self.observer.observe()
            return obj
        obj = self.sim.object_points_base()
        if self.cfg.obs_noise_m > 0:
            obj = obj + self.rngs["obs"].normal(0.0, self.cfg.obs_noise_m, obj.shape)
        return obj

    def _call_policy(self, policy, step: int) -> float | None:
        """Call the policy on the history and hand its plan to the executor: the call's ms, or None
        when the policy raised or returned a bad plan (the episode has ended)."""
        t0 = time.perf_counter()
        history = np.stack(self.hist_obj)
        if self.observer is not None:  # points without a 3D position in some history frame stay out
            self.mask = np.isfinite(history).all(axis=(0, 2))
            history = np.where(self.mask[None, :, None], history, 0.0)
        try:
            out = policy(history, self.mask.copy(), np.stack(self.hist_tip))
        except Exception as e:  # noqa: BLE001
            self.end(POLICY_ERROR, f"step {step}: {type(e).__name__}: {e}")
            return None
        t_policy = (time.perf_counter() - t0) * 1e3
        plan, bad, why = _check_plan(out, len(self.plans[0]) if self.plans else None)
        if plan is None:
            self.end(bad, f"step {step}: {why}")
            return None
        self.plans.append(plan)
        self.plan_steps.append(step)
        self.executor.add(step, plan)
        return t_policy

    def _targets(self, predicted: np.ndarray, obj: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The IK's fingertip targets (5, 3) from this step's predictions (contact push, closure on
        the picked object or the grasp heuristic) and its per-fingertip weights (None: uniform)."""
        from aina_pipe.robot.grasp import apply_grasp_heuristic

        cfg = self.cfg
        target = predicted
        if cfg.push_m > 0:
            target, _ = self.pusher(predicted, obj)
        if self.centring is not None:
            target = self.centring(target, obj[self.point_prompt == cfg.grasp_prompt])
        if self.closure is not None:
            target = self.closure(target, obj[self.point_prompt == cfg.grasp_prompt])
        elif cfg.grasp_heuristic:
            target = apply_grasp_heuristic(target, threshold_m=cfg.grasp_threshold_m, gain=cfg.grasp_gain,
                                           touching=self.sim.fingertips_touching() if cfg.grasp_on_touch else None)
        weights = None
        if cfg.ik_weighting == "contact":
            weights = contact_weights(predicted, obj[np.isfinite(obj).all(axis=1)], radius_m=cfg.ik_contact_radius_m,
                                      far_weight=cfg.far_weight, thumb=cfg.contact_thumb)
        return target, weights

    def _goes_on(self, step: int, stable: bool, worst_residual_m: float) -> bool:
        """Whether the episode continues after this step's physics (else its end reason is set)."""
        cfg = self.cfg
        if not stable:
            return self.end(PHYSICS_UNSTABLE, f"step {step}: non-finite state or MuJoCo instability warning")
        if cfg.stop_on_success and self.sim.success_any:
            return self.end(SUCCESS, self.detail)
        self.far_for = self.far_for + 1 if worst_residual_m > cfg.unreachable_m else 0
        if self.far_for >= self.unreachable_steps:
            return self.end(IK_UNREACHABLE, f"step {step}: worst fingertip residual above {cfg.unreachable_m} m for "
                                            f"{cfg.unreachable_s} s (now {worst_residual_m:.3f} m)")
        return True

    def result(self) -> RolloutResult:
        sim, plans = self.sim, self.plans
        if self.reason == HORIZON and sim.success_any:
            self.reason = SUCCESS
        sizes = {"N": self.n_points, "Q": sim.model.nq}
        steps = {k: (np.asarray(v, float) if v else np.zeros((0, *(sizes.get(d, d) for d in shp))))
                 for (k, v), shp in zip(self.rec.items(), STEP_FIELDS.values())}
        tp = len(plans[0]) if plans else 1
        return RolloutResult(
            task=self.task, seed=int(self.seed), success=bool(sim.success_any), success_final=sim.success(),
            progress_max=float(sim.progress_max), reason=self.reason, detail=self.detail,
            control_dt=self.cfg.control_dt, placement=sim.spec.placement, start_residual_m=sim.start_residual_m,
            steps=steps, plans=np.asarray(plans, float) if plans else np.zeros((0, tp, 5, 3)),
            plan_steps=np.asarray(self.plan_steps, int), point_prompt=self.point_prompt, prompts=sim.prompts,
            start_demo=sim.start_demo)


def config_dict(config: RolloutConfig) -> dict:
    """The config as a JSON-able dict."""
    d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config).items()}
    return {**d, "layout": config.layout.as_dict()}
