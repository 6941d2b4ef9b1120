"""The data's ceiling and what it rests on: contact pushed along the motion, tucked press hands,
demo-like starts, the training episodes replayed by the replay stage, residual policy outputs."""
from __future__ import annotations

import os

import numpy as np
import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")

from aina_pipe.evaluation.replay import (default_contact_map, demo_start_offsets, retarget_to_robot,  # noqa: E402
                                         scene_demo, training_episodes, trim_approach)
from aina_pipe.evaluation.rollout import RobotScene, RolloutConfig, episode_rngs, run_episode  # noqa: E402
from aina_pipe.evaluation.replay import hold_still  # noqa: E402
from aina_pipe.policy.model import PointPolicy, get_preset  # noqa: E402
from aina_pipe.robot.contact import ContactPush, fingertips_in_contact, motion_directions  # noqa: E402
from aina_pipe.robot.retarget import (TASK_HAND, contact_map, retarget_fingertips, tucked_fingers,  # noqa: E402
                                      tucked_joints)
from stereo_fixtures import FakeEntry, run_stage  # noqa: E402


def test_contact_push_moves_touching_fingers_along_their_last_motion_and_keeps_pushing_at_rest():
    push = ContactPush(push_m=0.01, radius_m=0.035, window=2)
    obj = np.array([[0.0, 0.0, 0.0]])
    F = np.tile([[0.5, 0.5, 0.5]], (5, 1))
    F[1] = [0.0, 0.0, 0.05]                        # the index comes down onto the point
    for z in (0.05, 0.03, 0.01):
        F[1, 2] = z
        out, touching = push(F, obj)
    assert touching.tolist() == [False, True, False, False, False]
    np.testing.assert_allclose(out[1], [0.0, 0.0, 0.0])  # 1 cm further down
    np.testing.assert_array_equal(out[[0, 2, 3, 4]], F[[0, 2, 3, 4]])
    for _ in range(4):                             # held still at the bottom: still pushed down
        out, _ = push(F, obj)
    np.testing.assert_allclose(out[1], [0.0, 0.0, 0.0])
    F2 = F.copy()
    F2[1, 2] = 0.03                                # the plan lifts it: the push turns with it
    for _ in range(2):
        out, _ = push(F2, obj)
    assert out[1, 2] > F2[1, 2]
    assert not fingertips_in_contact(F, np.full((3, 3), np.nan), 0.02).any()
    assert np.array_equal(motion_directions(np.zeros((3, 5, 3))), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="push_m"):
        ContactPush(push_m=-0.01)
    with pytest.raises(ValueError, match="finite"):
        push(np.full((5, 3), np.nan), obj)


def test_a_press_hand_tucks_every_finger_it_does_not_place():
    assert tucked_fingers("press", {1: 2}) == (0, 2, 3, 4)
    assert tucked_fingers("hook", {1: 1, 2: 2, 3: 3}) == (0, 4)  # the drawer's hook: thumb and pinky clear
    assert contact_map("hook", (1, 2, 3)) == {1: 1, 2: 2, 3: 3}
    # the hook is the index, middle and ring, whatever the contact test names
    assert contact_map("hook", (0, 2)) == contact_map("hook", (1, 2, 3, 4)) == contact_map("hook", ()) == \
        {1: 1, 2: 2, 3: 3}
    assert contact_map("hook", (0,), hook_fingers=["pinky", "index"]) == {1: 1, 4: 4}
    # a demo hooked with two fingers: the robot's hook has three
    hook2 = next(d for d in (scene_demo("drawer", seed, simulate=False) for seed in range(2000, 2010))
                 if tuple(d.contact_fingers) == (1, 2))
    assert default_contact_map(hook2) == {1: 1, 2: 2, 3: 3}
    assert contact_map("hook_contact", (0, 2)) == {0: 0, 2: 2} and tucked_fingers("hook_contact", {0: 0, 2: 2}) == (1, 3, 4)
    assert TASK_HAND["drawer"].contact == "hook"
    assert tucked_fingers("fingers", {1: 1, 2: 2}) == ()
    rng = np.random.default_rng(0)
    F = rng.normal(0, 0.05, (6, 5, 3)) + [0.5, 0.0, 0.2]
    T = np.stack([np.eye(4)] * 6)
    T[:, :3, 3] = [0.45, 0.0, 0.2]
    free = retarget_fingertips(F, T, {1: 1})
    tucked = retarget_fingertips(F, T, {1: 1}, tucked=(0, 2, 3, 4))
    mcp, rotator, flexor = tucked_joints()
    q = tucked[2]
    assert np.allclose(q[:, [1, 2, 3]], mcp, atol=0.02) and np.allclose(q[:, 4:], [rotator, flexor], atol=0.05)
    np.testing.assert_allclose(q[:, 0], free[2][:, 0])   # the placed finger is the person's, as before
    np.testing.assert_allclose(tucked[0][:, 1], F[:, 1], atol=0.03)
    with pytest.raises(ValueError, match="both mapped and tucked"):
        retarget_fingertips(F, T, {1: 1}, tucked=(1,))


