"""Scripted policies for tests and benchmarks: a replay of a demo's fingertips and "do nothing".

:func:`scene_demo` takes the in-scene demo of (task, seed) exactly as the recording simulator
plans it (``aina_pipe.sim.recording._scene_episode`` in the evaluation's layout) and returns its
human fingertip trajectory sampled at the control rate, in the robot base frame, with the
wrist poses and the fingers that touch the object.

Human fingertips are not Ability Hand fingertips: a human pointing or hooking hand puts its
fingertips where the robot hand (1-DOF fingers moving in a plane, a 2-DOF thumb, a longer palm)
can put all five only in contorted poses that collide with the object (the IK's least-squares
fit of the toaster's pointing hand turns the robot hand fingers-up, 3-7 cm off).
:func:`retarget_to_robot` maps a demo onto the robot: the hand base takes the human wrist's
orientation (fingers along the human's distal axis, palm where the palm is); each finger takes
the MCP angle (the thumb its rotator/flexor pair) that puts its tip nearest the human's in that
hand frame; the hand is then translated so the robot's task fingertips are on the person's on
average (:func:`default_contact_map`: the demo's ``contact_fingers``; a press is made with the
robot's index), alternating the two steps a few times.  The robot hand is pitched further down
than the person's wrist by a per-task offset measured in simulation (:data:`ROBOT_PITCH_OFFSET`).
The result is a trajectory of robot hand poses and hand joints whose fingertips the robot can
reach exactly (given the arm can reach the hand pose), with the task-relevant fingertips where
the person had theirs.  :func:`trim_approach` drops the start of the person's reach, which in the
robot's layout begins where the robot's own base is.

:class:`ScriptedReplay` replays such a trajectory as a policy: a lead-in from the robot's start
to the demo's first frame (for a retargeted demo the fingertips of a hand moving rigidly, pose
slerped and joints interpolated, so fingertip-only IK cannot flip the hand on the way; for a
human one a min-jerk blend of the fingertips), then the demo, then its last frame held; all of
it shifted by the offset between the episode's object and the demo's (the centroid of the
anchor prompt's observed points at the first call minus the demo's at its start) — "replay
relative to the object centroid" (``relative=False``: no shift).  The two scenes sample their
surface points independently, so on the demo's own placement the offset is a few mm, not 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from aina_pipe.evaluation.rollout import EpisodeStart, RolloutConfig


@dataclass(frozen=True)
class SceneDemo:
    """An in-scene demo in the robot base frame (m, rad): ``fingertips`` (T, 5, 3) thumb..pinky
    every ``dt`` s (the human's, or the robot's after :func:`retarget_to_robot`, which also sets
    ``T_base_hand`` (T, 4, 4) hand-base poses and ``q_hand`` (T, 6) hand joints in
    ``ACTUATED_JOINTS[7:]`` order); ``T_base_wrist`` (T, 4, 4) the human wrist poses (x distal,
    y radial, z dorsal); ``contact_fingers`` the fingertip indices that touch the object;
    ``anchor`` (3,) centroid of prompt ``anchor_prompt``'s surface points at the demo's start;
    ``placement`` its object's ``xy``/``yaw`` in the task frame; ``info`` the motion planner's
    parameters (grip style, presser, ...); ``success`` whether the human demo itself succeeded in
    simulation (None if not simulated); ``phases`` (T,) each frame's motion phase (approach,
    contact, act, release, retreat)."""

    task: str
    seed: int
    dt: float
    fingertips: np.ndarray
    T_base_wrist: np.ndarray
    contact_fingers: tuple[int, ...]
    anchor: np.ndarray
    anchor_prompt: int
    placement: dict
    info: dict
    success: bool | None
    phases: tuple[str, ...]
    T_base_hand: np.ndarray | None = None
    q_hand: np.ndarray | None = None

    @property
    def retargeted(self) -> bool:
        return self.T_base_hand is not None


def scene_demo(task: str, seed: int, config: RolloutConfig = RolloutConfig(), *, anchor_prompt: int = 0,
               simulate: bool = True) -> SceneDemo:
    """The in-scene demo ``(task, seed)`` in ``config``'s layout, sampled every control period
    from the start of its motion to its end.  ``simulate`` runs the human-hand physics episode
    to report whether the demo itself succeeds (~1-2 s)."""
    from aina_pipe.sim.recording import _scene_episode

    T_wb = config.T_world_base
    _, ep, _ = _scene_episode(task, seed, T_world_base=T_wb, table_height=config.table_height_m,
                              table_center_xy=config.table_center_xy, scene_yaw=config.scene_yaw)
    T_bw = np.linalg.inv(T_wb)
    P, inst = ep.object_points()  # instance ids 1..K in prompt order
    anchor = P[inst == anchor_prompt + 1].mean(axis=0) @ T_bw[:3, :3].T + T_bw[:3, 3]
    times = np.arange(0.0, ep.motion_duration + 1e-9, config.control_dt)
    F = np.stack([ep.hand_targets(t)[0] for t in times]) @ T_bw[:3, :3].T + T_bw[:3, 3]
    T_wrist = np.stack([T_bw @ ep.hand_state(t)["T_wrist"] for t in times])
    success = None
    if simulate:
        ep.advance_to(ep.motion_duration + 0.2)
        success = bool(ep.success_any)
    pl = ep.spec.placement
    info = {k: v for k, v in ep.motion.info.items() if k in ("grip_style", "presser", "pitch")}
    phase = np.array([ep.hand_state(t)["phase"] for t in times])
    return SceneDemo(task, int(seed), config.control_dt, F, T_wrist, tuple(int(i) for i in ep.motion.contact_fingers),
                     anchor, anchor_prompt, {"xy": tuple(pl["object_xy_task"]), "yaw": float(pl["object_yaw_task"])},
                     info, success, tuple(ep.phases[i] for i in phase))


# robot hand axes in the human wrist frame (columns): x = -radial, y (palm normal) = -dorsal, z = distal
R_WRIST_HAND = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@lru_cache(maxsize=1)
def _hand_model():
    from aina_pipe.robot.kinematics import RobotKinematics
    from aina_pipe.robot.model import ARM_HOME

    kin = RobotKinematics()
    q = np.array(ARM_HOME + (0.0,) * 6)
    return kin, q, kin.T_base_hand(q)


def hand_fingertips(q_hand) -> np.ndarray:
    """Fingertips (5, 3) in the robot hand-base frame (m) of hand joints ``q_hand`` (6,) rad."""
    kin, q, T = _hand_model()
    q = q.copy()
    q[7:] = q_hand
    return (kin.fingertips(q) - T[:3, 3]) @ T[:3, :3]


@lru_cache(maxsize=1)
def _finger_tables(n_finger: int = 176, n_thumb: int = 48):
    """Fingertips in the hand-base frame (m) over a grid of each finger's joints: ``(angles (n,),
    tips (4, n, 3))`` for index..pinky MCP and ``(pairs (m, 2), tips (m, 3))`` for the thumb
    (rotator, flexor).  A fingertip depends on its own finger's joints only."""
    from aina_pipe.robot.model import FLEXOR_RANGE, MCP_RANGE, ROTATOR_RANGE

    angles = np.linspace(*MCP_RANGE, n_finger)
    finger = np.stack([hand_fingertips([a] * 4 + [0.0, 0.0])[1:] for a in angles], axis=1)
    rot, flex = np.meshgrid(np.linspace(*ROTATOR_RANGE, n_thumb), np.linspace(*FLEXOR_RANGE, n_thumb), indexing="ij")
    pairs = np.column_stack([rot.ravel(), flex.ravel()])
    thumb = np.stack([hand_fingertips([0.0] * 4 + [r, f])[0] for r, f in pairs])
    return (angles, finger), (pairs, thumb)


