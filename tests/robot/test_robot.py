"""Robot model, kinematics, fingertip IK and grasp heuristic (aina_pipe.robot)."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from aina_pipe.robot import model as M
from aina_pipe.robot.approach import GripCentring, grip_centre, object_box
from aina_pipe.robot.closure import ObjectClosure
from aina_pipe.robot.grasp import apply_grasp_heuristic, grasp_engaged
from aina_pipe.robot.ik import FingertipIK, solve_ik, solve_ik_dls
from aina_pipe.robot.kinematics import RobotKinematics, dh_T_base_flange
from aina_pipe.robot.workspace import approach_rotation, pregrasp_fingertips, start_configuration
from aina_pipe.world.layout import SceneLayout

STEP = M.Q13_VELOCITY_LIMIT * 0.1  # motion allowed in one 0.1 s control period


@pytest.fixture(scope="module")
def kin():
    return RobotKinematics()


@pytest.fixture(scope="module")
def ik():
    return FingertipIK()


def random_q13(rng, n):
    lo = np.where(np.isfinite(M.Q13_LOWER), M.Q13_LOWER, -math.pi)
    hi = np.where(np.isfinite(M.Q13_UPPER), M.Q13_UPPER, math.pi)
    return rng.uniform(lo, hi, (n, M.N_DOF))


def reachable_cases(kin, n, seed):
    """(start, goal, fingertips of goal): goal within 90% of one period's motion of a start near home."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q0 = M.clip_q13(M.HOME_Q13 + rng.uniform(-0.4, 0.4, M.N_DOF))
        q1 = M.clip_q13(q0 + rng.uniform(-0.9, 0.9, M.N_DOF) * STEP)
        out.append((q0, q1, kin.fingertips(q1)))
    return out


def in_limits(q):
    return bool(np.all(q >= M.Q13_LOWER) and np.all(q <= M.Q13_UPPER))


# ------------------------------------------------------------------ model and kinematics


def test_mujoco_flange_matches_classic_dh(kin):
    for q in random_q13(np.random.default_rng(0), 200):
        T, D = kin.T_base_flange(q), dh_T_base_flange(q[:7])
        assert np.linalg.norm(T[:3, 3] - D[:3, 3]) < 1e-3
        assert np.allclose(T[:3, :3], D[:3, :3], atol=1e-6)


def test_flange_at_zero_configuration(kin):
    assert np.allclose(kin.T_base_flange(np.zeros(M.N_DOF))[:3, 3], (0.0, -0.0246, 1.1873), atol=1e-3)


def test_open_hand_fingertips_in_hand_frame(kin):
    q = np.zeros(M.N_DOF)
    T = kin.T_base_hand(q)
    tips_hand = (kin.fingertips(q) - T[:3, 3]) @ T[:3, :3]
    assert np.allclose(tips_hand[1], (-0.030, -0.008, 0.166), atol=2e-3)  # index
    assert np.allclose(tips_hand[0], (-0.101, 0.002, 0.079), atol=2e-3)  # thumb
    q[M.ACTUATED_JOINTS.index("index_mcp")] = 0.5  # flexion moves the tip towards the palm (+y)
    assert ((kin.fingertips(q)[1] - T[:3, 3]) @ T[:3, :3])[1] > tips_hand[1, 1] + 0.03


def test_fingertip_jacobian_matches_finite_differences(kin):
    """The reduced Jacobian carries the PIP coupling by the chain rule."""
    for q in M.clip_q13(random_q13(np.random.default_rng(8), 5)):
        _, J = kin.fingertip_jacobian(q)
        h = 1e-6
        J_fd = np.column_stack([(kin.fingertips(q + h * e) - kin.fingertips(q - h * e)).ravel() / (2 * h)
                                for e in np.eye(M.N_DOF)])
        assert np.abs(J - J_fd).max() < 1e-6


def test_hand_mount_follows_adapter_and_yaw():
    q = M.HOME_Q13
    a, b = RobotKinematics(M.RobotConfig(adapter_m=0.02)), RobotKinematics(M.RobotConfig(adapter_m=0.06, hand_yaw=0.3))
    for k, (adapter, yaw) in ((a, (0.02, math.pi)), (b, (0.06, 0.3))):
        T_flange_hand = np.linalg.inv(k.T_base_flange(q)) @ k.T_base_hand(q)
        assert np.allclose(T_flange_hand[:3, 3], (0.0, 0.0, adapter), atol=1e-9)
        turn = math.atan2(T_flange_hand[1, 0], T_flange_hand[0, 0]) - yaw
        assert math.isclose(math.remainder(turn, 2 * math.pi), 0.0, abs_tol=1e-9)