def _augment_entry(episodes, prompt=None):
    """A training set of (objects (T, N, 3), fingertips (T, 5, 3), source, split) episodes, every
    point of prompt 0 or of ``prompt`` (N,)."""
    objects = np.concatenate([O for O, *_ in episodes]).astype(np.float32)
    tips = np.concatenate([F for _, F, *_ in episodes]).astype(np.float32)
    lengths = np.array([len(O) for O, *_ in episodes])
    n = objects.shape[1]
    return FakeEntry({"objects": objects, "fingertips": tips, "object_mask": np.ones((len(episodes), n), bool),
                      "object_prompt": np.zeros((len(episodes), n), np.int16) + (0 if prompt is None else prompt),
                      "episode_start": np.concatenate([[0], np.cumsum(lengths)[:-1]]), "episode_length": lengths,
                      "episode_split": np.array([0 if s == "train" else 1 for *_, s in episodes], np.uint8)},
                     {"recordings": [f"rec-{i}" for i in range(len(episodes))],
                      "sources": [src for *_, src, _ in episodes]})


def test_training_episodes_start_before_contact_and_register_through_the_scene_cloud():
    t = np.arange(40) * 0.1
    O = np.tile(np.array([[0.6, 0.0, 0.1], [0.62, 0.02, 0.1]]), (40, 1, 1))
    F = np.zeros((40, 5, 3)) + [0.3, 0.0, 0.3]
    F[:, 1, 0] = 0.3 + 0.3 * np.minimum(t / 3.0, 1.0)    # the index reaches the object at t = 3 s
    F[:, 1, 2] = 0.3 - 0.2 * np.minimum(t / 3.0, 1.0)
    entry = _augment_entry([(O, F, "in_scene", "train"), (O + 0.5, F + 0.5, "aligned", "val")])
    eps = training_episodes(entry, dt=0.1, contact_radius_m=0.03)
    first = int(np.argmax(np.linalg.norm(F[:, 1] - O[0, 0], axis=1) <= 0.03))
    assert eps[0].start == first - 10 and len(eps[0].fingertips) == 40 - eps[0].start
    np.testing.assert_allclose(eps[0].anchor, O[0].mean(axis=0))
    scene_cloud = np.array([[1.0, 1.0, 0.0]])
    eps = training_episodes(entry, dt=0.1, contact_radius_m=0.03, scene_anchor_points=scene_cloud)
    assert all(np.array_equal(e.anchor_points, scene_cloud) for e in eps)
    off = demo_start_offsets(eps)
    assert off.shape == (1, 5, 3)                        # the train split only
    np.testing.assert_allclose(off[0], eps[0].fingertips[0] - scene_cloud[0])
    with pytest.raises(ValueError, match="no 'val' episode"):
        demo_start_offsets(eps[:1], split="val")
    hook = F.copy()
    hook[:, 1, 1] += 0.045                  # a hook 4.5 cm from the cloud all along (the handle is not in it)
    ep = training_episodes(_augment_entry([(O, hook, "in_scene", "train")]), dt=0.1, contact_radius_m=0.03)[0]
    d = np.linalg.norm(hook[:, 1, None] - O[0][None], axis=-1).min(axis=1)
    assert ep.start == int(np.argmax(d <= d.min() + 0.01)) - 10 > 0


