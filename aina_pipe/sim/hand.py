"""A right human hand as a kinematic model with Aria's 21 landmarks.

Used by the recording simulator to drive (and render, with primitives along
:data:`BONES`) a simulated person's hand. Only numpy and scipy; importing this
module is cheap.

Frames and conventions
----------------------
Metres, radians; 4x4 float64 transforms ``T_a_b`` map points from frame b to
frame a. The **wrist frame** has its origin at the wrist joint
centre (landmark 5), **x distal** (towards the middle-finger MCP), **z dorsal**
(out of the back of the hand) and **y = z × x radial** (towards the thumb; for
a right hand held palm-down with fingers forward, y points left). Finger
flexion is a positive rotation about the finger's local y axis (it bends the
finger towards the palm, -z); abduction is a positive rotation about the
local z axis (towards the thumb side). The **palm frame** has the wrist
frame's axes and its origin at the palm centre (landmark 20).

Landmarks (Aria's order, ``projectaria_tools`` ``HandLandmark``; each finger
point is the joint at the *start* of the named bone)
-------------------------------------------------------------------------
=====  ===================  =====================================
index  name                 anatomical point
=====  ===================  =====================================
0      thumb_fingertip      thumb tip
1      index_fingertip      index tip
2      middle_fingertip     middle tip
3      ring_fingertip       ring tip
4      pinky_fingertip      little-finger tip
5      wrist                wrist joint centre
6      thumb_intermediate   thumb MCP joint
7      thumb_distal         thumb IP joint
8      index_proximal       index MCP joint
9      index_intermediate   index PIP joint
10     index_distal         index DIP joint
11-13  middle_*             middle MCP, PIP, DIP
14-16  ring_*               ring MCP, PIP, DIP
17-19  pinky_*              pinky MCP, PIP, DIP
20     palm_center          midpoint of the wrist and the mean of the four MCPs
=====  ===================  =====================================

The thumb CMC (trapeziometacarpal) joint is modelled but is not a landmark.

Proportions (nominal adult, scale 1.0)
--------------------------------------
Joint-centre-to-joint-centre lengths in metres; the distal segment runs from
the DIP (thumb: IP) joint to the fingertip and includes the pulp (~3-4 mm).

=======  ===========  ========  ============  ==========
finger   metacarpal*  proximal  intermediate  distal+tip
=======  ===========  ========  ============  ==========
thumb    0.046        0.032     --            0.030
index    (0.091)      0.040     0.023         0.020
middle   (0.092)      0.045     0.027         0.021
ring     (0.087)      0.042     0.026         0.020
pinky    (0.084)      0.033     0.019         0.018
=======  ===========  ========  ============  ==========

``*`` thumb: CMC-to-MCP; fingers (in brackets): wrist-centre-to-MCP distance
implied by :data:`NOMINAL_MCP` (rigid palm). Resulting hand length (wrist
centre to middle tip) 0.185 m and MCP breadth (index-to-pinky joint centres)
0.058 m, i.e. ~0.08 m palm breadth with soft tissue.

Sources: phalanx proportions follow the mean segment lengths reported by
Buryanov & Kotiuk, "Proportions of hand segments", Int. J. Morphol.
28(3):755-758, 2010 (index P1:P2:P3 ~ 40:23:17 mm, middle ~ 45:27:18,
ring ~ 42:26:18, pinky ~ 33:19:17, thumb P1:P2 ~ 32:24 mm bone lengths;
distal values here add the pulp); overall size matches anthropometric hand
length (ANSUR II, Gordon et al. 2014: mean hand length ~0.19 m male,
~0.18 m female; palm length wrist crease to MCP crease ~0.10-0.11 m). The
values are rounded, plausible averages, not a fit to one table.

Per-person variation (:meth:`HandShape.sample`): a global scale (default
U(0.9, 1.1)), per-bone length factors N(1, 0.03) clipped to ±8 %, a palm
breadth factor N(1, 0.03), rest finger splay jitter N(0, 0.03 rad) and thumb
CMC position jitter N(0, 1.5 mm).

Joint parametrisation (:class:`HandPose`)
----------------------------------------
``T_world_wrist``; per finger (index, middle, ring, pinky) MCP flexion and
abduction, PIP flexion and DIP flexion (``dip=None``: coupled,
``DIP_PIP_RATIO`` = 2/3 of PIP); thumb CMC flexion (across the palm) and
CMC abduction (palmar, away from the palm plane), thumb MCP and IP flexion.

Grasp presets (:func:`open_hand`, :func:`pinch`, :func:`power_grasp`,
:func:`pointing`, :func:`hook`) map a 0..1 closure plus style parameters to
joint angles; :func:`grip` dispatches by name.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from aina_pipe.world.hand_topology import (BONES, FINGER_LANDMARKS, FINGER_NAMES, FINGERTIP_INDICES,  # noqa: F401
                                           LANDMARK_NAMES, NUM_LANDMARKS, PALM_CENTER_INDEX, WRIST_INDEX)

__all__ = [
    "LANDMARK_NAMES", "NUM_LANDMARKS", "FINGERTIP_INDICES", "WRIST_INDEX", "PALM_CENTER_INDEX",
    "FINGER_NAMES", "FINGER_LANDMARKS", "BONES", "DIP_PIP_RATIO", "JOINT_NAMES", "NUM_JOINTS",
    "NOMINAL_MCP", "NOMINAL_PHALANGES", "NOMINAL_THUMB_CMC", "NOMINAL_THUMB_LENGTHS",
    "HandShape", "HandPose", "landmarks", "fingertips", "palm_T_world", "T_world_palm",
    "joint_frames", "open_hand", "relaxed", "pinch", "power_grasp", "pointing", "hook", "grip",
    "GRIP_STYLES", "grip_centre", "grip_aperture", "closure_for_aperture", "make_T", "look_rotation",
]

DIP_PIP_RATIO = 2.0 / 3.0

# ----------------------------------------------------------------------------- nominal geometry
# MCP joint centres in the wrist frame (x distal, y radial, z dorsal), m. Slight palmar arch:
# the index and pinky MCPs sit a little palmar of the middle/ring ones.
NOMINAL_MCP = np.array([
    [0.0880, 0.0240, -0.0015],   # index
    [0.0920, 0.0040, 0.0000],    # middle
    [0.0860, -0.0150, -0.0015],  # ring
    [0.0770, -0.0340, -0.0050],  # pinky
])
# Proximal, intermediate, distal(+pulp) lengths, m (rows index..pinky).
NOMINAL_PHALANGES = np.array([
    [0.040, 0.023, 0.020],
    [0.045, 0.027, 0.021],
    [0.042, 0.026, 0.020],
    [0.033, 0.019, 0.018],
])
# Rest splay of each finger about the dorsal axis, rad (positive = radial).
NOMINAL_SPLAY = np.array([0.10, 0.0, -0.09, -0.20])
# Thumb CMC joint centre in the wrist frame and (metacarpal, proximal, distal+pulp) lengths.
NOMINAL_THUMB_CMC = np.array([0.024, 0.021, -0.013])
NOMINAL_THUMB_LENGTHS = np.array([0.046, 0.032, 0.030])
# Rest orientation of the thumb's base frame relative to the wrist frame, as intrinsic
# z-y-x angles (yaw radial, pitch palmar, roll pronating the thumbnail to face radially).
NOMINAL_THUMB_BASE_ZYX = np.array([0.706, 0.199, -1.50])

JOINT_NAMES: tuple[str, ...] = (
    *(f"{f}_mcp_flex" for f in FINGER_NAMES[1:]),
    *(f"{f}_mcp_abd" for f in FINGER_NAMES[1:]),
    *(f"{f}_pip" for f in FINGER_NAMES[1:]),
    *(f"{f}_dip" for f in FINGER_NAMES[1:]),
    "thumb_cmc_flex", "thumb_cmc_abd", "thumb_mcp", "thumb_ip",
)
NUM_JOINTS = len(JOINT_NAMES)  # 20


# ----------------------------------------------------------------------------- small rotations
def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_T(R: np.ndarray | None = None, p: np.ndarray | None = None) -> np.ndarray:
    """4x4 float64 transform from a rotation matrix and a translation."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def look_rotation(forward: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Rotation whose x axis is ``forward`` and whose z axis is as close to ``up`` as possible.

    For the wrist frame this is a hand with fingers along ``forward`` and the back of
    the hand towards ``up`` (palm facing away from ``up``).
    """
    x = np.asarray(forward, float)
    x = x / np.linalg.norm(x)
    u = np.asarray(up, float)
    z = u - np.dot(u, x) * x
    if np.linalg.norm(z) < 1e-9:  # forward parallel to up: pick any perpendicular
        z = np.cross(x, [1.0, 0.0, 0.0] if abs(x[0]) < 0.9 else [0.0, 1.0, 0.0])
    z = z / np.linalg.norm(z)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


# ----------------------------------------------------------------------------- shape
@dataclass(frozen=True, eq=False)
class HandShape:
    """One person's hand geometry (already scaled), in the wrist frame.

    Build with :meth:`default` or :meth:`sample`; the fields are the final values
    used by the kinematics (``scale`` is kept only as a record).
    """

    mcp: np.ndarray = field(default_factory=lambda: NOMINAL_MCP.copy())                 # (4, 3)
    phalanges: np.ndarray = field(default_factory=lambda: NOMINAL_PHALANGES.copy())     # (4, 3)
    splay: np.ndarray = field(default_factory=lambda: NOMINAL_SPLAY.copy())             # (4,)
    thumb_cmc: np.ndarray = field(default_factory=lambda: NOMINAL_THUMB_CMC.copy())     # (3,)
    thumb_lengths: np.ndarray = field(default_factory=lambda: NOMINAL_THUMB_LENGTHS.copy())  # (3,)
    thumb_base_zyx: np.ndarray = field(default_factory=lambda: NOMINAL_THUMB_BASE_ZYX.copy())
    scale: float = 1.0

    @classmethod
    def default(cls, scale: float = 1.0) -> "HandShape":
        return cls(mcp=NOMINAL_MCP * scale, phalanges=NOMINAL_PHALANGES * scale,
                   thumb_cmc=NOMINAL_THUMB_CMC * scale, thumb_lengths=NOMINAL_THUMB_LENGTHS * scale,
                   scale=float(scale))

    @classmethod
    def sample(cls, rng: np.random.Generator, scale_range: tuple[float, float] = (0.9, 1.1),
               length_sigma: float = 0.03, splay_sigma: float = 0.03,
               thumb_pos_sigma: float = 0.0015) -> "HandShape":
        """A random adult's hand: global scale plus small per-bone and palm variations."""
        s = float(rng.uniform(*scale_range))
        f_len = np.clip(rng.normal(1.0, length_sigma, (4, 3)), 0.92, 1.08)
        f_thumb = np.clip(rng.normal(1.0, length_sigma, 3), 0.92, 1.08)
        f_breadth = float(np.clip(rng.normal(1.0, length_sigma), 0.92, 1.08))
        f_palm_len = float(np.clip(rng.normal(1.0, length_sigma), 0.92, 1.08))
        mcp = NOMINAL_MCP.copy()
        mcp[:, 0] *= f_palm_len
        mcp[:, 1] = (mcp[:, 1] - mcp[1, 1]) * f_breadth + mcp[1, 1]
        thumb_cmc = NOMINAL_THUMB_CMC + rng.normal(0.0, thumb_pos_sigma, 3) / max(s, 1e-6)
        return cls(mcp=mcp * s, phalanges=NOMINAL_PHALANGES * f_len * s,
                   splay=NOMINAL_SPLAY + rng.normal(0.0, splay_sigma, 4),
                   thumb_cmc=thumb_cmc * s, thumb_lengths=NOMINAL_THUMB_LENGTHS * f_thumb * s,
                   thumb_base_zyx=NOMINAL_THUMB_BASE_ZYX.copy(), scale=s)

    @property
    def hand_length(self) -> float:
        """Wrist centre to the extended middle fingertip, m."""
        return float(self.mcp[1, 0] + self.phalanges[1].sum())

    def bone_lengths(self) -> dict[tuple[int, int], float]:
        """Lengths of the landmark segments that are constant for this hand (all but wrist->thumb MCP)."""
        out = {}
        lt = self.thumb_lengths
        out[(6, 7)], out[(7, 0)] = float(lt[1]), float(lt[2])
        for i, f in enumerate(FINGER_NAMES[1:]):
            a, b, c, tip = FINGER_LANDMARKS[f]
            out[(5, a)] = float(np.linalg.norm(self.mcp[i]))
            out[(a, b)], out[(b, c)], out[(c, tip)] = map(float, self.phalanges[i])
        return out

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dataclasses.asdict(self).items()}


