"""Kinova Gen3 (7 DOF) + right PSYONIC Ability Hand as MJCF generated in code.

Numbers from ``shared/reference/robot.md``; geometry is primitive (capsules, cylinders, a box) and
serves both collision and display (group 2).  Frames: the robot base frame is ``base_link``
(z up, x forward); every arm joint turns about its body's local z axis.  The hand's base frame
(``hand_base``) sits ``adapter_m`` along the flange's z axis, turned ``hand_yaw`` about it;
in it the fingers point along +z and the palm faces +y.

Each finger has an actuated MCP joint and a PIP joint that follows it through a joint equality
``pip = PIP_FROM_MCP[0] * mcp + PIP_FROM_MCP[1]`` (robot.md's linear fit of the four-bar), so the
PIP joint range is the image of the MCP range under the fit (robot.md's 0.766 rad lower PIP
bound is the exact linkage's, which the fit misses by 2.4 deg at mcp = 0).

Collision bits follow the scenes' hand convention (``contype=2 conaffinity=1``): the robot
touches the table and objects but never itself.

Two ways to get MJCF:

* :func:`robot_mjcf` — a standalone model (floor, light, robot on its base at ``T_world_base``,
  keyframes ``home`` and ``retract``);
* :func:`robot_fragments` + :meth:`RobotFragments.insert_into` — the robot's body subtree,
  actuators and equalities spliced into another MJCF string (e.g. ``SceneSpec.mjcf``), which
  must use ``angle="radian"``.  No default classes are used, so nothing can clash.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aina_pipe.world.mjcf import HAND_CONAFF, HAND_CONTACT, HAND_CONTYPE, HAND_FRICTION, TIMESTEP, fmt, mat2quat

FINGERTIP_NAMES = ("thumb", "index", "middle", "ring", "pinky")
FINGERTIP_SITES = tuple(f"tip_{n}" for n in FINGERTIP_NAMES)
FINGERS = ("index", "middle", "ring", "pinky")
ARM_JOINTS = tuple(f"joint_{i}" for i in range(1, 8))
MCP_JOINTS = tuple(f"{f}_mcp" for f in FINGERS)
PIP_JOINTS = tuple(f"{f}_pip" for f in FINGERS)
THUMB_JOINTS = ("thumb_rotator", "thumb_flexor")
# the 13 actuated DOF, in the order of every q13 vector; actuators carry the same names
ACTUATED_JOINTS = ARM_JOINTS + MCP_JOINTS + THUMB_JOINTS
N_DOF = len(ACTUATED_JOINTS)

PIP_FROM_MCP = (1.05851325, 0.72349796)  # pip = a * mcp + b (rad)

# ------------------------------------------------------------------ arm (robot.md)
_W = math.sqrt(0.5)
# body, parent offset pos (m), quat (wxyz), joint range (rad, None = unlimited)
ARM_CHAIN = (
    ("shoulder_link", (0.0, 0.0, 0.15643), (0.0, 1.0, 0.0, 0.0), None),
    ("half_arm_1_link", (0.0, 0.005375, -0.12838), (_W, _W, 0.0, 0.0), (-2.24, 2.24)),
    ("half_arm_2_link", (0.0, -0.21038, -0.006375), (_W, -_W, 0.0, 0.0), None),
    ("forearm_link", (0.0, 0.006375, -0.21038), (_W, _W, 0.0, 0.0), (-2.57, 2.57)),
    ("spherical_wrist_1_link", (0.0, -0.20843, -0.006375), (_W, -_W, 0.0, 0.0), None),
    ("spherical_wrist_2_link", (0.0, 0.00017505, -0.10593), (_W, _W, 0.0, 0.0), (-2.09, 2.09)),
    ("bracelet_link", (0.0, -0.10593, -0.00017505), (_W, -_W, 0.0, 0.0), None),
)
FLANGE_IN_BRACELET = ((0.0, 0.0, -0.061525), (0.0, 1.0, 0.0, 0.0))
# approximate link masses (kg), Gen3 total ~8 kg; radius (m) of each link's capsule
ARM_LINK_MASS = (1.4, 1.2, 1.2, 0.9, 0.7, 0.7, 0.5)
ARM_LINK_RADIUS = (0.046, 0.046, 0.046, 0.040, 0.037, 0.037, 0.036)
BASE_MASS, BASE_RADIUS = 1.7, 0.05
ARM_VELOCITY_LIMIT = (1.3963,) * 4 + (1.2218,) * 3  # rad/s
ARM_EFFORT = (39.0,) * 4 + (9.0,) * 3  # N m
ARM_KP = (2000.0,) * 4 + (500.0,) * 3
ARM_KV = (100.0,) * 4 + (50.0,) * 3
ARM_ARMATURE = (0.1,) * 4 + (0.05,) * 3  # kg m^2, reflected rotor inertia (assumed)

ARM_HOME = (0.0, 0.2618, math.pi, -2.2689, 0.0, 0.9599, math.pi / 2)
ARM_RETRACT = (0.0, -0.3491, math.pi, -2.5482, 0.0, -0.8727, math.pi / 2)

# ------------------------------------------------------------------ hand (robot.md, hand base frame)
FINGER_MCP_POSE = {
    "index": ((-0.02792, -0.00927, 0.09587), (0.685906, 0.0469401, -0.714459, -0.129917)),
    "middle": ((-0.00842, -0.01152, 0.09906), (0.704562, 0.0715738, -0.698395, -0.103508)),
    "ring": ((0.01175, -0.01039, 0.09670), (0.721351, 0.0986547, -0.681173, -0.0769649)),
    "pinky": ((0.03086, -0.00716, 0.09073), (0.719226, 0.122363, -0.681748, -0.0544096)),
}
DISTAL_IN_PROXIMAL = ((0.0384727, 0.0032577, 0.0), (0.999108, 0.0, 0.0, 0.0422244))
FINGERTIP_IN_DISTAL = (0.0315541, -0.01044, 0.00014)
THUMB_METACARPAL_POSE = ((-0.0240477, 0.00378125, 0.0323296), (-0.0947972, 0.0440301, -0.00419696, 0.994514))
THUMB_PHALANX_POSE = ((0.0278284, 0.0, 0.0147507), (0.608761, 0.793353, 0.0, 0.0))
THUMB_TIP_IN_PHALANX = (0.05200, 0.02801, 0.00698)
DEPLOYABLE = math.radians(100.0)  # hardware API range of fingers and thumb (rad)
MCP_RANGE = (0.0, DEPLOYABLE)
ROTATOR_RANGE = (-DEPLOYABLE, 0.0)
FLEXOR_RANGE = (0.0, DEPLOYABLE)
PIP_RANGE = (PIP_FROM_MCP[1] - 1e-3, PIP_FROM_MCP[0] * MCP_RANGE[1] + PIP_FROM_MCP[1] + 1e-3)
# assumed: full closure in ~0.2 s (not in robot.md)
HAND_VELOCITY_LIMIT = 8.0  # rad/s
HAND_KP, HAND_KV, HAND_EFFORT = 5.0, 0.2, 1.5  # N m/rad, N m s/rad, N m
HAND_ARMATURE, HAND_DAMPING = 0.002, 0.01
PALM_MASS, PROXIMAL_MASS, DISTAL_MASS, ADAPTER_MASS = 0.3, 0.02, 0.015, 0.1
COUPLING_SOLREF = (0.005, 1.0)

Q13_LOWER = np.array([-np.inf if r is None else r[0] for *_, r in ARM_CHAIN]
                     + [MCP_RANGE[0]] * 4 + [ROTATOR_RANGE[0], FLEXOR_RANGE[0]])
Q13_UPPER = np.array([np.inf if r is None else r[1] for *_, r in ARM_CHAIN]
                     + [MCP_RANGE[1]] * 4 + [ROTATOR_RANGE[1], FLEXOR_RANGE[1]])
Q13_VELOCITY_LIMIT = np.array(ARM_VELOCITY_LIMIT + (HAND_VELOCITY_LIMIT,) * 6)

HAND_OPEN = (0.0,) * 6
# natural pre-grasp: fingers curled, thumb opposed (its tip 58 mm from the index tip)
HAND_PREGRASP = (0.5, 0.5, 0.5, 0.5, -1.2, 0.5)
HOME_Q13 = np.array(ARM_HOME + HAND_PREGRASP)
RETRACT_Q13 = np.array(ARM_RETRACT + HAND_OPEN)


@dataclass(frozen=True)
class RobotConfig:
    """Mounting and physics options of the model.

    ``adapter_m``: wrist adapter thickness between flange and hand base (m, not published);
    ``hand_yaw``: hand turned about the flange z axis (rad; the default pi puts the palm down,
    fingers forward and thumb to the robot's left at ``ARM_HOME``); ``gravity_compensation``:
    bodies carry ``gravcomp=1``, as the Kinova and PSYONIC controllers hold their pose against
    gravity.
    """

    adapter_m: float = 0.03
    hand_yaw: float = math.pi
    gravity_compensation: bool = True

    def __post_init__(self):
        if not (math.isfinite(self.adapter_m) and 0.0 <= self.adapter_m <= 0.2):
            raise ValueError(f"adapter_m must be in [0, 0.2] m, got {self.adapter_m}")
        if not math.isfinite(self.hand_yaw):
            raise ValueError(f"hand_yaw must be finite, got {self.hand_yaw}")


def pip_from_mcp(mcp):
    """Coupled PIP angle (rad) of an MCP angle (rad)."""
    return PIP_FROM_MCP[0] * np.asarray(mcp, dtype=float) + PIP_FROM_MCP[1]


def clip_q13(q13) -> np.ndarray:
    """``q13`` clipped into the deployable joint ranges."""
    return np.clip(np.asarray(q13, dtype=float), Q13_LOWER, Q13_UPPER)


def check_q13(q13, name: str = "q13") -> np.ndarray:
    """``q13`` as a float (13,) array; ValueError if the shape is wrong or a value not finite."""
    q = np.asarray(q13, dtype=float)
    if q.shape != (N_DOF,):
        raise ValueError(f"{name} must have shape ({N_DOF},) (order {ACTUATED_JOINTS}), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name} has non-finite values: {q}")
    return q


# ------------------------------------------------------------------ MJCF generation


def _quat_z(angle: float) -> tuple:
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


def _geom(kind: str, size, *, fromto=None, pos=None, mass: float, rgba: str, name: str | None = None,
          hand: bool = False) -> str:
    where = f' fromto="{fmt(*fromto)}"' if fromto is not None else f' pos="{fmt(*pos)}"'
    n = f' name="{name}"' if name else ""
    contact = (f' condim="4" friction="{fmt(*HAND_FRICTION)}" {HAND_CONTACT}' if hand else "")
    return (f'<geom{n} type="{kind}" size="{fmt(*size)}"{where} mass="{fmt(mass)}" '
            f'contype="{HAND_CONTYPE}" conaffinity="{HAND_CONAFF}" group="2" rgba="{rgba}"{contact}/>')


def _joint(name: str, rng, *, armature: float, damping: float = 0.0) -> str:
    r = f' range="{fmt(*rng)}"' if rng is not None else ""
    return (f'<joint name="{name}" type="hinge" axis="0 0 1"{r} armature="{fmt(armature)}" '
            f'damping="{fmt(damping)}"/>')


_ARM_RGBA, _HAND_RGBA, _TIP_RGBA = "0.75 0.75 0.78 1", "0.15 0.15 0.17 1", "0.9 0.2 0.2 1"


def _finger_xml(finger: str, gc: str) -> str:
    (p, q), (pd, qd) = FINGER_MCP_POSE[finger], DISTAL_IN_PROXIMAL
    return (
        f'<body name="{finger}_proximal" pos="{fmt(*p)}" quat="{fmt(*q)}"{gc}>'
        + _joint(f"{finger}_mcp", MCP_RANGE, armature=HAND_ARMATURE, damping=HAND_DAMPING)
        + _geom("capsule", (0.0095,), fromto=(0, 0, 0, *pd), mass=PROXIMAL_MASS, rgba=_HAND_RGBA, hand=True)
        + f'<body name="{finger}_distal" pos="{fmt(*pd)}" quat="{fmt(*qd)}"{gc}>'
        + _joint(f"{finger}_pip", PIP_RANGE, armature=HAND_ARMATURE, damping=HAND_DAMPING)
        + _geom("capsule", (0.0085,), fromto=(0, 0, 0, 0.024, -0.005, 0.0), mass=DISTAL_MASS,
                rgba=_HAND_RGBA, name=f"{finger}_tip_geom", hand=True)
        + f'<site name="tip_{finger}" pos="{fmt(*FINGERTIP_IN_DISTAL)}" size="0.004" group="4" '
          f'rgba="{_TIP_RGBA}"/>'
        + "</body></body>")


def _hand_xml(gc: str) -> str:
    (pm, qm), (pp, qp) = THUMB_METACARPAL_POSE, THUMB_PHALANX_POSE
    tip = np.asarray(THUMB_TIP_IN_PHALANX)
    thumb = (
        f'<body name="thumb_metacarpal" pos="{fmt(*pm)}" quat="{fmt(*qm)}"{gc}>'
        + _joint("thumb_rotator", ROTATOR_RANGE, armature=HAND_ARMATURE, damping=HAND_DAMPING)
        + _geom("capsule", (0.011,), fromto=(0, 0, 0, *pp), mass=PROXIMAL_MASS, rgba=_HAND_RGBA, hand=True)
        + f'<body name="thumb_phalanx" pos="{fmt(*pp)}" quat="{fmt(*qp)}"{gc}>'
        + _joint("thumb_flexor", FLEXOR_RANGE, armature=HAND_ARMATURE, damping=HAND_DAMPING)
        + _geom("capsule", (0.0095,), fromto=(0, 0, 0, *(0.8 * tip)), mass=DISTAL_MASS + PROXIMAL_MASS,
                rgba=_HAND_RGBA, name="thumb_tip_geom", hand=True)
        + f'<site name="tip_thumb" pos="{fmt(*tip)}" size="0.004" group="4" rgba="{_TIP_RGBA}"/>'
        + "</body></body>")
    palm = _geom("box", (0.040, 0.017, 0.046), pos=(0.002, -0.006, 0.049), mass=PALM_MASS,
                 rgba=_HAND_RGBA, name="palm_geom", hand=True)
    return palm + thumb + "".join(_finger_xml(f, gc) for f in FINGERS)


def _robot_body_xml(T_world_base: np.ndarray, cfg: RobotConfig) -> str:
    gc = ' gravcomp="1"' if cfg.gravity_compensation else ""
    R, t = T_world_base[:3, :3], T_world_base[:3, 3]
    out = [f'<body name="base_link" pos="{fmt(*t)}" quat="{fmt(*mat2quat(R))}">',
           _geom("cylinder", (BASE_RADIUS,), fromto=(0, 0, 0, 0, 0, ARM_CHAIN[0][1][2] - 0.01),
                 mass=BASE_MASS, rgba=_ARM_RGBA)]
    for i, (body, pos, quat, rng) in enumerate(ARM_CHAIN):
        child = ARM_CHAIN[i + 1][1] if i + 1 < len(ARM_CHAIN) else FLANGE_IN_BRACELET[0]
        kind = "cylinder" if i + 1 == len(ARM_CHAIN) else "capsule"
        out += [f'<body name="{body}" pos="{fmt(*pos)}" quat="{fmt(*quat)}"{gc}>',
                _joint(ARM_JOINTS[i], rng, armature=ARM_ARMATURE[i]),
                _geom(kind, (ARM_LINK_RADIUS[i],), fromto=(0, 0, 0, *child), mass=ARM_LINK_MASS[i],
                      rgba=_ARM_RGBA)]
    fp, fq = FLANGE_IN_BRACELET
    adapter = (_geom("cylinder", (0.035,), fromto=(0, 0, 0, 0, 0, cfg.adapter_m), mass=ADAPTER_MASS,
                     rgba=_HAND_RGBA) if cfg.adapter_m > 0 else "")
    out += [f'<body name="flange" pos="{fmt(*fp)}" quat="{fmt(*fq)}"{gc}>',
            '<site name="flange" size="0.005" group="4"/>', adapter,
            f'<body name="hand_base" pos="{fmt(0, 0, cfg.adapter_m)}" quat="{fmt(*_quat_z(cfg.hand_yaw))}"{gc}>',
            '<site name="hand_base" size="0.005" group="4"/>',
            _hand_xml(gc), "</body></body>"]
    out += ["</body>"] * len(ARM_CHAIN)
    out.append("</body>")
    return "".join(out)


def _actuator_xml() -> list[str]:
    out = []
    for i, (j, (*_, rng)) in enumerate(zip(ARM_JOINTS, ARM_CHAIN)):
        cr = f' ctrlrange="{fmt(*rng)}"' if rng is not None else ""
        out.append(f'<position name="{j}" joint="{j}" kp="{fmt(ARM_KP[i])}" kv="{fmt(ARM_KV[i])}"{cr} '
                   f'forcerange="{fmt(-ARM_EFFORT[i], ARM_EFFORT[i])}"/>')
    hand_ranges = [MCP_RANGE] * 4 + [ROTATOR_RANGE, FLEXOR_RANGE]
    for j, rng in zip(MCP_JOINTS + THUMB_JOINTS, hand_ranges):
        out.append(f'<position name="{j}" joint="{j}" kp="{fmt(HAND_KP)}" kv="{fmt(HAND_KV)}" '
                   f'ctrlrange="{fmt(*rng)}" forcerange="{fmt(-HAND_EFFORT, HAND_EFFORT)}"/>')
    return out


def _equality_xml() -> list[str]:
    a, b = PIP_FROM_MCP
    return [f'<joint name="{f}_coupling" joint1="{f}_pip" joint2="{f}_mcp" polycoef="{fmt(b, a, 0, 0, 0)}" '
            f'solref="{fmt(*COUPLING_SOLREF)}"/>' for f in FINGERS]


@dataclass(frozen=True)
class RobotFragments:
    """The robot as MJCF pieces: ``body`` (worldbody subtree), ``actuators`` and ``equalities``
    (element strings, actuators in ``ACTUATED_JOINTS`` order)."""

    body: str
    actuators: tuple[str, ...]
    equalities: tuple[str, ...]

    def insert_into(self, mjcf: str) -> str:
        """``mjcf`` (a whole MJCF document using radians) with the robot added to its worldbody
        and its actuators and equalities in new sections."""
        if mjcf.count("</worldbody>") != 1 or mjcf.count("</mujoco>") != 1:
            raise ValueError("the host MJCF must have exactly one <worldbody> and one <mujoco> element")
        if 'angle="radian"' not in mjcf:
            raise ValueError('the host MJCF must set <compiler angle="radian"> (the robot is in radians)')
        if 'name="base_link"' in mjcf:
            raise ValueError("the host MJCF already has a robot (a body named base_link)")
        out = mjcf.replace("</worldbody>", self.body + "\n</worldbody>")
        extra = ("<actuator>\n" + "\n".join(self.actuators) + "\n</actuator>\n<equality>\n"
                 + "\n".join(self.equalities) + "\n</equality>\n")
        return out.replace("</mujoco>", extra + "</mujoco>")


def robot_fragments(T_world_base=None, config: RobotConfig = RobotConfig()) -> RobotFragments:
    """The robot with its base at ``T_world_base`` (4x4, base -> world; default identity)."""
    T = np.eye(4) if T_world_base is None else np.asarray(T_world_base, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"T_world_base must be a finite 4x4 transform, got shape {T.shape}")
    if not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6) or np.linalg.det(T[:3, :3]) < 0:
        raise ValueError("T_world_base's rotation block is not a rotation matrix")
    return RobotFragments(_robot_body_xml(T, config), tuple(_actuator_xml()), tuple(_equality_xml()))


def _qpos_of(q13, joint_order: tuple[str, ...]) -> np.ndarray:
    """Full joint vector (the robot's hinge joints in ``joint_order``) of a q13, PIP coupled."""
    values = dict(zip(ACTUATED_JOINTS, np.asarray(q13, dtype=float)))
    values.update(zip(PIP_JOINTS, pip_from_mcp([values[m] for m in MCP_JOINTS])))
    return np.array([values[j] for j in joint_order])


def _robot_joint_order() -> tuple[str, ...]:
    """Hinge joints in the order they appear in the generated body tree (= qpos order)."""
    fingers = tuple(j for f in FINGERS for j in (f"{f}_mcp", f"{f}_pip"))
    return ARM_JOINTS + THUMB_JOINTS + fingers


def robot_mjcf(T_world_base=None, config: RobotConfig = RobotConfig(), *, floor: bool = True) -> str:
    """Standalone MJCF: the robot on its base at ``T_world_base`` (4x4, base -> world), a floor
    (``floor``) and keyframes ``home`` (``HOME_Q13``) and ``retract`` (``RETRACT_Q13``)."""
    frag = robot_fragments(T_world_base, config)
    order = _robot_joint_order()
    keys = [f'<key name="{n}" qpos="{fmt(*_qpos_of(q, order))}" ctrl="{fmt(*q)}"/>'
            for n, q in (("home", HOME_Q13), ("retract", RETRACT_Q13))]
    world = ['<light name="top" directional="true" pos="0 0 3" dir="0 0 -1" castshadow="false"/>']
    if floor:
        world.append('<geom name="floor" type="plane" size="3 3 0.1" rgba="0.6 0.6 0.6 1" contype="1" '
                     'conaffinity="3"/>')
    return "\n".join([
        '<mujoco model="kinova_gen3_ability_hand">',
        '<compiler angle="radian" autolimits="true"/>',
        f'<option timestep="{fmt(TIMESTEP)}" integrator="implicitfast"/>',
        "<worldbody>", *world, frag.body, "</worldbody>",
        "<actuator>", *frag.actuators, "</actuator>",
        "<equality>", *frag.equalities, "</equality>",
        "<keyframe>", *keys, "</keyframe>",
        "</mujoco>"]) + "\n"
