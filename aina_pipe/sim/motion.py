"""Human-like task motions for the simulated right hand (:mod:`aina_pipe.sim.hand`).

Everything here is deterministic given an ``np.random.Generator``: the same seed
gives identical arrays, two seeds give different demos. Only numpy and scipy.

Trajectory primitive (:mod:`aina_pipe.sim.keyframes`)
-----------------------------------------------------
Point-to-point **minimum-jerk** segments (Flash & Hogan 1985):
``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵``, τ = t / duration, so velocity and acceleration are
zero at both ends of every segment. A motion is a chain of keyframes (wrist pose,
joint angles, phase label) joined by such segments: positions interpolate linearly
in ``s``, orientations by slerp in ``s`` (``scipy.spatial.transform.Slerp``), and
finger joints linearly in ``s``. Via points are keyframes too, so the hand comes to
rest at each one (zero velocity and acceleration at every segment end).

Task planners
-------------
:func:`plan_toaster`, :func:`plan_drawer`, :func:`plan_toy` (and :func:`plan_task`)
take the scene's interaction targets in the world frame (z up, metres) and return
a :class:`HandMotion` sampled at ``rate`` Hz (default 30; resample later). Every
frame carries a phase label from :data:`PHASES`:
``approach`` (rest → pre-contact pose, with via point, overshoot/correction and
hesitation), ``contact`` (the last move into contact, closing the grip),
``act`` (press / pull / lift-and-carry, with holds), ``release`` (let go) and
``retreat`` (move away and come to rest).

The person is assumed to stand on the side ``toward_user`` of the target (a
horizontal unit vector from the target towards the person; default −x). The hand
starts at rest, relaxed, 25–45 cm (sampled) from the target, measured from the
task's effector point (the pressing fingertip or the grip centre).

Per-demo variation (:class:`MotionStyle`, all drawn from the generator)
---------------------------------------------------------------------
- speed: a global duration factor U(0.65, 1.4) (±~40 %) times a per-segment
  factor U(0.85, 1.2); durations follow a Fitts-like law
  ``0.25 + 0.2·log2(1 + d/1 cm)`` s, stretched when needed so that wrist speed
  stays ≤ ~1 m/s, rotation ≤ 2.5 rad/s and every landmark ≤ :data:`MAX_SPEED`.
- approach: a via point 8–15 cm from the pre-contact pose in a direction sampled
  within ±60° azimuth of ``toward_user`` and 10–80° elevation (side, front or top),
  skipped with probability 0.3.
- overshoot/correction: with probability 0.6 the hand passes the pre-contact
  pose by 5–20 mm along its direction of travel (minus any component towards the
  object) and comes back.
- hesitation: pauses of 0.1–0.5 s before contact (p = 0.5) and before retreat
  (p = 0.3), plus an initial rest of 0.1–0.4 s.
- hand orientation: yaw ±25°, roll ±15–20° and task-dependent pitch ranges.
- grasp style and aperture: toaster ``point`` / ``point2`` (index or index+middle);
  drawer ``hook`` / ``hook2``; toy ``pinch`` / ``tripod`` / ``power_sphere``
  (``power_sphere`` for objects too big to pinch), pre-shape aperture the grasp's
  + the squeeze + 1–2.5 cm (whole-hand grasps 3–5 cm), squeeze 6–12 mm.
- retreat: 15–30 cm towards the user within ±50° azimuth, 10–60° elevation.
- physiological tremor (optional, default on): two sinusoids at 8–12 Hz with random
  direction and phase, 0.3–1.0 mm total amplitude, on the wrist position.
- the person's hand (:meth:`~aina_pipe.sim.hand.HandShape.sample`) unless given.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from aina_pipe.sim import hand as H
from aina_pipe.sim.keyframes import (PHASES, HandMotion, Keyframe, min_jerk, min_jerk_acceleration,  # noqa: F401
                                      min_jerk_path, min_jerk_segment, min_jerk_velocity, slerp_min_jerk,
                                      synthesize)

__all__ = [
    "PHASES", "MAX_SPEED", "min_jerk", "min_jerk_velocity", "min_jerk_acceleration",
    "min_jerk_segment", "min_jerk_path", "slerp_min_jerk", "Keyframe", "synthesize",
    "HandMotion", "MotionStyle", "sample_start", "plan_toaster", "plan_drawer", "plan_toy",
    "plan_task", "TASK_PLANNERS",
]

UP = np.array([0.0, 0.0, 1.0])
DEFAULT_TOWARD_USER = np.array([-1.0, 0.0, 0.0])
MAX_SPEED = 1.3          # m/s, cap on any landmark's frame-to-frame speed
_WRIST_SPEED = 1.0       # m/s, peak wrist speed used to lower-bound segment durations
_ROT_SPEED = 2.5         # rad/s, peak wrist angular speed
_JOINT_SPEED = 4.0       # rad/s, peak finger joint speed


# ----------------------------------------------------------------------------- variation
_U_KEYS = ("style", "hover", "lateral", "depth", "hold", "extra", "squeeze", "preshape", "lift",
           "release_h", "seg")

@dataclass
class MotionStyle:
    """Per-demo variation parameters (see the module docstring); :meth:`sample` draws them."""

    speed: float = 1.0                 # global duration factor (>1 = slower)
    segment_jitter: tuple[float, float] = (0.85, 1.2)
    approach_azimuth: float = 0.0      # rad, relative to toward_user
    approach_elevation: float = 0.6    # rad
    approach_via: bool = True
    approach_via_dist: float = 0.12
    overshoot: float = 0.0             # m (0 = none)
    hesitate_contact: float = 0.0      # s
    hesitate_retreat: float = 0.0      # s
    initial_rest: float = 0.2          # s
    start_dist: float = 0.35           # m
    start_azimuth: float = 0.0         # rad
    start_elevation: float = 0.1       # rad
    yaw: float = 0.0                   # rad, hand yaw about up
    roll: float = 0.0                  # rad, hand roll about the finger axis
    pitch_u: float = 0.5               # 0..1 position in the task's pitch range
    retreat_azimuth: float = 0.0
    retreat_elevation: float = 0.5
    retreat_dist: float = 0.22
    tremor: dict | None = None
    u: dict = field(default_factory=lambda: dict.fromkeys(_U_KEYS, 0.5))  # task-specific uniforms in [0, 1]

    @classmethod
    def sample(cls, rng: np.random.Generator, tremor: bool = True) -> "MotionStyle":
        def U(a, b):
            return float(rng.uniform(a, b))
        st = cls(
            speed=U(0.65, 1.4),
            approach_azimuth=U(-np.pi / 3, np.pi / 3),
            approach_elevation=U(np.radians(10), np.radians(80)),
            approach_via=bool(rng.uniform() > 0.3),
            approach_via_dist=U(0.08, 0.15),
            overshoot=U(0.005, 0.02) if rng.uniform() < 0.6 else 0.0,
            hesitate_contact=U(0.1, 0.5) if rng.uniform() < 0.5 else 0.0,
            hesitate_retreat=U(0.1, 0.5) if rng.uniform() < 0.3 else 0.0,
            initial_rest=U(0.1, 0.4),
            start_dist=U(0.25, 0.45),
            start_azimuth=U(-np.radians(35), np.radians(35)),
            start_elevation=U(-np.radians(10), np.radians(25)),
            yaw=U(-np.radians(25), np.radians(25)),
            roll=U(-np.radians(15), np.radians(15)),
            pitch_u=U(0.0, 1.0),
            retreat_azimuth=U(-np.radians(50), np.radians(50)),
            retreat_elevation=U(np.radians(10), np.radians(60)),
            retreat_dist=U(0.15, 0.30),
        )
        st.u = {k: float(rng.uniform()) for k in _U_KEYS}
        st._seg_rng = np.random.default_rng(rng.integers(2 ** 63))
        if tremor:
            st.tremor = {
                "amp": [x * U(0.3e-3, 1.0e-3) for x in (0.75, 0.45)],
                "freq": [U(8.0, 12.0), U(8.0, 12.0)],
                "phase": [U(0, 2 * np.pi), U(0, 2 * np.pi)],
                "dir": [_unit(rng.normal(size=3)).tolist(), _unit(rng.normal(size=3)).tolist()],
            }
        return st

    def segment_factor(self) -> float:
        rng = getattr(self, "_seg_rng", None)
        if rng is None:
            return 1.0
        return float(rng.uniform(*self.segment_jitter))

    def to_dict(self) -> dict:
        out = {k: v for k, v in self.__dict__.items() if not k.startswith("_")}
        return out


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _horizontal(v, up=UP) -> np.ndarray:
    v = np.asarray(v, float)
    h = v - np.dot(v, up) * up
    n = np.linalg.norm(h)
    if n < 1e-9:
        raise ValueError("direction has no horizontal component")
    return h / n


def _rot_about(axis, angle) -> np.ndarray:
    return Rotation.from_rotvec(_unit(axis) * angle).as_matrix()


def _direction(toward_user, azimuth, elevation, up=UP) -> np.ndarray:
    """Unit vector ``azimuth`` about up from toward_user, raised by ``elevation``."""
    h = _rot_about(up, azimuth) @ _horizontal(toward_user, up)
    return np.cos(elevation) * h + np.sin(elevation) * up


def _hand_rotation(forward_h, pitch, yaw, roll, up=UP) -> np.ndarray:
    """Wrist rotation: fingers along forward_h (horizontal) yawed by ``yaw``, pitched down by
    ``pitch``, back of the hand towards up, then rolled about the finger axis."""
    f = _rot_about(up, yaw) @ _horizontal(forward_h, up)
    x = np.cos(pitch) * f - np.sin(pitch) * up
    R = H.look_rotation(x, up)
    return _rot_about(R[:, 0], roll) @ R


def _lerp(a, b, u):
    return a + (b - a) * u


# ----------------------------------------------------------------------------- planning helper
class _Planner:
    """Builds keyframes by placing an effector point of the hand at world targets."""

    def __init__(self, shape: H.HandShape, style: MotionStyle, effector_fn):
        self.shape = shape
        self.style = style
        self.effector_fn = effector_fn  # HandPose (identity wrist) -> (3,) point in the wrist frame
        self.keys: list[Keyframe] = []
        self.eff: list[np.ndarray] = []

    def wrist_for(self, R, pose: H.HandPose, p_eff) -> np.ndarray:
        local = self.effector_fn(pose.with_wrist(np.eye(4)))
        return H.make_T(R, np.asarray(p_eff, float) - R @ local)

    def duration(self, T0, T1, q0, q1, slow: float = 1.0) -> float:
        d = np.linalg.norm(T1[:3, 3] - T0[:3, 3])
        ang = np.linalg.norm(Rotation.from_matrix(T0[:3, :3].T @ T1[:3, :3]).as_rotvec())
        dq = float(np.max(np.abs(np.asarray(q1) - np.asarray(q0)))) if len(q0) else 0.0
        base = (0.25 + 0.2 * np.log2(1.0 + d / 0.01)) * self.style.speed * self.style.segment_factor() * slow
        floor = 1.875 * max(d / _WRIST_SPEED, ang / _ROT_SPEED, dq / _JOINT_SPEED)
        return float(max(base, floor, 0.12))

    def add(self, pose: H.HandPose, R, p_eff, phase: str, duration: float | None = None, slow: float = 1.0):
        T = self.wrist_for(R, pose, p_eff)
        q = pose.joint_vector()
        if not self.keys:
            self.keys.append(Keyframe(T, q, 0.0, phase))
        else:
            prev = self.keys[-1]
            dur = self.duration(prev.T_world_wrist, T, prev.q, q, slow) if duration is None else duration
            self.keys.append(Keyframe(T, q, float(dur), phase))
        self.eff.append(np.asarray(p_eff, float))
        return T

    def hold(self, duration: float, phase: str):
        if duration > 0:
            prev = self.keys[-1]
            self.keys.append(Keyframe(prev.T_world_wrist.copy(), prev.q.copy(), float(duration), phase))
            self.eff.append(self.eff[-1])

    def reach(self, pose, R, p_eff, phase, via_dir=None, avoid=()):
        """Approach-style reach with optional via point (from ``via_dir``) and overshoot/correction.

        The overshoot never has a component along any unit vector in ``avoid`` (e.g. towards
        the object's surface)."""
        st = self.style
        p_eff = np.asarray(p_eff, float)
        prev_eff = self.eff[-1]
        if via_dir is not None and st.approach_via:
            via = p_eff + st.approach_via_dist * _unit(via_dir)
            # blend pose/orientation half way at the via point
            pv = H.HandPose.from_vector(0.5 * (self.keys[-1].q + pose.joint_vector()), shape=self.shape)
            Rv = Slerp([0, 1], Rotation.from_matrix(np.stack([self.keys[-1].T_world_wrist[:3, :3], R])))(0.6)
            self.add(pv, Rv.as_matrix(), via, phase)
            prev_eff = via
        if st.overshoot > 0:
            d = _unit(p_eff - prev_eff) if np.linalg.norm(p_eff - prev_eff) > 1e-6 else np.zeros(3)
            for a in avoid:
                a = _unit(a)
                d = d - max(float(d @ a), 0.0) * a
            if np.linalg.norm(d) > 0.2:
                self.add(pose, R, p_eff + st.overshoot * _unit(d), phase)
                self.add(pose, R, p_eff, phase, duration=_lerp(0.15, 0.3, st.u["extra"]) * st.speed)
                return
        self.add(pose, R, p_eff, phase)

    def motion(self, rate: float, task: str, contact_fingers, info: dict) -> HandMotion:
        tremor = self.style.tremor
        for _ in range(4):
            times, poses, phases = synthesize(self.keys, rate, self.shape, tremor)
            lms = np.stack([H.landmarks(p) for p in poses])
            v = np.linalg.norm(np.diff(lms, axis=0), axis=-1).max() * rate if len(lms) > 1 else 0.0
            if v <= MAX_SPEED:
                break
            f = v / MAX_SPEED * 1.05  # too fast somewhere: stretch every segment and redo
            for kf in self.keys[1:]:
                kf.duration *= f
        eff = np.stack([_world(p.T_world_wrist, self.effector_fn(p.with_wrist(np.eye(4)))) for p in poses])
        return HandMotion(times=times, poses=poses, landmarks=lms, fingertips=lms[:, list(H.FINGERTIP_INDICES)],
                          phases=phases, rate=float(rate), task=task, contact_fingers=tuple(contact_fingers),
                          effector=eff, shape=self.shape, keyframes=self.keys,
                          info={**info, "style": self.style.to_dict(), "shape": self.shape.to_dict()})


def _world(T, p):
    return T[:3, :3] @ p + T[:3, 3]


def _tips_mean(fingers):
    idx = list(fingers)

    def fn(pose):
        return H._local_landmarks(pose)[idx].mean(axis=0)
    return fn


def sample_start(planner: _Planner, target, toward_user, phase: str = "approach",
                 support_z: float | None = None):
    """Add the resting start keyframe: relaxed hand, effector ``style.start_dist`` from target,
    raised when needed so every landmark is >= 1.5 cm above ``support_z`` (world z, m)."""
    st = planner.style
    rest = H.relaxed(planner.shape)
    d = _direction(toward_user, st.start_azimuth, st.start_elevation)
    p = np.asarray(target, float) + st.start_dist * d
    R = _hand_rotation(-_horizontal(toward_user), np.radians(_lerp(5, 30, st.u["seg"])),
                       st.yaw * 0.8, st.roll * 1.5)
    if support_z is not None:
        T = planner.wrist_for(R, rest, p)
        low = (H._local_landmarks(rest) @ T[:3, :3].T + T[:3, 3])[:, 2].min()
        p = p + UP * max(0.0, support_z + 0.015 - low)
    planner.add(rest, R, p, phase)
    planner.hold(st.initial_rest, phase)
    return rest, R


def _retreat(planner: _Planner, ref_point, toward_user):
    st = planner.style
    planner.hold(st.hesitate_retreat, "retreat")
    d = _direction(toward_user, st.retreat_azimuth, st.retreat_elevation)
    rest = H.relaxed(planner.shape)
    R = _hand_rotation(-_horizontal(toward_user), np.radians(15), -st.yaw * 0.5, st.roll)
    planner.add(rest, R, np.asarray(ref_point, float) + st.retreat_dist * d, "retreat")
    planner.hold(_lerp(0.15, 0.4, st.u["hold"]), "retreat")


def _prepare(rng, shape, style, tremor, toward_user):
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator")
    shape = H.HandShape.sample(rng) if shape is None else shape
    style = MotionStyle.sample(rng, tremor=tremor) if style is None else style
    tu = DEFAULT_TOWARD_USER if toward_user is None else _horizontal(toward_user)
    return shape, style, tu


def _vec(targets, key, n=3):
    try:
        v = np.asarray(targets[key], dtype=np.float64)
    except KeyError:
        raise KeyError(f"missing interaction target {key!r}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(f"target {key!r} must be a finite ({n},) vector, got {v}")
    return v


# ----------------------------------------------------------------------------- toaster
def plan_toaster(targets: dict, rng: np.random.Generator, rate: float = 30.0, shape: H.HandShape | None = None,
                 toward_user=None, tremor: bool = True, style: MotionStyle | None = None,
                 grip_style: str | None = None) -> HandMotion:
    """Press the toaster lever: targets ``press_point`` (3,), ``press_dir`` (3,) unit (down), ``travel`` m.

    Pointing pose (index, or index+middle) above the lever, press along ``press_dir`` to
    ``travel`` + 5–9 mm beyond the press point, hold 0.2–0.6 s, release up, retreat.
    ``contact_fingers`` is (1,) or (1, 2); ``effector`` is the lowest of their tips
    (``info["presser"]``).
    """
    shape, st, tu = _prepare(rng, shape, style, tremor, toward_user)
    P = _vec(targets, "press_point")
    d = _unit(_vec(targets, "press_dir"))
    travel = float(targets["travel"])
    up = -d
    gs = grip_style or ("point" if st.u["style"] < 0.65 else "point2")
    if gs not in ("point", "point2"):
        raise ValueError("toaster grip_style must be 'point' or 'point2'")
    fingers = (1,) if gs == "point" else (1, 2)
    press = H.grip(gs, _lerp(0.75, 1.0, st.u["extra"]), shape)
    pitch = np.radians(_lerp(40.0, 75.0, st.pitch_u))
    R = _hand_rotation(-tu, pitch, st.yaw, st.roll, up=UP)
    # the effector is whichever pressing fingertip is lowest along press_dir in this pose
    tips_local = H._local_landmarks(press)[list(fingers)]
    presser = fingers[int(np.argmax(tips_local @ R.T @ d))]
    pl = _Planner(shape, st, _tips_mean((presser,)))
    sample_start(pl, P, tu)
    hover = P + up * _lerp(0.04, 0.08, st.u["hover"]) \
        + _horizontal(tu) * _lerp(-0.01, 0.02, st.u["lateral"])
    via_dir = _direction(tu, st.approach_azimuth, st.approach_elevation)
    pl.reach(press, R, hover, "approach", via_dir=via_dir, avoid=(d,))
    pl.hold(st.hesitate_contact, "approach")
    pl.add(press, R, P, "contact", slow=1.2)
    beyond = travel + 0.005 + _lerp(0.0, 0.004, st.u["depth"])
    pl.add(press, R, P + d * beyond, "act", slow=1.3)
    pl.hold(_lerp(0.2, 0.6, st.u["hold"]), "act")
    pl.add(press, R, P + up * _lerp(0.02, 0.04, st.u["release_h"]), "release")
    _retreat(pl, P, tu)
    return pl.motion(rate, "toaster", fingers, {"grip_style": gs, "presser": presser, "press_beyond": beyond, "pitch": float(pitch),
                                                 "targets": _jsonable(targets)})


# ----------------------------------------------------------------------------- drawer
def plan_drawer(targets: dict, rng: np.random.Generator, rate: float = 30.0, shape: H.HandShape | None = None,
                toward_user=None, tremor: bool = True, style: MotionStyle | None = None,
                grip_style: str | None = None) -> HandMotion:
    """Open the drawer: targets ``handle`` (3,), ``pull_dir`` (3,) unit, ``travel`` m, and
    optionally ``handle_radius`` m (half the bar's thickness along pull_dir, default 0.006)
    and ``clearance`` m (how deep behind the handle centre the hand may reach, i.e. the
    handle's stand-off from the drawer front; default 0.035).

    Fingers come down just behind the handle (relative to ``pull_dir``) and hook it, pull
    along ``pull_dir`` by ``travel`` + 1–2.5 cm, open the hook, retreat. ``contact_fingers``
    (1, 2, 3) for ``hook`` or (1, 2) for ``hook2``; ``effector`` is their mean tip.
    """
    shape, st, tu = _prepare(rng, shape, style, tremor, toward_user)
    Hd = _vec(targets, "handle")
    u = _unit(_vec(targets, "pull_dir"))
    travel = float(targets["travel"])
    up = UP - np.dot(UP, u) * u
    up = _unit(up) if np.linalg.norm(up) > 1e-6 else np.array([0.0, 1.0, 0.0])
    gs = grip_style or ("hook" if st.u["style"] < 0.6 else "hook2")
    if gs not in ("hook", "hook2"):
        raise ValueError("drawer grip_style must be 'hook' or 'hook2'")
    fingers = (1, 2, 3) if gs == "hook" else (1, 2)
    pl = _Planner(shape, st, _tips_mean(fingers))
    sample_start(pl, Hd, tu)

    c_closed = _lerp(0.9, 1.0, st.u["extra"])
    closed = H.grip(gs, c_closed, shape)
    pre = H.grip(gs, _lerp(0.3, 0.5, st.u["preshape"]), shape)
    pitch = np.radians(_lerp(0.0, 25.0, st.pitch_u))
    R = _hand_rotation(-u, pitch, st.yaw * 0.6, st.roll, up=up)
    radius = float(targets.get("handle_radius", 0.006))
    clearance = float(targets.get("clearance", 0.035))
    behind = radius + _lerp(0.004, 0.010, st.u["depth"])
    below = _lerp(0.003, 0.010, st.u["lateral"])
    grasp_tip = Hd - u * behind - up * below

    def depth_range(p_eff):  # (deepest landmark, least-deep contact tip) behind the handle centre
        Tc = pl.wrist_for(R, closed, p_eff)
        lm = H._local_landmarks(closed) @ Tc[:3, :3].T + Tc[:3, 3] - Hd
        return float(np.max(-lm @ u)), float(np.min(-lm[list(fingers)] @ u))
    # every contact tip must end >= 2 mm behind the bar's back; the curled knuckles reach
    # deeper than the tips, so also keep every landmark within the handle's clearance
    # (stand-off from the drawer front) where that does not conflict
    # (stand-off from the drawer front); where both cannot hold, curl the hook less
    tip0 = grasp_tip
    for c_hook in np.linspace(c_closed, 0.6, 9):
        closed = H.grip(gs, float(c_hook), shape)
        grasp_tip = tip0
        deepest, least = depth_range(grasp_tip)
        if least < radius + 0.002:
            grasp_tip = grasp_tip - u * (radius + 0.002 - least)
        deepest, least = depth_range(grasp_tip)
        shift = float(np.clip(deepest - clearance, 0.0, max(least - radius - 0.002, 0.0)))
        grasp_tip = grasp_tip + u * shift
        if deepest - shift <= clearance + 1e-4:
            break
    behind = float(-(grasp_tip - Hd) @ u)
    # hover with the tips straight above where they will hook, then come down behind the bar
    above = grasp_tip + up * (below + radius + _lerp(0.025, 0.045, st.u["hover"]))
    via_dir = _direction(u, st.approach_azimuth * 0.75, st.approach_elevation * 0.75, up=UP)
    pl.reach(pre, R, above, "approach", via_dir=via_dir, avoid=(-u, -up))
    pl.hold(st.hesitate_contact, "approach")
    pl.add(closed, R, grasp_tip, "contact", slow=1.2)
    pull = travel + _lerp(0.01, 0.025, st.u["hold"])
    pl.add(closed, R, grasp_tip + u * pull, "act", slow=1.4)
    pl.hold(_lerp(0.05, 0.3, st.u["release_h"]), "act")
    opened = H.grip(gs, 0.15, shape)
    pl.add(opened, R, grasp_tip + u * (pull + 0.015) + up * 0.03, "release")
    _retreat(pl, Hd + u * pull, tu)
    m = pl.motion(rate, "drawer", fingers, {"grip_style": gs, "pull": pull, "behind": behind,
                                             "hook_closure": float(c_hook),
                                             "pitch": float(pitch), "targets": _jsonable(targets)})
    # how far any landmark reaches behind / below the handle centre while hooked (lets the
    # scene check the handle's stand-off from the drawer front)
    c0, c1 = m.phase_span("contact")
    a0, a1 = m.phase_span("act")
    hooked = m.landmarks[c1 - 1] - Hd
    m.info["max_behind_handle"] = float(np.max(-hooked @ u))
    m.info["max_below_handle"] = float(np.max(-hooked @ up))
    return m


# ----------------------------------------------------------------------------- toy
_TOY_GRIPS = ("pinch", "pinch_pad", "tripod", "power", "power_sphere")


@dataclass(frozen=True)
class _Toy:
    """The toy as the planner sees it (world frame, m): centre ``G`` (the grasp point), ``place``
    point, ``size``, half extents ``semi`` (3,) in the object frame, ``R_obj`` world <- object,
    and the fingertip pads' contact radius ``pad``."""

    G: np.ndarray
    place: np.ndarray
    size: float
    semi: np.ndarray
    R_obj: np.ndarray
    pad: float

    @classmethod
    def from_targets(cls, targets: dict) -> "_Toy":
        size = float(targets["object_size"])
        return cls(G=_vec(targets, "grasp_point"), place=_vec(targets, "place_point"), size=size,
                   semi=0.5 * np.asarray(targets.get("object_extents", (size, size, size)), float),
                   R_obj=np.asarray(targets.get("object_rotation", np.eye(3)), float),
                   pad=float(targets.get("fingertip_radius", 0.0)))

    @property
    def narrow(self) -> float:
        """Direction (rad, about up) of the toy's shortest horizontal chord."""
        thetas = np.linspace(0.0, np.pi, 90, endpoint=False)
        dirs = np.stack([np.cos(thetas), np.sin(thetas), np.zeros_like(thetas)], axis=1) @ self.R_obj
        return float(thetas[np.argmax(np.linalg.norm(dirs / self.semi, axis=1))])

    @property
    def support_z(self) -> float:
        """Height of the toy's bottom: the table."""
        return self.G[2] - float(np.linalg.norm(self.R_obj[2] * self.semi))

    def pad_depths(self, pose, gs: str, R: np.ndarray, centre_w: np.ndarray) -> np.ndarray:
        """How far the thumb and each opposing pad press into the toy (m, < 0: a gap) with the
        grip centre at ``centre_w`` (the toy as its ellipsoid, radial distance)."""
        lm = H._local_landmarks(pose)
        tips = (lm[[0, *H.opposing_fingers(gs)]] - H.grip_centre(pose, gs, frame="wrist")) @ R.T + centre_w
        q = (tips - self.G) @ self.R_obj
        k = np.linalg.norm(q / self.semi, axis=1)
        return self.pad - (1.0 - 1.0 / k) * np.linalg.norm(q, axis=1)


@dataclass(frozen=True)
class _ToyGrip:
    """A planned grip: the closed pose and its closure, the hand rotation (world <- wrist), its
    pitch (rad) and the grip centre (world, m)."""

    closed: H.HandPose
    closure: float
    R: np.ndarray
    pitch: float
    centre: np.ndarray


def _toy_grip_style(st: MotionStyle, grip_style: str | None) -> str:
    gs = ("pinch", "tripod", "power_sphere")[min(2, int(st.u["style"] * 3))] if grip_style is None else grip_style
    if gs not in _TOY_GRIPS:
        raise ValueError(f"toy grip_style {gs!r} is not a grasp")
    return gs


def _toy_squeeze(st: MotionStyle) -> float:
    """How far (m) the grip closes beyond the toy's chord: each pad presses in by half of it."""
    return _lerp(0.006, 0.012, st.u["squeeze"])


def _plan_toy_grip(toy: _Toy, gs: str, st: MotionStyle, shape: H.HandShape, tu) -> _ToyGrip:
    """The grip of style ``gs``: the grip centre 4–10 mm below the toy's centre, the closed grip's
    axis within ±5° of horizontal and across the toy's narrow side (±10°); the centre slides along
    the axis until the thumb and the opposing pads press in equally, and the closure is the one
    where they press ``squeeze / 2``."""
    squeeze = _toy_squeeze(st)
    tilt = np.radians(_lerp(-5.0, 5.0, st.pitch_u))
    drop = _lerp(0.004, 0.010, st.u["hover"])  # grip centre below the toy's centre
    aim = np.radians(_lerp(-10.0, 10.0, st.u["depth"]))  # grip axis vs the toy's narrow side
    narrow = toy.narrow
    opp = list(H.opposing_fingers(gs))
    c = H.closure_for_aperture(gs, max(toy.size - squeeze, 0.0), shape)
    centre_w = toy.G - UP * drop
    for _ in range(3):
        closed = H.grip(gs, c, shape)
        lm = H._local_landmarks(closed)
        axis = lm[opp].mean(axis=0) - lm[0]
        pitch = _level_pitch(axis, tu) + tilt
        # yaw the hand (about up, which turns the grip axis by the same angle) so the grip
        # goes across the toy's narrow side, as people orient their hand to an object
        a0 = _hand_rotation(-tu, pitch, st.yaw, st.roll) @ axis
        turn = (narrow - np.arctan2(a0[1], a0[0]) + np.pi / 2) % np.pi - np.pi / 2 + aim
        R = _hand_rotation(-tu, pitch, st.yaw + turn, st.roll)
        a_w = _unit(R @ axis)
        cs = np.linspace(0.0, 1.0, 101)
        press = []
        for ci in cs:
            pose = H.grip(gs, float(ci), shape)
            d = toy.pad_depths(pose, gs, R, centre_w)
            shift = 0.5 * (d[1:].mean() - d[0])          # + along the axis: toward the fingers
            d = toy.pad_depths(pose, gs, R, centre_w + shift * a_w)
            press.append((min(d[0], d[1:].mean()), shift))
        k = next((i for i, (p, _) in enumerate(press) if p >= 0.5 * squeeze), len(cs) - 1)
        c, shift = float(cs[k]), press[k][1]
    centre_w = centre_w + shift * a_w
    return _ToyGrip(H.grip(gs, c, shape), c, R, pitch, centre_w)


def _toy_preshape_aperture(grip: _ToyGrip, gs: str, st: MotionStyle, shape: H.HandShape) -> tuple[float, float]:
    """(pre-shape aperture, the style's widest aperture), m: the grasp's aperture plus the squeeze
    plus a clearance beyond the pads' contact (1–2.5 cm; whole-hand grasps 3–5 cm)."""
    clearance = (_lerp(0.03, 0.05, st.u["preshape"]) if gs.startswith("power")
                 else _lerp(0.01, 0.025, st.u["preshape"]))
    pre_ap = H.grip_aperture(grip.closed, gs) + _toy_squeeze(st) + clearance
    return pre_ap, H.grip_aperture(H.grip(gs, 0.0, shape), gs)


def _toy_grasp(toy: _Toy, gs: str, st: MotionStyle, shape: H.HandShape, tu):
    """(style, grip, pre-shape closure, pre-shape aperture): a pinch or tripod the hand cannot
    open wide enough for becomes a whole-hand ``power_sphere``."""
    grip = _plan_toy_grip(toy, gs, st, shape, tu)
    pre_ap, max_ap = _toy_preshape_aperture(grip, gs, st, shape)
    if pre_ap > max_ap and not gs.startswith("power"):
        gs = "power_sphere"
        grip = _plan_toy_grip(toy, gs, st, shape, tu)
        pre_ap, max_ap = _toy_preshape_aperture(grip, gs, st, shape)
    pre_ap = min(pre_ap, max_ap - 0.002)
    return gs, grip, H.closure_for_aperture(gs, pre_ap, shape), pre_ap


def _toy_pick(pl: _Planner, toy: _Toy, grip: _ToyGrip, pre, st: MotionStyle, tu) -> tuple[np.ndarray, float]:
    """Approach, descend and close on the toy, its lowest landmark kept above the table; returns
    the grip centre used and how far it was lifted for that (m)."""
    R, Gc = grip.R, grip.centre
    Tg = pl.wrist_for(R, grip.closed, Gc)
    low = (H._local_landmarks(grip.closed) @ Tg[:3, :3].T + Tg[:3, 3])[:, 2].min()
    lift_fix = float(np.clip(toy.support_z + toy.pad + 0.002 - low, 0.0, 0.3 * toy.size))
    Gc = Gc + UP * lift_fix
    above = Gc + UP * _lerp(0.06, 0.09, st.u["hover"])
    via_dir = _direction(tu, st.approach_azimuth, max(st.approach_elevation, np.radians(30)))
    pl.reach(pre, R, above, "approach", via_dir=via_dir, avoid=(-UP,))
    pl.hold(st.hesitate_contact, "approach")
    pl.add(pre, R, Gc, "contact", slow=1.2)
    pl.add(grip.closed, R, Gc, "contact", duration=_lerp(0.25, 0.5, st.u["seg"]) * st.speed)
    pl.hold(_lerp(0.05, 0.2, st.u["hold"]), "contact")
    return Gc, lift_fix


def _toy_carry_and_drop(pl: _Planner, toy: _Toy, grip: _ToyGrip, Gc: np.ndarray, gs: str, c_pre: float,
                        st: MotionStyle, shape: H.HandShape, tu) -> tuple[float, float]:
    """Lift 10–20 cm, carry (turning up to ±0.2 rad about up) to 6–12 cm above the place point,
    open and retreat; returns (lift, release height), m."""
    lift = _lerp(0.10, 0.20, st.u["lift"])
    top = Gc + UP * lift
    pl.add(grip.closed, grip.R, top, "act", slow=1.1)
    release_h = _lerp(0.06, 0.12, st.u["release_h"])
    over = toy.place + UP * release_h
    carry_z = max(top[2], over[2] + 0.02)
    R_carry = _rot_about(UP, _lerp(-0.2, 0.2, st.u["lateral"])) @ grip.R
    carry = np.array([toy.place[0], toy.place[1], carry_z])
    pl.add(grip.closed, R_carry, carry, "act")
    pl.add(grip.closed, R_carry, over, "act")
    pl.hold(_lerp(0.05, 0.25, st.u["extra"]), "act")
    opened = H.grip(gs, max(0.0, c_pre - 0.1), shape)
    pl.add(opened, R_carry, over + UP * 0.01, "release", duration=_lerp(0.25, 0.45, st.u["seg"]) * st.speed)
    _retreat(pl, over, tu)
    return lift, release_h


def plan_toy(targets: dict, rng: np.random.Generator, rate: float = 30.0, shape: H.HandShape | None = None,
             toward_user=None, tremor: bool = True, style: MotionStyle | None = None,
             grip_style: str | None = None) -> HandMotion:
    """Pick the toy and drop it: targets ``grasp_point`` (3,), ``object_size`` m, ``place_point`` (3,),
    optionally ``object_extents`` (3,) full extents in the object frame, ``object_rotation``
    (3, 3) world <- object, and ``fingertip_radius`` m (the pads' contact radius).

    Pre-shape (aperture = the grasp's + the squeeze + 1–2.5 cm, 3–5 cm for whole-hand grasps)
    6–9 cm above the toy, descend to a grip centre 4–10 mm below the toy's centre with the grip
    axis within ±5° of horizontal (fingers above the equator squeeze the toy into the table and
    slide off when lifting), close until each pad presses 3–6 mm into the toy's chord along the
    grip axis, lift 10–20 cm, carry to 6–12 cm above ``place_point``, open, retreat. ``effector``
    is the grip centre (mid thumb tip / opposing tips); ``contact_fingers`` are the thumb plus the
    opposing fingers.
    """
    shape, st, tu = _prepare(rng, shape, style, tremor, toward_user)
    toy = _Toy.from_targets(targets)
    gs, grip, c_pre, pre_ap = _toy_grasp(toy, _toy_grip_style(st, grip_style), st, shape, tu)
    pre = H.grip(gs, c_pre, shape)
    fingers = (0, *H.opposing_fingers(gs))

    def centre(pose):
        return H.grip_centre(pose, gs, frame="wrist")
    pl = _Planner(shape, st, centre)
    sample_start(pl, toy.G, tu, support_z=toy.support_z)
    Gc, lift_fix = _toy_pick(pl, toy, grip, pre, st, tu)
    lift, release_h = _toy_carry_and_drop(pl, toy, grip, Gc, gs, c_pre, st, shape, tu)
    return pl.motion(rate, "toy", fingers, {
        "grip_style": gs, "closure_pre": c_pre, "closure_grasp": grip.closure, "pre_aperture": pre_ap,
        "grasp_aperture": H.grip_aperture(grip.closed, gs), "squeeze": _toy_squeeze(st), "lift": lift,
        "release_height": release_h, "pitch": float(grip.pitch), "lift_fix": lift_fix,
        "targets": _jsonable(targets)})


def _level_pitch(axis_local, toward_user) -> float:
    """Pitch (rad, 0..90°) for which the wrist-frame ``axis_local`` is closest to horizontal."""
    best, best_p = np.inf, 0.0
    for p in np.radians(np.linspace(0.0, 90.0, 181)):
        R = _hand_rotation(-toward_user, p, 0.0, 0.0)
        z = abs((R @ axis_local)[2]) / np.linalg.norm(axis_local)
        if z < best - 1e-12:
            best, best_p = z, p
    return float(best_p)


def _jsonable(targets: dict) -> dict:
    return {k: (np.asarray(v).tolist() if np.ndim(v) else float(v)) for k, v in targets.items()}


TASK_PLANNERS = {"toaster": plan_toaster, "drawer": plan_drawer, "toy": plan_toy}


def plan_task(task: str, targets: dict, rng: np.random.Generator, **kwargs) -> HandMotion:
    """Dispatch to the planner for ``task`` (``toaster``, ``drawer`` or ``toy``)."""
    try:
        fn = TASK_PLANNERS[task]
    except KeyError:
        raise ValueError(f"no hand-motion planner for task {task!r}; known: {sorted(TASK_PLANNERS)}") from None
    return fn(targets, rng, **kwargs)
