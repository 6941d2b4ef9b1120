"""Scripted policies for tests and benchmarks: a replay of a demo's fingertips and "do nothing".

:func:`scene_demo` takes the in-scene demo of (task, seed) exactly as the recording simulator
plans it (``aina_pipe.sim.episode.scene_episode`` in the evaluation's layout) and returns its
human fingertip trajectory sampled at the control rate, in the robot base frame, with the
wrist poses and the fingers that touch the object.

Human fingertips are not Ability Hand fingertips (aina_pipe.robot.retarget).
:func:`retarget_to_robot` maps a demo onto the robot with
:func:`~aina_pipe.robot.retarget.retarget_fingertips`, from the simulator's true wrist poses and
the motion planner's contact fingers (:func:`default_contact_map`; the retarget stage does the
same from tracked landmarks and detected contacts), with the task's measured pitch offset
(:data:`ROBOT_PITCH_OFFSET`).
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
relative to the object centroid" (``relative="pose"`` also turns it by the object's yaw, as
registered from the observed points; ``"none"``: as recorded).  The two scenes sample their
surface points independently, so on the demo's own placement the offset is a few mm, not 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from aina_pipe.evaluation.rollout import EpisodeStart, RolloutConfig
from aina_pipe.params.augment import AugmentParams as _AUG  # the plans' length: the policy's
from aina_pipe.params.retarget import RetargetParams as _RETARGET  # what counts as contact
from aina_pipe.robot.retarget import TASK_HAND, TaskHand, contact_map, contact_reach
from aina_pipe.sim.keyframes import min_jerk


@dataclass(frozen=True)
class SceneDemo:
    """An in-scene demo in the robot base frame (m, rad): ``fingertips`` (T, 5, 3) thumb..pinky
    every ``dt`` s (the human's, or the robot's after :func:`retarget_to_robot`, which also sets
    ``T_base_hand`` (T, 4, 4) hand-base poses and ``q_hand`` (T, 6) hand joints in
    ``ACTUATED_JOINTS[7:]`` order); ``T_base_wrist`` (T, 4, 4) the human wrist poses (x distal,
    y radial, z dorsal); ``contact_fingers`` the fingertip indices that touch the object;
    ``anchor`` (3,) centroid of prompt ``anchor_prompt``'s observed points at the demo's start
    (``anchor_points`` (M, 3) the points themselves);
    ``placement`` its object's ``xy``/``yaw`` in the task frame; ``info`` the motion planner's
    parameters (grip style, presser, ...); ``success`` whether the human demo itself succeeded in
    simulation (None if not simulated); ``phases`` (T,) each frame's motion phase (approach,
    contact, act, release, retreat); for a pick and place ``grasp_prompt``, its points
    ``grasp_points`` (K, 3) at the start and ``transport`` (T,) the weights of
    :func:`transport_weights` (0: registered to the picked object, 1: to the anchor)."""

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
    anchor_points: np.ndarray | None = None
    grasp_points: np.ndarray | None = None
    grasp_prompt: int | None = None
    transport: np.ndarray | None = None

    @property
    def retargeted(self) -> bool:
        return self.T_base_hand is not None


def scene_demo(task: str, seed: int, config: RolloutConfig = RolloutConfig(), *, anchor_prompt: int = 0,
               simulate: bool = True, grasp_prompt: int | None = None) -> SceneDemo:
    """The in-scene demo ``(task, seed)`` in ``config``'s layout, sampled every control period
    from the start of its motion to its end.  ``simulate`` runs the human-hand physics episode
    to report whether the demo itself succeeds (~1-2 s).  The anchor is the anchor prompt's
    centroid as ``config``'s observation model sees the demo's placement at an episode start
    (the robot in the scene), so a replay's object offset compares like with like.
    ``grasp_prompt`` (a pick and place: the toy, anchored on its bowl) also records that
    prompt's points and the transport weights for ``ScriptedReplay(relative="phases")``."""
    from aina_pipe.evaluation.rollout import RobotScene, episode_rngs
    from aina_pipe.sim.episode import scene_episode

    T_wb = config.T_world_base
    _, ep, _ = scene_episode(task, seed, layout=config.layout)
    T_bw = np.linalg.inv(T_wb)
    pl = ep.spec.placement
    placement = {"xy": tuple(pl["object_xy_task"]), "yaw": float(pl["object_yaw_task"])}
    at_start = RobotScene(task, episode_rngs(task, seed)["scene"], config, placement=placement)
    anchor_points = at_start.object_points_base()[at_start.point_prompt == anchor_prompt]
    times = np.arange(0.0, ep.motion_duration + 1e-9, config.control_dt)
    F = np.stack([ep.hand_targets(t)[0] for t in times]) @ T_bw[:3, :3].T + T_bw[:3, 3]
    T_wrist = np.stack([T_bw @ ep.hand_state(t)["T_wrist"] for t in times])
    success = None
    if simulate:
        ep.advance_to(ep.motion_duration + 0.2)
        success = bool(ep.success_any)
    info = {k: v for k, v in ep.motion.info.items() if k in ("grip_style", "presser", "pitch")}
    phase = np.array([ep.hand_state(t)["phase"] for t in times])
    grasp = {}
    if grasp_prompt is not None:
        G = at_start.object_points_base()[at_start.point_prompt == grasp_prompt]
        grasp = {"grasp_prompt": int(grasp_prompt), "grasp_points": G,
                 "transport": transport_weights(F, G, anchor_points)}
    return SceneDemo(task, int(seed), config.control_dt, F, T_wrist, tuple(int(i) for i in ep.motion.contact_fingers),
                     anchor_points.mean(axis=0), anchor_prompt, placement, info, success,
                     tuple(ep.phases[i] for i in phase), anchor_points=anchor_points, **grasp)