DEFAULT_SHAPE = HandShape()


def _thumb_base_rotation(zyx: np.ndarray) -> np.ndarray:
    return _rz(zyx[0]) @ _ry(zyx[1]) @ _rx(zyx[2])


# ----------------------------------------------------------------------------- pose
def _arr4(x) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape == ():
        a = np.full(4, float(a))
    if a.shape != (4,):
        raise ValueError(f"expected 4 values (index, middle, ring, pinky), got shape {a.shape}")
    return a


@dataclass(eq=False)
class HandPose:
    """Wrist pose plus joint angles (rad) of one right hand.

    Per-finger arrays are (4,) in the order index, middle, ring, pinky. ``dip=None``
    couples each DIP to ``DIP_PIP_RATIO`` × PIP. ``shape`` is the person's hand.
    """

    T_world_wrist: np.ndarray = field(default_factory=lambda: np.eye(4))
    mcp_flex: np.ndarray = field(default_factory=lambda: np.zeros(4))
    mcp_abd: np.ndarray = field(default_factory=lambda: np.zeros(4))
    pip: np.ndarray = field(default_factory=lambda: np.zeros(4))
    dip: np.ndarray | None = None
    thumb_cmc_flex: float = 0.0
    thumb_cmc_abd: float = 0.0
    thumb_mcp: float = 0.0
    thumb_ip: float = 0.0
    shape: HandShape = field(default_factory=lambda: DEFAULT_SHAPE)

    def __post_init__(self):
        self.T_world_wrist = np.asarray(self.T_world_wrist, dtype=np.float64).reshape(4, 4)
        self.mcp_flex, self.mcp_abd, self.pip = _arr4(self.mcp_flex), _arr4(self.mcp_abd), _arr4(self.pip)
        if self.dip is not None:
            self.dip = _arr4(self.dip)

    @property
    def dip_resolved(self) -> np.ndarray:
        return DIP_PIP_RATIO * self.pip if self.dip is None else self.dip

    def joint_vector(self) -> np.ndarray:
        """(20,) joint angles in :data:`JOINT_NAMES` order (DIP resolved)."""
        return np.concatenate([self.mcp_flex, self.mcp_abd, self.pip, self.dip_resolved,
                               [self.thumb_cmc_flex, self.thumb_cmc_abd, self.thumb_mcp, self.thumb_ip]])

    @classmethod
    def from_vector(cls, q: np.ndarray, T_world_wrist: np.ndarray | None = None,
                    shape: HandShape | None = None) -> "HandPose":
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (NUM_JOINTS,):
            raise ValueError(f"joint vector must have shape ({NUM_JOINTS},), got {q.shape}")
        return cls(T_world_wrist=np.eye(4) if T_world_wrist is None else T_world_wrist,
                   mcp_flex=q[0:4], mcp_abd=q[4:8], pip=q[8:12], dip=q[12:16],
                   thumb_cmc_flex=q[16], thumb_cmc_abd=q[17], thumb_mcp=q[18], thumb_ip=q[19],
                   shape=DEFAULT_SHAPE if shape is None else shape)

    def replace(self, **changes) -> "HandPose":
        return dataclasses.replace(self, **changes)

    def with_wrist(self, T_world_wrist: np.ndarray) -> "HandPose":
        return dataclasses.replace(self, T_world_wrist=np.array(T_world_wrist, dtype=np.float64))

    def with_shape(self, shape: HandShape) -> "HandPose":
        return dataclasses.replace(self, shape=shape)


