"""Drawer Opening: slide a white storage drawer open (prompt "white box").

Geometry (carcass frame: origin on the table under the box's centre; the opening faces −y,
towards the person): a 0.35 × 0.25 × 0.18 m open-front carcass (1 cm walls) holding a drawer
(tray + 0.34 × 0.16 m front panel) with a bar handle standing 2.4 cm proud of the panel, so a
fingertip (Ø 18 mm) can hook behind it.  The carcass is static on the table.

Drawer: a slide joint along −y of the carcass (q = 0 closed, q = ``TRAVEL`` = 0.18 m fully out),
mass 0.5 kg, viscous damping 8 N·s/m and Coulomb friction 1 N (``frictionloss``) — it stays put
unless pulled (hooked finger or pinch on the handle) and stops soon after the pull ends.
Carcass–drawer contacts are excluded (the joint is the rail).
Success: drawer at ≥ 75 % of its travel and at rest (|q̇| < 1 cm/s).
"""

from __future__ import annotations

import numpy as np

from .base import (MjcfBuilder, Part, TaskScene, body_id, box_mesh, fmt, pose_attrs, T_from,
                   world_dir, world_point)

SIZE = (0.35, 0.25, 0.18)
WALL = 0.01
TRAVEL = 0.18
DRAWER_MASS = 0.5
DAMPING = 8.0
FRICTIONLOSS = 1.0
SUCCESS_FRACTION = 0.75
REST_SPEED = 0.01

PANEL_T = 0.012
PANEL_HALF = (0.17, PANEL_T / 2, 0.08)
HANDLE_Z = 0.095          # handle centre height above the drawer frame origin
HANDLE_GAP = 0.024        # clear space between panel and bar
BAR_HALF = (0.06, 0.006, 0.006)
POST_X = 0.055


def _carcass_boxes():
    L, D, H = SIZE
    w = WALL
    return [
        ((L / 2, D / 2, w / 2), (0.0, 0.0, w / 2)),                       # bottom
        ((L / 2, D / 2, w / 2), (0.0, 0.0, H - w / 2)),                   # top
        ((w / 2, D / 2, H / 2 - w), (-L / 2 + w / 2, 0.0, H / 2)),        # left
        ((w / 2, D / 2, H / 2 - w), (L / 2 - w / 2, 0.0, H / 2)),         # right
        ((L / 2 - w, w / 2, H / 2 - w), (0.0, D / 2 - w / 2, H / 2)),     # back
    ]


def _drawer_boxes():
    """Drawer pieces in the drawer frame (origin: front face of the carcass, bottom inner wall)."""
    L, D, H = SIZE
    iw = L / 2 - WALL - 0.002           # half inner width
    depth = D - WALL - 0.01
    th = 0.006
    h_tray = 0.12
    bar_y = -PANEL_T - HANDLE_GAP - BAR_HALF[1]
    post_half = (0.006, HANDLE_GAP / 2, 0.006)
    post_y = -PANEL_T - HANDLE_GAP / 2
    return [
        (PANEL_HALF, (0.0, -PANEL_T / 2, PANEL_HALF[2] + 0.002)),               # front panel
        ((iw, depth / 2, th / 2), (0.0, depth / 2, th / 2)),                     # tray bottom
        ((th / 2, depth / 2, h_tray / 2), (-iw + th / 2, depth / 2, h_tray / 2)),  # tray left
        ((th / 2, depth / 2, h_tray / 2), (iw - th / 2, depth / 2, h_tray / 2)),   # tray right
        ((iw - th, th / 2, h_tray / 2), (0.0, depth - th / 2, h_tray / 2)),        # tray back
        (BAR_HALF, (0.0, bar_y, HANDLE_Z)),                                       # handle bar
        (post_half, (-POST_X, post_y, HANDLE_Z)),                                 # posts
        (post_half, (POST_X, post_y, HANDLE_Z)),
    ]


