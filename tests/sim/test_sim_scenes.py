"""MuJoCo task scenes: real physics, the hand proxy driven by scripted fingertip paths."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("trimesh")

from aina_pipe.sim.scenes import SCENES, HandProxy, get_scene  # noqa: E402
from aina_pipe.sim.scenes.base import body_id  # noqa: E402
from aina_pipe.sim.scenes.toy import TOY_SEMI  # noqa: E402

EZ = np.array([0.0, 0.0, 1.0])


def setup(name, seed=0, **kw):
    scene = get_scene(name)
    spec = scene.build(np.random.default_rng(seed), **kw)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return scene, spec, model, data, HandProxy(model)


def settle(model, data, seconds):
    for _ in range(int(round(seconds / model.opt.timestep))):
        mujoco.mj_step(model, data)


def run_path(model, data, hand, waypoints, *, speed=0.12, start=True):
    """Drive the hand targets through (tips (5,3), T_world_palm) waypoints with smooth-step
    interpolation at roughly ``speed`` m/s; ``start`` teleports the proxies to the first one."""
    tips0, T0 = waypoints[0]
    if start:
        hand.set_targets(data, tips0, T0, teleport=True)
        mujoco.mj_forward(model, data)
    for tips1, T1 in waypoints[1:]:
        dist = max(np.linalg.norm(tips1 - tips0, axis=1).max(), np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
        n = max(1, int(dist / speed / model.opt.timestep))
        for k in range(1, n + 1):
            a = k / n
            s = a * a * (3 - 2 * a)
            T = T1.copy()
            T[:3, 3] = T0[:3, 3] + (T1[:3, 3] - T0[:3, 3]) * s
            hand.set_targets(data, tips0 + (tips1 - tips0) * s, T)
            mujoco.mj_step(model, data)
        tips0, T0 = tips1, T1


def palm_T(R, p):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


# --------------------------------------------------------------------------- building


@pytest.mark.parametrize("name", sorted(SCENES))
def test_compiles_steps_and_exposes_api(name):
    scene, spec, model, data, hand = setup(name, seed=3, distractors=4)
    assert set(spec.object_bodies) == set(scene.prompts)
    for prompt in scene.prompts:
        body_id(model, spec.object_bodies[prompt])
        pts = spec.surface_points_local[prompt]
        assert sum(len(p) for _, p in pts) == 500 // len(scene.prompts) + (
            500 % len(scene.prompts) if prompt == scene.prompts[0] else 0)
    assert all(k.endswith((".stl", ".png")) and v[:80] is not None for k, v in spec.assets.items())
    assert {"table_tex.png", "floor_tex.png"} <= set(spec.assets)            # procedural textures
    assert model.nmesh >= 2
    settle(model, data, 0.2)
    assert np.all(np.isfinite(data.qpos))
    t = scene.interaction_targets(model, data)
    assert {"toaster": {"press_point", "press_dir", "travel"},
            "drawer": {"handle", "pull_dir", "travel"},
            "toy": {"grasp_point", "object_size", "place_point"}}[name] <= set(t)
    assert 0.0 <= scene.progress(model, data) <= 1.0 and not scene.success(model, data)
    # distractors never overlap the task object
    for dd in spec.placement["distractors"]:
        for prompt, b in spec.object_bodies.items():
            xy = data.xpos[body_id(model, b)][:2]
            assert np.linalg.norm(np.asarray(dd["xy_world"]) - xy) > dd["radius"] + 0.05
    # object meshes sit on the table: lowest surface point at the table top
    P = scene.object_points_world(model, data, spec)
    zmin = min(p[:, 2].min() for p in P.values())
    assert abs(zmin - spec.table_height) < 0.005


def test_realistic_sizes():
    for name, expect in [("toaster", (0.28, 0.17, 0.19)), ("drawer", (0.35, 0.25, 0.18))]:
        scene, spec, model, data, _ = setup(name, placement={"xy": (0.0, 0.0), "yaw": 0.0})
        P = scene.object_points_world(model, data, spec)[scene.prompts[0]]
        ext = P.max(0) - P.min(0)
        assert np.all(ext >= np.array(expect) - 0.005) and np.all(ext <= np.array(expect) + 0.06), ext
    scene, spec, model, data, _ = setup("toy")
    P = scene.object_points_world(model, data, spec)
    bowl = P["bowl"].max(0) - P["bowl"].min(0)
    toy = P["pink toy"].max(0) - P["pink toy"].min(0)
    assert abs(bowl[0] - 0.18) < 0.01 and abs(bowl[1] - 0.18) < 0.01
    assert 0.06 < toy.max() < 0.095


def test_deterministic_and_within_range():
    for name, cls in SCENES.items():
        a = cls().build(np.random.default_rng(11), distractors=3)
        b = cls().build(np.random.default_rng(11), distractors=3)
        assert a.mjcf == b.mjcf and a.assets == b.assets
        for pr in a.surface_points_local:
            for (na, pa), (nb, pb) in zip(a.surface_points_local[pr], b.surface_points_local[pr]):
                assert na == nb and np.array_equal(pa, pb)
        xys = []
        for seed in range(12):
            s = cls().build(np.random.default_rng(seed), table_height=0.6 + 0.03 * seed)
            xy = np.array(s.placement["object_xy_task"]) - np.array(cls.nominal_xy)
            assert np.all(np.abs(xy) <= np.array(cls.placement_range_m) / 2 + 1e-9)
            assert s.table_height == pytest.approx(0.6 + 0.03 * seed)
            xys.append(xy)
        xys = np.array(xys)
        assert len({tuple(x) for x in xys.round(6)}) == 12
        # the samples actually spread over the range
        assert np.all(xys.max(0) - xys.min(0) > 0.4 * np.array(cls.placement_range_m))
        assert cls().build(np.random.default_rng(1)).mjcf != cls().build(np.random.default_rng(2)).mjcf


def test_task_frame_transform():
    scene = get_scene("toaster")
    spec = scene.build(np.random.default_rng(0), origin_xy=(1.0, -2.0), yaw=1.2, table_height=0.9,
                       placement={"xy": (0.1, 0.0), "yaw": 0.0})
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    p = data.xpos[body_id(model, "toaster")]
    np.testing.assert_allclose(p, [1.0 + 0.1 * np.cos(1.2), -2.0 + 0.1 * np.sin(1.2), 0.9], atol=1e-6)
    np.testing.assert_allclose(spec.placement["T_world_object"], np.vstack(
        [np.c_[data.xmat[body_id(model, "toaster")].reshape(3, 3), p], [0, 0, 0, 1]]), atol=1e-6)


def test_shadow_box_and_near_plane_follow_the_table():
    """The key light's shadow box (half-width stat.extent x shadowclip, centred on the light's line)
    and the near plane are fitted to the table wherever the task frame is, not to every body
    (the parked hand, the floor) as the compiler's statistic would be."""
    from aina_pipe.sim.scenes.base import WORKSPACE_RADIUS_M

    spec = get_scene("toaster").build(np.random.default_rng(0), origin_xy=(1.0, -2.0), table_height=0.9)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    table = np.array([1.0, -2.0, 0.9])
    assert model.stat.extent == pytest.approx(WORKSPACE_RADIUS_M)
    assert np.linalg.norm(model.stat.center - table) < 0.3
    assert model.vis.map.shadowclip * model.stat.extent >= 2.0  # covers the table and the floor beside it
    assert model.vis.map.znear * model.stat.extent < 0.03        # a hand 3 cm from a camera is drawn
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "key")
    pos, d = data.light_xpos[key], data.light_xdir[key] / np.linalg.norm(data.light_xdir[key])
    off = (table - pos) - np.dot(table - pos, d) * d  # the table centre's distance from the light's line
    assert np.linalg.norm(off) < 0.25 and np.dot(table - pos, d) > 1.0