def test_a_demo_start_puts_the_fingertips_where_the_demo_had_them_relative_to_the_object():
    offsets = np.zeros((2, 5, 3))
    offsets[0] = [[-0.05, -0.12, 0.12], [0.0, -0.2, 0.12], [0.02, -0.2, 0.12], [0.04, -0.2, 0.12],
                  [0.06, -0.19, 0.12]]                    # out of reach: 3 m away
    offsets[0] += [3.0, 0.0, 0.0]
    above = run_episode("toaster", hold_still, 3, RolloutConfig(horizon_s=0.2))
    sim = RobotScene("toaster", episode_rngs("toaster", 3)["scene"], RolloutConfig())
    toaster = sim.scene.object_points_world(sim.model, sim.data, sim.spec)["toaster"]
    centroid = toaster.mean(axis=0) @ sim.T_base_world[:3, :3].T + sim.T_base_world[:3, 3]
    goal = above.observed_fingertips[0] - [0.05, 0.0, 0.0]   # 5 cm nearer the robot than the default start
    offsets[1] = goal - centroid
    cfg = RolloutConfig(horizon_s=0.2, start="demo", start_offsets=tuple(map(tuple, map(tuple, offsets))))
    r = run_episode("toaster", hold_still, 3, cfg)
    assert r.start_demo == 1 and r.start_residual_m < 0.015
    assert np.abs(r.observed_fingertips[0] - goal).max() < 0.015
    assert above.start_demo is None
    with pytest.raises(ValueError, match="start='demo' needs start_offsets"):
        RolloutConfig(start="demo")
    with pytest.raises(ValueError, match="start must be one of"):
        RolloutConfig(start="home")


def test_residual_policy_predicts_offsets_from_the_last_observed_fingertips():
    p = get_preset("cpu", n_points=8, obs_frames=3, pred_frames=4, residual=True)
    model = PointPolicy(p).eval()
    with torch.no_grad():
        for layer in model.head:
            if isinstance(layer, torch.nn.Linear):
                layer.weight.zero_()
                layer.bias.zero_()
        tips = torch.randn(2, 3, 5, 3)
        out = model(torch.randn(2, 3, 8, 3), torch.ones(2, 8, dtype=torch.bool), tips)
    torch.testing.assert_close(out, tips[:, -1:].expand(-1, 4, -1, -1))
    assert get_preset("cpu").residual and not get_preset("paper").residual
    assert get_preset("cpu", steps=100, batch_size=10).epochs_for(45) == 20   # 5 steps an epoch
    assert get_preset("paper").epochs_for(45) == 2000
    with pytest.raises(ValueError, match="steps"):
        get_preset("cpu", steps=0)


