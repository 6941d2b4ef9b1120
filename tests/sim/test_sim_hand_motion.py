"""The simulated human hand (aina_pipe.sim.hand) and its task motions (aina_pipe.sim.motion)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aina_pipe.sim import hand as H
from aina_pipe.sim import motion as M

TOASTER = {"press_point": np.array([0.52, 0.08, 0.95]), "press_dir": np.array([0.0, 0.0, -1.0]), "travel": 0.03}
DRAWER = {"handle": np.array([0.55, -0.02, 0.78]), "pull_dir": np.array([-1.0, 0.0, 0.0]), "travel": 0.12}
TOY = {"grasp_point": np.array([0.48, -0.06, 0.78]), "object_size": 0.06, "place_point": np.array([0.56, 0.18, 0.80]),
       "object_extents": np.array([0.06, 0.06, 0.06]), "fingertip_radius": 0.009}
SEEDS = range(6)


def random_pose(rng, shape=None) -> H.HandPose:
    q = np.concatenate([rng.uniform(-0.2, 1.5, 4), rng.uniform(-0.3, 0.3, 4), rng.uniform(0.0, 1.7, 4),
                        rng.uniform(0.0, 1.2, 4), rng.uniform(-0.4, 1.2, 4)])
    T = H.make_T(Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix(), rng.uniform(-1, 1, 3))
    return H.HandPose.from_vector(q, T, shape or H.HandShape.sample(rng))


# ----------------------------------------------------------------------------- hand model
def test_bone_lengths_constant_across_poses():
    rng = np.random.default_rng(0)
    for _ in range(3):
        shape = H.HandShape.sample(rng)
        ref = shape.bone_lengths()
        first = None
        for _ in range(25):
            lm = H.landmarks(random_pose(rng, shape))
            got = {b: np.linalg.norm(lm[b[0]] - lm[b[1]]) for b in ref}
            for b, L in ref.items():
                assert abs(got[b] - L) < 1e-9, (b, got[b], L)
            # the palm is rigid: MCP-to-MCP and wrist-to-palm-centre distances too
            rigid = [np.linalg.norm(lm[a] - lm[b]) for a, b in ((8, 11), (11, 14), (14, 17), (8, 17), (5, 20))]
            if first is None:
                first = rigid
            assert np.allclose(rigid, first, atol=1e-9, rtol=0)


def test_landmark_order_and_names():
    assert len(H.LANDMARK_NAMES) == H.NUM_LANDMARKS == 21
    assert H.LANDMARK_NAMES[:5] == tuple(f"{f}_fingertip" for f in H.FINGER_NAMES)
    assert H.LANDMARK_NAMES[5] == "wrist" and H.LANDMARK_NAMES[20] == "palm_center"
    try:
        from aina_pipe.sources.aria import HAND_LANDMARK_NAMES
    except Exception:  # the reader module is optional here
        HAND_LANDMARK_NAMES = None
    if HAND_LANDMARK_NAMES is not None:
        assert H.LANDMARK_NAMES == tuple(HAND_LANDMARK_NAMES)
    rng = np.random.default_rng(1)
    for pose in [H.relaxed(), H.open_hand(0.0), H.grip("pinch", 0.3), H.grip("point", 1.0),
                 H.grip("power", 0.5)]:
        pose = pose.with_wrist(random_pose(rng).T_world_wrist)
        lm = H.landmarks(pose)
        wrist = pose.T_world_wrist[:3, 3]
        assert np.allclose(lm[5], wrist)
        # fingertip 0 is the thumb tip: the farthest thumb point from the wrist
        thumb = [0, 6, 7]
        assert thumb[int(np.argmax(np.linalg.norm(lm[thumb] - wrist, axis=1)))] == 0
        # each finger's chain runs MCP -> PIP -> DIP -> tip (tip farthest from the MCP unless curled)
        for k, f in enumerate(H.FINGER_NAMES[1:]):
            chain = H.FINGER_LANDMARKS[f]
            steps = np.linalg.norm(np.diff(lm[list(chain)], axis=0), axis=1)
            assert np.allclose(steps, pose.shape.phalanges[k])
            if pose.pip[k] > 0.9:
                continue
            assert np.argmax(np.linalg.norm(lm[list(chain)] - lm[chain[0]], axis=1)) == len(chain) - 1
        # palm centre lies between the wrist and the MCPs
        mcp = lm[[8, 11, 14, 17]].mean(axis=0)
        t = np.dot(lm[20] - wrist, mcp - wrist) / np.dot(mcp - wrist, mcp - wrist)
        assert 0.2 < t < 0.8
        assert np.linalg.norm(lm[20] - (wrist + t * (mcp - wrist))) < 0.02
        assert np.allclose(H.fingertips(pose), lm[:5])
        # right hand: thumb on the radial (+y) side, pinky on the ulnar side of the wrist frame
        local = (lm - wrist) @ pose.T_world_wrist[:3, :3]
        assert local[6, 1] > local[8, 1] > local[11, 1] > local[14, 1] > local[17, 1]


def test_flexing_a_finger_moves_only_that_finger():
    rng = np.random.default_rng(2)
    base = random_pose(rng)
    lm0 = H.landmarks(base)
    q0 = base.joint_vector()
    for k, f in enumerate(H.FINGER_NAMES[1:]):
        for offset in (0, 4, 8, 12):  # MCP flex, abduction, PIP, DIP
            q = q0.copy()
            q[offset + k] += 0.3
            lm = H.landmarks(H.HandPose.from_vector(q, base.T_world_wrist, base.shape))
            moved = set(np.nonzero(np.linalg.norm(lm - lm0, axis=1) > 1e-9)[0])
            assert moved, (f, offset)
            assert moved <= set(H.FINGER_LANDMARKS[f][1:]), (f, offset, moved)
    for j in range(16, 20):  # thumb CMC flex/abd, MCP, IP
        q = q0.copy()
        q[j] += 0.3
        lm = H.landmarks(H.HandPose.from_vector(q, base.T_world_wrist, base.shape))
        moved = set(np.nonzero(np.linalg.norm(lm - lm0, axis=1) > 1e-9)[0])
        assert moved and moved <= {6, 7, 0}, (j, moved)
    # coupled DIP: dip=None follows 2/3 of PIP
    p = H.HandPose(pip=[0.9, 0.6, 0.3, 0.0])
    assert np.allclose(p.dip_resolved, np.array([0.9, 0.6, 0.3, 0.0]) * 2 / 3)


def test_palm_frame_and_shapes():
    rng = np.random.default_rng(3)
    pose = random_pose(rng)
    T = H.palm_T_world(pose)
    assert np.allclose(T[:3, 3], H.landmarks(pose)[20])
    assert np.allclose(T[:3, :3], pose.T_world_wrist[:3, :3])
    d = H.HandShape.default()
    assert 0.17 < d.hand_length < 0.20
    assert 0.085 <= d.mcp[1, 0] <= 0.10  # palm (wrist centre to middle MCP)
    lengths = [H.HandShape.sample(np.random.default_rng(s)).hand_length for s in range(40)]
    assert 0.9 * 0.17 < min(lengths) < max(lengths) < 1.1 * 0.20
    assert np.std(lengths) > 0.005
    frames = H.joint_frames(pose)
    lm = H.landmarks(pose)
    assert np.allclose(frames["index_1"][:3, 3], lm[9]) and np.allclose(frames["thumb_2"][:3, 3], lm[7])


@pytest.mark.parametrize("style", ["pinch", "tripod", "power", "pinch_pad"])
def test_grasp_apertures(style):
    ap = [H.grip_aperture(H.grip(style, c), style) for c in np.linspace(0, 1, 11)]
    assert ap[0] > 0.10 and min(ap) < 0.03
    # closing the hand narrows the grip (a full power grasp curls the tips past the thumb)
    assert np.all(np.diff(ap[:9] if style == "power" else ap) < 0)
    for target in (0.04, 0.07):
        c = H.closure_for_aperture(style, target)
        assert abs(H.grip_aperture(H.grip(style, c), style) - target) < 1e-3
    assert H.grip_aperture(H.grip("pinch", 1.0), "pinch") < 0.012  # tip pinch: tips (nearly) touch
    with pytest.raises(ValueError):
        H.grip("pinch", 1.5)
    with pytest.raises(ValueError):
        H.grip("claw", 0.5)


def test_pointing_keeps_index_extended_and_lowest():
    p = H.grip("point", 1.0)
    lm = H._local_landmarks(p)
    assert np.argmax(lm[:, 0]) == 1  # the index tip is the most distal point
    assert np.linalg.norm(lm[1] - lm[8]) > 0.95 * H.DEFAULT_SHAPE.phalanges[0].sum()


# ----------------------------------------------------------------------------- minimum jerk
def test_min_jerk_closed_form_and_boundaries():
    tau = np.linspace(0, 1, 101)
    assert np.allclose(M.min_jerk(tau), 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5, atol=1e-15)
    assert M.min_jerk(0.0) == 0.0 and M.min_jerk(1.0) == 1.0
    D, T = np.array([0.3, -0.1, 0.2]), 1.2
    dt = 1e-4
    t = np.arange(0, T + dt / 2, dt)
    p = M.min_jerk_segment(np.zeros(3), D, T, t)
    assert np.allclose(p[0], 0) and np.allclose(p[-1], D)
    assert np.allclose(p, (M.min_jerk(t / T))[:, None] * D)
    v = np.gradient(p, dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    speed = np.linalg.norm(v, axis=1)
    assert speed[0] < 1e-6 and speed[-1] < 1e-6
    assert np.linalg.norm(a[1]) < 1e-2 and np.linalg.norm(a[-2]) < 1e-2
    assert abs(t[np.argmax(speed)] - T / 2) < 2 * dt
    assert speed.max() == pytest.approx(1.875 * np.linalg.norm(D) / T, rel=1e-4)
    # analytic derivatives agree with the numerical ones
    assert np.allclose(M.min_jerk_velocity(t / T, T) * np.linalg.norm(D), speed, atol=1e-4)
    assert M.min_jerk_acceleration(0.0, T) == 0 and M.min_jerk_acceleration(1.0, T) == 0


def test_min_jerk_path_rests_at_every_via_point():
    W = np.array([[0, 0, 0], [0.2, 0.1, 0], [0.25, 0.1, 0.1], [0, 0, 0.3]], float)
    d = np.array([0.8, 0.3, 1.1])
    dt = 1e-3
    t = np.arange(0, d.sum() + dt / 2, dt)
    p = M.min_jerk_path(W, d, t)
    v = np.linalg.norm(np.gradient(p, dt, axis=0), axis=1)
    for tk, w in zip(np.concatenate([[0], np.cumsum(d)]), W):
        i = int(round(tk / dt))
        assert np.allclose(p[i], w, atol=1e-9)
        assert v[i] < 1e-3
    R0, R1 = Rotation.from_euler("z", 0.0), Rotation.from_euler("zx", [1.0, 0.5])
    rs = M.slerp_min_jerk(R0, R1, 1.0, np.array([0.0, 0.5, 1.0]))
    assert np.allclose(rs[0].as_matrix(), R0.as_matrix()) and np.allclose(rs[2].as_matrix(), R1.as_matrix())
    full = (R0.inv() * R1).magnitude()
    assert (R0.inv() * rs[1]).magnitude() == pytest.approx(full / 2)


# ----------------------------------------------------------------------------- task plans
def _common_checks(m: M.HandMotion, target):
    T = len(m)
    assert m.landmarks.shape == (T, 21, 3) and m.fingertips.shape == (T, 5, 3) and m.times.shape == (T,)
    assert len(m.poses) == T and m.phases.shape == (T,)
    assert np.allclose(np.diff(m.times), 1 / 30)
    assert np.allclose(m.fingertips, m.landmarks[:, :5])
    # phases appear once each, in order
    order = [p for i, p in enumerate(m.phases) if i == 0 or p != m.phases[i - 1]]
    assert order == list(M.PHASES)
    # hand speeds stay human
    assert m.speeds().max() < 1.5
    # starts at rest, relaxed, 25-45 cm from the target
    assert 0.24 < np.linalg.norm(m.effector[0] - target) < 0.46
    assert np.allclose(m.poses[0].joint_vector(), H.relaxed(m.shape).joint_vector())
    # bones keep their lengths through the motion
    for (a, b), L in m.shape.bone_lengths().items():
        assert np.allclose(np.linalg.norm(m.landmarks[:, a] - m.landmarks[:, b], axis=1), L, atol=1e-9)


@pytest.mark.parametrize("seed", SEEDS)
def test_toaster_press_reaches_past_travel(seed):
    m = M.plan_toaster(TOASTER, np.random.default_rng(seed))
    P, d = TOASTER["press_point"], TOASTER["press_dir"]
    _common_checks(m, P)
    a0, a1 = m.phase_span("act")
    tips = m.fingertips[a0:a1][:, list(m.contact_fingers)]
    assert 1 in m.contact_fingers
    depth = ((tips - P) @ d).max()
    assert depth >= TOASTER["travel"]
    assert depth < TOASTER["travel"] + 0.015
    # before contact the pressing tips stay above the lever when near it
    c0, _ = m.phase_span("contact")
    rel = m.fingertips[:c0][:, list(m.contact_fingers)] - P
    near = np.linalg.norm(rel - (rel @ d)[..., None] * d, axis=-1) < 0.03
    assert np.all((rel @ d)[near] < -0.015)
    # the pressing fingertip is the lowest point of the hand at full press
    k = a0 + int(np.argmax(((tips - P) @ d).max(axis=1)))
    assert int(np.argmax(m.landmarks[k] @ d)) in m.contact_fingers


@pytest.mark.parametrize("seed", SEEDS)
def test_drawer_pull_moves_fingertips_by_travel(seed):
    m = M.plan_drawer(DRAWER, np.random.default_rng(seed))
    Hd, u = DRAWER["handle"], DRAWER["pull_dir"]
    _common_checks(m, Hd)
    c0, c1 = m.phase_span("contact")
    a0, a1 = m.phase_span("act")
    tips = m.fingertips[:, list(m.contact_fingers)]
    # hooked: the fingertips are slightly behind the handle (relative to pull_dir)
    behind = -(tips[c1 - 1] - Hd) @ u
    assert np.all(behind > 0.0) and np.all(behind < 0.03)
    assert np.all(np.linalg.norm(tips[c1 - 1] - Hd, axis=1) < 0.05)
    disp = (tips[a0:a1] - tips[c1 - 1]) @ u
    assert np.all(disp.max(axis=0) >= DRAWER["travel"])
    assert m.info["max_behind_handle"] <= 0.035 + 0.002
    # the tips never pass through the bar (radius 6 mm) on the way in, and the hand stays
    # within the handle's clearance (35 mm) from the drawer front
    side = np.cross([0.0, 0.0, 1.0], u)
    rel = tips[:c1] - Hd
    dist_axis = np.linalg.norm(rel - (rel @ side)[..., None] * side, axis=-1)
    assert dist_axis.min() > 0.006
    assert (-(m.landmarks[:c1] - Hd) @ u).max() < 0.035 + 0.003


@pytest.mark.parametrize("seed", SEEDS)
def test_toy_grasp_lift_and_place(seed):
    m = M.plan_toy(TOY, np.random.default_rng(seed))
    G, size, Pp = TOY["grasp_point"], TOY["object_size"], TOY["place_point"]
    _common_checks(m, G)
    pad = TOY["fingertip_radius"]
    assert m.info["pre_aperture"] > size + 2 * pad
    assert m.info["grasp_aperture"] < size + 2 * pad
    c0, c1 = m.phase_span("contact")
    tips = m.fingertips[c1 - 1][list(m.contact_fingers)]
    assert 0 in m.contact_fingers
    assert np.all(np.linalg.norm(tips - G, axis=1) < size)
    # the thumb pad and the opposing pads (on average) press squeeze/2 into the toy (a sphere here)
    press = size / 2 + pad - np.linalg.norm(tips - G, axis=1)
    half = m.info["squeeze"] / 2
    assert abs(press[0] - half) < 0.003 and abs(press[1:].mean() - half) < 0.003
    # the grip centre sits 4-10 mm below the toy's centre, the grip axis near horizontal
    assert -0.0105 < 0.5 * (tips[0] + tips[1:].mean(axis=0))[2] - G[2] < -0.0035
    # lifted 10-20 cm during act, above the place point at the end of act (before release)
    a0, a1 = m.phase_span("act")
    assert m.effector[a0:a1, 2].max() - m.effector[a0, 2] > 0.095
    end = m.effector[a1 - 1]
    assert np.linalg.norm(end[:2] - Pp[:2]) < 0.01 and end[2] > Pp[2] + 0.05
    # the grip is kept closed while carrying and opens in release
    assert np.allclose(m.poses[a0].joint_vector(), m.poses[a1 - 1].joint_vector())
    r0, r1 = m.phase_span("release")
    assert H.grip_aperture(m.poses[r1 - 1], m.info["grip_style"]) > m.info["grasp_aperture"] + 0.02


def test_toy_large_object_switches_to_power_grasp():
    big = dict(TOY, object_size=0.10, object_extents=np.array([0.10, 0.10, 0.10]))
    m = M.plan_toy(big, np.random.default_rng(0), grip_style="pinch")
    assert m.info["grip_style"] == "power_sphere"
    assert m.info["pre_aperture"] > 0.10


def test_rotated_scene_and_user_side():
    # world yaw is arbitrary (Aria): the same task rotated about z plans equally well
    Rz = Rotation.from_euler("z", 2.1).as_matrix()
    tg = {"press_point": Rz @ TOASTER["press_point"], "press_dir": TOASTER["press_dir"], "travel": 0.025}
    m = M.plan_toaster(tg, np.random.default_rng(7), toward_user=Rz @ np.array([-1.0, 0, 0]))
    a0, a1 = m.phase_span("act")
    assert ((m.effector[a0:a1] - tg["press_point"]) @ tg["press_dir"]).max() >= 0.025
    dr = {"handle": Rz @ DRAWER["handle"], "pull_dir": Rz @ DRAWER["pull_dir"], "travel": 0.1}
    m = M.plan_drawer(dr, np.random.default_rng(8), toward_user=Rz @ np.array([-1.0, 0, 0]))
    a0, a1 = m.phase_span("act")
    c1 = m.phase_span("contact")[1]
    assert ((m.effector[a1 - 1] - m.effector[c1 - 1]) @ dr["pull_dir"]) >= 0.1


@pytest.mark.parametrize("task,targets", [("toaster", TOASTER), ("drawer", DRAWER), ("toy", TOY)])
def test_seeds_differ_and_repeat(task, targets):
    a = M.plan_task(task, targets, np.random.default_rng(11))
    b = M.plan_task(task, targets, np.random.default_rng(11))
    c = M.plan_task(task, targets, np.random.default_rng(12))
    assert np.array_equal(a.landmarks, b.landmarks) and np.array_equal(a.times, b.times)
    assert np.array_equal(a.phases, b.phases)
    assert a.landmarks.shape != c.landmarks.shape or not np.allclose(a.landmarks, c.landmarks, atol=1e-3)
    # demos differ in timing and path, not only by noise
    n = min(len(a), len(c))
    assert len(a) != len(c) or np.abs(a.landmarks[:n] - c.landmarks[:n]).max() > 0.02


def test_tremor_is_small_and_optional():
    rng_args = dict(rate=30.0)
    a = M.plan_toaster(TOASTER, np.random.default_rng(5), tremor=False, **rng_args)
    b = M.plan_toaster(TOASTER, np.random.default_rng(5), tremor=True, **rng_args)
    assert a.info["style"]["tremor"] is None and b.info["style"]["tremor"] is not None
    assert len(a) == len(b)
    diff = np.linalg.norm(a.landmarks[:, 5] - b.landmarks[:, 5], axis=1)
    assert 0.0001 < diff.max() < 0.0016
    assert all(8.0 <= f <= 12.0 for f in b.info["style"]["tremor"]["freq"])


def test_bad_targets_are_rejected():
    with pytest.raises(KeyError, match="press_point"):
        M.plan_toaster({"press_dir": [0, 0, -1], "travel": 0.03}, np.random.default_rng(0))
    with pytest.raises(ValueError):
        M.plan_task("oven", {}, np.random.default_rng(0))
    with pytest.raises(TypeError):
        M.plan_toy(TOY, 3)
