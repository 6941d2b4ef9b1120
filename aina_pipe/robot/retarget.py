"""Human hand → Ability Hand retargeting of fingertip trajectories.

A person's five fingertips are not a configuration the robot hand can take: its fingers are
1-DOF (MCP with the PIP coupled) and move in a plane, the thumb has two joints, the palm is
longer.  Fed to the fingertip IK as they are, a person's pointing or hooking hand becomes a
least-squares compromise 2–7 cm off every target, often turned fingers-up and colliding with
the object (measured: the in-scene demo's human fingertips replayed through the IK succeed on
0–2 of 10 placements, the retargeted ones on 3–5; benchmarks/evaluation.py).

:func:`retarget_fingertips` maps each frame onto the robot hand: the hand base takes the human
wrist's orientation (:data:`R_WRIST_HAND`: robot fingers along the human's distal axis, palm on
the palm side), pitched a further ``pitch_offset`` (rad) fingers-down about its lateral axis;
each finger takes the MCP angle (the thumb its rotator/flexor pair) that puts its tip nearest
the human's in that hand frame; the hand is translated so the robot's mapped fingertips
(``contact_map`` {robot finger: human finger}) land on the human ones on average; the last two
steps alternate a few times.  The output is what the robot can reach exactly (given the arm
reaches the hand pose), with the task-relevant fingertips where the person had theirs.

Which fingers matter comes from the data (:func:`finger_contacts` / :func:`contact_fingers`:
fingertips that come within ``radius_m`` of the object points, or when none does those nearer
than the widest gap between the fingers' closest approaches) and the task's contact style (:func:`contact_map`):
``"fingers"`` maps each contact finger onto itself; ``"press"`` maps the robot's index onto the
human's lowest finger while in contact (a press is made with the robot's index whatever finger the
person used: the index is the hand's outermost finger on the thumb side, so the rest of the
hand stays clear of the object the lever sticks out of) and tucks every other finger
(:func:`tucked_fingers`: fingers curled, thumb into the palm — a pointing hand), since a
free finger placed where the person's was meets the object before the press is down (the
thumb's phalanx on the toaster's top, measured).  ``"hook"`` hooks with the robot's index,
middle and ring, each onto the person's same finger, and tucks the thumb and pinky (the retarget
stage's ``hook_fingers``): the robot's pinky, placed where the
person's curled one was, landed on top of the drawer's handle bar and held the hook above it (the
in-scene demo's training episode replayed on 0 of 10 placements with them free, 10 of 10 with
thumb and pinky tucked); and the contact test, run on the glasses' view of the handle, is no
guide to which fingers hook: on the drawer's 50 simulated wild demos (whose person hooks with the
index and middle, or those and the ring) it names the thumb on 24, the pinky on 5, and misses the
index or the middle on 19.  ``"hook_contact"`` maps each contact finger onto itself and tucks the
others.

Frames: any one right-handed frame with z up (world or robot base), metres, radians; fingers
in Aria's order thumb, index, middle, ring, pinky (0–4); the wrist frame is Aria's / the
simulator's (x distal, y radial, z dorsal), built from landmarks by :func:`wrist_frames`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from aina_pipe.params.retarget import RetargetParams as _RETARGET  # what counts as contact

# robot hand axes in the human wrist frame (columns): x = -radial, y (palm normal) = -dorsal, z = distal
R_WRIST_HAND = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
CONTACT_STYLES = ("fingers", "press", "hook", "hook_contact")


@dataclass(frozen=True)
class TaskHand:
    """How the robot hand does a task: ``contact`` style (:data:`CONTACT_STYLES`) and the hand's
    pitch offset (deg, fingers down) relative to the person's wrist."""

    contact: str
    pitch_offset_deg: float