def test_replay_stage_scores_each_training_episode_on_the_evaluation_seeds(tmp_path):
    """The in-scene demo retargeted to the robot (the simulator's truth), stored as a training
    episode, replays to success; an episode that never comes near the object fails; both are
    reported per episode and by source."""
    from conftest import stage_params
    from stages.replay import replay

    from aina_pipe.engine.config import ConfigError

    demo = trim_approach(retarget_to_robot(scene_demo("toaster", 1000, simulate=False)))
    F = demo.fingertips
    O = np.repeat(demo.anchor_points[None, :200], len(F), axis=0)
    away = np.repeat(F[:1] + [0.0, 0.0, 0.3], len(F), axis=0)
    entry = _augment_entry([(O, F, "in_scene", "train"), (O, away, "aligned", "train")])
    task = {"name": "toaster", "success": "lever down", "prompts": ["toaster"]}
    _, attrs = run_stage(replay, tmp_path / "r", task=task, augment=entry, seeds=1, seed0=5, execute_steps=10,
                         start="above_table", hand_orientation_cost=0.0, jobs=1)
    assert [e["successes"] for e in attrs["episodes"]] == [1, 0]
    assert attrs["successes"] == 1 and attrs["n"] == 2
    assert attrs["by_source"]["in_scene"]["successes"] == 1 and attrs["by_source"]["aligned"]["successes"] == 0
    with pytest.raises(ConfigError, match="replay.episodes='some': must be one of 'all', 'in_scene'"):
        stage_params("replay", episodes="some")


def test_scene_view_moves_the_robots_view_of_the_object_through_the_wild_tracks():
    from aina_pipe.dataset.views import filled_tracks, scene_view

    rng = np.random.default_rng(1)
    T = 5
    body = rng.uniform([0.4, -0.1, 0.0], [0.6, 0.1, 0.2], (60, 3))
    lever = rng.uniform([0.62, -0.02, 0.15], [0.66, 0.02, 0.17], (20, 3))
    wild = np.repeat(np.concatenate([body, lever])[None], T, axis=0)
    wild[:, 60:, 2] -= np.linspace(0, 0.07, T)[:, None]          # the lever goes down 7 cm
    wild[3, 5] += [0.5, 0.0, 0.0]                                 # one lost track
    visible = np.ones(wild.shape[:2], bool)
    visible[0, 7] = False                                          # first seen at frame 1
    scene_pts = np.array([[0.5, 0.1, 0.1], [0.64, 0.0, 0.16], [0.9, 0.0, 0.0]])
    P, prompt = scene_view(scene_pts, np.array([0, 0, 1]), wild, visible, np.zeros(80, int))
    assert P.shape == (T, 2, 3) and prompt.tolist() == [0, 0]     # prompt 1 is never seen in the wild: dropped
    np.testing.assert_allclose(P[:, 0], np.repeat(scene_pts[:1], T, axis=0), atol=1e-9)  # body: static
    np.testing.assert_allclose(P[:, 1, 2], 0.16 - np.linspace(0, 0.07, T), atol=1e-9)    # lever: down with it
    toy = wild[:, :20] + [1.0, 0.0, 0.0]                           # a non-anchor prompt lying elsewhere
    P, prompt = scene_view(np.array([[0.5, 0.0, 0.1], [0.52, 0.0, 0.1]]), np.array([1, 1]), toy, visible[:, :20],
                           np.ones(20, int), anchor_prompt=0)
    np.testing.assert_allclose(P[0].mean(axis=0), filled_tracks(toy, visible[:, :20])[0].mean(axis=0), atol=1e-9)
    with pytest.raises(ValueError, match="never sees a prompt"):
        scene_view(scene_pts[:1], np.array([2]), wild, visible, np.zeros(80, int))


def _pick_and_place():
    """A toy at (0.5, 0, 0.03) picked at t = 2 s and carried to a bowl at (0.5, 0.3, 0.03) by t = 4 s:
    (objects (T, 2N, 3): toy points then bowl points, prompts (2N,), fingertips (T, 5, 3))."""
    t = np.arange(50) * 0.1
    carry = np.clip((t - 2.0) / 2.0, 0.0, 1.0)
    toy = np.array([[0.5, 0.0, 0.03], [0.52, 0.01, 0.03]])
    bowl = np.array([[0.5, 0.3, 0.03], [0.52, 0.31, 0.03]])
    O = np.concatenate([np.tile(toy, (50, 1, 1)), np.tile(bowl, (50, 1, 1))], axis=1)
    O[:, :2, 1] += 0.3 * carry[:, None]
    F = np.zeros((50, 5, 3)) + [0.5, 0.0, 0.05]
    F[:, :, 0] -= 0.2 * np.clip(1.0 - t / 2.0, 0.0, 1.0)[:, None]    # the reach to the toy
    F[:, :, 1] += 0.3 * carry[:, None]
    return O, np.array([0, 0, 1, 1], np.int16), F