# --------------------------------------------------------------------------- physics


@pytest.mark.parametrize("name", sorted(SCENES))
def test_objects_stay_put_with_hand_away(name):
    scene, spec, model, data, hand = setup(name, seed=5, distractors=3)
    q0 = data.qpos.copy()
    P0 = scene.object_points_world(model, data, spec)
    settle(model, data, 2.0)
    if name == "toy":
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "toy_free")
        a = model.jnt_qposadr[j]
        assert np.linalg.norm(data.qpos[a:a + 3] - q0[a:a + 3]) < 1e-3
    else:
        assert abs(scene.joint_qpos(model, data, scene.joint)) < 1e-3
    P1 = scene.object_points_world(model, data, spec)
    for k in P0:
        assert np.abs(P1[k] - P0[k]).max() < 1e-3


def _toaster_pose(R, idx):
    ex, ey = R[:, 0], R[:, 1]
    tips = np.array([idx + 0.04 * ex + 0.03 * EZ - 0.03 * ey, idx, idx + 0.05 * ex + 0.04 * EZ,
                     idx + 0.06 * ex + 0.04 * EZ + 0.02 * ey, idx + 0.07 * ex + 0.04 * EZ + 0.04 * ey])
    return tips, palm_T(R, idx + 0.08 * ex + 0.06 * EZ)