# the robot hand's per-task pitch offset (rad), measured: see aina_pipe.robot.retarget.TASK_HAND
ROBOT_PITCH_OFFSET = {task: math.radians(h.pitch_offset_deg) for task, h in TASK_HAND.items()}


def default_contact_map(demo: SceneDemo) -> dict[int, int]:
    """{robot finger: human finger} placing the robot's task fingertips on the human's.  A press
    (the toaster, ``info["presser"]``) is made with the robot's index whatever finger the person
    pressed with: the index is the hand's outermost finger on the thumb side, so the rest of the
    hand stays clear of the object the lever sticks out of (pressing with the middle finger puts
    the index on top of the toaster); a hook (the drawer) with the retarget stage's hook fingers
    (:func:`aina_pipe.robot.retarget.contact_map`); otherwise each contact finger on itself."""
    if "presser" in demo.info:
        return {1: int(demo.info["presser"])}
    if TASK_HAND.get(demo.task, TaskHand("fingers", 0.0)).contact == "hook":
        return contact_map("hook", tuple(demo.contact_fingers or ()))
    return {i: i for i in (demo.contact_fingers or range(5))}


def retarget_to_robot(demo: SceneDemo, *, contact_map: dict[int, int] | None = None,
                      pitch_offset: float | None = None, iterations: int = 3) -> SceneDemo:
    """``demo`` with its human fingertips replaced by the robot's
    (:func:`aina_pipe.robot.retarget.retarget_fingertips` with the simulator's true wrist poses).
    ``contact_map`` {robot finger: human finger} (0 = thumb .. 4 = pinky) says which robot
    fingertips are placed on which human ones on average (default :func:`default_contact_map`);
    ``pitch_offset`` (rad) turns the robot hand about its lateral axis, fingers towards the
    palm, relative to the human wrist (default :data:`ROBOT_PITCH_OFFSET` of the task)."""
    from aina_pipe.robot.retarget import retarget_fingertips, tucked_fingers

    pitch = ROBOT_PITCH_OFFSET.get(demo.task, 0.0) if pitch_offset is None else float(pitch_offset)
    cmap = contact_map or default_contact_map(demo)
    tucked = tucked_fingers(TASK_HAND.get(demo.task, TaskHand("fingers", 0.0)).contact, cmap)
    F, T_hand, q_hand, _ = retarget_fingertips(demo.fingertips, demo.T_base_wrist, cmap, pitch_offset=pitch,
                                               iterations=iterations, tucked=tucked)
    return replace(demo, fingertips=F, T_base_hand=T_hand, q_hand=q_hand)


def trim_approach(demo: SceneDemo, before_contact_s: float = 1.0) -> SceneDemo:
    """``demo`` from ``before_contact_s`` before its first ``contact`` frame on.  The person's hand
    starts 25-45 cm from the object towards the person, which in the robot's layout is where the
    robot's own base and shoulder are (the first frames are out of the arm's reach)."""
    first = demo.phases.index("contact") if "contact" in demo.phases else 0
    k = max(0, first - int(round(before_contact_s / demo.dt)))
    cut = {f: getattr(demo, f)[k:] for f in ("fingertips", "T_base_wrist", "T_base_hand", "q_hand", "transport")
           if getattr(demo, f) is not None}
    return replace(demo, phases=demo.phases[k:], **cut)