def test_model_actuators_limits_and_keyframes():
    m = mujoco.MjModel.from_xml_string(M.robot_mjcf())
    assert m.nu == M.N_DOF == 13 and m.neq == 4 and m.nq == 17
    for i, name in enumerate(M.ACTUATED_JOINTS):
        assert m.actuator(i).name == name
        assert m.joint(int(m.actuator_trnid[i, 0])).name == name
    assert m.actuator_gainprm[0, 0] == 2000 and m.actuator_gainprm[6, 0] == 500
    assert np.allclose(m.actuator_forcerange[3], (-39, 39)) and np.allclose(m.actuator_forcerange[4], (-9, 9))
    assert np.allclose(m.jnt_range[m.joint("joint_4").id], (-2.57, 2.57))
    assert not m.jnt_limited[m.joint("joint_1").id]
    assert np.allclose(m.jnt_range[m.joint("thumb_rotator").id], (-math.radians(100), 0))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    for f in M.FINGERS:
        mcp, pip = d.joint(f"{f}_mcp").qpos[0], d.joint(f"{f}_pip").qpos[0]
        assert math.isclose(pip, 1.05851325 * mcp + 0.72349796, abs_tol=1e-7)
    assert np.allclose([d.joint(j).qpos[0] for j in M.ACTUATED_JOINTS], M.HOME_Q13)


def test_base_pose_moves_the_robot():
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = (0.3, -0.2, 0.75)
    m = mujoco.MjModel.from_xml_string(M.robot_mjcf(T))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_kinematics(m, d)
    tips_world = np.array([d.site(s).xpos for s in M.FINGERTIP_SITES])
    tips_base = RobotKinematics().fingertips(M.HOME_Q13)
    assert np.allclose(tips_world, tips_base @ T[:3, :3].T + T[:3, 3], atol=1e-9)


def test_coupling_holds_while_actuators_move_the_robot():
    m = mujoco.MjModel.from_xml_string(M.robot_mjcf())
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    goal = M.HOME_Q13 + np.array([0.2, -0.15, 0.1, 0.2, -0.1, 0.15, 0.2, 0.9, 0.6, -0.4, 1.0, 0.3, 0.8])
    goal = M.clip_q13(goal)
    d.ctrl[:] = goal
    worst = 0.0
    for _ in range(750):  # 1.5 s
        mujoco.mj_step(m, d)
        worst = max(worst, max(abs(d.joint(f"{f}_pip").qpos[0] - M.pip_from_mcp(d.joint(f"{f}_mcp").qpos[0]))
                               for f in M.FINGERS))
    q = np.array([d.joint(j).qpos[0] for j in M.ACTUATED_JOINTS])
    assert worst < 0.02
    assert np.abs(q[:7] - goal[:7]).max() < 0.01
    assert np.abs(q[7:] - goal[7:]).max() < 0.05


def test_robot_goes_into_a_task_scene():
    from aina_pipe.sim.scenes import get_scene
    from aina_pipe.sim.scenes.base import T_from

    spec = get_scene("toy").build(np.random.default_rng(0), table_height=0.75, origin_xy=(0.55, 0.0), yaw=-math.pi / 2)
    xml = M.robot_fragments(T_from((0.0, 0.0, 0.75))).insert_into(spec.mjcf)
    m = mujoco.MjModel.from_xml_string(xml, spec.assets)
    assert [m.actuator(i).name for i in range(m.nu)] == list(M.ACTUATED_JOINTS)
    assert m.body("table") and m.site("tip_index")
    with pytest.raises(ValueError, match="radian"):
        M.robot_fragments().insert_into("<mujoco><worldbody></worldbody></mujoco>")
    with pytest.raises(ValueError, match="already"):
        M.robot_fragments().insert_into(xml)


# ------------------------------------------------------------------ IK


def test_ik_reaches_reachable_targets_within_the_period(ik, kin):
    for q0, _, F in reachable_cases(kin, 25, seed=1):
        r = ik.solve(F, q0)
        assert r.residual_m.max() <= 2e-3
        assert in_limits(r.q) and np.all(np.abs(r.q - q0) <= STEP + 1e-9)
        assert np.allclose(r.fingertips, kin.fingertips(r.q))


