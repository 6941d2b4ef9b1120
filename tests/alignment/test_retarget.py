"""Human → Ability Hand retargeting: wrist frames from landmarks, contact detection, the
retargeting itself (identity on hands the robot can make, rigid-equivariant, mapped fingertips
on the person's) and the retarget stage."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aina_pipe.robot.retarget import (R_WRIST_HAND, contact_fingers, contact_map, finger_contacts, finger_distances,
                                      finger_tables, hand_fingertips, pitch_rotation, press_point, retarget_fingertips,
                                      wrist_frames)
from aina_pipe.sim import hand as H
from stages.retarget import retarget as retarget_stage
from stereo_fixtures import FakeEntry, run_stage


def _rigid(rng):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-1, 1, 3)
    return T


def _apply(T, X):
    return X @ T[:3, :3].T + T[:3, 3]


def test_wrist_frames_match_the_simulated_hand_and_are_equivariant():
    rng = np.random.default_rng(0)
    T_true = np.stack([_rigid(rng) for _ in range(6)])
    poses = [H.relaxed(), H.pointing(), H.power_grasp(0.5)]
    L = np.stack([H.landmarks(poses[i % 3].with_wrist(T_true[i])) for i in range(6)])
    W = wrist_frames(L)
    for w, t in zip(W, T_true):
        assert np.allclose(w[:3, 3], t[:3, 3], atol=1e-9)  # origin: the wrist landmark
        assert np.allclose(w[:3, :3].T @ w[:3, :3], np.eye(3), atol=1e-9) and np.linalg.det(w[:3, :3]) > 0
        # axes within a few degrees of the model's wrist frame (the palm's arch tilts the MCP line)
        assert np.degrees(Rotation.from_matrix(t[:3, :3].T @ w[:3, :3]).magnitude()) < 6.0
    G = _rigid(rng)
    assert np.allclose(wrist_frames(_apply(G, L)), G @ W, atol=1e-9)
    L[2, 8] = np.nan
    assert np.isnan(wrist_frames(L)[2]).all() and np.isfinite(wrist_frames(L)[3]).all()


def _robot_hand_frames(rng, n=8):
    """Fingertips of random robot hand poses + joints, and the wrist poses that put the robot hand
    frame exactly there (T_wrist R_WRIST_HAND = R_hand, same origin)."""
    from aina_pipe.robot.model import FLEXOR_RANGE, MCP_RANGE, ROTATOR_RANGE

    F, Tw, Q, Th = [], [], [], []
    for _ in range(n):
        q = np.concatenate([rng.uniform(*MCP_RANGE, 4), [rng.uniform(*ROTATOR_RANGE), rng.uniform(*FLEXOR_RANGE)]])
        T_hand = _rigid(rng)
        F.append(_apply(T_hand, hand_fingertips(q)))
        T_wrist = T_hand.copy()
        T_wrist[:3, :3] = T_hand[:3, :3] @ R_WRIST_HAND.T
        Tw.append(T_wrist)
        Q.append(q)
        Th.append(T_hand)
    return np.stack(F), np.stack(Tw), np.stack(Q), np.stack(Th)


def test_retargeting_a_hand_the_robot_can_make_returns_it():
    F, Tw, Q, Th = _robot_hand_frames(np.random.default_rng(1))
    R, T_hand, q_hand, valid = retarget_fingertips(F, Tw, {i: i for i in range(5)})
    assert valid.all()
    # only the joint grids' resolution separates them (176 MCP steps, 48 x 48 thumb pairs)
    assert np.abs(R - F).max() < 0.004
    assert np.abs(q_hand[:, :4] - Q[:, :4]).max() < 0.01
    assert np.allclose(T_hand[:, :3, :3], Th[:, :3, :3], atol=1e-9)
    assert np.abs(T_hand[:, :3, 3] - Th[:, :3, 3]).max() < 0.003
    # what comes out is exactly what the robot hand reaches with those joints at that pose
    for r, t, q in zip(R, T_hand, q_hand):
        assert np.allclose(_apply(t, hand_fingertips(q)), r, atol=1e-9)


def test_retargeting_is_rigid_equivariant_and_puts_mapped_tips_on_the_persons():
    rng = np.random.default_rng(2)
    T_true = np.stack([_rigid(rng) for _ in range(5)])
    L = np.stack([H.landmarks(H.pointing().with_wrist(T)) for T in T_true])
    F, Tw = L[:, :5], wrist_frames(L)
    cmap = {1: 2}  # a press with the person's middle finger, made with the robot's index
    R1, T1, q1, _ = retarget_fingertips(F, Tw, cmap, pitch_offset=0.4)
    G = _rigid(rng)
    R2, T2, q2, _ = retarget_fingertips(_apply(G, F), G @ Tw, cmap, pitch_offset=0.4)
    assert np.allclose(R2, _apply(G, R1), atol=1e-9) and np.array_equal(q1, q2)
    # one mapped finger: the hand is translated until that robot tip is on the person's (by construction)
    assert np.linalg.norm(R1[:, 1] - F[:, 2], axis=1).max() < 1e-9
    # the pitch offset turns the hand about its lateral (x) axis relative to the wrist
    assert np.allclose(T1[:, :3, :3], Tw[:, :3, :3] @ R_WRIST_HAND @ pitch_rotation(0.4), atol=1e-9)


def test_missing_frames_stay_missing():
    F, Tw, _, _ = _robot_hand_frames(np.random.default_rng(3), n=4)
    F[1, 2] = np.nan
    Tw[3] = np.nan
    R, T_hand, q_hand, valid = retarget_fingertips(F, Tw, {1: 1})
    assert valid.tolist() == [True, False, True, False]
    assert np.isnan(R[[1, 3]]).all() and np.isnan(q_hand[[1, 3]]).all() and np.isfinite(R[[0, 2]]).all()
    R0, _, _, valid0 = retarget_fingertips(F[[1, 3]], Tw[[1, 3]], {1: 1})
    assert not valid0.any() and np.isnan(R0).all()


def test_contacts_and_contact_maps():
    T = 10
    O = np.zeros((T, 3, 3))  # object points at the origin
    V = np.ones((T, 3), bool)
    F = np.full((T, 5, 3), 0.5)
    F[2:8, 1] = [0.0, 0.0, 0.02]   # index touches for 6 frames
    F[4:6, 2] = [0.0, 0.01, 0.0]   # middle for 2
    F[:, 3] = [0.0, 0.0, -0.01]    # ring: always, and lower than the index
    V[:, :] = True
    V[0] = False                   # nothing visible in frame 0
    c = finger_contacts(F, O, V, radius_m=0.03)
    assert c.sum(axis=0).tolist() == [0, 6, 2, 9, 0]
    assert contact_fingers(c, 3) == (1, 3) and contact_fingers(c, 1) == (1, 2, 3)
    assert contact_map("fingers", (1, 3)) == {1: 1, 3: 3}
    assert contact_map("fingers", ()) == {i: i for i in range(5)}
    assert contact_map("press", (1, 3), F, c.any(axis=1)) == {1: 3}  # the lowest finger while in contact
    F[:, 0, 2] = -0.5  # a thumb lower than every finger is never the presser
    assert contact_map("press", (0,), F, c.any(axis=1)) == {1: 3}
    F[:, 2, 2] = -0.2  # the middle lowest, and no contact at all: over every frame
    assert contact_map("press", (), F, np.zeros(T, bool)) == {1: 2}
    with pytest.raises(ValueError, match="contact style"):
        contact_map("poke", (1,))


def test_contact_fingers_of_an_unseen_contact():
    """No fingertip within the radius (a hook on a handle the cameras do not see): the fingers
    nearer than the widest gap between the fingers' closest approaches are the contact fingers."""
    T = 6
    O = np.zeros((T, 1, 3))
    V = np.ones((T, 1), bool)
    F = np.full((T, 5, 3), 0.5)
    F[3] = 0.0
    F[3, :, 0] = [0.077, 0.046, 0.037, 0.047, 0.066]  # the in-scene drawer hook's closest approach, m
    F[1, 2] = np.nan  # an unknown fingertip is infinitely far
    d = finger_distances(F, O, V)
    assert np.isinf(d[1, 2]) and np.allclose(d[3], [0.077, 0.046, 0.037, 0.047, 0.066])
    c = d <= 0.03
    assert not c.any()
    assert contact_fingers(c, 3) == ()  # without the distances: none, as before
    assert contact_fingers(c, 3, d) == (1, 2, 3)
    F[3, :, 0] = [0.077, 0.06, 0.037, 0.062, 0.066]  # the middle alone reaches in
    assert contact_fingers(c, 3, finger_distances(F, O, V)) == (2,)
    assert contact_fingers(np.zeros((T, 5), bool), 3, np.full((T, 5), np.inf)) == ()
    F[2:5, 0] = 0.0  # a finger that does touch decides, however near the others come
    d = finger_distances(F, O, V)
    assert contact_fingers(d <= 0.03, 3, d) == (0,)