@dataclass(frozen=True)
class TrainingEpisode:
    """One episode of a training set (the augment stage's entry) as a replayable trajectory, robot
    base frame, m: ``fingertips`` (T, 5, 3) every ``dt`` s from ``start`` (the entry's frame
    index where the replay begins), ``anchor_points`` (M, 3) the anchor prompt's points at its
    first frame, ``recording`` / ``source`` / ``split`` as the entry names them; for a pick and
    place (``training_episodes(phases=True)``) ``grasp_prompt``, ``grasp_points`` (K, 3) and
    ``transport`` (T,) as :class:`SceneDemo` has them."""

    recording: str
    source: str
    split: str
    dt: float
    start: int
    fingertips: np.ndarray
    anchor_points: np.ndarray
    anchor_prompt: int
    grasp_points: np.ndarray | None = None
    grasp_prompt: int | None = None
    transport: np.ndarray | None = None
    T_base_hand = None
    q_hand = None

    @property
    def anchor(self) -> np.ndarray:
        return self.anchor_points.mean(axis=0)

    @property
    def retargeted(self) -> bool:
        return False


ALIGNED_SOURCES = ("in_scene", "aligned")  # episodes in the in-scene demo's frame (augment's sources)


def training_episodes(entry, *, dt: float, contact_radius_m: float, anchor_prompt: int = 0,
                      before_contact_s: float = 1.0, scene_anchor_points=None,
                      phases: bool = False, grasp_reference: str = "cloud") -> list[TrainingEpisode]:
    """Every episode of the augment ``entry`` (train and val) as it holds them, from
    ``before_contact_s`` before the first frame where a fingertip comes within
    :func:`~aina_pipe.robot.retarget.contact_reach` of the episode's object points:
    ``contact_radius_m``, or a slack past its closest approach when it never comes that near (the
    person's reach before it starts where the robot's base is; :func:`trim_approach` for the
    in-scene demo).  ``anchor_points``:
    for the episodes in the in-scene demo's frame (:data:`ALIGNED_SOURCES`) ``scene_anchor_points``
    (M, 3) when given — the in-scene cameras' view of the anchor object, the view an evaluation
    observes, so the placement is registered like with like (a wild demo's cloud is the side the
    glasses saw: on the toaster its centroid sits 5-9 cm from the in-scene one's while its press
    lies within 1.5 cm) — otherwise prompt ``anchor_prompt``'s points at the episode's first
    replayed frame (all points when the entry has no ``object_prompt``).
    ``phases``: an episode whose first contact is with another prompt than the anchor (the toy,
    picked and dropped into its bowl) also gets that prompt (``grasp_prompt``), its points at
    the first replayed frame (``grasp_points``) and the per-frame ``transport`` weights
    (:func:`transport_weights`), for ``ScriptedReplay(relative="phases")``.  ``grasp_reference``
    says where an aligned episode's picked object is: ``"cloud"`` its own points (for a wild demo
    the in-scene cloud put at the glasses' view's centroid, which sits ~3 cm off the in-scene
    cameras' on the toy); ``"hand"`` its points moved to lie under its grip centre
    (:func:`grip_centre`) as the in-scene episode's lie under its grip (the in-scene cameras'
    view of the picked object, registered like with like; ``"cloud"`` without an in-scene
    episode that picks)."""
    if grasp_reference not in GRASP_REFERENCES:
        raise ValueError(f"grasp_reference must be one of {GRASP_REFERENCES}, got {grasp_reference!r}")
    a = entry.attrs
    starts, lengths = np.asarray(entry["episode_start"]), np.asarray(entry["episode_length"])
    splits, masks = np.asarray(entry["episode_split"]), np.asarray(entry["object_mask"], bool)
    prompt = np.asarray(entry["object_prompt"]) if "object_prompt" in entry else None
    objects, tips = entry["objects"], entry["fingertips"]
    out = []
    for e, (s0, n) in enumerate(zip(starts, lengths)):
        O = np.asarray(objects[s0:s0 + n], float)
        F = np.asarray(tips[s0:s0 + n], float)
        sel = masks[e] & (prompt[e] == anchor_prompt if prompt is not None else True)
        if not sel.any():
            sel = masks[e]
        d = np.linalg.norm(F[:, :, None, :] - O[:, None, masks[e], :], axis=-1).min(axis=(1, 2))  # (T,)
        first = int(np.argmax(d <= contact_reach(d.min(), contact_radius_m)))
        k = max(0, first - int(round(before_contact_s / dt)))
        anchor = O[k][sel]
        grasp = {}
        if phases and prompt is not None:
            grasp = _grasp_phase(O, F, masks[e], prompt[e], anchor_prompt, first, k, contact_radius_m)
        if scene_anchor_points is not None and a["sources"][e] in ALIGNED_SOURCES:
            anchor = np.asarray(scene_anchor_points, float).reshape(-1, 3)
        out.append(TrainingEpisode(a["recordings"][e], a["sources"][e], ("train", "val")[int(splits[e])], dt, k,
                                   F[k:], anchor, anchor_prompt, **grasp))
    return _grasped_like_in_scene(out) if grasp_reference == "hand" else out