# ----------------------------------------------------------------------------- forward kinematics
def _local_landmarks(pose: HandPose) -> np.ndarray:
    """(21, 3) landmarks in the wrist frame."""
    sh = pose.shape
    out = np.zeros((NUM_LANDMARKS, 3))
    dip = pose.dip_resolved
    for i, name in enumerate(FINGER_NAMES[1:]):
        mcp_i, pip_i, dip_i, tip_i = FINGER_LANDMARKS[name]
        L = sh.phalanges[i]
        R = _rz(sh.splay[i] + pose.mcp_abd[i]) @ _ry(pose.mcp_flex[i])
        p = sh.mcp[i].copy()
        out[mcp_i] = p
        p = p + R[:, 0] * L[0]
        out[pip_i] = p
        R = R @ _ry(pose.pip[i])
        p = p + R[:, 0] * L[1]
        out[dip_i] = p
        R = R @ _ry(dip[i])
        out[tip_i] = p + R[:, 0] * L[2]
    # thumb: CMC (2 DoF) -> metacarpal -> MCP -> proximal -> IP -> distal -> tip
    Lt = sh.thumb_lengths
    R = _thumb_base_rotation(sh.thumb_base_zyx) @ _rz(pose.thumb_cmc_abd) @ _ry(pose.thumb_cmc_flex)
    p = sh.thumb_cmc + R[:, 0] * Lt[0]
    out[6] = p
    R = R @ _ry(pose.thumb_mcp)
    p = p + R[:, 0] * Lt[1]
    out[7] = p
    R = R @ _ry(pose.thumb_ip)
    out[0] = p + R[:, 0] * Lt[2]
    out[WRIST_INDEX] = 0.0
    out[PALM_CENTER_INDEX] = _palm_centre_local(sh)
    return out