def _unproject_entry(n=30, seed=4):
    """A person's pointing hand pressing down on an object cloud with the middle fingertip."""
    rng = np.random.default_rng(seed)
    T0 = np.eye(4)
    T0[:3, :3] = Rotation.from_euler("y", 60, degrees=True).as_matrix()  # fingers pointing down-forward
    L = []
    for t in range(n):
        T = T0.copy()
        T[:3, 3] = [0.4, 0.0, 0.3 - 0.004 * t]
        L.append(H.landmarks(H.pointing(style="two_finger").with_wrist(T)))
    L = np.stack(L)
    tip = L[-1, 2]
    O = np.repeat((tip + rng.normal(0, 0.01, (50, 3)) - [0, 0, 0.02])[None], n, axis=0)
    valid = np.ones(n, bool)
    valid[3] = False
    return FakeEntry({"hand_landmarks": L.astype(np.float32), "fingertips": L[:, :5].astype(np.float32),
                      "fingertips_valid": valid, "object_points": O.astype(np.float32),
                      "object_visible": np.ones((n, 50), bool)}, {"frame": "world"})


def test_retarget_stage_outputs(tmp_path):
    up = _unproject_entry()
    entry, attrs = run_stage(retarget_stage, tmp_path / "r", recording={"id": "wild-007"}, task={"name": "toaster"},
                             unproject=up)
    F = np.asarray(entry["fingertips"])
    assert F.shape == (30, 5, 3) and np.asarray(entry["fingertips_valid"]).tolist() == [i != 3 for i in range(30)]
    assert np.isnan(F[3]).all() and np.isfinite(F[np.arange(30) != 3]).all()
    assert attrs["contact_style"] == "press" and attrs["pitch_offset_deg"] == 30.0  # the toaster's measured defaults
    assert attrs["frame"] == "world" and attrs["contact_map"] == {"index": "middle"}  # the person pressed with it
    human = np.asarray(up["fingertips"], float)
    mapped = {"thumb": 0, "index": 1, "middle": 2, "ring": 3, "pinky": 4}[attrs["contact_map"]["index"]]
    assert np.nanmax(np.linalg.norm(F[:, 1] - human[:, mapped], axis=1)) < 1e-5
    moved = attrs["moved_median_m"]  # the robot index sits on the person's middle: ~1-2 cm from their index
    assert len(moved) == 5 and 0.005 < moved[1] < 0.05 and all(m >= 0 for m in moved)
    T = np.asarray(entry["T_frame_hand"])
    assert np.allclose(np.einsum("tji,tjk->tik", T[:, :3, :3], T[:, :3, :3])[np.arange(30) != 3], np.eye(3), atol=1e-6)
    # overrides per task name; a task not listed takes the neutral default
    _, a2 = run_stage(retarget_stage, tmp_path / "r2", recording={"id": "wild-007"}, task={"name": "toaster"},
                      unproject=up, pitch_offset_deg={"toaster": 45.0}, contact_style={"toaster": "fingers"})
    assert a2["pitch_offset_deg"] == 45.0 and a2["contact_style"] == "fingers"
    _, a3 = run_stage(retarget_stage, tmp_path / "r3", recording={"id": "x"}, task={"name": "kettle"}, unproject=up)
    assert a3["contact_style"] == "fingers" and a3["pitch_offset_deg"] == 0.0
    with pytest.raises(ValueError, match=r"retarget.contact_style=\{'toaster': 'poke'\}: each style must be"):
        run_stage(retarget_stage, tmp_path / "r4", recording={"id": "wild-007"}, task={"name": "toaster"},
                  unproject=up, contact_style={"toaster": "poke"})
    blind = FakeEntry({**{k: np.asarray(up[k]) for k in up.keys()}, "fingertips_valid": np.zeros(30, bool)},
                      {"frame": "world"})
    with pytest.raises(ValueError, match="wild-007: no frame has the fingertips and the wrist"):
        run_stage(retarget_stage, tmp_path / "r5", recording={"id": "wild-007"}, task={"name": "toaster"},
                  unproject=blind)


