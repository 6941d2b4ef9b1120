"""Toy Picking: pick a soft pink toy and drop it into a fixed bowl (prompts "pink toy", "bowl").

Toy: a free body, 30 g, a soft-looking lumpy blob (an icosphere stretched to an 8 × 6.4 × 6 cm
ellipsoid with smooth low-frequency bumps of ±4 %), colliding as the matching ellipsoid with
soft, high-friction contacts (μ = 1.2, torsional/rolling friction, condim 6).  It moves only when
pushed or grasped: the grasp is friction between opposing fingertip proxies (see
:class:`~aina_pipe.sim.scenes.base.HandProxy`), no attachment trick.

Bowl: a revolved profile (Ø 18 cm at the rim, Ø 11 cm foot, 7 cm tall, 6 mm wall), static at a
fixed place in the task frame; it collides as a base cylinder plus a ring of 20 slanted boxes
(the concave wall as convex pieces).
Success: the toy's centre inside the bowl (radially within the inner rim, below the rim height)
and at rest (speed < 5 cm/s).
"""

from __future__ import annotations

import math

import numpy as np

from .base import (FINGERTIP_RADIUS, MjcfBuilder, Part, TaskScene, body_id, fmt, mat2quat, pose_attrs, T_from,
                   OBJ_CONAFF, OBJ_CONTYPE)

TOY_SEMI = (0.040, 0.032, 0.030)
TOY_MASS = 0.03
BOWL_PROFILE = np.array([[0.0, 0.0], [0.055, 0.0], [0.09, 0.07], [0.084, 0.07],
                         [0.05, 0.006], [0.0, 0.006]])
BOWL_XY = (0.26, 0.05)  # fixed place of the bowl in the task frame
BOWL_WALL_PIECES = 20
REST_SPEED = 0.05