# Pitch offsets measured with benchmarks/evaluation.py's sweep_pitch_offset (the in-scene demo
# retargeted with the simulator's true wrist poses and replayed on its own placement, demo seeds
# 1000-1007 / 2000-2007 / 3100-3107; successes of 8 per pitch offset in degrees):
#   toaster  0: 1   15: 2   30: 4   45: 2
#   drawer   0: 5   25: 2   40: 6   50: 7   60: 5
#   toy      0: 8   10: 5   20: 2
# Not monotonic: success hinges on a few mm of hand-object clearance.  Failures seen: with the
# human's pitch the robot's hooked fingers (two segments, longer than a person's curled three)
# catch the drawer's front panel on the way down behind the handle; the palm's radial edge and
# the thumb (beside the pressing index, over the toaster) meet the toaster's top before the
# lever is down 80 % (the person's fingertips are independent spheres in the demo).  The drawer's
# row has the hook's fingers free; tucked (``"hook"``), 50° replays the training set's in-scene
# episode on 10 of 10 placements (docs/closed-loop.md).  A task not listed gets ``TaskHand("fingers", 0.0)``.
TASK_HAND = {"toaster": TaskHand("press", 30.0), "drawer": TaskHand("hook", 50.0), "toy": TaskHand("fingers", 0.0)}


def task_contact_style(task: str, overrides: dict | None = None) -> str:
    """The contact style of ``task``: ``overrides`` (the retarget stage's ``contact_style``
    {task: style}) over :data:`TASK_HAND`'s, ``"fingers"`` for a task not listed."""
    return (overrides or {}).get(task, TASK_HAND.get(task, TaskHand("fingers", 0.0)).contact)
# Aria landmark indices (aina_pipe.sources.aria.HAND_LANDMARK_NAMES)
WRIST, INDEX_MCP, MIDDLE_MCP, PINKY_MCP = 5, 8, 11, 17
WRIST_LANDMARKS = (WRIST, INDEX_MCP, MIDDLE_MCP, PINKY_MCP)  # what wrist_frames needs
# A hand whose contact the cameras do not see (a drawer's hook: the handle is hidden from the in-scene
# cameras, its fingertips stay 3-5 cm from the nearest point) is in contact within this of its closest
# approach (the replay's contact frame, val_contact_error).
CONTACT_SLACK_M = 0.01


def contact_reach(closest_m: float, radius_m: float) -> float:
    """The distance (m) within which a fingertip counts as in contact: ``radius_m``, or the closest
    approach ``closest_m`` plus :data:`CONTACT_SLACK_M` when that is farther (a contact the
    cameras do not see)."""
    return max(float(radius_m), float(closest_m) + CONTACT_SLACK_M)


@lru_cache(maxsize=1)
def hand_kinematics():
    """(kinematics, q13 at ARM_HOME with the hand open, T_base_hand there) — shared, built once."""
    from aina_pipe.robot.kinematics import RobotKinematics
    from aina_pipe.robot.model import ARM_HOME

    kin = RobotKinematics()
    q = np.array(ARM_HOME + (0.0,) * 6)
    return kin, q, kin.T_base_hand(q)


def hand_fingertips(q_hand) -> np.ndarray:
    """Robot fingertips (5, 3) in the hand-base frame (m) of hand joints ``q_hand`` (6,) rad
    (``ACTUATED_JOINTS[7:]`` order)."""
    kin, q, T = hand_kinematics()
    q = q.copy()
    q[7:] = q_hand
    return (kin.fingertips(q) - T[:3, 3]) @ T[:3, :3]


@lru_cache(maxsize=1)
def finger_tables(n_finger: int = 176, n_thumb: int = 48):
    """Robot fingertips in the hand-base frame (m) over a grid of each finger's joints:
    ``(angles (n,), tips (4, n, 3))`` for index..pinky MCP and ``(pairs (m, 2), tips (m, 3))``
    for the thumb (rotator, flexor).  A fingertip depends on its own finger's joints only."""
    from aina_pipe.robot.model import FLEXOR_RANGE, MCP_RANGE, ROTATOR_RANGE

    angles = np.linspace(*MCP_RANGE, n_finger)
    finger = np.stack([hand_fingertips([a] * 4 + [0.0, 0.0])[1:] for a in angles], axis=1)
    rot, flex = np.meshgrid(np.linspace(*ROTATOR_RANGE, n_thumb), np.linspace(*FLEXOR_RANGE, n_thumb), indexing="ij")
    pairs = np.column_stack([rot.ravel(), flex.ravel()])
    thumb = np.stack([hand_fingertips([0.0] * 4 + [r, f])[0] for r, f in pairs])
    return (angles, finger), (pairs, thumb)