class DrawerScene(TaskScene):
    name = "drawer"
    prompts = ("white box",)
    placement_range_m = (0.50, 0.30)
    nominal_xy = (0.0, 0.12)
    joint = "drawer_slide"
    travel = TRAVEL

    def _add_objects(self, b: MjcfBuilder, rng, T_world_task, pl):
        import trimesh

        T = T_world_task @ T_from((*pl["xy"], 0.0), pl["yaw"])
        L, D, H = SIZE
        cboxes, dboxes = _carcass_boxes(), _drawer_boxes()
        cmeshes = [box_mesh(h, c) for h, c in cboxes]
        dmeshes = [box_mesh(h, c) for h, c in dboxes]
        b.add_mesh("drawer_carcass", trimesh.util.concatenate(cmeshes))
        b.add_mesh("drawer_tray", trimesh.util.concatenate(dmeshes[:5]))
        b.add_mesh("drawer_handle", trimesh.util.concatenate(dmeshes[5:]))
        b.add_textured_material("drawer_white", "speckle", (0.93, 0.93, 0.91), contrast=0.35, specular=0.2, shininess=0.2)
        b.add_material("drawer_handle_mat", (0.85, 0.85, 0.86, 1), specular=0.6)
        ccol = "".join(b.col_box(h, c) for h, c in cboxes)
        dcol = "".join(b.col_box(h, c, name=f"drawer_col_{k}") for k, (h, c) in enumerate(dboxes))
        dpos = (0.0, -D / 2, WALL)
        drawer = (
            f'<body name="drawer" pos="{fmt(*dpos)}">'
            f'<inertial pos="0 0.1 0.05" mass="{fmt(DRAWER_MASS)}" diaginertia="0.004 0.005 0.006"/>'
            f'<joint name="{self.joint}" type="slide" axis="0 -1 0" range="0 {fmt(TRAVEL)}" '
            f'damping="{fmt(DAMPING)}" frictionloss="{fmt(FRICTIONLOSS)}" '
            f'solreflimit="0.004 1" solimplimit="0.99 0.995 0.001"/>'
            + b.visual_mesh_geom("drawer_tray", "drawer_white")
            + b.visual_mesh_geom("drawer_handle", "drawer_handle_mat")
            + dcol + "</body>")
        b.world_xml.append(
            f'<body name="drawer_box" {pose_attrs(T)}>'
            + b.visual_mesh_geom("drawer_carcass", "drawer_white") + ccol + drawer + "</body>")
        b.exclude("drawer_box", "drawer")
        b.parts["white box"] = [Part("drawer_box", cmeshes, cboxes),
                                Part("drawer", dmeshes, dboxes)]
        b.object_bodies["white box"] = "drawer_box"
        r = float(np.hypot(L / 2, D / 2 + 0.06))
        # the drawer sweeps TRAVEL towards −y: keep distractors out of that area too
        front = (T @ np.array([0.0, -D / 2 - TRAVEL / 2, 0.0, 1.0]))[:2]
        return [(T[:2, 3], r), (front, float(np.hypot(L / 2, TRAVEL / 2 + 0.04)))]

    # ------------------------------------------------------------------ runtime
    def drawer_q(self, model, data) -> float:
        return self.joint_qpos(model, data, self.joint)

    def interaction_targets(self, model, data) -> dict:
        i = body_id(model, "drawer")
        bar_y = -PANEL_T - HANDLE_GAP - BAR_HALF[1]
        return {"handle": world_point(data, i, (0.0, bar_y, HANDLE_Z)),
                # centre of the clear space behind the bar: where a hooking fingertip goes
                "hook_point": world_point(data, i, (0.0, -PANEL_T - HANDLE_GAP / 2, HANDLE_Z)),
                "pull_dir": world_dir(data, i, (0.0, -1.0, 0.0)),
                "travel": float(TRAVEL)}

    def progress(self, model, data) -> float:
        return float(np.clip(self.drawer_q(model, data) / TRAVEL, 0.0, 1.0))

    def success(self, model, data) -> bool:
        return (self.progress(model, data) >= SUCCESS_FRACTION
                and abs(self.joint_qvel(model, data, self.joint)) < REST_SPEED)