# Robot hand pitched further down than the person's wrist (rad), per task: measured with
# tests/benchmarks/evaluation.py's sweep_pitch_offset (replay on each demo's own placement, in-scene
# demo seeds 1000-1007 / 2000-2007 / 3100-3107; successes of 8 per pitch offset in degrees):
#   toaster  0: 1   15: 2   30: 4   45: 2
#   drawer   0: 5   25: 2   40: 6   50: 7   60: 5
#   toy      0: 8   10: 5   20: 2
# Not monotonic: success hinges on a few mm of hand-object clearance.  Failures seen: with the
# human's pitch the robot's hooked fingers (two segments, longer than a person's curled three)
# catch the drawer's front panel on the way down behind the handle; the palm's radial edge and
# the thumb (beside the pressing index, over the toaster) meet the toaster's top before the
# lever is down 80 % (the person's fingertips are independent spheres in the demo).
ROBOT_PITCH_OFFSET = {"toaster": math.radians(30.0), "drawer": math.radians(50.0), "toy": 0.0}


def default_contact_map(demo: SceneDemo) -> dict[int, int]:
    """{robot finger: human finger} placing the robot's task fingertips on the human's.  A press
    (the toaster, ``info["presser"]``) is made with the robot's index whatever finger the person
    pressed with: the index is the hand's outermost finger on the thumb side, so the rest of the
    hand stays clear of the object the lever sticks out of (pressing with the middle finger puts
    the index on top of the toaster); otherwise each contact finger on itself."""
    if "presser" in demo.info:
        return {1: int(demo.info["presser"])}
    return {i: i for i in (demo.contact_fingers or range(5))}