def test_finger_tables_cover_the_joint_ranges():
    (angles, finger), (pairs, thumb) = finger_tables()
    assert finger.shape == (4, len(angles), 3) and thumb.shape == (len(pairs), 3)
    assert np.isfinite(finger).all() and np.isfinite(thumb).all()
    # a finger's tip moves as its MCP closes (no degenerate table)
    assert np.linalg.norm(finger[:, -1] - finger[:, 0], axis=1).min() > 0.05


def test_a_frame_missing_one_palm_landmark_takes_it_from_the_rigid_palm_of_the_nearest_full_frame():
    from aina_pipe.robot.retarget import INDEX_MCP, fill_palm, wrist_frames

    rng = np.random.default_rng(0)
    L0 = rng.normal(0.0, 0.04, (21, 3))
    c, s = np.cos(0.4), np.sin(0.4)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    L = np.stack([L0, L0 @ R.T + [0.1, 0.0, 0.05]])          # the hand turned and moved
    lost = L.copy()
    lost[1, INDEX_MCP] = np.nan
    assert np.isnan(wrist_frames(lost)[1]).all()
    filled = fill_palm(lost)
    np.testing.assert_allclose(filled[1, INDEX_MCP], L[1, INDEX_MCP], atol=1e-9)
    np.testing.assert_allclose(wrist_frames(filled), wrist_frames(L), atol=1e-9)
    assert np.isnan(lost[1, INDEX_MCP]).all()               # the input is left alone