def test_ik_stays_in_limits_on_noisy_and_unreachable_targets(ik, kin):
    rng = np.random.default_rng(2)
    cases = [(q0, F + rng.normal(0, 0.01, (5, 3))) for q0, _, F in reachable_cases(kin, 10, seed=3)]
    cases += [(M.HOME_Q13, np.full((5, 3), 2.0)),  # out of reach
              (M.HOME_Q13, np.tile([0.5, 0.0, 0.2], (5, 1))),  # all tips on one point
              (M.clip_q13(np.full(M.N_DOF, 9.0)), kin.fingertips(M.HOME_Q13))]  # start on upper limits
    for q0, F in cases:
        r = ik.solve(F, q0)
        assert in_limits(r.q) and np.all(np.abs(r.q - M.clip_q13(q0)) <= STEP + 1e-9)
        assert np.allclose(r.residual_m, np.linalg.norm(kin.fingertips(r.q) - F, axis=1))


def test_hand_orientation_prior_turns_the_hand_and_is_removable(kin):
    """A human-like constellation the hand cannot make leaves the hand's orientation loose: the
    prior pulls it towards the target (here: the unconstrained solution pitched 40 degrees about
    the hand's x axis), costs little fingertip error, and set_hand_orientation(None) undoes it."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    q0 = M.HOME_Q13.copy()
    F = kin.fingertips(q0) + rng.normal(0, 0.01, (5, 3))  # not a constellation the hand can make
    free = FingertipIK(dt=None)
    r0 = free.solve(F, q0)
    R0 = kin.T_base_hand(r0.q)[:3, :3]
    target = R0 @ Rotation.from_euler("x", 40, degrees=True).as_matrix()
    ik = FingertipIK(dt=None)
    ik.set_hand_orientation(target, 0.3)
    r1 = ik.solve(F, q0)

    def angle(R):
        return Rotation.from_matrix(R.T @ target).magnitude()

    assert angle(kin.T_base_hand(r1.q)[:3, :3]) < angle(R0) - 0.1
    assert in_limits(r1.q) and r1.residual_m.max() < r0.residual_m.max() + 0.05
    ik.set_hand_orientation(None, 0.0)
    np.testing.assert_allclose(ik.solve(F, q0).q, r0.q, atol=1e-9)
    with pytest.raises(ValueError, match="rotation matrix"):
        ik.set_hand_orientation(np.eye(3) * 2, 0.3)


def test_ik_is_a_least_squares_projection_of_noisy_targets(ik, kin):
    """The noise-free goal is feasible, so the solution fits the noisy target at least as well as
    it; the noise the hand cannot follow stays in the residual."""
    rng = np.random.default_rng(4)
    residual = []
    for q0, _, F in reachable_cases(kin, 10, seed=5):
        noise = rng.normal(0, 0.01, (5, 3))
        r = ik.solve(F + noise, q0)
        assert np.linalg.norm(r.residual_m) <= 1.01 * np.linalg.norm(noise)
        residual.append(np.linalg.norm(r.residual_m))
    assert np.median(residual) > 0.005


def test_ik_tracks_a_far_target_over_control_periods(kin):
    ik = FingertipIK()
    q = M.HOME_Q13.copy()
    goal = M.clip_q13(M.HOME_Q13 + np.array([0.4, 0.3, -0.3, 0.4, 0.2, -0.3, 0.3, 0.5, 0.5, 0.5, 0.5, 0.2, 0.3]))
    F = kin.fingertips(goal)
    first = ik.solve(F, q)
    assert first.residual_m.max() > 0.01  # too far for one period: some joint moves its full bound
    assert np.any(np.isclose(np.abs(first.q - q), STEP, atol=1e-6)) and np.all(np.abs(first.q - q) <= STEP + 1e-9)
    for _ in range(15):
        q = ik.solve(F, q).q
    assert np.linalg.norm(kin.fingertips(q) - F, axis=1).max() <= 2e-3


def test_mink_and_dls_oracle_agree(ik, kin):
    for q0, _, F in reachable_cases(kin, 10, seed=6):
        a, b = ik.solve(F, q0), solve_ik_dls(F, q0, kinematics=kin)
        assert a.residual_m.max() <= 2e-3 and b.residual_m.max() <= 2e-3
        assert np.abs(a.fingertips - b.fingertips).max() <= 2e-3
        # the tips fix the hand pose and the hand joints (the arm keeps one self-motion)
        Ta, Tb = kin.T_base_hand(a.q), kin.T_base_hand(b.q)
        assert np.linalg.norm(Ta[:3, 3] - Tb[:3, 3]) < 2e-3 and np.abs(Ta[:3, :3] - Tb[:3, :3]).max() < 0.02
        assert np.abs(a.q[7:] - b.q[7:]).max() < 0.02


def test_solve_ik_shares_one_solver(kin):
    import aina_pipe.robot.ik as ik_module

    q0, _, F = reachable_cases(kin, 1, seed=7)[0]
    r = solve_ik(F, q0)
    solver = ik_module._DEFAULT
    assert solve_ik(F, q0).residual_m.max() <= 2e-3 and ik_module._DEFAULT is solver
    assert r.q.shape == (13,) and r.residual_m.shape == (5,) and r.iterations >= 1


def test_ik_weights_prioritise_fingertips(ik, kin):
    """Targets the hand cannot make (every tip but the index moved 3 cm): uniform weights share
    the error, weights [0, 1, 0, 0, 0] reach the index; None is the unweighted fit exactly,
    also right after a weighted solve (the shared solver's costs are reset)."""
    rng = np.random.default_rng(8)
    uniform_index, weighted_index = [], []
    for q0, _, F in reachable_cases(kin, 8, seed=9):
        G = F.copy()
        offsets = rng.normal(0, 1, (4, 3))
        G[[0, 2, 3, 4]] += 0.03 * offsets / np.linalg.norm(offsets, axis=1, keepdims=True)
        plain = ik.solve(G, q0)
        w = ik.solve(G, q0, weights=[0, 1, 0, 0, 0])
        assert in_limits(w.q) and np.all(np.abs(w.q - q0) <= STEP + 1e-9)
        assert w.residual_m[1] < 2e-3 and np.allclose(w.residual_m, np.linalg.norm(w.fingertips - G, axis=1))
        again = ik.solve(G, q0)
        np.testing.assert_array_equal(again.q, plain.q)
        np.testing.assert_array_equal(ik.solve(G, q0, weights=np.ones(5)).q, plain.q)
        uniform_index.append(plain.residual_m[1])
        weighted_index.append(w.residual_m[1])
    assert np.median(uniform_index) > 5e-3 and np.median(weighted_index) < 1e-3
    # a small weight still pulls: the thumb's error lies between the two fits
    q0, _, F = reachable_cases(kin, 1, seed=10)[0]
    G = F + np.r_[[[0.03, 0, 0]], np.zeros((4, 3))]
    soft = ik.solve(G, q0, weights=[0.05, 1, 1, 1, 1])
    assert ik.solve(G, q0).residual_m[0] < soft.residual_m[0] < 0.03 - 1e-4
    assert solve_ik(G, q0, weights=[0.05, 1, 1, 1, 1]).residual_m[0] == pytest.approx(soft.residual_m[0], abs=1e-9)
    for bad in ([1, 1, 1, 1], [0, 0, 0, 0, 0], [1, -1, 1, 1, 1], [np.nan, 1, 1, 1, 1]):
        with pytest.raises(ValueError, match="weights"):
            ik.solve(F, q0, weights=bad)


@pytest.mark.parametrize("F, q, match", [
    (np.full((5, 3), np.nan), M.HOME_Q13, "non-finite"),
    (np.zeros((4, 3)), M.HOME_Q13, "shape"),
    (np.zeros(15), M.HOME_Q13, "shape"),
    (np.zeros((5, 3)), np.zeros(12), "shape"),
    (np.zeros((5, 3)), np.r_[np.zeros(12), np.inf], "non-finite"),
])
def test_ik_rejects_bad_input(ik, F, q, match):
    with pytest.raises(ValueError, match=match):
        ik.solve(F, q)
    with pytest.raises(ValueError, match=match):
        solve_ik_dls(F, q)


def test_bad_model_parameters_raise():
    with pytest.raises(ValueError, match="adapter_m"):
        M.RobotConfig(adapter_m=-0.01)
    with pytest.raises(ValueError, match="4x4"):
        M.robot_fragments(np.eye(3))
    with pytest.raises(ValueError, match="rotation"):
        M.robot_fragments(np.diag([1.0, 1.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match="shape"):
        dh_T_base_flange(np.zeros(6))
    with pytest.raises(ValueError, match="dt"):
        FingertipIK(dt=0.0)


# ------------------------------------------------------------------ workspace


def test_approach_rotation_axes():
    R = approach_rotation(math.radians(30), yaw=math.pi / 2)
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, 2], (0, math.cos(math.radians(30)), -0.5))  # fingers: forward-down along +y
    assert R[2, 1] < -0.8  # palm faces down
    side = approach_rotation(0.0, roll=math.pi / 2)
    assert np.allclose(side[:, 1], (0, 1, 0)) and np.allclose(-side[:, 0], (0, 0, 1))  # palm left, thumb up


def test_start_configuration_and_region_corners_on_a_base_level_table(kin):
    start = start_configuration(SceneLayout(table_height=0.0))
    assert start.residual_m.max() <= 2e-3
    assert np.allclose(kin.fingertips(start.q).mean(axis=0), (0.55, 0.0, 0.30), atol=2e-3)
    assert kin.T_base_hand(start.q)[2, 1] < -0.6  # palm down
    ik = FingertipIK(dt=None, max_iterations=200)
    for x in (0.35, 0.75):
        for y in (-0.25, 0.25):
            for z in (0.02, 0.25):
                F = pregrasp_fingertips((x, y, z), approach_rotation(math.radians(30), math.atan2(y, x)))
                assert ik.solve(F, start.q).residual_m.max() <= 2e-3


# ------------------------------------------------------------------ grasp heuristic


def _hand(thumb_index_m):
    F = np.array([[0.0, 0.0, 0.0], [thumb_index_m, 0, 0], [0.07, 0.02, 0], [0.08, 0.04, 0], [0.09, 0.06, 0]])
    return F


def test_grasp_heuristic_squeezes_below_the_threshold():
    F = _hand(0.04)
    out = apply_grasp_heuristic(F, threshold_m=0.05, gain=0.25)
    assert grasp_engaged(F).tolist() == [True, False, False, False]
    assert np.allclose(out[2:], F[2:])  # fingers away from the thumb stay
    c = F[:2].mean(axis=0)
    assert np.allclose(out[:2], F[:2] + 0.25 * (c - F[:2]))
    assert np.isclose(np.linalg.norm(out[1] - out[0]), 0.75 * 0.04)
    assert np.allclose(F, _hand(0.04))  # input untouched


def test_grasp_heuristic_leaves_open_hands_and_respects_parameters():
    F = _hand(0.06)
    assert np.array_equal(apply_grasp_heuristic(F), F)
    assert not np.array_equal(apply_grasp_heuristic(F, threshold_m=0.07), F)
    assert np.array_equal(apply_grasp_heuristic(_hand(0.04), gain=0.0), _hand(0.04))
    batch = np.stack([_hand(0.04), _hand(0.06)])
    out = apply_grasp_heuristic(batch, gain=1.0)
    assert np.allclose(out[0, 0], out[0, 1]) and np.array_equal(out[1], batch[1])


def test_grasp_heuristic_on_touch_engages_only_touching_pairs():
    F = _hand(0.04)
    none, thumb, index, middle = (np.eye(5, dtype=bool)[k] if k is not None else np.zeros(5, bool)
                                  for k in (None, 0, 1, 2))
    assert np.array_equal(apply_grasp_heuristic(F, touching=none), F)  # in free air: the shape as planned
    squeezed = apply_grasp_heuristic(F)
    assert np.allclose(apply_grasp_heuristic(F, touching=thumb), squeezed)
    assert np.allclose(apply_grasp_heuristic(F, touching=index), squeezed)
    assert np.array_equal(apply_grasp_heuristic(F, touching=middle), F)  # the middle finger is not in the pair
    batch = apply_grasp_heuristic(np.stack([F, F]), touching=np.stack([none, thumb]))
    assert np.array_equal(batch[0], F) and np.allclose(batch[1], squeezed)


@pytest.mark.parametrize("F, kw, match", [
    (np.zeros((4, 3)), {}, "shape"),
    (np.full((5, 3), np.nan), {}, "non-finite"),
    (np.zeros((5, 3)), {"gain": 1.5}, "gain"),
    (np.zeros((5, 3)), {"threshold_m": 0.0}, "threshold"),
])
def test_grasp_heuristic_rejects_bad_input(F, kw, match):
    with pytest.raises(ValueError, match=match):
        apply_grasp_heuristic(F, **kw)


# ------------------------------------------------------------------ closure on the picked object


def _ball(radius=0.032, n=400, seed=0):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return radius * d / np.linalg.norm(d, axis=1, keepdims=True)


def _grip(gap_m, z=0.0):
    """Thumb and index ``gap_m`` apart across the origin along x at height ``z``; the other
    fingers curled back towards the thumb, out of the grip."""
    F = np.array([[-gap_m / 2, 0, z], [gap_m / 2, 0, z], [0.005 - gap_m / 2, 0.03, z],
                  [0.005 - gap_m / 2, 0.05, z], [0.005 - gap_m / 2, 0.07, z]])
    return F


def test_object_closure_squeezes_a_straddled_object_and_lets_go_when_the_hand_opens():
    ball = _ball()
    closure = ObjectClosure(reach_m=0.02, squeeze_m=0.01, release_m=0.01)
    F = _grip(0.086)  # an open-ish grip: 1.1 cm each side of a 6.4 cm ball, which a 5 cm gap heuristic never closes
    out = closure(F, ball)
    assert closure.engaged.tolist() == [True, False, False, False]
    width = np.linalg.norm(out[1] - out[0])
    assert 0.064 - 0.02 - 0.004 < width < 0.064 - 0.02 + 0.002  # the ball's width less 2 squeeze_m
    assert np.allclose(out[:2, :2].mean(axis=0), np.median(ball, axis=0)[:2])  # about the ball's centre
    assert np.allclose(out[2:] - F[2:], closure.shift) and np.array_equal(F, _grip(0.086))  # moved, not closed
    moved = closure(F + [0.0, 0.0, 0.02], ball)  # the plan lifts: the pair stays closed and goes with it
    assert closure.engaged[0] and np.isclose(moved[:2, 2].mean(), 0.02)
    assert np.isclose(np.linalg.norm(moved[1] - moved[0]), width)
    closure(_grip(0.086 + 2 * 0.008), ball)  # opens by less than release_m a side: still closed
    assert closure.engaged[0]
    assert np.array_equal(closure(_grip(0.086 + 2 * 0.012), ball), _grip(0.086 + 2 * 0.012))
    assert not closure.engaged.any()


@pytest.mark.parametrize("F", [
    _grip(0.086 + 2 * 0.025),          # around the ball but 2.5 cm clear of it each side (reach 2 cm)
    _grip(0.086, z=0.05),              # above the ball
    _grip(0.086, z=0.01),              # above its centre: still coming down onto it
    _grip(0.086) + [0.05, 0.0, 0.0],   # both on one side of it
])
def test_object_closure_leaves_a_hand_that_does_not_straddle_the_object(F):
    closure = ObjectClosure()
    assert np.array_equal(closure(F, _ball()), F) and not closure.engaged.any()


def test_object_closure_moves_an_off_centre_grip_onto_the_object_in_the_table_plane():
    ball, F = _ball(), _grip(0.086) + [0.01, 0.015, -0.01]
    closure = ObjectClosure()
    out = closure(F, ball)
    assert closure.engaged[0]
    centre = np.median(ball, axis=0)[:2]
    assert np.allclose(out[:2, :2].mean(axis=0), centre) and np.isclose(out[:2, 2].mean(), -0.01)
    assert np.allclose(out[2:] - F[2:], out[:2].mean(axis=0) - F[:2].mean(axis=0))  # the whole hand moves
    later = closure(F + [0.0, 0.0, 0.02], ball)  # the plan lifts: the same offset, taken when it engaged
    assert np.allclose(later[:2, :2].mean(axis=0), centre)


def test_object_closure_parameters_move_the_decision():
    ball, F = _ball(), _grip(0.086 + 2 * 0.025)
    assert ObjectClosure(reach_m=0.04)(F, ball)[1, 0] < F[1, 0]
    gaps = [np.linalg.norm(np.subtract(*ObjectClosure(squeeze_m=sq)(_grip(0.07), ball)[:2])) for sq in (0.005, 0.01)]
    assert np.isclose(gaps[0] - gaps[1], 0.01)
    closure = ObjectClosure()
    closure(_grip(0.07), ball)
    assert np.array_equal(closure(_grip(0.07), np.full((5, 3), np.nan)), _grip(0.07))  # object lost: let go
    with pytest.raises(ValueError, match="reach_m"):
        ObjectClosure(reach_m=0.0)


# ------------------------------------------------------------------ the grasp approach: grip centring


def test_grip_centring_brings_an_off_centre_grip_down_onto_the_object_and_lets_it_go_when_lifted():
    ball = _ball() + [0.0, 0.0, 0.032]  # resting on a table at z = 0: top at 6.4 cm, centre at 3.2 cm
    off = np.array([0.025, -0.02])  # the grip centre 3.2 cm off the ball in the table plane (a wild demo's)
    centring = GripCentring(band_m=0.03)

    def at(z):  # the grip with its centre at (off, z)
        F = _grip(0.08)
        return F + [*(off - grip_centre(F)[:2]), z - grip_centre(F)[2]]

    top = np.percentile(ball[:, 2], 98)
    high = at(top + 0.07)
    assert np.array_equal(centring(high, ball), high)                       # above the band: as predicted
    half = centring(at(top + 0.045), ball)                                  # half-way through the band
    assert np.allclose(grip_centre(half)[:2], off / 2, atol=0.004)
    for z in (top + 0.03, 0.03):                                            # below it: over the ball's centre
        out = centring(at(z), ball)
        assert np.linalg.norm(grip_centre(out)[:2]) < 0.004 and np.isclose(grip_centre(out)[2], z)
        assert np.allclose(out - at(z), out[0] - at(z)[0])                  # the whole hand moves, in x and y
    lifted = centring(at(0.06), ball + [0.03, 0.0, 0.03])   # the ball moved (touched): the shift is held,
    assert centring.held and np.linalg.norm(grip_centre(lifted)[:2]) < 0.004  # not chasing the ball
    assert np.array_equal(centring(at(top + 0.07), ball), at(top + 0.07))   # lifted out of the band: ended
    assert centring.armed and centring.rest is None and not centring.held


@pytest.mark.parametrize("F", [_grip(0.08) + [0.12, 0.0, 0.05],  # coming down 10 cm beside the ball
                               _grip(0.08) + [0.025, 0.0, 0.2]])  # still far above it
def test_grip_centring_leaves_a_hand_that_is_not_coming_down_onto_the_object(F):
    ball = _ball() + [0.0, 0.0, 0.032]
    assert np.array_equal(GripCentring()(F, ball), F)


def test_grip_centring_pulls_a_hand_passing_beside_the_object_in_no_further_than_it_predicts():
    ball = _ball() + [0.0, 0.0, 0.032]
    r = object_box(ball)[2]
    offsets = []
    for d in np.linspace(0.0, 2.5 * r, 11):  # a low hand at distance d from the ball (new rollouts)
        F = _grip(0.08) + [d - grip_centre(_grip(0.08))[0], -grip_centre(_grip(0.08))[1], 0.03]
        offsets.append(np.linalg.norm(grip_centre(GripCentring()(F, ball))[:2]))
    assert np.all(np.diff(offsets) >= -1e-5) and offsets[0] < 0.004 and np.isclose(offsets[-1], 2.5 * r, atol=0.004)


def test_grip_centring_band_sets_where_the_grip_starts_to_move():
    ball = _ball() + [0.0, 0.0, 0.032]
    F = _grip(0.08) + [0.03, 0.0, 0.11]  # grip centre 4.6 cm above the ball's top, 1.3 cm off it
    assert np.array_equal(GripCentring(band_m=0.02)(F, ball), F)          # below 2 x 2 cm: not yet
    assert not np.allclose(GripCentring(band_m=0.04)(F, ball), F)         # within 2 x 4 cm: moving
    assert np.array_equal(GripCentring()(F, np.full((5, 3), np.nan)), F)  # no object seen: as predicted
    with pytest.raises(ValueError, match="band_m"):
        GripCentring(band_m=0.0)


def test_rendering_works_after_mujoco_was_first_imported_for_kinematics():
    """A worker that imports MuJoCo for kinematics (retarget, IK) before it renders (evaluate's
    videos) still gets an offscreen OpenGL context: the package sets MUJOCO_GL first."""
    import os
    import subprocess
    import sys

    code = ("import aina_pipe.robot.kinematics, mujoco\n"
            "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>')\n"
            "mujoco.Renderer(m, 32, 32).close()\n")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