def retarget_to_robot(demo: SceneDemo, *, contact_map: dict[int, int] | None = None,
                      pitch_offset: float | None = None, iterations: int = 3) -> SceneDemo:
    """``demo`` with its human fingertips replaced by the robot's (see the module docstring).
    ``contact_map`` {robot finger: human finger} (0 = thumb .. 4 = pinky) says which robot
    fingertips are placed on which human ones on average (default :func:`default_contact_map`);
    ``pitch_offset`` (rad) turns the robot hand about its lateral axis, fingers towards the
    palm, relative to the human wrist (default :data:`ROBOT_PITCH_OFFSET` of the task)."""
    (angles, finger), (pairs, thumb) = _finger_tables()
    cmap = contact_map or default_contact_map(demo)
    rob, hum = list(cmap), list(cmap.values())
    pitch = ROBOT_PITCH_OFFSET.get(demo.task, 0.0) if pitch_offset is None else float(pitch_offset)
    c, s = np.cos(pitch), np.sin(pitch)
    R_pitch = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
    T_hand = np.zeros((len(demo.fingertips), 4, 4))
    q_hand = np.zeros((len(demo.fingertips), 6))
    for t, (F, Tw) in enumerate(zip(demo.fingertips, demo.T_base_wrist)):
        R = Tw[:3, :3] @ R_WRIST_HAND @ R_pitch
        goal = (F - Tw[:3, 3]) @ R  # human tips in the robot hand frame at the wrist
        goal[rob] = goal[hum]
        d = np.zeros(3)
        for _ in range(iterations):
            k_thumb = int(np.argmin(np.linalg.norm(thumb - (goal[0] - d), axis=1)))
            k_fing = [int(np.argmin(np.linalg.norm(finger[i] - (goal[i + 1] - d), axis=1))) for i in range(4)]
            tips = np.vstack([thumb[k_thumb], finger[np.arange(4), k_fing]])
            d = (goal[rob] - tips[rob]).mean(axis=0)
        T_hand[t] = np.eye(4)
        T_hand[t, :3, :3] = R
        T_hand[t, :3, 3] = Tw[:3, 3] + R @ d
        q_hand[t] = [*angles[k_fing], *pairs[k_thumb]]
    F_robot = np.stack([hand_fingertips(qh) @ T[:3, :3].T + T[:3, 3] for qh, T in zip(q_hand, T_hand)])
    return replace(demo, fingertips=F_robot, T_base_hand=T_hand, q_hand=q_hand)