def test_a_press_point_is_the_pressers_bottom_while_in_contact():
    """The middle finger (the lowest in contact) pushes a lever 7 cm down at (0.30, -0.12); the
    thumb, lower still, never is the presser, and frames out of contact do not count."""
    rng = np.random.default_rng(2)
    T = 40
    F = np.full((T, 5, 3), np.nan)
    F[:, :, 0], F[:, :, 1] = 0.30 + 0.03 * np.arange(5), -0.12
    z = np.r_[np.linspace(0.30, 0.15, 15), np.linspace(0.15, 0.08, 10), np.full(5, 0.08), np.linspace(0.08, 0.3, 10)]
    F[:, :, 2] = z[:, None] + 0.03
    F[:, 2, 0] = 0.30
    F[:, 2, 2] = z
    F[:, 0, 2] = z - 0.05  # the thumb below the knob, out of contact
    F[:, 2, :2] += rng.normal(0, 0.002, (T, 2))  # stereo noise on the presser
    F[20, 2] = np.nan
    knob = np.array([0.30, -0.12, 0.15]) + rng.normal(0, 0.005, (30, 3))  # moves down with the lever
    O = np.repeat(knob[None], T, axis=0)
    O[:, :, 2] -= np.clip(0.15 - z, 0.0, None)[:, None] + 0.01
    V = np.ones(O.shape[:2], bool)
    p = press_point(F, O, V, radius_m=0.03)
    assert np.allclose(p[:2], [0.30, -0.12], atol=0.002) and p[2] == pytest.approx(0.08, abs=1e-6)
    assert press_point(F + [0.0, 0.0, 1.0], O, V) is None  # nothing touches the object