@pytest.mark.parametrize("seed,yaw", [(0, 0.0), (7, 2.5)])
def test_press_lever_moves_it_and_it_springs_back(seed, yaw):
    scene, spec, model, data, hand = setup("toaster", seed=seed, yaw=yaw)
    t = scene.interaction_targets(model, data)
    R = data.xmat[body_id(model, "toaster")].reshape(3, 3)
    top = t["press_point"] + 0.009 * EZ           # fingertip centre resting on the knob
    above = _toaster_pose(R, top + 0.08 * EZ)
    touch = _toaster_pose(R, top + 0.005 * EZ)
    down = _toaster_pose(R, top + (t["travel"] + 0.03) * t["press_dir"])
    lever = body_id(model, "toaster_lever")
    P0 = scene.object_points_world(model, data, spec)["toaster"].copy()
    run_path(model, data, hand, [above, touch])
    assert scene.progress(model, data) < 0.02     # touching is not pressing
    run_path(model, data, hand, [touch, down], start=False)
    settle(model, data, 0.3)
    assert scene.progress(model, data) >= 0.8 and scene.success(model, data)
    # the proxy fingertip stopped on the knob instead of tunnelling through it
    assert hand.fingertips(data)[1][2] > scene.interaction_targets(model, data)["press_point"][2] + 0.006
    # surface points of the lever moved down with it, the body's did not
    P1 = scene.object_points_world(model, data, spec)["toaster"]
    n_body = len(spec.surface_points_local["toaster"][0][1])
    q = scene.lever_q(model, data)
    np.testing.assert_allclose(P1[n_body:] - P0[n_body:], np.tile([0, 0, -q], (len(P1) - n_body, 1)),
                               atol=1e-6)
    np.testing.assert_allclose(P1[:n_body], P0[:n_body], atol=1e-9)
    assert data.xpos[lever][2] < P0[n_body:, 2].mean()
    run_path(model, data, hand, [down, above], start=False)
    settle(model, data, 1.0)
    assert scene.progress(model, data) < 0.02 and not scene.success(model, data)


def test_pressing_toaster_body_does_not_move_lever():
    scene, spec, model, data, hand = setup("toaster", seed=1)
    R = data.xmat[body_id(model, "toaster")].reshape(3, 3)
    p = data.xpos[body_id(model, "toaster")] + np.array([0, 0, 0.19 + 0.009]) + R[:, 1] * 0.0
    run_path(model, data, hand, [_toaster_pose(R, p + 0.06 * EZ), _toaster_pose(R, p - 0.02 * EZ)])
    settle(model, data, 0.3)
    assert abs(scene.lever_q(model, data)) < 1e-3


def _drawer_pose(R, u, idx):
    ex = R[:, 0]
    tips = np.array([idx + 0.05 * u - 0.04 * ex, idx, idx + 0.05 * u + 0.02 * ex + 0.03 * EZ,
                     idx + 0.05 * u + 0.04 * ex + 0.03 * EZ, idx + 0.05 * u + 0.06 * ex + 0.03 * EZ])
    return tips, palm_T(R, idx + 0.09 * u + 0.05 * EZ)


@pytest.mark.parametrize("seed", [0, 4])
def test_hooked_pull_opens_drawer(seed):
    scene, spec, model, data, hand = setup("drawer", seed=seed)
    t = scene.interaction_targets(model, data)
    h, u = t["hook_point"], t["pull_dir"]
    R = data.xmat[body_id(model, "drawer")].reshape(3, 3)
    P0 = scene.object_points_world(model, data, spec)["white box"].copy()
    wps = [_drawer_pose(R, u, h + 0.08 * EZ), _drawer_pose(R, u, h)]
    run_path(model, data, hand, wps)
    assert scene.progress(model, data) < 0.01     # finger in the hook, not pulling yet
    out = _drawer_pose(R, u, h + 0.9 * t["travel"] * u)
    run_path(model, data, hand, [wps[-1], out], start=False)
    run_path(model, data, hand, [out, _drawer_pose(R, u, h + 0.9 * t["travel"] * u + 0.08 * EZ)],
             start=False)
    settle(model, data, 0.5)
    assert scene.progress(model, data) >= 0.75 and scene.success(model, data)
    q = scene.drawer_q(model, data)
    P1 = scene.object_points_world(model, data, spec)["white box"]
    n_box = len(spec.surface_points_local["white box"][0][1])
    np.testing.assert_allclose(P1[:n_box], P0[:n_box], atol=1e-9)
    np.testing.assert_allclose(P1[n_box:] - P0[n_box:], np.tile(q * u, (len(P1) - n_box, 1)), atol=1e-6)