def trim_approach(demo: SceneDemo, before_contact_s: float = 1.0) -> SceneDemo:
    """``demo`` from ``before_contact_s`` before its first ``contact`` frame on.  The person's hand
    starts 25-45 cm from the object towards the person, which in the robot's layout is where the
    robot's own base and shoulder are (the first frames are out of the arm's reach)."""
    first = demo.phases.index("contact") if "contact" in demo.phases else 0
    k = max(0, first - int(round(before_contact_s / demo.dt)))
    cut = {f: getattr(demo, f)[k:] for f in ("fingertips", "T_base_wrist", "T_base_hand", "q_hand")
           if getattr(demo, f) is not None}
    return replace(demo, phases=demo.phases[k:], **cut)


def min_jerk(n: int) -> np.ndarray:
    """(n,) min-jerk profile from 0 towards 1 (1 excluded)."""
    tau = np.arange(n) / max(n, 1)
    return 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5


class ScriptedReplay:
    """Policy replaying ``demo`` (see the module docstring); ``pred_frames`` = Tp.  The lead-in
    lasts the longest fingertip path divided by ``lead_in_speed`` (m/s), at least
    ``min_lead_in_s``."""

    def __init__(self, demo: SceneDemo, *, relative: bool = True, pred_frames: int = 30,
                 lead_in_speed: float = 0.25, min_lead_in_s: float = 1.0):
        self.demo, self.relative, self.pred_frames = demo, relative, int(pred_frames)
        self.lead_in_speed, self.min_lead_in_s = float(lead_in_speed), float(min_lead_in_s)
        self.start: EpisodeStart | None = None
        self.trajectory: np.ndarray | None = None
        self.offset = np.zeros(3)
        self.clock = 0

    def reset(self, start: EpisodeStart) -> None:
        if abs(start.control_dt - self.demo.dt) > 1e-9:
            raise ValueError(f"demo sampled every {self.demo.dt} s, episode control period {start.control_dt} s")
        self.start, self.trajectory, self.offset, self.clock = start, None, np.zeros(3), 0

    def _lead_in(self, F: np.ndarray) -> np.ndarray:
        F0 = self.start.start_fingertips
        path = float(np.linalg.norm(F[0] - F0, axis=1).max())
        n = max(int(np.ceil(max(path / self.lead_in_speed, self.min_lead_in_s) / self.demo.dt)), 1)
        s = min_jerk(n)
        if not self.demo.retargeted:
            return F0[None] + s[:, None, None] * (F[0] - F0)[None]
        from scipy.spatial.transform import Rotation, Slerp

        kin, _, _ = _hand_model()
        T0, T1 = kin.T_base_hand(self.start.start_q), self.demo.T_base_hand[0]
        q0, q1 = self.start.start_q[7:], self.demo.q_hand[0]
        rot = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]])))(s).as_matrix()
        p = T0[:3, 3] + s[:, None] * (T1[:3, 3] + self.offset - T0[:3, 3])
        return np.stack([hand_fingertips(q0 + si * (q1 - q0)) @ Ri.T + pi for si, Ri, pi in zip(s, rot, p)])

    def __call__(self, obs_objects, obs_mask, obs_fingertips) -> np.ndarray:
        if self.start is None:
            raise RuntimeError("ScriptedReplay needs reset(EpisodeStart) before the first call")
        if self.trajectory is None:
            if self.relative:
                sel = self.start.point_prompt == self.demo.anchor_prompt
                self.offset = np.asarray(obs_objects, float)[-1][sel].mean(axis=0) - self.demo.anchor
            F = self.demo.fingertips + self.offset
            self.trajectory = np.concatenate([self._lead_in(F), F])
        idx = np.clip(np.arange(self.clock, self.clock + self.pred_frames), 0, len(self.trajectory) - 1)
        self.clock += self.start.steps_per_call
        return self.trajectory[idx].copy()


def hold_still(obs_objects, obs_mask, obs_fingertips, pred_frames: int = 30) -> np.ndarray:
    """The "do nothing" baseline: the last observed fingertips (5, 3) repeated ``pred_frames`` times."""
    return np.repeat(np.asarray(obs_fingertips, float)[-1:], pred_frames, axis=0)