GRASP_REFERENCES = ("cloud", "hand")


def grip_centre(ep: TrainingEpisode) -> np.ndarray:
    """(3,) the fingertips' mean (m) at the frame of ``ep`` where its farthest fingertip is nearest
    its ``grasp_points``: the grip on the picked object."""
    d = np.linalg.norm(ep.fingertips[:, :, None] - ep.grasp_points[None, None], axis=-1).min(axis=2)  # (T, 5)
    return ep.fingertips[int(np.argmin(d.max(axis=1)))].mean(axis=0)


def _grasped_like_in_scene(episodes: list[TrainingEpisode]) -> list[TrainingEpisode]:
    """``episodes`` with every aligned pick's ``grasp_points`` moved in the table plane so that its
    grip centre sits on them as the in-scene episode's sits on its own (see training_episodes)."""
    scene = next((ep for ep in episodes if ep.source == "in_scene" and ep.grasp_points is not None), None)
    if scene is None:
        return episodes
    offset = grip_centre(scene) - scene.grasp_points.mean(axis=0)
    out = []
    for ep in episodes:
        if ep.source == "aligned" and ep.grasp_points is not None:
            shift = grip_centre(ep) - offset - ep.grasp_points.mean(axis=0)
            shift[2] = 0.0
            ep = replace(ep, grasp_points=ep.grasp_points + shift)
        out.append(ep)
    return out


def _grasp_phase(O, F, mask, prompt, anchor_prompt: int, first: int, k: int, contact_radius_m: float) -> dict:
    """TrainingEpisode fields of an episode that first touches another prompt than the anchor:
    ``grasp_prompt``, ``grasp_points`` (its points at frame ``k``) and ``transport`` (from frame
    ``k`` on); {} when the first contact (frame ``first``) is with the anchor.  ``O`` (T, N, 3)
    object points, ``F`` (T, 5, 3) fingertips, ``mask`` / ``prompt`` (N,) per point."""
    idx = np.flatnonzero(mask)
    d = np.linalg.norm(F[first][:, None, :] - O[first][None, idx, :], axis=-1).min(axis=0)
    touched = int(prompt[idx[int(np.argmin(d))]])
    place = mask & (prompt == anchor_prompt)
    held = mask & (prompt == touched)
    if touched == anchor_prompt or not place.any() or not held.any():
        return {}
    w = transport_weights(F[k:], O[k][held], O[k][place], contact_radius_m=contact_radius_m)
    return {"grasp_prompt": touched, "grasp_points": O[k][held], "transport": w}


