"""Toaster Press: push the toaster's lever down (prompt "toaster").

Geometry (body frame: origin on the table under the toaster's centre, x along the long side):
a 0.28 × 0.17 × 0.19 m body with two bread slots (0.20 × 0.03 m, 7 cm deep) in the top, a dark
guide strip on the +x end face, and a lever knob riding in it.  The body is static on the table
(a real toaster does not slide when its lever is pressed straight down).

Lever: a slide joint along −z (q = 0 up, q = ``TRAVEL`` down), carriage mass 0.1 kg, a preloaded
return spring (stiffness 80 N/m, spring reference 3 cm above the top stop: 2.4 N up at rest,
1.4 N net of gravity; ~8 N needed at the bottom), damping 0.5 N·s/m, stiff joint-limit stops.
It moves only when a fingertip pushes it (contact), and springs back up when released.
Success: lever at ≥ 80 % of its travel.
"""

from __future__ import annotations

import numpy as np

from .base import (MjcfBuilder, Part, TaskScene, body_id, box_mesh, fmt, pose_attrs, T_from,
                   world_point)

SIZE = (0.28, 0.17, 0.19)
SLOT_LEN, SLOT_W, SLOT_DEPTH = 0.20, 0.03, 0.07
SLOT_Y = 0.035
LEVER_Z_TOP = 0.15  # knob centre height at q = 0 (body frame)
TRAVEL = 0.07
KNOB_HALF = (0.018, 0.02, 0.008)
LEVER_MASS = 0.1
SPRING_K = 80.0
SPRING_PRELOAD = 0.03
LEVER_DAMPING = 0.5
SUCCESS_FRACTION = 0.8


def _body_boxes():
    """Solid boxes of the toaster body (half, centre): base block + top layer around 2 slots."""
    L, W, H = SIZE
    zb = H - SLOT_DEPTH
    boxes = [((L / 2, W / 2, zb / 2), (0.0, 0.0, zb / 2))]
    zt, ht = (zb + H) / 2, SLOT_DEPTH / 2
    end = (L - SLOT_LEN) / 2
    for sx in (-1, 1):
        boxes.append(((end / 2, W / 2, ht), (sx * (SLOT_LEN / 2 + end / 2), 0.0, zt)))
    # strips between/outside the slots along y
    edges = [-W / 2, -SLOT_Y - SLOT_W / 2, -SLOT_Y + SLOT_W / 2, SLOT_Y - SLOT_W / 2,
             SLOT_Y + SLOT_W / 2, W / 2]
    for y0, y1 in ((edges[0], edges[1]), (edges[2], edges[3]), (edges[4], edges[5])):
        boxes.append(((SLOT_LEN / 2, (y1 - y0) / 2, ht), (0.0, (y0 + y1) / 2, zt)))
    return boxes


class ToasterScene(TaskScene):
    name = "toaster"
    prompts = ("toaster",)
    placement_range_m = (0.30, 0.50)
    nominal_xy = (0.0, 0.05)
    joint = "toaster_lever_slide"
    travel = TRAVEL

    def _add_objects(self, b: MjcfBuilder, rng, T_world_task, pl):
        T = T_world_task @ T_from((*pl["xy"], 0.0), pl["yaw"])
        L, W, H = SIZE
        boxes = _body_boxes()
        body_meshes = [box_mesh(h, c) for h, c in boxes]
        import trimesh

        b.add_mesh("toaster_body", trimesh.util.concatenate(body_meshes))
        strip = box_mesh((0.001, 0.008, (TRAVEL + 0.03) / 2),
                         (L / 2 + 0.001, 0.0, LEVER_Z_TOP - TRAVEL / 2))
        b.add_mesh("toaster_strip", strip)
        knob = box_mesh(KNOB_HALF, (KNOB_HALF[0] + 0.001, 0.0, 0.0))
        b.add_mesh("toaster_knob", knob)
        b.add_textured_material("toaster_mat", "brushed", (0.78, 0.79, 0.8), specular=0.8, shininess=0.8)
        b.add_material("toaster_dark", (0.08, 0.08, 0.09, 1))
        b.add_material("toaster_knob_mat", (0.12, 0.12, 0.12, 1), specular=0.5)

        col = "".join(b.col_box(h, c) for h, c in boxes)
        lever_pos = (L / 2, 0.0, LEVER_Z_TOP)
        kc = (KNOB_HALF[0] + 0.001, 0.0, 0.0)
        lever = (
            f'<body name="toaster_lever" pos="{fmt(*lever_pos)}">'
            f'<inertial pos="{fmt(*kc)}" mass="{fmt(LEVER_MASS)}" diaginertia="2e-5 2e-5 2e-5"/>'
            f'<joint name="{self.joint}" type="slide" axis="0 0 -1" range="0 {fmt(TRAVEL)}" '
            f'stiffness="{fmt(SPRING_K)}" springref="{fmt(-SPRING_PRELOAD)}" '
            f'damping="{fmt(LEVER_DAMPING)}" solreflimit="0.004 1" solimplimit="0.99 0.995 0.001"/>'
            + b.visual_mesh_geom("toaster_knob", "toaster_knob_mat")
            + b.col_box(KNOB_HALF, kc, name="toaster_knob_col", friction=(1.0, 0.005, 0.0001))
            + "</body>")
        b.world_xml.append(
            f'<body name="toaster" {pose_attrs(T)}>'
            + b.visual_mesh_geom("toaster_body", "toaster_mat")
            + b.visual_mesh_geom("toaster_strip", "toaster_dark")
            + col + lever + "</body>")
        b.exclude("toaster", "toaster_lever")
        # the knob mesh is in the lever frame; the body meshes in the toaster frame
        b.parts["toaster"] = [Part("toaster", body_meshes + [strip], boxes),
                              Part("toaster_lever", [knob], [(KNOB_HALF, kc)])]
        b.object_bodies["toaster"] = "toaster"
        r = float(np.hypot(L / 2 + 0.04, W / 2))
        return [(T[:2, 3], r)]

    # ------------------------------------------------------------------ runtime
    def lever_q(self, model, data) -> float:
        return self.joint_qpos(model, data, self.joint)

    def interaction_targets(self, model, data) -> dict:
        i = body_id(model, "toaster_lever")
        kc = np.array([KNOB_HALF[0] + 0.001, 0.0, KNOB_HALF[2]])
        return {"press_point": world_point(data, i, kc),
                "press_dir": np.array([0.0, 0.0, -1.0]),
                "travel": float(TRAVEL)}

    def progress(self, model, data) -> float:
        return float(np.clip(self.lever_q(model, data) / TRAVEL, 0.0, 1.0))

    def success(self, model, data) -> bool:
        return self.progress(model, data) >= SUCCESS_FRACTION