def toy_mesh(seed: int = 7):
    """The soft toy's visual mesh: a lumpy ellipsoid (fixed shape, independent of the scene rng)."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    v = np.asarray(m.vertices, dtype=float)
    r = np.random.default_rng(seed)
    bump = np.zeros(len(v))
    for _ in range(4):
        d = r.normal(size=3)
        d /= np.linalg.norm(d)
        bump += 0.01 * np.cos(3.0 * v @ d + r.uniform(0, 2 * np.pi))
    v = v * (1.0 + bump)[:, None] * np.asarray(TOY_SEMI)
    return trimesh.Trimesh(v, m.faces, process=False)


def bowl_mesh():
    import trimesh

    m = trimesh.creation.revolve(BOWL_PROFILE, sections=64)
    if m.volume < 0:
        m.invert()
    return m


def bowl_collision_xml() -> str:
    (r0o, z0o), (r1o, z1o) = BOWL_PROFILE[1], BOWL_PROFILE[2]
    (r1i, z1i), (r0i, z0i) = BOWL_PROFILE[3], BOWL_PROFILE[4]
    a0 = np.array([(r0o + r0i) / 2, (z0o + z0i) / 2])
    a1 = np.array([(r1o + r1i) / 2, (z1o + z1i) / 2])
    seg = a1 - a0
    length = float(np.linalg.norm(seg))
    thick = 0.006
    out = [f'<geom type="cylinder" size="{fmt(r0i + 0.004, 0.003)}" pos="0 0 0.003" '
           f'contype="{OBJ_CONTYPE}" conaffinity="{OBJ_CONAFF}" group="3" rgba="0.5 0.5 0.5 0.3"/>']
    n = BOWL_WALL_PIECES
    rmid = (a0[0] + a1[0]) / 2
    for k in range(n):
        th = 2 * math.pi * k / n
        er = np.array([math.cos(th), math.sin(th), 0.0])
        et = np.array([-math.sin(th), math.cos(th), 0.0])
        s = (seg[0] * er + np.array([0, 0, seg[1]])) / length
        R = np.column_stack([s, et, np.cross(s, et)])
        c = er * rmid + np.array([0, 0, (a0[1] + a1[1]) / 2])
        half_w = (a1[0] * math.tan(math.pi / n)) * 1.1
        out.append(MjcfBuilder.col_box((length / 2, half_w, thick / 2), c, mat2quat(R)))
    return "".join(out)


class ToyScene(TaskScene):
    name = "toy"
    prompts = ("pink toy", "bowl")
    placement_range_m = (0.30, 0.30)
    nominal_xy = (-0.10, 0.05)
    yaw_jitter = math.pi

    def _add_objects(self, b: MjcfBuilder, rng, T_world_task, pl):
        T = T_world_task @ T_from((*pl["xy"], TOY_SEMI[2]), pl["yaw"])
        Tb = T_world_task @ T_from((*BOWL_XY, 0.0), 0.0)
        tm, bm = toy_mesh(), bowl_mesh()
        b.add_mesh("toy_blob", tm)
        b.add_mesh("bowl_shell", bm)
        b.add_textured_material("toy_pink", "fabric", (0.96, 0.55, 0.72), per_m=4.0, specular=0.05, shininess=0.05)
        b.add_textured_material("bowl_mat", "speckle", (0.25, 0.45, 0.75), specular=0.6, shininess=0.6)
        b.world_xml.append(
            f'<body name="toy" {pose_attrs(T)}><freejoint name="toy_free"/>'
            + b.visual_mesh_geom("toy_blob", "toy_pink")
            + f'<geom name="toy_col" type="ellipsoid" size="{fmt(*TOY_SEMI)}" mass="{fmt(TOY_MASS)}" '
            f'contype="{OBJ_CONTYPE}" conaffinity="{OBJ_CONAFF}" condim="6" '
            f'friction="1.2 0.02 0.001" solref="0.01 1" group="3" rgba="1 0.5 0.7 0.3"/>'
            "</body>")
        b.world_xml.append(
            f'<body name="bowl" {pose_attrs(Tb)}>'
            + b.visual_mesh_geom("bowl_shell", "bowl_mat") + bowl_collision_xml() + "</body>")
        b.parts["pink toy"] = [Part("toy", [tm])]
        b.parts["bowl"] = [Part("bowl", [bm])]
        b.object_bodies.update({"pink toy": "toy", "bowl": "bowl"})
        return [(T[:2, 3], float(TOY_SEMI[0]) + 0.02), (Tb[:2, 3], 0.09 + 0.02)]

    # ------------------------------------------------------------------ runtime
    def toy_state(self, model, data):
        import mujoco

        i = body_id(model, "toy")
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "toy_free")
        a = model.jnt_dofadr[j]
        return data.xpos[i].copy(), data.qvel[a:a + 3].copy()  # world linear velocity

    def in_bowl(self, model, data) -> bool:
        p, _ = self.toy_state(model, data)
        j = body_id(model, "bowl")
        local = data.xmat[j].reshape(3, 3).T @ (p - data.xpos[j])
        r_in = BOWL_PROFILE[4, 0] + (local[2] - BOWL_PROFILE[4, 1]) * (
            (BOWL_PROFILE[3, 0] - BOWL_PROFILE[4, 0]) / (BOWL_PROFILE[3, 1] - BOWL_PROFILE[4, 1]))
        return bool(np.hypot(local[0], local[1]) < max(r_in, BOWL_PROFILE[4, 0])
                    and 0.0 < local[2] < BOWL_PROFILE[3, 1])

    def interaction_targets(self, model, data) -> dict:
        p, _ = self.toy_state(model, data)
        j = body_id(model, "bowl")
        place = data.xpos[j] + np.array([0.0, 0.0, BOWL_PROFILE[2, 1] + 0.08])
        return {"grasp_point": p, "object_size": float(2 * max(TOY_SEMI)),
                "object_extents": 2 * np.asarray(TOY_SEMI),
                "object_rotation": data.xmat[body_id(model, "toy")].reshape(3, 3).copy(),
                "fingertip_radius": FINGERTIP_RADIUS,
                "place_point": place}

    def progress(self, model, data) -> float:
        return 1.0 if self.in_bowl(model, data) else 0.0

    def success(self, model, data) -> bool:
        _, v = self.toy_state(model, data)
        return self.in_bowl(model, data) and float(np.linalg.norm(v)) < REST_SPEED