def wrist_frames(landmarks) -> np.ndarray:
    """Wrist poses T (T, 4, 4) from Aria's 21 hand landmarks (T, 21, 3): origin at the wrist,
    x towards the middle-finger MCP (distal), y along pinky MCP → index MCP made orthogonal
    (radial), z = x × y (dorsal for a right hand; on the simulated hand within 4–5° of the
    model's wrist frame, the palm's arch).  Frames missing one of these landmarks are all NaN."""
    L = np.asarray(landmarks, float)
    x = L[:, MIDDLE_MCP] - L[:, WRIST]
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    y = L[:, INDEX_MCP] - L[:, PINKY_MCP]
    y = y - (y * x).sum(axis=1, keepdims=True) * x
    y = y / np.linalg.norm(y, axis=1, keepdims=True)
    T = np.zeros((len(L), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = x, y, np.cross(x, y)
    T[:, :3, 3] = L[:, WRIST]
    T[:, 3, 3] = 1.0
    T[~np.isfinite(T).all(axis=(1, 2))] = np.nan
    return T


def fill_palm(landmarks) -> np.ndarray:
    """``landmarks`` (T, 21, 3) with a palm landmark (one of :data:`WRIST_LANDMARKS`) that a frame
    lacks while it has the other three put where the rigid palm of the nearest frame that has all
    four says (the rigid motion of the three onto that frame's, Kabsch): the wrist pose survives
    an occluded MCP joint (in scene the index MCP is lost above the toy's bowl, the whole carry and
    release).  Any one frame, m; a new array."""
    L = np.array(landmarks, float)
    idx = np.array(WRIST_LANDMARKS)
    ok = np.isfinite(L[:, idx]).all(axis=2)  # (T, 4)
    full = np.flatnonzero(ok.all(axis=1))
    for t in np.flatnonzero(ok.sum(axis=1) == 3) if len(full) else ():
        r = full[np.argmin(np.abs(full - t))]
        have = idx[ok[t]]
        R, c_ref, c_now = _rigid(L[r, have], L[t, have])
        missing = idx[~ok[t]][0]
        L[t, missing] = (L[r, missing] - c_ref) @ R.T + c_now
    return L


def _rigid(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R, centroid of A, centroid of B) of the rotation taking points ``A`` (K, 3) onto ``B``."""
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    return Vt.T @ D @ U.T, ca, cb


def finger_distances(fingertips, object_points, object_visible) -> np.ndarray:
    """(T, 5) each fingertip's distance to the nearest visible object point in that frame (inf where
    the fingertip or every point is unknown).  ``fingertips`` (T, 5, 3), ``object_points`` (T, N, 3),
    ``object_visible`` (T, N), one frame, m."""
    from scipy.spatial import cKDTree

    F = np.asarray(fingertips, float)
    O = np.asarray(object_points, float)
    V = np.asarray(object_visible, bool) & np.isfinite(O).all(axis=-1)
    out = np.full(F.shape[:2], np.inf)
    for t in range(len(F)):
        ok = np.isfinite(F[t]).all(axis=1)
        if ok.any() and V[t].any():
            out[t, np.flatnonzero(ok)] = cKDTree(O[t][V[t]]).query(F[t][ok])[0]
    return out


def finger_contacts(fingertips, object_points, object_visible, *,
                    radius_m: float = _RETARGET.contact_radius_m) -> np.ndarray:
    """(T, 5) bool: fingertip within ``radius_m`` of a visible object point in that frame
    (:func:`finger_distances`)."""
    return finger_distances(fingertips, object_points, object_visible) <= radius_m


def contact_fingers(contacts, min_frames: int = 3, distances=None) -> tuple[int, ...]:
    """Fingers (0–4) in contact (:func:`finger_contacts`, (T, 5)) on at least ``min_frames`` frames.
    None is, and ``distances`` (T, 5) (:func:`finger_distances`) are given: the fingers nearer than
    the widest gap between the fingers' closest approaches, sorted — what touches a part the cameras
    do not see (the in-scene cameras look at the drawer from behind: its handle is hidden by the
    carcass, and the hooking fingertips come to 3.7, 4.6 and 4.7 cm of the nearest point, the
    pinky and thumb to 6.6 and 7.7 cm)."""
    found = tuple(int(i) for i in np.flatnonzero(np.asarray(contacts, bool).sum(axis=0) >= min_frames))
    if found or distances is None:
        return found
    closest = np.asarray(distances, float).min(axis=0)  # (5,)
    seen = np.flatnonzero(np.isfinite(closest))
    if len(seen) < 2:
        return tuple(int(i) for i in seen)
    order = seen[np.argsort(closest[seen])]
    cut = int(np.argmax(np.diff(closest[order]))) + 1
    return tuple(sorted(int(i) for i in order[:cut]))


def finger_indices(names) -> tuple[int, ...]:
    """Finger names (thumb .. pinky) as indices 0-4."""
    from aina_pipe.robot.model import FINGERTIP_NAMES

    return tuple(FINGERTIP_NAMES.index(n) for n in names)


def contact_map(style: str, fingers: tuple[int, ...], fingertips=None, contact_frames=None, *,
                hook_fingers=tuple(_RETARGET().hook_fingers)) -> dict[int, int]:
    """{robot finger: human finger} for a contact ``style`` (see the module docstring).
    ``"fingers"`` / ``"hook_contact"``: each contact finger onto itself (every finger if none touched).
    ``"hook"``: ``hook_fingers`` (names), each onto itself, whatever ``fingers`` holds.  ``"press"``:
    the robot's index onto the person's lowest finger (index..pinky, min mean z) over the
    ``contact_frames`` (T,) bool — whatever the contact test found (tracked clouds are noisy: a
    thumb resting near the object can be the only finger "in contact") — or over every frame
    when there is none; needs ``fingertips`` (T, 5, 3)."""
    if style not in CONTACT_STYLES:
        raise ValueError(f"contact style must be one of {CONTACT_STYLES}, got {style!r}")
    if style in ("fingers", "hook_contact"):
        return {i: i for i in (fingers or range(5))}
    if style == "hook":
        return {i: i for i in sorted(finger_indices(hook_fingers))}
    F = np.asarray(fingertips, float)[:, 1:]
    sel = np.asarray(contact_frames, bool) if contact_frames is not None else np.zeros(len(F), bool)
    if not (sel & np.isfinite(F).all(axis=(1, 2))).any():
        sel = np.ones(len(F), bool)
    z = np.nanmean(F[sel][..., 2], axis=0)
    return {1: 1 + int(np.nanargmin(z))}


def press_point(fingertips, object_points, object_visible, *, radius_m: float = _RETARGET.contact_radius_m,
                reach_m: float = 0.05, bottom_band_m: float = 0.01) -> np.ndarray | None:
    """Where a press demo presses (3,), in the recording's frame (m): the presser (the finger
    :func:`contact_map` ``"press"`` puts the robot's index on, from the frames it touches the
    object: :func:`finger_contacts` within ``radius_m``) at the bottom of its press — the median
    x, y of its positions that lie within ``bottom_band_m`` of its lowest, and that lowest z, over
    the frames it is within ``reach_m`` horizontally of a point the object ever shows (a lever
    pushed down leaves the tracked points: a partial cloud often lacks it and the face it sticks
    out of). None when no fingertip touches the object. ``fingertips`` (T, 5, 3),
    ``object_points`` (T, N, 3), ``object_visible`` (T, N)."""
    from scipy.spatial import cKDTree

    F = np.asarray(fingertips, float)
    O = np.asarray(object_points, float)
    V = np.asarray(object_visible, bool) & np.isfinite(O).all(axis=-1)
    frames = finger_contacts(F, O, V, radius_m=radius_m).any(axis=1)
    if not frames.any():
        return None
    presser = contact_map("press", (), F, frames)[1]
    P = F[np.isfinite(F[:, presser]).all(axis=1), presser]
    near, _ = cKDTree(np.unique(np.round(O[V][:, :2], 3), axis=0)).query(P[:, :2], distance_upper_bound=reach_m)
    P = P[np.isfinite(near)]
    if not len(P):
        return None
    bottom = P[P[:, 2] <= P[:, 2].min() + bottom_band_m]
    return np.array([np.median(bottom[:, 0]), np.median(bottom[:, 1]), P[:, 2].min()])


def tucked_fingers(style: str, cmap: dict[int, int]) -> tuple[int, ...]:
    """Robot fingers (0 = thumb .. 4) a contact ``style`` holds tucked: for ``"press"`` and the hooks
    every finger the contact map does not place, none for ``"fingers"`` (grasps use the whole hand)."""
    if style not in CONTACT_STYLES:
        raise ValueError(f"contact style must be one of {CONTACT_STYLES}, got {style!r}")
    return tuple(i for i in range(5) if i not in cmap) if style in ("press", "hook", "hook_contact") else ()


def tucked_joints() -> tuple[float, float, float]:
    """(finger MCP, thumb rotator, thumb flexor) of a tucked finger, rad: fingers fully curled, the
    thumb rotated and flexed into the palm.  Folded across the palm unrotated, its tip 2.4 cm in
    front of it, the thumb still met the toaster's top: the retargeted in-scene demo's pose replay
    succeeded on 6 of 10 placements against 10 of 10 with it in the palm (docs/closed-loop.md)."""
    from aina_pipe.robot.model import FLEXOR_RANGE, MCP_RANGE, ROTATOR_RANGE

    return float(MCP_RANGE[1]), float(ROTATOR_RANGE[0]), float(FLEXOR_RANGE[1])


def pitch_rotation(pitch: float) -> np.ndarray:
    """Rotation of the robot hand about its x (lateral) axis by ``pitch`` rad, fingers towards the palm."""
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def retarget_fingertips(fingertips, T_wrist, cmap: dict[int, int], *, pitch_offset: float = 0.0,
                        iterations: int = 3, tucked: tuple[int, ...] = ()):
    """Robot fingertips for human ``fingertips`` (T, 5, 3) with wrist poses ``T_wrist`` (T, 4, 4)
    (see the module docstring); the robot fingers in ``tucked`` (not in ``cmap``) take
    :func:`tucked_joints` instead of the person's.  Returns ``(F_robot (T, 5, 3), T_hand (T, 4, 4), q_hand (T, 6),
    valid (T,))``: robot fingertips, hand-base poses and hand joints (rad); frames whose input
    is not finite are NaN and not ``valid``."""
    (angles, finger), (pairs, thumb) = finger_tables()
    F = np.asarray(fingertips, float)
    Tw = np.asarray(T_wrist, float)
    n = len(F)
    valid = np.isfinite(F).all(axis=(1, 2)) & np.isfinite(Tw).all(axis=(1, 2))
    rob, hum = list(cmap), list(cmap.values())
    if set(tucked) & set(rob):
        raise ValueError(f"fingers {sorted(set(tucked) & set(rob))} are both mapped and tucked")
    mcp, rotator, flexor = tucked_joints()
    k_mcp = int(np.argmin(np.abs(angles - mcp)))
    k_tuck = int(np.argmin(np.abs(pairs - [rotator, flexor]).sum(axis=1)))
    R = Tw[valid, :3, :3] @ (R_WRIST_HAND @ pitch_rotation(pitch_offset))  # (V, 3, 3) hand axes
    goal = np.einsum("tki,tij->tkj", F[valid] - Tw[valid, None, :3, 3], R)  # human tips in the hand frame
    goal[:, rob] = goal[:, hum]
    d = np.zeros((len(goal), 3))
    for _ in range(iterations):
        g = goal - d[:, None]
        k_thumb = np.argmin(((thumb[None] - g[:, 0, None]) ** 2).sum(-1), axis=1)  # (V,)
        k_fing = np.argmin(((finger[None] - g[:, 1:, None]) ** 2).sum(-1), axis=2)  # (V, 4)
        if 0 in tucked:
            k_thumb[:] = k_tuck
        for i in tucked:
            if i > 0:
                k_fing[:, i - 1] = k_mcp
        tips = np.concatenate([thumb[k_thumb][:, None], finger[np.arange(4)[None], k_fing]], axis=1)
        d = (goal[:, rob] - tips[:, rob]).mean(axis=1)
    T_hand = np.full((n, 4, 4), np.nan)
    T_hand[valid] = np.eye(4)
    T_hand[valid, :3, :3] = R
    T_hand[valid, :3, 3] = Tw[valid, :3, 3] + np.einsum("tij,tj->ti", R, d)
    q_hand = np.full((n, 6), np.nan)
    q_hand[valid] = np.column_stack([angles[k_fing], pairs[k_thumb]])
    out = np.full((n, 5, 3), np.nan)
    out[valid] = np.einsum("tij,tkj->tki", R, tips + d[:, None]) + Tw[valid, None, :3, 3]
    return out, T_hand, q_hand, valid