def test_a_pick_and_place_follows_the_picked_object_until_the_grasp_and_the_anchor_after_it():
    from aina_pipe.evaluation.replay import ScriptedReplay, transport_weights
    from aina_pipe.evaluation.rollout import EpisodeStart

    O, prompt, F = _pick_and_place()
    w = transport_weights(F, O[0, :2], O[0, 2:])
    assert w[:15].max() == 0.0 and w[-1] == pytest.approx(1.0) and np.all(np.diff(w) >= 0)
    entry = _augment_entry([(O, F, "in_scene", "train")], prompt)
    ep, = training_episodes(entry, dt=0.1, contact_radius_m=0.03, anchor_prompt=1, phases=True)
    assert ep.grasp_prompt == 0 and len(ep.transport) == len(ep.fingertips)
    np.testing.assert_allclose(ep.grasp_points, O[ep.start, :2])
    at = dict(dt=0.1, contact_radius_m=0.03)
    assert training_episodes(entry, **at, anchor_prompt=1)[0].transport is None   # phases off: as before
    assert training_episodes(entry, **at, anchor_prompt=0, phases=True)[0].transport is None  # touches its anchor
    now = np.concatenate([O[ep.start, :2] + [0.1, -0.05, 0.0], O[ep.start, 2:]])   # the toy elsewhere, the bowl put
    start = EpisodeStart("toy", 0, 0.1, 10, ("pink toy", "bowl"), prompt, np.zeros(13), F[ep.start])
    replay = ScriptedReplay(ep, relative="phases", min_lead_in_s=0.1, lead_in_speed=100.0)
    replay.reset(start)
    replay(now[None], np.ones(4, bool), F[:1])
    shift = replay.trajectory[-len(ep.fingertips):] - ep.fingertips
    np.testing.assert_allclose(shift[0], np.tile([0.1, -0.05, 0.0], (5, 1)), atol=1e-6)   # the grasp: at the toy
    np.testing.assert_allclose(shift[-1], 0.0, atol=1e-6)                                # the drop: at the bowl
    offsets = demo_start_offsets([ep], relative_to="grasp")
    np.testing.assert_allclose(offsets[0], ep.fingertips[0] - ep.grasp_points.mean(axis=0))


def test_an_aligned_pick_can_take_its_object_from_under_its_grip_as_the_in_scene_pick_has_it():
    O, prompt, F = _pick_and_place()
    seen_off = O.copy()
    seen_off[:, :2, 0] += 0.01                      # a wild view: the toy's cloud 1 cm off where the hand grips it
    entry = _augment_entry([(O, F, "in_scene", "train"), (seen_off, F, "aligned", "train")], prompt)
    scene, wild = training_episodes(entry, dt=0.1, contact_radius_m=0.03, anchor_prompt=1, phases=True,
                                    grasp_reference="hand")
    np.testing.assert_allclose(wild.grasp_points.mean(axis=0)[:2], scene.grasp_points.mean(axis=0)[:2], atol=1e-6)
    _, as_held = training_episodes(entry, dt=0.1, contact_radius_m=0.03, anchor_prompt=1, phases=True)
    assert as_held.grasp_points.mean(axis=0)[0] == pytest.approx(scene.grasp_points.mean(axis=0)[0] + 0.01, abs=1e-6)
    with pytest.raises(ValueError, match="grasp_reference"):
        training_episodes(entry, dt=0.1, contact_radius_m=0.03, grasp_reference="bowl")