def _palm_centre_local(shape: HandShape) -> np.ndarray:
    return 0.5 * shape.mcp.mean(axis=0)  # midpoint of the wrist (origin) and the MCP centroid


def _to_world(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ T[:3, :3].T + T[:3, 3]


def landmarks(pose: HandPose) -> np.ndarray:
    """(21, 3) float64 world-frame landmarks in Aria's order (see the module docstring)."""
    return _to_world(pose.T_world_wrist, _local_landmarks(pose))


def fingertips(pose: HandPose) -> np.ndarray:
    """(5, 3) world-frame fingertips: thumb, index, middle, ring, pinky."""
    return landmarks(pose)[list(FINGERTIP_INDICES)]


def palm_T_world(pose: HandPose) -> np.ndarray:
    """Pose of the palm frame in the world, i.e. ``T_world_palm`` (palm-frame points -> world).

    Origin at the palm centre (landmark 20), axes as the wrist frame (x distal, y radial,
    z dorsal; the palm normal points along -z).
    """
    return pose.T_world_wrist @ make_T(p=_palm_centre_local(pose.shape))


T_world_palm = palm_T_world  # the same function, named as the package names transforms (T_a_b)


def joint_frames(pose: HandPose) -> dict[str, np.ndarray]:
    """World 4x4 frames of every bone (e.g. for rendering capsules): ``"<finger>_<k>"``.

    Each frame's origin is the bone's proximal joint and its x axis runs along the bone.
    """
    sh = pose.shape
    T = pose.T_world_wrist
    out: dict[str, np.ndarray] = {"wrist": T.copy(), "palm": palm_T_world(pose)}
    dip = pose.dip_resolved
    for i, name in enumerate(FINGER_NAMES[1:]):
        R = _rz(sh.splay[i] + pose.mcp_abd[i]) @ _ry(pose.mcp_flex[i])
        p = sh.mcp[i].copy()
        for k, ang in enumerate((None, pose.pip[i], dip[i])):
            if ang is not None:
                R = R @ _ry(ang)
            out[f"{name}_{k}"] = T @ make_T(R, p)
            p = p + R[:, 0] * sh.phalanges[i][k]
    R = _thumb_base_rotation(sh.thumb_base_zyx) @ _rz(pose.thumb_cmc_abd) @ _ry(pose.thumb_cmc_flex)
    p = sh.thumb_cmc.copy()
    for k, ang in enumerate((None, pose.thumb_mcp, pose.thumb_ip)):
        if ang is not None:
            R = R @ _ry(ang)
        out[f"thumb_{k}"] = T @ make_T(R, p)
        p = p + R[:, 0] * sh.thumb_lengths[k]
    return out


# ----------------------------------------------------------------------------- grasp presets
def _lerp(a, b, c):
    return np.asarray(a, float) + (np.asarray(b, float) - np.asarray(a, float)) * c


def _pose(shape, mcp, abd, pip, thumb, dip=None) -> HandPose:
    return HandPose(mcp_flex=mcp, mcp_abd=abd, pip=pip, dip=dip, thumb_cmc_flex=thumb[0],
                    thumb_cmc_abd=thumb[1], thumb_mcp=thumb[2], thumb_ip=thumb[3],
                    shape=DEFAULT_SHAPE if shape is None else shape)


def _check_closure(c: float) -> float:
    c = float(c)
    if not 0.0 <= c <= 1.0:
        raise ValueError(f"closure must be in [0, 1], got {c}")
    return c


def open_hand(closure: float = 0.0, spread: float = 0.5, shape: HandShape | None = None) -> HandPose:
    """Open (closure 0: nearly flat, fingers spread by ``spread``) to relaxed (closure 1:
    the natural resting curl of an unloaded hand)."""
    c = _check_closure(closure)
    mcp = _lerp([0.05, 0.05, 0.06, 0.08], [0.35, 0.40, 0.45, 0.50], c)
    pip = _lerp([0.05, 0.05, 0.06, 0.08], [0.55, 0.60, 0.65, 0.70], c)
    abd = np.array([0.10, 0.0, -0.08, -0.15]) * float(spread) * (1.0 - 0.6 * c)
    thumb = _lerp([-0.37, -0.13, 0.39, 0.56], [-0.11, 0.09, 0.62, 0.65], c)
    return _pose(shape, mcp, abd, pip, thumb)


def relaxed(shape: HandShape | None = None) -> HandPose:
    """The relaxed, resting hand (``open_hand(1.0, spread=0.2)``)."""
    return open_hand(1.0, spread=0.2, shape=shape)


def pinch(closure: float, fingers: int = 1, style: str = "tip", shape: HandShape | None = None) -> HandPose:
    """Thumb–index pinch (``fingers=2``: tripod with the middle finger as well).

    closure 0 = wide pre-shape (~0.11 m aperture), 1 = the pinching fingertips touch.
    ``style``: ``"tip"`` (fingertip pinch, flexed DIP) or ``"pad"`` (flatter fingers,
    pulp-to-pulp). The fingers not pinching curl loosely out of the way.
    """
    c = _check_closure(closure)
    if fingers not in (1, 2):
        raise ValueError("pinch fingers must be 1 (index) or 2 (index + middle)")
    if style not in ("tip", "pad"):
        raise ValueError(f"unknown pinch style {style!r}")
    pad = style == "pad"
    idx_mcp = _lerp(0.15, 0.62 if pad else 0.55, c)
    idx_pip = _lerp(0.15, 0.45 if pad else 0.75, c)
    mid_mcp = _lerp(0.20, 0.55 if pad else 0.50, c) if fingers == 2 else _lerp(0.3, 0.7, c)
    mid_pip = _lerp(0.18, 0.50 if pad else 0.80, c) if fingers == 2 else _lerp(0.4, 1.0, c)
    mcp = np.array([idx_mcp, mid_mcp, _lerp(0.35, 0.8, c), _lerp(0.4, 0.9, c)])
    pip = np.array([idx_pip, mid_pip, _lerp(0.45, 1.1, c), _lerp(0.5, 1.1, c)])
    dip = DIP_PIP_RATIO * pip
    if pad:
        dip[:2] = 0.25 * pip[:2]
    abd = np.array([0.0, -0.05 if fingers == 2 else -0.02, -0.06, -0.10])
    # thumb: open pre-shape -> opposed to the index (and middle) tip. All thumb angles in the
    # presets were fitted (least squares, nominal hand) to target thumb-tip placements:
    # tip pinch ~8 mm from the index tip, power grasp over the index middle phalanx, pointing
    # over the curled middle finger, relaxed beside the index.
    t_open = [-0.31, 0.74, 0.65, 0.75]
    if fingers == 2:
        t_close = [0.61, 0.36, 0.11, 0.06]
    else:
        t_close = [0.58, 0.26, 0.02, 0.01] if pad else [0.34, 0.37, 0.26, 0.22]
    thumb = _lerp(t_open, t_close, c)
    return _pose(shape, mcp, abd, pip, thumb, dip)


def power_grasp(closure: float, style: str = "wrap", shape: HandShape | None = None) -> HandPose:
    """Power (whole-hand) grasp: all four fingers curl and the thumb wraps opposite them.

    closure 0 = wide pre-shape, 1 = fist around a ~2 cm object. ``style``: ``"wrap"``
    (cylindrical, fingers parallel) or ``"sphere"`` (spherical, fingers spread).
    """
    c = _check_closure(closure)
    if style not in ("wrap", "sphere"):
        raise ValueError(f"unknown power grasp style {style!r}")
    mcp = _lerp([0.15, 0.15, 0.18, 0.20], [0.95, 1.00, 1.05, 1.10], c)
    pip = _lerp([0.20, 0.20, 0.22, 0.25], [1.10, 1.15, 1.20, 1.20], c)
    spread = 1.0 if style == "sphere" else 0.25
    abd = np.array([0.12, 0.0, -0.10, -0.18]) * spread
    thumb = _lerp([-0.36, 0.79, 0.45, 0.60], [0.03, 0.34, 0.66, 0.63], c)
    return _pose(shape, mcp, abd, pip, thumb)


def pointing(closure: float = 1.0, style: str = "index", shape: HandShape | None = None) -> HandPose:
    """Pointing/pressing: the index (``style="two_finger"``: index and middle) stays nearly
    extended while the other fingers curl with ``closure`` and the thumb tucks."""
    c = _check_closure(closure)
    if style not in ("index", "two_finger"):
        raise ValueError(f"unknown pointing style {style!r}")
    two = style == "two_finger"
    mcp = np.array([0.12, _lerp(0.3, 0.12, c) if two else _lerp(0.3, 1.35, c),
                    _lerp(0.3, 1.40, c), _lerp(0.3, 1.45, c)])
    pip = np.array([0.18, _lerp(0.35, 0.18, c) if two else _lerp(0.35, 1.45, c),
                    _lerp(0.35, 1.50, c), _lerp(0.35, 1.50, c)])
    abd = np.array([0.0, -0.08 if two else 0.0, 0.0, 0.0])
    thumb = _lerp([-0.11, 0.09, 0.62, 0.65], [0.21, 0.87, 0.98, 0.82] if two else [0.05, 0.61, 0.92, 0.83], c)
    return _pose(shape, mcp, abd, pip, thumb)


def hook(closure: float, fingers: int = 4, shape: HandShape | None = None) -> HandPose:
    """Hook grip for pulling a handle: MCPs nearly straight, PIP/DIP curl with ``closure``
    (0 = straight fingers, 1 = PIP 1.15 rad, the tips pointing back ~120° from the palm
    direction, so the tip is only ~5 mm proximal of the PIP knuckle); ``fingers=2``: only index and
    middle hook, ring and pinky tuck. The thumb rests alongside the index."""
    c = _check_closure(closure)
    if fingers not in (2, 4):
        raise ValueError("hook fingers must be 2 or 4")
    mcp = _lerp([0.10, 0.10, 0.12, 0.14], [0.25, 0.25, 0.28, 0.30], c)
    pip = _lerp([0.10, 0.10, 0.12, 0.14], [1.15, 1.15, 1.15, 1.15], c)
    if fingers == 2:
        mcp[2:] = _lerp(0.3, 1.3, c)
        pip[2:] = _lerp(0.4, 1.45, c)
    thumb = _lerp([-0.40, -0.13, 0.54, 0.85], [-0.36, -0.07, 0.81, 0.91], c)
    return _pose(shape, mcp, np.zeros(4), pip, thumb)


GRIP_STYLES = {
    "open": (open_hand, {}),
    "pinch": (pinch, {"fingers": 1}),
    "pinch_pad": (pinch, {"fingers": 1, "style": "pad"}),
    "tripod": (pinch, {"fingers": 2}),
    "power": (power_grasp, {"style": "wrap"}),
    "power_sphere": (power_grasp, {"style": "sphere"}),
    "point": (pointing, {"style": "index"}),
    "point2": (pointing, {"style": "two_finger"}),
    "hook": (hook, {"fingers": 4}),
    "hook2": (hook, {"fingers": 2}),
}

# Fingers whose tips oppose the thumb (grip aperture) or make contact, per grip style.
_OPPOSING = {"pinch": (1,), "pinch_pad": (1,), "tripod": (1, 2), "power": (1, 2), "power_sphere": (1, 2),
             "open": (1, 2), "point": (1,), "point2": (1, 2), "hook": (1, 2, 3, 4), "hook2": (1, 2)}


def grip(style: str, closure: float, shape: HandShape | None = None) -> HandPose:
    """Grasp preset by name (:data:`GRIP_STYLES`) at ``closure`` (identity wrist)."""
    try:
        fn, kw = GRIP_STYLES[style]
    except KeyError:
        raise ValueError(f"unknown grip style {style!r}; known: {sorted(GRIP_STYLES)}") from None
    return fn(closure, shape=shape, **kw)


def opposing_fingers(style: str) -> tuple[int, ...]:
    """Fingertip indices (0 = thumb .. 4 = pinky) that oppose the thumb / make contact in ``style``."""
    return _OPPOSING[style]


def grip_centre(pose: HandPose, style: str, frame: str = "world") -> np.ndarray:
    """Midpoint of the thumb tip and the mean opposing fingertip (the object's centre in a grasp)."""
    lm = _local_landmarks(pose) if frame == "wrist" else landmarks(pose)
    opp = lm[list(_OPPOSING[style])].mean(axis=0)
    return 0.5 * (lm[0] + opp)


def grip_aperture(pose: HandPose, style: str) -> float:
    """Distance between the thumb tip and the mean opposing fingertip, m."""
    lm = _local_landmarks(pose)
    return float(np.linalg.norm(lm[0] - lm[list(_OPPOSING[style])].mean(axis=0)))


def closure_for_aperture(style: str, aperture: float, shape: HandShape | None = None,
                         n: int = 201) -> float:
    """The closure in [0, 1] whose grip aperture is closest to ``aperture`` (m).

    Searches the closure grid for the first crossing from above (apertures shrink as the
    hand closes), then refines linearly; clamps to 0 or 1 when out of range.
    """
    cs = np.linspace(0.0, 1.0, n)
    ap = np.array([grip_aperture(grip(style, c, shape), style) for c in cs])
    below = np.nonzero(ap <= aperture)[0]
    if len(below) == 0:
        return 1.0
    k = int(below[0])
    if k == 0:
        return 0.0
    a0, a1 = ap[k - 1], ap[k]
    t = (a0 - aperture) / (a0 - a1) if a0 != a1 else 0.0
    return float(cs[k - 1] + t * (cs[k] - cs[k - 1]))
