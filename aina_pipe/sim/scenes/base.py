"""Common machinery of the MuJoCo task scenes: MJCF assembly, table, appearance, distractors,
the physical hand proxy, surface-point sampling and the :class:`TaskScene` API.

A task is one subclass of :class:`TaskScene` in its own module (``toaster.py``, ``drawer.py``,
``toy.py``; the paper's other tasks are added the same way).  A subclass implements

* ``_add_objects(b, rng, T_world_task, placement) -> list[footprint]`` — add its bodies to the
  :class:`MjcfBuilder` (meshes built with trimesh, in the body frame), register the parts whose
  surfaces are sampled for ground-truth points, and return the table footprints (world xy,
  radius) that distractors must avoid;
* ``interaction_targets``, ``progress`` and ``success`` on a compiled model.

Geometry conventions: metres, radians, z up.  Every object body's frame has its origin on the
table top (``z = table_height``) under the object's centre, except free bodies (the toy), whose
frame is at the body's centre.  Visual meshes are given in the body frame (MuJoCo re-centres mesh
geoms, and shifts ``geom_pos`` back, so the visual appears exactly where the trimesh vertices say).

Collision model: meshes are visual only (``contype=conaffinity=0``, group 1); contacts use
primitive geoms (boxes, cylinders, ellipsoids) that match the meshes and are convex by
construction (e.g. bowl walls are a ring of slanted boxes), in group 3 (hidden by default).

Collision bit masks: world/objects ``contype=1 conaffinity=3``; hand proxy ``contype=2
conaffinity=1`` — so the hand touches objects and the table but its own pieces do not collide.

The hand proxy (see :class:`HandProxy`): five fingertip spheres and a palm box, each a free body
with gravity compensation, welded (a soft equality constraint) to a mocap target the driver moves
every step.  The weld makes the proxies follow the targets with a stiff but finite spring, so they
push with bounded force, stop at contacts instead of tunnelling, and carry real velocities into
the contact solver (which friction grasping needs; a bare mocap body has none).  Proxy geoms are in
group 5, hidden from default rendering (the recording simulator draws its own 21-landmark hand).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
import numpy as np

from aina_pipe.geometry.rotations import rot_z
from aina_pipe.world.hand_topology import FINGER_NAMES
from aina_pipe.world.mjcf import (HAND_CONAFF, HAND_CONTACT, HAND_CONTYPE, HAND_FRICTION, OBJ_CONAFF,  # noqa: F401
                                  OBJ_CONTYPE, TIMESTEP, fmt, mat2quat)

# hand proxy physical parameters
FINGERTIP_RADIUS = 0.009
FINGERTIP_MASS = 0.2  # kg, heavy enough that the weld spring pushes ~20 N per cm of lag
PALM_HALF = (0.045, 0.042, 0.012)
PALM_MASS = 0.4
HAND_WELD_SOLREF = (0.02, 1.0)
HAND_WELD_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)

# rendering: the key light's shadow covers a box of this half-width around the table (table, objects,
# hand, robot and the floor the cameras see; floor outside the box shows shadow-map acne); 1024
# texels across it are 4.9 mm each
WORKSPACE_RADIUS_M = 2.5
SHADOW_MAP_SIZE = 1024


def rgba_str(c) -> str:
    return fmt(*c)




def T_from(xyz, yaw: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rot_z(yaw)
    T[:3, 3] = xyz
    return T


def pose_attrs(T: np.ndarray) -> str:
    return f'pos="{fmt(*T[:3, 3])}" quat="{fmt(*mat2quat(T[:3, :3]))}"'


def box_mesh(half, center=(0.0, 0.0, 0.0)):
    import trimesh

    m = trimesh.creation.box(extents=2 * np.asarray(half, dtype=float))
    m.apply_translation(center)
    return m


def mesh_bytes(mesh) -> bytes:
    """Binary STL of a trimesh (deterministic bytes)."""
    return mesh.export(file_type="stl")


@dataclass
class Part:
    """A body whose surface is sampled for ground-truth points.

    ``meshes`` are in the body frame; ``boxes`` (list of (half, center), axis-aligned in the body
    frame) describe solid pieces: a sampled point lying on/in a box other than the one it was
    sampled from is hidden (an internal face where pieces touch) and rejected.
    """

    body: str
    meshes: list
    boxes: list = field(default_factory=list)


@dataclass
class SceneSpec:
    """What :meth:`TaskScene.build` returns: an MJCF string plus its in-memory assets."""

    mjcf: str
    assets: dict[str, bytes]
    object_bodies: dict[str, str]  # prompt -> main body name
    surface_points_local: dict[str, list[tuple[str, np.ndarray]]]  # prompt -> [(body, (N,3))]
    table_height: float
    placement: dict

    def compile(self):
        """Compile to a ``mujoco.MjModel`` (assets stay in memory; nothing touches the disk)."""
        import mujoco

        return mujoco.MjModel.from_xml_string(self.mjcf, self.assets)


class MjcfBuilder:
    """Accumulates MJCF fragments and asset bytes for one scene."""

    def __init__(self, name: str):
        self.name = name
        self.assets: dict[str, bytes] = {}
        self.asset_xml: list[str] = []
        self.world_xml: list[str] = []
        self.equality_xml: list[str] = []
        self.contact_xml: list[str] = []
        self.parts: dict[str, list[Part]] = {}
        self.object_bodies: dict[str, str] = {}
        self.texture_seed = 0  # base seed of the procedural textures (set from the scene's Appearance)
        self.workspace: tuple[np.ndarray, float] | None = None  # (centre, radius m), see set_workspace

    def set_workspace(self, centre, radius_m: float) -> None:
        """Fix the model's ``<statistic>`` to the space the cameras look at: ``extent`` sets the
        directional shadow's half-width (``vis.map.shadowclip`` x extent) and the near plane
        (``vis.map.znear`` x extent). Left to the compiler, both follow every body, including
        the parked hand and the 10 m floor (12 m: 1.2 cm shadow texels, a 12 cm near plane)."""
        self.workspace = (np.asarray(centre, float), float(radius_m))

    def add_mesh(self, name: str, mesh) -> str:
        fname = f"{name}.stl"
        self.assets[fname] = mesh_bytes(mesh)
        self.asset_xml.append(f'<mesh name="{name}" file="{fname}" inertia="shell"/>')
        return name

    def add_material(self, name: str, rgba, *, specular=0.3, shininess=0.3, texture=None,
                     texrepeat=None) -> str:
        extra = f' texture="{texture}"' if texture else ""
        if texrepeat is not None:
            extra += f' texrepeat="{fmt(*texrepeat)}"'
        self.asset_xml.append(
            f'<material name="{name}" rgba="{rgba_str(rgba)}" specular="{fmt(specular)}" '
            f'shininess="{fmt(shininess)}"{extra}/>'
        )
        return name

    def add_textured_material(self, name: str, kind: str, rgb, *, contrast: float = 0.35, per_m: float = 2.5,
                              specular=0.3, shininess=0.3, cube: bool = True) -> str:
        """A material whose colour is a procedural ``kind`` texture (aina_pipe.sim.textures) around
        ``rgb``: ``per_m`` repeats per metre; ``cube`` for meshes (no texture coordinates needed)."""
        from aina_pipe.sim.textures import texture_png

        rgb = np.asarray(rgb[:3], dtype=float)
        seed = self.texture_seed + len(self.assets)
        fname = f"{name}_tex.png"
        self.assets[fname] = texture_png(kind, np.clip(rgb * (1 - contrast), 0, 1),
                                         np.clip(rgb * (1 + contrast * 0.6), 0, 1), seed)
        self.asset_xml.append(f'<texture name="{name}_tex" type="{"cube" if cube else "2d"}" file="{fname}"/>')
        self.asset_xml.append(
            f'<material name="{name}" texture="{name}_tex" texuniform="true" texrepeat="{fmt(per_m, per_m)}" '
            f'specular="{fmt(specular)}" shininess="{fmt(shininess)}"/>')
        return name

    def visual_mesh_geom(self, mesh_name: str, material: str) -> str:
        return (f'<geom type="mesh" mesh="{mesh_name}" material="{material}" contype="0" '
                f'conaffinity="0" group="1" density="0"/>')

    @staticmethod
    def col_box(half, pos=(0, 0, 0), quat=None, *, name=None, friction=(1.0, 0.005, 0.0001),
                extra="") -> str:
        q = f' quat="{fmt(*quat)}"' if quat is not None else ""
        n = f' name="{name}"' if name else ""
        return (f'<geom{n} type="box" size="{fmt(*half)}" pos="{fmt(*pos)}"{q} '
                f'contype="{OBJ_CONTYPE}" conaffinity="{OBJ_CONAFF}" group="3" '
                f'rgba="0.5 0.5 0.5 0.3" friction="{fmt(*friction)}"{extra}/>')

    def exclude(self, body1: str, body2: str):
        self.contact_xml.append(f'<exclude body1="{body1}" body2="{body2}"/>')

    def to_xml(self) -> str:
        parts = [f'<mujoco model="{self.name}">',
                 '<compiler angle="radian" autolimits="true"/>',
                 f'<option timestep="{fmt(TIMESTEP)}" integrator="implicitfast" cone="elliptic" '
                 'impratio="10" noslip_iterations="4"/>',
                 '<visual><global offwidth="1280" offheight="960"/>'
                 f'<quality shadowsize="{SHADOW_MAP_SIZE}"/></visual>',
                 *([f'<statistic center="{fmt(*self.workspace[0])}" extent="{fmt(self.workspace[1])}"/>']
                   if self.workspace is not None else []),
                 "<asset>", *self.asset_xml, "</asset>",
                 "<worldbody>", *self.world_xml, "</worldbody>"]
        if self.equality_xml:
            parts += ["<equality>", *self.equality_xml, "</equality>"]
        if self.contact_xml:
            parts += ["<contact>", *self.contact_xml, "</contact>"]
        parts.append("</mujoco>")
        return "\n".join(parts) + "\n"


# --------------------------------------------------------------------------- hand proxy


class HandProxy:
    """Physical stand-in for the human hand: 5 fingertip spheres + a palm box.

    Each is a free body (gravity-compensated) welded to a mocap target. ``set_targets`` moves
    the targets; the bodies follow through the weld spring (time constant
    ``HAND_WELD_SOLREF[0]``), so contact forces stay bounded and objects move only through
    contacts.  Use ``HandProxy.xml(park_T)`` when building and ``HandProxy(model)`` at run time.
    """

    TIP_BODIES = tuple(f"hand_tip_{n}" for n in FINGER_NAMES)
    TIP_TARGETS = tuple(f"hand_target_{n}" for n in FINGER_NAMES)
    PALM_BODY = "hand_palm"
    PALM_TARGET = "hand_target_palm"

    # fingertip offsets in the palm frame used for the parked (open, flat) hand
    OPEN_TIPS_PALM = np.array([
        [0.055, -0.050, -0.01],   # thumb
        [0.030, 0.090, -0.01],    # index
        [0.005, 0.100, -0.01],    # middle
        [-0.020, 0.093, -0.01],   # ring
        [-0.042, 0.075, -0.01],   # pinky
    ])

    @classmethod
    def xml(cls, b: MjcfBuilder, park_T_world: np.ndarray) -> None:
        """Add mocap targets, proxy bodies and welds to the builder, parked at ``park_T_world``."""
        R = park_T_world[:3, :3]
        q = fmt(*mat2quat(R))
        tips = (R @ cls.OPEN_TIPS_PALM.T).T + park_T_world[:3, 3]
        fr = fmt(*HAND_FRICTION)
        sol = f'solref="{fmt(*HAND_WELD_SOLREF)}" solimp="{fmt(*HAND_WELD_SOLIMP)}"'
        skin = "0.87 0.68 0.58 1"
        for tname, bname, p in zip(cls.TIP_TARGETS, cls.TIP_BODIES, tips):
            b.world_xml.append(f'<body name="{tname}" mocap="true" pos="{fmt(*p)}" quat="{q}"/>')
            b.world_xml.append(
                f'<body name="{bname}" pos="{fmt(*p)}" quat="{q}" gravcomp="1">'
                f'<freejoint name="{bname}_free"/>'
                f'<geom name="{bname}_geom" type="sphere" size="{fmt(FINGERTIP_RADIUS)}" '
                f'mass="{fmt(FINGERTIP_MASS)}" contype="{HAND_CONTYPE}" conaffinity="{HAND_CONAFF}" '
                f'condim="6" friction="{fr}" {HAND_CONTACT} group="5" rgba="{skin}"/></body>')
            b.equality_xml.append(
                f'<weld name="{bname}_weld" body1="{tname}" body2="{bname}" '
                f'relpose="0 0 0 1 0 0 0" {sol}/>')
        p = park_T_world[:3, 3]
        b.world_xml.append(f'<body name="{cls.PALM_TARGET}" mocap="true" pos="{fmt(*p)}" quat="{q}"/>')
        b.world_xml.append(
            f'<body name="{cls.PALM_BODY}" pos="{fmt(*p)}" quat="{q}" gravcomp="1">'
            f'<freejoint name="{cls.PALM_BODY}_free"/>'
            f'<geom name="{cls.PALM_BODY}_geom" type="box" size="{fmt(*PALM_HALF)}" '
            f'mass="{fmt(PALM_MASS)}" contype="{HAND_CONTYPE}" conaffinity="{HAND_CONAFF}" '
            f'condim="3" friction="{fr}" {HAND_CONTACT} group="5" rgba="{skin}"/></body>')
        b.equality_xml.append(
            f'<weld name="{cls.PALM_BODY}_weld" body1="{cls.PALM_TARGET}" body2="{cls.PALM_BODY}" '
            f'relpose="0 0 0 1 0 0 0" {sol}/>')

    def __init__(self, model):
        import mujoco

        self._mj = mujoco
        bid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        self.tip_body_ids = np.array([bid(n) for n in self.TIP_BODIES])
        self.palm_body_id = bid(self.PALM_BODY)
        tgt = [bid(n) for n in self.TIP_TARGETS] + [bid(self.PALM_TARGET)]
        self.mocap_ids = np.array([model.body_mocapid[i] for i in tgt])
        bodies = list(self.tip_body_ids) + [self.palm_body_id]
        self.qpos_adr = np.array([model.jnt_qposadr[model.body_jntadr[i]] for i in bodies])
        self.qvel_adr = np.array([model.jnt_dofadr[model.body_jntadr[i]] for i in bodies])
        self.geom_ids = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{b}_geom")
                         for n, b in zip(FINGER_NAMES, self.TIP_BODIES)}
        self.palm_geom_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{self.PALM_BODY}_geom")
        # parked pose = the targets' initial poses in the model
        self.park_pos = np.array([model.body_pos[i] for i in tgt])
        self.park_quat = np.array([model.body_quat[i] for i in tgt])
        self.model = model

    def set_targets(self, data, fingertips_world: np.ndarray, palm_T_world: np.ndarray, *,
                    teleport: bool = False) -> None:
        """Move the targets: ``fingertips_world`` (5,3) thumb→pinky, ``palm_T_world`` the palm's
        pose in the world (4x4, maps palm-frame points to world, i.e. T_world_palm).  With
        ``teleport`` the proxy bodies are placed on the targets at zero velocity (use only when
        nothing is in contact, e.g. at the start of an episode)."""
        F = np.asarray(fingertips_world, dtype=float).reshape(5, 3)
        T = np.asarray(palm_T_world, dtype=float)
        q = mat2quat(T[:3, :3])
        pos = np.vstack([F, T[:3, 3][None]])
        data.mocap_pos[self.mocap_ids] = pos
        data.mocap_quat[self.mocap_ids] = q
        if teleport:
            self._teleport(data, pos, np.repeat(q[None], 6, axis=0))

    def park(self, data, *, teleport: bool = True) -> None:
        """Return the hand to its parked pose (far from every object)."""
        data.mocap_pos[self.mocap_ids] = self.park_pos
        data.mocap_quat[self.mocap_ids] = self.park_quat
        if teleport:
            self._teleport(data, self.park_pos, self.park_quat)

    def _teleport(self, data, pos, quat):
        for k in range(6):
            a, v = self.qpos_adr[k], self.qvel_adr[k]
            data.qpos[a:a + 3] = pos[k]
            data.qpos[a + 3:a + 7] = quat[k]
            data.qvel[v:v + 6] = 0.0

    def fingertips(self, data) -> np.ndarray:
        """Actual (5,3) proxy fingertip positions in the world."""
        return data.xpos[self.tip_body_ids].copy()

    def touching(self, data, body_ids) -> list[str]:
        """Names of the fingertips in contact with any of ``body_ids``."""
        body_ids = set(np.atleast_1d(body_ids).tolist())
        gid2name = {g: n for n, g in self.geom_ids.items()}
        out = set()
        for c in data.contact[: data.ncon]:
            for g, other in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                if g in gid2name and int(self.model.geom_bodyid[other]) in body_ids:
                    out.add(gid2name[g])
        return [n for n in FINGER_NAMES if n in out]


# --------------------------------------------------------------------------- sampling


def _visible_mask(pts: np.ndarray, own: int, boxes: list, eps: float = 1e-6) -> np.ndarray:
    keep = np.ones(len(pts), dtype=bool)
    for j, (half, center) in enumerate(boxes):
        if j == own:
            continue
        d = np.abs(pts - np.asarray(center)) - np.asarray(half)
        keep &= ~np.all(d <= eps, axis=1)
    return keep


def sample_part_points(parts: list[Part], n: int, rng: np.random.Generator
                       ) -> list[tuple[str, np.ndarray]]:
    """Area-weighted, seeded surface samples over ``parts`` (hidden internal faces removed)."""
    import trimesh

    seeds = rng.integers(0, 2**31 - 1, size=len(parts) * 8)
    cand, vis_area = [], []
    for pi, part in enumerate(parts):
        pts_all, area_vis = [], 0.0
        total_area = sum(m.area for m in part.meshes)
        for mi, m in enumerate(part.meshes):
            k = int(math.ceil(4 * n * m.area / max(total_area, 1e-12))) + 16
            p, _ = trimesh.sample.sample_surface(m, k, seed=int(seeds[(pi * 8 + mi) % len(seeds)]) + mi)
            p = np.asarray(p, dtype=float)
            own = mi if (part.boxes and mi < len(part.boxes)) else -1
            mask = _visible_mask(p, own, part.boxes) if part.boxes else np.ones(len(p), bool)
            frac = mask.mean() if len(mask) else 0.0
            area_vis += m.area * frac
            pts_all.append((p[mask], m.area * frac))
        cand.append(pts_all)
        vis_area.append(area_vis)
    vis_area = np.asarray(vis_area)
    # largest-remainder allocation of n over (part, mesh) pieces by visible area
    pieces = [(pi, mi, a) for pi, pl in enumerate(cand) for mi, (_, a) in enumerate(pl)]
    areas = np.array([a for _, _, a in pieces])
    raw = n * areas / max(areas.sum(), 1e-12)
    cnt = np.floor(raw).astype(int)
    for i in np.argsort(-(raw - cnt), kind="stable")[: n - cnt.sum()]:
        cnt[i] += 1
    out = []
    for pi, part in enumerate(parts):
        chunks = []
        for (ppi, mi, _), c in zip(pieces, cnt):
            if ppi == pi and c > 0:
                p = cand[pi][mi][0]
                idx = rng.permutation(len(p))[:c] if len(p) >= c else rng.integers(0, len(p), c)
                chunks.append(p[np.sort(idx)])
        if chunks:
            out.append((part.body, np.vstack(chunks)))
    return out


# --------------------------------------------------------------------------- scene base


@dataclass
class Appearance:
    surface_rgb1: tuple
    surface_rgb2: tuple
    surface_texture: str  # a procedural texture kind of aina_pipe.sim.textures: "wood" | "speckle" | "fabric"
    background_rgb1: tuple
    background_rgb2: tuple
    floor_rgb: tuple
    light_dir: tuple
    light_diffuse: float
    texture_seed: int = 0

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "Appearance":
        base = rng.uniform(0.25, 0.85, 3)
        alt = np.clip(base * rng.uniform(0.75, 0.95), 0, 1)
        tex = ("wood", "speckle", "fabric")[int(rng.integers(3))]
        bg = rng.uniform(0.3, 0.9, 3)
        d = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), -1.0])
        return cls(tuple(base.round(4)), tuple(alt.round(4)), tex, tuple(bg.round(4)),
                   tuple((bg * 0.6).round(4)), tuple(rng.uniform(0.2, 0.6, 3).round(4)),
                   tuple((d / np.linalg.norm(d)).round(4)), float(round(rng.uniform(0.5, 0.9), 4)),
                   int(rng.integers(2**31)))


class TaskScene:
    """Base class of a task scene. Subclasses set ``name``, ``prompts``, ``placement_range_m``
    (x, y extent in the task frame, metres) and ``nominal_xy`` (centre of that range), and
    implement ``_add_objects``, ``interaction_targets``, ``progress`` and ``success``."""

    name: str = ""
    prompts: tuple[str, ...] = ()
    placement_range_m: tuple[float, float] = (0.3, 0.3)
    nominal_xy: tuple[float, float] = (0.0, 0.0)
    yaw_jitter: float = math.radians(15)
    table_size: tuple[float, float] = (1.2, 0.8)
    table_thickness: float = 0.04

    # ------------------------------------------------------------------ build
    def sample_placement(self, rng: np.random.Generator, placement: dict | None) -> dict:
        rx, ry = self.placement_range_m
        p = {"xy": (float(self.nominal_xy[0] + rng.uniform(-rx / 2, rx / 2)),
                    float(self.nominal_xy[1] + rng.uniform(-ry / 2, ry / 2))),
             "yaw": float(rng.uniform(-self.yaw_jitter, self.yaw_jitter))}
        if placement:
            p.update({k: v for k, v in placement.items() if k in ("xy", "yaw")})
        return p

    def build(self, rng: np.random.Generator, *, table_height: float = 0.75,
              placement: dict | None = None, distractors: int = 0, frame: str = "world",
              origin_xy=(0.0, 0.0), yaw: float = 0.0, appearance: Appearance | None = None,
              n_points: int = 500) -> SceneSpec:
        """Build the scene MJCF.

        ``origin_xy``/``yaw`` place the task frame (centre of the table) in ``frame`` (the MJCF's
        world, e.g. Aria's gravity-aligned world or the robot base); the object is sampled within
        ``placement_range_m`` around ``nominal_xy`` in the task frame (``placement`` may fix
        ``xy`` and/or ``yaw`` in that frame).  ``n_points`` surface points are split evenly over
        the prompts.  Everything random comes from ``rng``, in a fixed order.
        """
        rng_place, rng_app, rng_distr, rng_pts = rng.spawn(4)
        pl = self.sample_placement(rng_place, placement)
        app = appearance if appearance is not None else Appearance.sample(rng_app)
        T_world_task = T_from((origin_xy[0], origin_xy[1], table_height), yaw)
        b = MjcfBuilder(f"aina_{self.name}")
        b.texture_seed = app.texture_seed
        self._add_environment(b, app, T_world_task)
        footprints = self._add_objects(b, rng_place, T_world_task, pl)
        distr = self._add_distractors(b, rng_distr, T_world_task, footprints, distractors)
        park = T_world_task @ T_from((0.0, -self.table_size[1] / 2 - 0.25, 0.45))
        HandProxy.xml(b, park)

        counts = [n_points // len(self.prompts)] * len(self.prompts)
        counts[0] += n_points - sum(counts)
        pts = {pr: sample_part_points(b.parts[pr], c, rng_pts)
               for pr, c in zip(self.prompts, counts)}
        placement_out = {
            "frame": frame, "origin_xy": [float(origin_xy[0]), float(origin_xy[1])],
            "yaw": float(yaw), "range_m": list(self.placement_range_m),
            "nominal_xy": list(self.nominal_xy),
            "object_xy_task": list(pl["xy"]), "object_yaw_task": float(pl["yaw"]),
            "T_world_task": T_world_task.tolist(),
            "T_world_object": (T_world_task @ T_from((*pl["xy"], 0.0), pl["yaw"])).tolist(),
            "distractors": distr, "appearance": app.__dict__,
            "hand_park_T_world": park.tolist(),
        }
        return SceneSpec(mjcf=b.to_xml(), assets=b.assets, object_bodies=dict(b.object_bodies),
                         surface_points_local=pts, table_height=float(table_height),
                         placement=placement_out)

    def _add_environment(self, b: MjcfBuilder, app: Appearance, T_world_task: np.ndarray):
        b.asset_xml.append(
            f'<texture name="sky" type="skybox" builtin="gradient" rgb1="{fmt(*app.background_rgb1)}" '
            f'rgb2="{fmt(*app.background_rgb2)}" width="256" height="256"/>')
        # surfaces with the fine irregular detail of real ones (stereo and tracking rely on it)
        from aina_pipe.sim.textures import texture_png

        base = np.asarray(app.surface_rgb1)
        b.assets["table_tex.png"] = texture_png(app.surface_texture, base * 0.5, np.clip(base * 1.25, 0, 1),
                                                app.texture_seed, contrast=0.8)
        b.assets["floor_tex.png"] = texture_png("speckle", np.array(app.floor_rgb) * 0.7, app.floor_rgb,
                                                app.texture_seed + 1, contrast=0.8)
        b.asset_xml.append('<texture name="table_tex" type="2d" file="table_tex.png"/>')
        b.asset_xml.append('<texture name="floor_tex" type="2d" file="floor_tex.png"/>')
        b.asset_xml.append('<material name="table_mat" texture="table_tex" texuniform="true" texrepeat="1 1" '
                           'specular="0.2" shininess="0.2"/>')
        b.asset_xml.append('<material name="floor_mat" texture="floor_tex" texuniform="true" texrepeat="0.5 0.5" '
                           'specular="0.1" shininess="0.1"/>')
        b.add_material("leg_mat", (0.3, 0.25, 0.2, 1))
        d = np.asarray(app.light_dir, float)
        centre = T_world_task[:3, 3] + (0.0, 0.0, 0.2)
        b.set_workspace(centre, WORKSPACE_RADIUS_M)
        # a directional light's shadow box is centred on the line through its pos along dir
        key_pos = centre - 3.0 * d / np.linalg.norm(d)
        b.world_xml.append(
            f'<light name="key" directional="true" pos="{fmt(*key_pos)}" dir="{fmt(*d)}" '
            f'diffuse="{fmt(app.light_diffuse, app.light_diffuse, app.light_diffuse)}" castshadow="true"/>')
        b.world_xml.append('<light name="fill" directional="true" pos="0 0 3" dir="0.3 0.3 -1" '
                           'diffuse="0.3 0.3 0.3" castshadow="false"/>')
        ox, oy, h = T_world_task[:3, 3]
        b.world_xml.append(f'<geom name="floor" type="plane" size="5 5 0.1" pos="{fmt(ox, oy, 0)}" '
                           f'material="floor_mat" contype="{OBJ_CONTYPE}" conaffinity="{OBJ_CONAFF}"/>')
        hx, hy = self.table_size[0] / 2, self.table_size[1] / 2
        th = self.table_thickness
        legs = "".join(
            f'<geom type="box" size="{fmt(0.025, 0.025, (h - th) / 2)}" '
            f'pos="{fmt(sx * (hx - 0.05), sy * (hy - 0.05), -th - (h - th) / 2)}" '
            f'material="leg_mat" contype="0" conaffinity="0" group="1"/>'
            for sx in (-1, 1) for sy in (-1, 1))
        b.world_xml.append(
            f'<body name="table" {pose_attrs(T_world_task)}>'
            f'<geom name="table_top" type="box" size="{fmt(hx, hy, th / 2)}" pos="{fmt(0, 0, -th / 2)}" '
            f'material="table_mat" contype="{OBJ_CONTYPE}" conaffinity="{OBJ_CONAFF}" '
            f'friction="0.8 0.005 0.0001"/>{legs}</body>')

    def _add_distractors(self, b: MjcfBuilder, rng: np.random.Generator, T_world_task,
                         footprints: list, n: int) -> list:
        """Static simple shapes with random colours on the table, not overlapping the task
        objects' footprints (world xy, radius) nor each other."""
        out = []
        hx, hy = self.table_size[0] / 2 - 0.06, self.table_size[1] / 2 - 0.06
        taken = [(np.asarray(c, float), r) for c, r in footprints]
        for i in range(n):
            kind = ("box", "cylinder", "sphere", "capsule")[int(rng.integers(4))]
            s = rng.uniform(0.02, 0.045, 3)
            if kind == "box":
                size, z, r = s, s[2], float(np.hypot(s[0], s[1]))
            elif kind == "cylinder":
                size, z, r = s[:2], s[1], float(s[0])
            elif kind == "sphere":
                size, z, r = s[:1], s[0], float(s[0])
            else:  # capsule lying on its side
                size, z, r = s[:2], s[0], float(s[0] + s[1])
            rgba = (*rng.uniform(0.05, 0.95, 3).round(4), 1.0)
            yaw_i = float(rng.uniform(-math.pi, math.pi))
            for _ in range(200):
                xy_t = np.array([rng.uniform(-hx + r, hx - r), rng.uniform(-hy + r, hy - r)])
                xy_w = (T_world_task @ np.array([*xy_t, 0.0, 1.0]))[:2]
                if all(np.linalg.norm(xy_w - c) > r + rc + 0.02 for c, rc in taken):
                    break
            else:
                continue  # no room: skip this distractor
            taken.append((xy_w, r))
            T = T_world_task @ T_from((*xy_t, z), yaw_i)
            quat = ' quat="0.7071068 0.7071068 0 0"' if kind == "capsule" else ""
            name = f"distractor_{i}"
            b.world_xml.append(
                f'<body name="{name}" {pose_attrs(T)}><geom name="{name}_geom" type="{kind}" '
                f'size="{fmt(*size)}"{quat} rgba="{rgba_str(rgba)}" contype="{OBJ_CONTYPE}" '
                f'conaffinity="{OBJ_CONAFF}"/></body>')
            out.append({"name": name, "kind": kind, "size": [float(x) for x in size],
                        "xy_world": [float(xy_w[0]), float(xy_w[1])], "rgba": list(rgba),
                        "radius": r})
        return out

    # ------------------------------------------------------------------ subclass API
    def _add_objects(self, b: MjcfBuilder, rng: np.random.Generator, T_world_task: np.ndarray,
                     placement: dict) -> list:
        raise NotImplementedError

    def interaction_targets(self, model, data) -> dict:
        raise NotImplementedError

    def progress(self, model, data) -> float:
        raise NotImplementedError

    def success(self, model, data) -> bool:
        raise NotImplementedError

    # ------------------------------------------------------------------ shared runtime helpers
    def object_points_world(self, model, data, spec: SceneSpec) -> dict[str, np.ndarray]:
        """Surface points of every prompt in the world at the current state: prompt -> (N,3)."""
        out = {}
        for prompt, lst in spec.surface_points_local.items():
            chunks = []
            for body, P in lst:
                i = body_id(model, body)
                R = data.xmat[i].reshape(3, 3)
                chunks.append(P @ R.T + data.xpos[i])
            out[prompt] = np.vstack(chunks) if chunks else np.zeros((0, 3))
        return out

    @staticmethod
    def joint_qpos(model, data, joint: str) -> float:
        import mujoco

        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        return float(data.qpos[model.jnt_qposadr[j]])

    @staticmethod
    def joint_qvel(model, data, joint: str) -> float:
        import mujoco

        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        return float(data.qvel[model.jnt_dofadr[j]])


def body_id(model, name: str) -> int:
    import mujoco

    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if i < 0:
        raise KeyError(f"no body {name!r} in the model")
    return i


def world_point(data, bid: int, p_local) -> np.ndarray:
    return data.xmat[bid].reshape(3, 3) @ np.asarray(p_local, float) + data.xpos[bid]


def world_dir(data, bid: int, d_local) -> np.ndarray:
    return data.xmat[bid].reshape(3, 3) @ np.asarray(d_local, float)

