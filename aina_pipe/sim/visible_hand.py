"""The visible 21-landmark hand of a simulated recording: spheres at the landmarks, capsules along
the bones, an ellipsoid palm; mocap bodies that never collide (``contype=conaffinity=0``), placed
every frame, rendered in skin colour. Also the instance ids the recordings' masks use."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from aina_pipe.sim import hand as H

SKIN_RGBA = (0.87, 0.68, 0.58, 1.0)
HAND_INSTANCE = -1
DISTRACTOR_BASE = 100

# visible-hand geometry (m)
JOINT_RADIUS = 0.0085
TIP_RADIUS = 0.0075
BONE_RADIUS = 0.0075
PALM_SEMI = (0.048, 0.040, 0.014)


class VisibleHand:
    """Primitive-geom rendering of the 21-landmark hand: mocap bodies set every frame.

    Built into the MJCF with :func:`add_visible_hand`; :meth:`set` places spheres at the landmarks,
    capsules along :data:`aina_pipe.sim.hand.BONES` (their half-lengths are model fields updated
    per frame; they never collide, so this touches only rendering) and an ellipsoid palm.
    """

    PREFIX = "vhand"

    def __init__(self, model):
        import mujoco

        self._mj = mujoco
        self.model = model
        bid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        gid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        self.joint_mocap = np.array([model.body_mocapid[bid(f"{self.PREFIX}_lm{i}")] for i in range(21)])
        self.bone_mocap = np.array([model.body_mocapid[bid(f"{self.PREFIX}_bone{k}")] for k in range(len(H.BONES))])
        self.bone_geom = np.array([gid(f"{self.PREFIX}_bone{k}_geom") for k in range(len(H.BONES))])
        self.palm_mocap = int(model.body_mocapid[bid(f"{self.PREFIX}_palm")])
        self.body_ids = np.array(
            [bid(f"{self.PREFIX}_lm{i}") for i in range(21)]
            + [bid(f"{self.PREFIX}_bone{k}") for k in range(len(H.BONES))]
            + [bid(f"{self.PREFIX}_palm")])

    def set(self, data, landmarks_world: np.ndarray, T_world_palm: np.ndarray) -> None:
        L = np.asarray(landmarks_world, float).reshape(21, 3)
        P = L.copy()
        # fingertip spheres sit one radius inside the tip, so the visible surface ends at the landmark
        for f in H.FINGER_NAMES:
            chain = H.FINGER_LANDMARKS[f]
            tip, prev = chain[-1], chain[-2]
            d = L[tip] - L[prev]
            n = np.linalg.norm(d)
            if n > 1e-9:
                P[tip] = L[tip] - d / n * min(TIP_RADIUS, 0.5 * n)
        data.mocap_pos[self.joint_mocap] = P
        for k, (a, b) in enumerate(H.BONES):
            pa, pb = P[a], P[b]
            d = pb - pa
            n = float(np.linalg.norm(d))
            data.mocap_pos[self.bone_mocap[k]] = 0.5 * (pa + pb)
            data.mocap_quat[self.bone_mocap[k]] = _quat_z_to(d / n if n > 1e-9 else np.array([0.0, 0.0, 1.0]))
            self.model.geom_size[self.bone_geom[k], 1] = max(0.5 * n, 1e-4)
        from aina_pipe.world.mjcf import mat2quat

        data.mocap_pos[self.palm_mocap] = T_world_palm[:3, 3]
        data.mocap_quat[self.palm_mocap] = mat2quat(T_world_palm[:3, :3])


def _quat_z_to(d: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) rotating +z onto unit vector ``d``."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    if c < -1 + 1e-9:
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, d)
    q = np.array([1.0 + c, *axis])
    return q / np.linalg.norm(q)


def add_visible_hand(mjcf: str) -> str:
    """Insert the visible-hand mocap bodies (see :class:`VisibleHand`) into a scene MJCF string."""
    from aina_pipe.world.mjcf import fmt

    skin = fmt(*SKIN_RGBA)
    skin2 = fmt(*(np.array(SKIN_RGBA) * np.array([0.93, 0.9, 0.9, 1.0])))
    common = 'contype="0" conaffinity="0" group="1" density="0"'
    xml = []
    park = "0 0 -5"  # below the floor until the first frame sets them
    for i in range(21):
        r = TIP_RADIUS if i in H.FINGERTIP_INDICES else JOINT_RADIUS
        xml.append(f'<body name="{VisibleHand.PREFIX}_lm{i}" mocap="true" pos="{park}">'
                   f'<geom name="{VisibleHand.PREFIX}_lm{i}_geom" type="sphere" size="{fmt(r)}" '
                   f'rgba="{skin}" {common}/></body>')
    for k, (a, b) in enumerate(H.BONES):
        r = BONE_RADIUS * (1.15 if a == H.WRIST_INDEX or (a, b) in ((8, 11), (11, 14), (14, 17)) else 1.0)
        xml.append(f'<body name="{VisibleHand.PREFIX}_bone{k}" mocap="true" pos="{park}">'
                   f'<geom name="{VisibleHand.PREFIX}_bone{k}_geom" type="capsule" size="{fmt(r, 0.02)}" '
                   f'rgba="{skin2}" {common}/></body>')
    xml.append(f'<body name="{VisibleHand.PREFIX}_palm" mocap="true" pos="{park}">'
               f'<geom name="{VisibleHand.PREFIX}_palm_geom" type="ellipsoid" size="{fmt(*PALM_SEMI)}" '
               f'pos="-0.004 0 0" rgba="{skin}" {common}/></body>')
    marker = "</worldbody>"
    if mjcf.count(marker) != 1:
        raise ValueError("scene MJCF must contain exactly one </worldbody>")
    return mjcf.replace(marker, "\n".join(xml) + "\n" + marker)


def instance_lut(model, spec, prompts: Sequence[str]) -> np.ndarray:
    """(nbody,) int16 body id -> instance id (0 background, 1..K prompts, -1 hand, 100+i distractor i)."""
    import mujoco

    nb = model.nbody
    lut = np.zeros(nb, dtype=np.int16)
    roots = np.asarray(model.body_rootid)
    name = lambda i: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) or ""  # noqa: E731
    for k, pr in enumerate(prompts, start=1):
        main = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.object_bodies[pr])
        lut[roots == roots[main]] = k
        # parts whose surface is sampled for this prompt count too (e.g. a lever child body)
        for body, _ in spec.surface_points_local.get(pr, []):
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
            if j >= 0:
                lut[j] = k
    for i in range(nb):
        n = name(i)
        if n.startswith(VisibleHand.PREFIX) or n.startswith("hand_"):
            lut[i] = HAND_INSTANCE
        elif n.startswith("distractor_"):
            lut[roots == roots[i]] = DISTRACTOR_BASE + int(n.split("_")[1])
    lut[0] = 0
    return lut