def test_hand_sliding_past_handle_does_not_open_drawer():
    scene, spec, model, data, hand = setup("drawer", seed=2)
    t = scene.interaction_targets(model, data)
    R = data.xmat[body_id(model, "drawer")].reshape(3, 3)
    # in front of the bar (not hooked): moving away never pulls it
    p = t["handle"] + 0.03 * t["pull_dir"]
    run_path(model, data, hand, [_drawer_pose(R, t["pull_dir"], p),
                                 _drawer_pose(R, t["pull_dir"], p + 0.12 * t["pull_dir"])])
    settle(model, data, 0.3)
    assert scene.progress(model, data) < 0.005


def _toy_pose(a, b, center, half_open):
    tips = np.array([center - half_open * a, center + half_open * a,
                     center + 0.5 * half_open * a + 0.02 * b + 0.05 * EZ,
                     center + 0.3 * half_open * a + 0.04 * b + 0.05 * EZ,
                     center + 0.1 * half_open * a + 0.06 * b + 0.05 * EZ])
    return tips, palm_T(np.column_stack([b, a, np.cross(b, a)]), center + 0.03 * b + 0.09 * EZ)


def _pick_and_drop(seed, drop_offset=np.zeros(3)):
    scene, spec, model, data, hand = setup("toy", seed=seed)
    t = scene.interaction_targets(model, data)
    c, place = t["grasp_point"], t["place_point"] + drop_offset
    toy = body_id(model, "toy")
    a = data.xmat[toy].reshape(3, 3)[:, 1].copy()   # pinch across the toy's short horizontal axis
    a[2] = 0
    a /= np.linalg.norm(a)
    b = np.cross(EZ, a)
    r = TOY_SEMI[1] + 0.009
    wide, closed = r + 0.03, r - 0.006
    P0 = scene.object_points_world(model, data, spec)["pink toy"].copy()
    run_path(model, data, hand, [_toy_pose(a, b, c + 0.12 * EZ, wide), _toy_pose(a, b, c, wide)])
    assert np.linalg.norm(data.xpos[toy] - c) < 2e-3          # open hand around it: no motion
    run_path(model, data, hand, [_toy_pose(a, b, c, wide), _toy_pose(a, b, c, closed)], start=False)
    assert set(hand.touching(data, [toy])) >= {"thumb", "index"}
    run_path(model, data, hand, [_toy_pose(a, b, c, closed), _toy_pose(a, b, c + 0.15 * EZ, closed)],
             start=False)
    lifted = data.xpos[toy][2] - c[2]
    P1 = scene.object_points_world(model, data, spec)["pink toy"]
    run_path(model, data, hand, [_toy_pose(a, b, c + 0.15 * EZ, closed), _toy_pose(a, b, place, closed)],
             start=False)
    carried = np.linalg.norm(data.xpos[toy][:2] - place[:2])
    run_path(model, data, hand, [_toy_pose(a, b, place, closed), _toy_pose(a, b, place, wide + 0.02),
                                 _toy_pose(a, b, place + 0.1 * EZ, wide + 0.02)], start=False)
    settle(model, data, 1.5)
    return scene, model, data, hand, lifted, carried, P1 - P0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_grasp_lift_move_release_into_bowl(seed):
    scene, model, data, hand, lifted, carried, dP = _pick_and_drop(seed)
    assert lifted > 0.12                    # held by friction between the opposing fingertips
    assert carried < 0.02
    assert np.allclose(dP, dP.mean(0), atol=0.02) and dP[:, 2].mean() > 0.12   # points went up with it
    assert hand.touching(data, [body_id(model, "toy")]) == []
    assert scene.progress(model, data) == 1.0 and scene.success(model, data)


def test_drop_beside_bowl_is_not_success():
    scene, model, data, hand, lifted, carried, _ = _pick_and_drop(0, drop_offset=np.array([0, -0.2, 0]))
    assert lifted > 0.12
    assert scene.progress(model, data) == 0.0 and not scene.success(model, data)