def transport_weights(F, grasp_points, place_points, *,
                      contact_radius_m: float = _RETARGET.contact_radius_m) -> np.ndarray:
    """(T,) how far each frame of a pick-and-place is registered to the place object rather than
    the object picked: 0 until a fingertip of ``F`` (T, 5, 3) comes within ``contact_radius_m`` of
    ``grasp_points`` (M, 3) (the approach and the grasp act on the picked object), then the
    smoothstep of the fingertips' mean's progress in the table plane from where it was at that
    contact towards the ``place_points``' (K, 3) centroid, never decreasing and relative to the
    furthest it gets (at least half-way; the carry, then 1 for the drop over the place object,
    which a person releases a few cm off its centre).  Any one frame for all arguments, metres."""
    F = np.asarray(F, float)
    G = np.asarray(grasp_points, float).reshape(-1, 3)
    d = np.linalg.norm(F[:, :, None, :] - G[None, None], axis=-1).min(axis=(1, 2))
    near = d <= contact_reach(d.min(), contact_radius_m)
    c = int(np.argmax(near))
    h = F.mean(axis=1)
    span = (np.asarray(place_points, float).reshape(-1, 3).mean(axis=0) - h[c])[:2]
    L2 = float(span @ span)
    if L2 < 1e-6:
        return (np.arange(len(F)) >= c).astype(float)
    s = np.maximum((h[:, :2] - h[c, :2]) @ span / L2, 0.0)
    s[:c] = 0.0
    s = np.clip(np.maximum.accumulate(s) / max(float(s.max()), 0.5), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def demo_start_offsets(episodes: list[TrainingEpisode], split: str = "train", *,
                       relative_to: str = "anchor") -> np.ndarray:
    """(K, 5, 3) every ``split`` episode's first replayed fingertips relative to the centroid of
    its anchor points (``relative_to="anchor"``) or of the object it picks (``"grasp"``: its
    ``grasp_points``, the anchor's for an episode without them) (base frame axes, m): where the
    demos' hands start relative to the object, for
    :class:`~aina_pipe.evaluation.rollout.RolloutConfig`'s ``start="demo"``."""
    if relative_to not in ("anchor", "grasp"):
        raise ValueError(f"relative_to must be 'anchor' or 'grasp', got {relative_to!r}")

    def centre(ep):
        use_grasp = relative_to == "grasp" and ep.grasp_points is not None
        return ep.grasp_points.mean(axis=0) if use_grasp else ep.anchor

    rows = [ep.fingertips[0] - centre(ep) for ep in episodes if ep.split == split]
    if not rows:
        raise ValueError(f"no {split!r} episode to take a start from")
    return np.stack(rows)


REPLAY_ANCHORS = ("none", "centroid", "pose", "phases")


class ScriptedReplay:
    """Policy replaying ``demo`` (a :class:`SceneDemo` or a :class:`TrainingEpisode`; see the module
    docstring); ``pred_frames`` = Tp.  The lead-in
    lasts the longest fingertip path divided by ``lead_in_speed`` (m/s), at least
    ``min_lead_in_s``.  ``relative`` says how the demo is moved onto this episode's object, from
    the anchor prompt's observed points at the first call: ``"centroid"`` shifted by the offset
    of their centroid from the demo's; ``"pose"`` turned about gravity and shifted by the yaw and
    offset that register the demo's first observed cloud onto them
    (:func:`~aina_pipe.geometry.align.register_yaw_xy`, yaw within ±``pose_search_deg``), hand
    poses included — the object's pose as the observations give it; ``"phases"`` (a pick and
    place: ``demo.grasp_points`` / ``grasp_prompt`` / ``transport`` set, e.g. by
    :func:`training_episodes` with ``phases=True``) each frame shifted in the table plane by the
    offsets of the picked object's and the anchor's observed centroids from the demo's, blended
    by ``transport`` (the approach and grasp follow the toy, the carry and drop the bowl; a demo
    without them replays as ``"centroid"``); ``"none"`` as recorded."""

    def __init__(self, demo: SceneDemo, *, relative: str = "centroid", pred_frames: int = _AUG.pred_frames,
                 lead_in_speed: float = 0.25, min_lead_in_s: float = 1.0, pose_search_deg: float = 60.0):
        if relative not in REPLAY_ANCHORS:
            raise ValueError(f"relative must be one of {REPLAY_ANCHORS}, got {relative!r}")
        if relative == "pose" and demo.anchor_points is None:
            raise ValueError("relative='pose' needs the demo's anchor_points (scene_demo records them)")
        self.demo, self.relative, self.pred_frames = demo, relative, int(pred_frames)
        self.lead_in_speed, self.min_lead_in_s = float(lead_in_speed), float(min_lead_in_s)
        self.pose_search_deg = float(pose_search_deg)
        self.start: EpisodeStart | None = None
        self.trajectory: np.ndarray | None = None
        self.T_episode_demo = np.eye(4)
        self.clock = 0

    def reset(self, start: EpisodeStart) -> None:
        if abs(start.control_dt - self.demo.dt) > 1e-9:
            raise ValueError(f"demo sampled every {self.demo.dt} s, episode control period {start.control_dt} s")
        self.start, self.trajectory, self.T_episode_demo, self.clock = start, None, np.eye(4), 0

    def _object_transform(self, observed: np.ndarray) -> np.ndarray:
        """(4, 4) base-frame motion taking the demo's object onto this episode's (``observed``:
        the anchor prompt's points (M, 3) at the first call)."""
        T = np.eye(4)
        if self.relative in ("centroid", "phases"):
            T[:3, 3] = observed.mean(axis=0) - self.demo.anchor
        elif self.relative == "pose":
            from aina_pipe.geometry.align import register_yaw_xy

            P = self.demo.anchor_points
            yaw, delta, _, _ = register_yaw_xy(P, observed, 0.0, search_deg=self.pose_search_deg)
            c, s = math.cos(yaw), math.sin(yaw)
            T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
            T[:3, 3] = observed.mean(axis=0) + delta - T[:3, :3] @ P.mean(axis=0)
            T[2, 3] = 0.0  # the same table: the object moved on it, not up or down (centroid heights are view-biased)
        return T

    def _registered(self, observed: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The demo's fingertips (T, 5, 3) moved onto this episode's objects (``observed`` (N, 3)
        points of the first call, ``mask`` (N,)); sets ``T_episode_demo`` (the first frame's)."""
        def of(prompt):
            return observed[(self.start.point_prompt == prompt) & mask]

        if self.relative == "phases" and self.demo.transport is not None:
            d_grasp = of(self.demo.grasp_prompt).mean(axis=0) - self.demo.grasp_points.mean(axis=0)
            d_place = of(self.demo.anchor_prompt).mean(axis=0) - self.demo.anchor
            d_grasp[2] = d_place[2] = 0.0  # the same table: the objects moved on it (centroid heights are view-biased)
            w = np.asarray(self.demo.transport, float)[:, None]
            shift = (1.0 - w) * d_grasp + w * d_place  # (T, 3)
            self.T_episode_demo = np.eye(4)
            self.T_episode_demo[:3, 3] = shift[0]
            return self.demo.fingertips + shift[:, None, :]
        T = self.T_episode_demo = self._object_transform(of(self.demo.anchor_prompt))
        return self.demo.fingertips @ T[:3, :3].T + T[:3, 3]

    def _lead_in(self, F: np.ndarray) -> np.ndarray:
        F0 = self.start.start_fingertips
        path = float(np.linalg.norm(F[0] - F0, axis=1).max())
        n = max(int(np.ceil(max(path / self.lead_in_speed, self.min_lead_in_s) / self.demo.dt)), 1)
        s = min_jerk(np.arange(n) / n)  # from 0 towards 1, 1 excluded
        if not self.demo.retargeted:
            return F0[None] + s[:, None, None] * (F[0] - F0)[None]
        from scipy.spatial.transform import Rotation, Slerp

        from aina_pipe.robot.retarget import hand_fingertips, hand_kinematics

        kin, _, _ = hand_kinematics()
        T0, T1 = kin.T_base_hand(self.start.start_q), self.T_episode_demo @ self.demo.T_base_hand[0]
        q0, q1 = self.start.start_q[7:], self.demo.q_hand[0]
        rot = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]])))(s).as_matrix()
        p = T0[:3, 3] + s[:, None] * (T1[:3, 3] - T0[:3, 3])
        return np.stack([hand_fingertips(q0 + si * (q1 - q0)) @ Ri.T + pi for si, Ri, pi in zip(s, rot, p)])

    def __call__(self, obs_objects, obs_mask, obs_fingertips) -> np.ndarray:
        if self.start is None:
            raise RuntimeError("ScriptedReplay needs reset(EpisodeStart) before the first call")
        if self.trajectory is None:
            F = self._registered(np.asarray(obs_objects, float)[-1], np.asarray(obs_mask, bool))
            self.trajectory = np.concatenate([self._lead_in(F), F])
        idx = np.clip(np.arange(self.clock, self.clock + self.pred_frames), 0, len(self.trajectory) - 1)
        self.clock += self.start.steps_per_call
        return self.trajectory[idx].copy()


def hold_still(obs_objects, obs_mask, obs_fingertips, pred_frames: int = _AUG.pred_frames) -> np.ndarray:
    """The "do nothing" baseline: the last observed fingertips (5, 3) repeated ``pred_frames`` times."""
    return np.repeat(np.asarray(obs_fingertips, float)[-1:], pred_frames, axis=0)
