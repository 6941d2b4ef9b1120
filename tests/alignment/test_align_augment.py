"""Alignment (AINA's yaw-from-hands + centroid offset), windows, augmentation and the dataset
stage, on synthetic demos whose true transform is known."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aina_pipe.dataset.augment import AugmentationSpec, augment_window, draw
from aina_pipe.dataset.torch_dataset import WindowArrays
from aina_pipe.dataset.windows import fill_gaps, make_episode, window_frames, window_index
from aina_pipe.geometry.align import (Alignment, align_wild_to_scene, alignment_doubts, apply_transform,
                                      head_frame_to_workspace, rot_z, yaw_of, yaw_about_pivot)
from stages.align import align as align_stage
from stages.augment import VARIANTS, augment as augment_stage
from stereo_fixtures import FakeEntry, run_stage

TASK = {"name": "toy", "prompts": ["toy"]}  # the align stage reads the prompts (its anchor: the first)

T_FRAMES, N_PTS = 40, 60


def scene_demo(seed=0):
    """An in-scene demo in the robot base frame: an object cloud near (0.55, 0, 0.8) and a hand
    (21 landmarks) that starts 25 cm in front of it and reaches it."""
    rng = np.random.default_rng(seed)
    obj = np.array([0.55, 0.0, 0.8]) + rng.normal(0, [0.05, 0.03, 0.04], (N_PTS, 3))
    hand0 = np.array([0.3, -0.05, 0.9]) + rng.normal(0, 0.04, (21, 3))  # an irregular, non-planar hand
    s = np.linspace(0, 1, T_FRAMES)[:, None, None]
    hand = hand0[None] + s * (obj.mean(0) - hand0.mean(0))
    O = np.repeat(obj[None], T_FRAMES, axis=0)
    return O, np.ones((T_FRAMES, N_PTS), bool), hand


def to_wild(O, H, yaw, offset):
    """The same demo seen in an Aria world: world = R_z(yaw) base + offset."""
    R = rot_z(yaw)
    return O @ R.T + offset, H @ R.T + offset


@settings(max_examples=40, deadline=None)
@given(yaw=st.floats(0.0, 2 * np.pi), ox=st.floats(-5, 5), oy=st.floats(-5, 5), oz=st.floats(-1, 1))
def test_alignment_recovers_known_yaw_and_offset(yaw, ox, oy, oz):
    O, V, H = scene_demo()
    Ow, Hw = to_wild(O, H, yaw, np.array([ox, oy, oz]))
    a = align_wild_to_scene(Ow, V, Hw, O, V, H)
    err = (a.yaw + yaw + np.pi) % (2 * np.pi) - np.pi  # base <- world undoes the world's yaw
    assert abs(err) < 1e-6
    assert np.allclose(apply_transform(a.T_base_world, Ow), O, atol=1e-6)
    assert a.kabsch_rms_m < 1e-6 and a.tilt_discarded_rad < 1e-6


def test_alignment_pivot_puts_the_aligned_centroid_on_the_scene_centroid():
    """Different object placements: the aligned first-frame centroid coincides with the in-scene
    one whatever the yaw (AINA's rotate-about-origin would miss it by |(I - R) c_w|)."""
    O, V, H = scene_demo()
    Ow, Hw = to_wild(O + [0.1, -0.08, 0.0], H, 2.0, np.array([3.0, -4.0, 0.2]))
    a = align_wild_to_scene(Ow, V, Hw, O, V, H)
    assert np.allclose(apply_transform(a.T_base_world, Ow[0]).mean(0), O[0].mean(0), atol=1e-9)
    assert np.allclose(a.wild_centroid, Ow[0].mean(0))


def test_alignment_keeps_only_the_yaw_and_reports_the_tilt():
    O, V, H = scene_demo()
    from scipy.spatial.transform import Rotation

    tilt = Rotation.from_euler("x", 10, degrees=True).as_matrix()
    Hw = (H - H[0].mean(0)) @ (rot_z(0.7) @ tilt).T + H[0].mean(0)
    a = align_wild_to_scene(O, V, Hw, O, V, H)
    assert abs(np.degrees(a.tilt_discarded_rad) - 10) < 0.5
    assert abs(a.yaw + 0.7) < 0.05
    assert np.allclose(a.T_base_world[:3, :3], rot_z(a.yaw))
    assert a.yaw_rms_m > a.kabsch_rms_m


def test_alignment_uses_the_first_frame_with_a_hand():
    O, V, H = scene_demo()
    Ow, Hw = to_wild(O, H, 1.0, np.array([1.0, 2.0, 0.0]))
    Hw = Hw.copy()
    Hw[:4] = np.nan
    a = align_wild_to_scene(Ow, V, Hw, O, V, H)
    assert a.wild_hand_frame == 4 and a.scene_hand_frame == 0
    # rotation from frame 4 of the wild demo vs frame 0 in scene: the hand moved, the yaw stays close
    assert abs((a.yaw + 1.0 + np.pi) % (2 * np.pi) - np.pi) < 0.2
    with pytest.raises(ValueError, match="never tracked"):
        align_wild_to_scene(Ow, V, np.full_like(Hw, np.nan), O, V, H)


def test_yaw_helpers():
    for y in (-3.0, -0.5, 0.0, 1.2, 3.1):
        assert abs(yaw_of(rot_z(y)) - y) < 1e-12
    T = yaw_about_pivot(0.9, np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, 0.7]))
    assert np.allclose(apply_transform(T, np.array([1.0, 2.0, 3.0])), [0.5, 0.0, 0.7])


def test_fixed_head_offset_puts_the_head_at_the_workspace_pose():
    T_wd = np.eye(4)
    T_wd[:3, :3] = rot_z(2.0)
    T_wd[:3, 3] = [4.0, -1.0, 1.6]
    T = head_frame_to_workspace(T_wd, np.array([0.0, 0.0, 1.0]) + [1.0, 0, 0], np.array([0.15, 0.0, 1.2]))
    assert np.allclose(apply_transform(T, T_wd[:3, 3]), [0.15, 0.0, 1.2])
    fwd_world = T_wd[:3, :3] @ np.array([1.0, 0.0, 1.0])
    f = T[:3, :3] @ fwd_world
    assert abs(np.arctan2(f[1], f[0])) < 1e-9  # the head looks along the base's +x


# ------------------------------------------------------------------------------ windows
def test_windows_at_recording_boundaries():
    obs, tgt = window_frames(0, 12, 10, 30)
    assert (obs == 0).all() and tgt[:12].tolist() == list(range(12)) and (tgt[12:] == 11).all()
    obs, tgt = window_frames(5, 12, 10, 30)
    assert obs.tolist() == [0] * 5 + [0, 1, 2, 3, 4] and tgt[0] == 5
    obs, tgt = window_frames(11, 12, 10, 30)
    assert obs.tolist() == list(range(1, 11)) and (tgt == 11).all()
    idx = window_index([3, 2])
    assert idx.tolist() == [[0, 0], [0, 1], [0, 2], [1, 0], [1, 1]]


def test_episode_with_fewer_points_than_n_is_padded_with_a_mask():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(8, 20, 3))
    V = np.ones((8, 20), bool)
    P[:3, 5] = np.nan  # seen from frame 3 on
    V[:3, 5] = False
    P[:, 7] = np.nan  # never seen
    V[:, 7] = False
    F = rng.normal(size=(8, 5, 3))
    F[2:4] = np.nan
    ep = make_episode(P, V, F, 500, np.random.default_rng(1))
    assert ep.objects.shape == (8, 500, 3) and ep.mask.sum() == 19
    assert np.isfinite(ep.objects).all()
    assert ep.filled_fingertip_frames == 2
    assert np.allclose(ep.fingertips[2], F[1] + (F[4] - F[1]) / 3, atol=1e-5)
    # the same physical point over the episode: point 5 before its first sighting = its first position
    j = np.flatnonzero(np.isclose(ep.objects[5], P[5, 5]).all(axis=1))
    assert len(j) == 1 and np.allclose(ep.objects[:3, j[0]], P[3, 5])
    big = make_episode(rng.normal(size=(4, 900, 3)), np.ones((4, 900), bool), F[:4] * 0, 500, np.random.default_rng(2))
    assert big.mask.all() and big.objects.shape == (4, 500, 3)
    assert np.allclose(fill_gaps(np.array([[0.0], [np.nan], [2.0]]), np.array([1, 0, 1], bool)), [[0], [1], [2]])


def test_augmentation_is_one_transform_on_inputs_and_targets():
    rng = np.random.default_rng(3)
    o = rng.normal(size=(10, 50, 3)).astype(np.float32)
    mask = np.ones(50, bool)
    mask[45:] = False
    f = rng.normal(size=(10, 5, 3)).astype(np.float32)
    y = rng.normal(size=(30, 5, 3)).astype(np.float32)
    spec = AugmentationSpec(fingertip_noise_m=0.0)
    d = draw(spec, seed=7, epoch=0, index=3, obs_frames=10)
    o2, f2, y2 = augment_window(o, mask, f, y, d)
    # a similarity transform: all pairwise distances (inputs and targets together) scale by s
    X = np.concatenate([o[:, :45].reshape(-1, 3), f.reshape(-1, 3), y.reshape(-1, 3)])
    X2 = np.concatenate([o2[:, :45].reshape(-1, 3), f2.reshape(-1, 3), y2.reshape(-1, 3)])
    i, j = rng.integers(0, len(X), (2, 200))
    ratio = np.linalg.norm(X2[i] - X2[j], axis=1) / np.maximum(np.linalg.norm(X[i] - X[j], axis=1), 1e-9)
    assert np.allclose(ratio[np.linalg.norm(X[i] - X[j], axis=1) > 1e-3], d.scale, rtol=1e-4)
    # the pivot (last observed object centroid) moves exactly by the translation
    c, c2 = o[-1][mask].mean(0), o2[-1][mask].mean(0)
    assert np.allclose(c2 - c, d.translation, atol=1e-5)
    assert (o2[:, ~mask] == 0).all()
    # noise only on the observed fingertips
    dn = draw(AugmentationSpec(), seed=7, epoch=0, index=3, obs_frames=10)
    _, f3, y3 = augment_window(o, mask, f, y, dn)
    assert np.allclose(y3, y2) and not np.allclose(f3, f2)
    assert np.abs(f3 - f2).max() <= 0.02 + 1e-6
    # deterministic per (seed, epoch, index), different otherwise
    assert draw(spec, 7, 0, 3, 10).yaw == d.yaw and draw(spec, 7, 1, 3, 10).yaw != d.yaw
    assert abs(np.degrees(d.yaw)) <= 60 and 0.8 <= d.scale <= 1.2 and (np.abs(d.translation) <= 0.3).all()


# ------------------------------------------------------------------------------ stages
def _wild_entries(n_wild=5):
    O, V, H = scene_demo(0)
    scene = FakeEntry({"object_points": O, "object_visible": V, "hand_landmarks": H, "fingertips": H[:, :5],
                       "fingertips_valid": np.ones(T_FRAMES, bool)})
    calib = {"T_device_camera": np.eye(4).tolist()}
    ingest, unproject, truth = {}, {}, {}
    for k in range(n_wild):
        yaw, off = 0.9 * k + 0.3, np.array([k - 2.0, 1.5 - k, 0.1 * k])
        Ow, Hw = to_wild(O + [0.02 * k, 0.0, 0.0], H, yaw, off)
        rid = f"wild-{k:03d}"
        Twd = np.repeat(np.eye(4)[None], T_FRAMES, axis=0)
        Twd[:, :3, 3] = off + [0.0, 0.0, 0.5]
        ingest[rid] = FakeEntry({"T_world_device": Twd, "pose_valid": np.ones(T_FRAMES, bool)},
                                {"calib_left": calib, "calib_right": calib})
        unproject[rid] = FakeEntry({"object_points": Ow, "object_visible": V, "hand_landmarks": Hw,
                                    "fingertips": Hw[:, :5], "fingertips_valid": np.ones(T_FRAMES, bool)})
        truth[rid] = (yaw, off)
    return scene, ingest, unproject, truth


def test_align_stage_outputs_and_diagnostics(tmp_path):
    scene, ingest, unproject, truth = _wild_entries(2)
    rid = "wild-001"
    entry, attrs = run_stage(align_stage, tmp_path / "a", recording={"id": rid}, task=TASK, ingest=ingest[rid],
                             unproject=unproject[rid], scene={"scene-000": scene})
    yaw, _ = truth[rid]
    assert abs((attrs["yaw_rad"] + yaw + np.pi) % (2 * np.pi) - np.pi) < 1e-6
    # the wild object sat 2 cm further along x: matching the centroids shifts the hand back by that
    assert np.allclose(entry["fingertips"], scene["fingertips"] - [0.02, 0.0, 0.0], atol=1e-4)
    assert np.allclose(entry["object_points"][0].mean(0), np.asarray(attrs["scene_centroid_base"]), atol=1e-4)
    assert entry["T_base_world"].shape == (4, 4) and entry["T_base_world_fixed"].shape == (4, 4)
    _, fallback = run_stage(align_stage, tmp_path / "h", recording={"id": rid}, task=TASK, ingest=ingest[rid],
                            unproject=unproject[rid], scene={"scene-000": scene}, object_fit="hull")
    assert fallback["object_fit"] == "yaw_xy" and any("instead of hull" in n for n in fallback["notes"])
    with pytest.raises(ValueError, match="wild-001.*exactly one in-scene demo"):
        run_stage(align_stage, tmp_path / "b", recording={"id": rid}, task=TASK, ingest=ingest[rid], unproject=unproject[rid],
                  scene={})
    for bad, match in (({"anchor_prompt": "bowl"}, "anchor_prompt 'bowl' is not one of its prompts"),
                       ({"align_yaw": "sideways"}, "align_yaw must be 'objects' or 'hand'")):
        with pytest.raises(ValueError, match=match):
            run_stage(align_stage, tmp_path / "c", recording={"id": rid}, task={**TASK, **bad}, ingest=ingest[rid],
                      unproject=unproject[rid], scene={"scene-000": scene})


def test_align_reads_each_table_under_its_object_and_doubts_one_off_level(tmp_path):
    """The z offset is the two support planes' heights under the two objects (a plane 0.5° off
    level is 1.3 cm lower at this object, 1.5 m from the origin, than at the origin), and a plane
    far off level is a doubt."""
    scene, ingest, unproject, _ = _wild_entries(1)
    rid = "wild-000"

    def segment(tilt_deg, z0):  # a plane tilted about y through (0, 0, z0)
        t = np.radians(tilt_deg)
        n = np.array([np.sin(t), 0.0, np.cos(t)])
        return FakeEntry({}, {"plane": {"normal": n.tolist(), "d": float(-z0 * n[2])}})

    c_w = np.asarray(unproject[rid]["object_points"])[0].mean(axis=0)
    assert abs(c_w[0]) > 1.0
    for tilt, doubted in ((0.5, False), (5.0, True)):
        _, attrs = run_stage(align_stage, tmp_path / f"t{tilt}", recording={"id": rid}, task=TASK, ingest=ingest[rid],
                             unproject=unproject[rid], scene={"scene-000": scene}, segment=segment(tilt, 0.7),
                             scene_segment={"scene-000": segment(0.0, 0.75)}, object_fit="yaw_xy")
        table_w = 0.7 - np.tan(np.radians(tilt)) * c_w[0]
        assert attrs["translation_m"][2] == pytest.approx(0.75 - table_w, abs=1e-6)
        assert any("support plane is 5.0° off level" in d for d in attrs["doubts"]) == doubted, attrs["doubts"]


def _dataset(tmp_path, variant, n_wild=5, seed=0, robot_hand=None):
    scene, ingest, unproject, _ = _wild_entries(n_wild)
    aligned = {}
    for rid in unproject:
        aligned[rid], _ = run_stage(align_stage, tmp_path / f"align-{rid}", recording={"id": rid}, task=TASK, ingest=ingest[rid],
                                    unproject=unproject[rid], scene={"scene-000": scene})
    return run_stage(augment_stage, tmp_path / f"aug-{variant}-{seed}", task={"name": "synthetic"}, align=aligned,
                     scene={"scene-000": scene}, wild=unproject, variant=variant, num_points=32, seed=seed,
                     val_fraction=0.2, robot_hand=robot_hand, fingertips="robot" if robot_hand else "human")


def test_dataset_robot_fingertips_come_from_retarget_in_each_variants_frame(tmp_path):
    """fingertips=robot: every episode's fingertips are the retarget entry's, moved by the same
    transform as the recording's object points (aligned / fixed offset / none in scene)."""
    scene, ingest, unproject, _ = _wild_entries(5)
    shift = np.array([0.01, -0.02, 0.03])  # stands in for retargeting: any per-recording fingertips
    robot = {rid: FakeEntry({"fingertips": np.asarray(e["fingertips"]) + shift}) for rid, e in
             {**unproject, "scene-000": scene}.items()}
    aligned = {rid: run_stage(align_stage, tmp_path / f"al-{rid}", recording={"id": rid}, task=TASK, ingest=ingest[rid],
                              unproject=unproject[rid], scene={"scene-000": scene})[0] for rid in unproject}
    for variant in VARIANTS:
        human, _ = _dataset(tmp_path / f"h-{variant}", variant)
        rob, attrs = _dataset(tmp_path / f"r-{variant}", variant, robot_hand=robot)
        assert attrs["fingertips"] == "robot"
        assert np.array_equal(rob["objects"], human["objects"])
        starts, lengths = np.asarray(rob["episode_start"]), np.asarray(rob["episode_length"])
        for rid, src, s0, n in zip(attrs["recordings"], attrs["sources"], starts, lengths):
            d = np.asarray(rob["fingertips"])[s0:s0 + n] - np.asarray(human["fingertips"])[s0:s0 + n]
            # the episode's own transform moves the constant shift by its rotation: aligned episodes by
            # align's T_base_world, fixed-offset ones by T_base_world_fixed, the in-scene demo not at all
            R = (np.eye(3) if src == "in_scene" else
                 np.asarray(aligned[rid]["T_base_world" if src == "aligned" else "T_base_world_fixed"])[:3, :3])
            assert np.allclose(d, R @ shift, atol=1e-5), (variant, rid, src)
            if src == "aligned":  # and the person's fingertips are align's own
                idx = np.flatnonzero(np.isfinite(np.asarray(aligned[rid]["fingertips"])).all(axis=(1, 2)))
                np.testing.assert_allclose(np.asarray(human["fingertips"])[s0:s0 + n][idx],
                                           np.asarray(aligned[rid]["fingertips"])[idx], atol=1e-5)
    with pytest.raises(ValueError, match="wild-000.*needs its retarget entry"):
        _dataset(tmp_path / "missing", "aina", robot_hand={"scene-000": robot["scene-000"]})


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_dataset_variants_and_split_by_recording(tmp_path, variant):
    entry, attrs = _dataset(tmp_path, variant)
    names, split = attrs["recordings"], np.asarray(entry["episode_split"])
    train = {n for n, s in zip(names, split) if s == 0}
    val = {n for n, s in zip(names, split) if s == 1}
    assert val == set(attrs["val_recordings"]) and len(val) == 1 and not (train & val)
    use_scene, wild_mode = VARIANTS[variant]
    assert ("scene-000" in train) == use_scene
    assert (len(train - {"scene-000"}) > 0) == (wild_mode is not None)
    srcs = dict(zip(names, attrs["sources"]))
    assert all(srcs[n] == "aligned" for n in val)
    if wild_mode == "fixed":
        assert all(srcs[n] == "fixed_offset" for n in train - {"scene-000"})
    tr, va = WindowArrays(entry, "train"), WindowArrays(entry, "val")
    assert len(tr) == int(np.asarray(entry["episode_length"])[split == 0].sum()) and len(va) == T_FRAMES
    w = va.window(3)
    assert w["obs_objects"].shape == (10, 32, 3) and w["target_fingertips"].shape == (30, 5, 3)
    # validation windows are unaugmented: the targets are the stored frames
    assert np.allclose(w["target_fingertips"][0], np.asarray(entry["fingertips"])[np.asarray(entry["episode_start"])[split == 1][0] + 3])


def test_dataset_is_deterministic_and_augments_only_training(tmp_path):
    e1, a1 = _dataset(tmp_path / "1", "aina")
    e2, a2 = _dataset(tmp_path / "2", "aina")
    for k in e1.keys():
        assert np.array_equal(e1[k], e2[k]), k
    assert a1["val_recordings"] == a2["val_recordings"]
    tr1, tr2 = WindowArrays(e1, "train"), WindowArrays(e2, "train")
    w1, w2 = tr1.window(5), tr2.window(5)
    assert np.array_equal(w1["obs_objects"], w2["obs_objects"])
    raw = WindowArrays(e1, "train", augment=False).window(5)
    assert not np.allclose(raw["obs_objects"], w1["obs_objects"])
    tr1.set_epoch(1)
    assert not np.allclose(tr1.window(5)["obs_objects"], w1["obs_objects"])
    assert WindowArrays(e1, "val").augment is False
    e3, a3 = _dataset(tmp_path / "3", "aina", seed=5)
    assert a3["val_recordings"] != a1["val_recordings"] or not np.array_equal(e3["objects"], e1["objects"])


def test_alignment_doubts_name_a_weak_yaw_and_a_cloud_off_the_object():
    a = Alignment(np.eye(4), 0.0, 0.0, 0.0, 0.0, np.zeros(3), np.zeros(3), 0, 0, [0, 1, 2])
    assert alignment_doubts(a, min_yaw_contrast=0.1, max_object_fit_m=0.015) == []  # no object fit ran
    a.yaw_contrast, a.object_fit_m = 0.3, 0.008
    assert alignment_doubts(a, min_yaw_contrast=0.1, max_object_fit_m=0.015) == []
    a.yaw_contrast, a.object_fit_m = 0.02, 0.018
    doubts = alignment_doubts(a, min_yaw_contrast=0.1, max_object_fit_m=0.015)
    assert len(doubts) == 2 and "yaw contrast 0.020" in doubts[0] and "18.0 mm" in doubts[1]


def test_dataset_leaves_out_demos_whose_alignment_is_doubted(tmp_path, capsys):
    """The align stage's doubts (here forced by an unreachable contrast bar) take a demo out of
    every split that uses its alignment, and only there; the seeded split does not move."""
    scene, ingest, unproject, _ = _wild_entries(5)
    kw = dict(task=TASK, scene={"scene-000": scene}, refine_search_deg=30.0, object_fit="yaw_xy")
    doubted = {"wild-002", "wild-003"}  # with seed 0 and 2 of 5 held out: one validation, one training demo
    aligned = {}
    for rid in unproject:
        bar = {"doubt_min_yaw_contrast": 1e9} if rid in doubted else {}
        aligned[rid], attrs = run_stage(align_stage, tmp_path / f"al-{rid}", recording={"id": rid}, ingest=ingest[rid],
                                        unproject=unproject[rid], **kw, **bar)
        assert bool(attrs["doubts"]) == (rid in doubted), attrs["doubts"]

    def dataset(variant, val_fraction=0.4, **extra):
        return run_stage(augment_stage, tmp_path / f"aug-{variant}-{val_fraction}-{len(extra)}",
                         task={"name": "synthetic"}, align=aligned, scene={"scene-000": scene}, wild=unproject,
                         variant=variant, num_points=32, val_fraction=val_fraction, fingertips="human", **extra)[1]

    kept = dataset("aina", drop_doubtful=False)
    assert kept["val_recordings"] == ["wild-002", "wild-004"] and kept["dropped_doubtful"] == {}
    capsys.readouterr()
    aina = dataset("aina")
    assert set(aina["recordings"]) == set(kept["recordings"]) - doubted and aina["val_recordings"] == ["wild-004"]
    assert aina["n_dropped_doubtful"] == 2 and kept["n_dropped_doubtful"] == 0
    logged = capsys.readouterr().out
    assert all(f"{rid} left out, doubtfully aligned: yaw contrast" in logged for rid in doubted), logged
    assert set(aina["dropped_doubtful"]) == doubted and "contrast" in aina["dropped_doubtful"]["wild-003"][0]
    fixed = dataset("scene_train_wild")  # trains on the fixed offset (no alignment); validates aligned
    assert "wild-003" in fixed["recordings"] and set(fixed["dropped_doubtful"]) == {"wild-002"}
    with pytest.raises(ValueError, match=r"every validation recording \(\['wild-002'\]\).*drop_doubtful=false"):
        dataset("aina", val_fraction=0.2)


def test_unknown_variant_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="augment.variant='best': must be one of 'aina', 'in_scene_only'"):
        _dataset(tmp_path, "best")


def test_object_refinement_recovers_the_object_yaw_when_the_hands_disagree():
    """The person starts 20° further round the object than in scene: the hand fit is off by 20°,
    the overlay of the (asymmetric) object clouds brings it back."""
    rng = np.random.default_rng(4)
    body = rng.uniform([-0.1, -0.05, 0.0], [0.1, 0.05, 0.15], (300, 3))
    lever = rng.uniform([0.08, -0.01, 0.1], [0.14, 0.01, 0.12], (60, 3))  # the asymmetric part
    obj = np.concatenate([body, lever]) + [0.55, 0.0, 0.0]
    _, _, H = scene_demo()
    O = obj[None]
    V = np.ones((1, len(obj)), bool)
    yaw_true, off = 1.3, np.array([2.0, -1.0, 0.6])
    Ow = O @ rot_z(yaw_true).T + off
    c = H[0].mean(0)
    Hw = ((H[:1] - c) @ rot_z(np.radians(20)).T + c) @ rot_z(yaw_true).T + off
    hand_only = align_wild_to_scene(Ow, V, Hw, O, V, H[:1], centroid_frames=1)
    refined = align_wild_to_scene(Ow, V, Hw, O, V, H[:1], centroid_frames=1, refine_search_deg=60)
    wrap = lambda x: (x + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    assert abs(np.degrees(wrap(hand_only.yaw + yaw_true)) + 20) < 1.0
    assert abs(np.degrees(wrap(refined.yaw + yaw_true))) < 0.5
    assert abs(refined.hand_yaw - hand_only.yaw) < 1e-12 and refined.object_fit_m < 0.005


def _box_surface(rng, size=(0.28, 0.16, 0.2), n=3000):
    """Points (n, 3) and outward normals on the five visible faces of a box standing on z = 0."""
    size = np.asarray(size)
    axis = rng.choice(3, n, p=[size[1] * size[2], size[0] * size[2], size[0] * size[1] / 2] / (
        size[1] * size[2] + size[0] * size[2] + size[0] * size[1] / 2))
    sign = np.where(axis == 2, 1.0, rng.choice([-1.0, 1.0], n))
    P = rng.uniform(-0.5, 0.5, (n, 3)) * size
    N = np.zeros((n, 3))
    P[np.arange(n), axis] = sign * size[axis] / 2
    N[np.arange(n), axis] = sign
    P[:, 2] += size[2] / 2
    return P, N


def test_a_press_decides_the_slide_the_hull_leaves_free_along_a_box():
    """The toaster's case: the glasses see the box's near long side and its top, but not its ends
    (stereo finds them at a grazing angle), so the hull's faces hold the cloud anywhere along the
    long axis (cm). The demo's press, on a lever at one end, landing where the in-scene demo's
    does decides it; the yaw stays the shape's, and a press elsewhere on the object is capped
    (it pulls no further) and reported."""
    rng = np.random.default_rng(3)
    P, N = _box_surface(rng, size=(0.28, 0.17, 0.19), n=6000)
    seen_scene = np.einsum("ij,ij->i", np.array([0.9, 0.6, 0.8]) - P, N) > 0
    seen_wild = (N[:, 1] < -0.5) | (N[:, 2] > 0.5)
    seen_wild &= np.abs(P[:, 0]) < 0.115  # not the ends: a 23 cm strip of a 28 cm box
    press = np.array([0.159, 0.0, 0.08])  # on the lever, beyond the +x end face
    table_w, table_s = 0.71, 0.0
    yaw_true, off = 0.7, np.array([1.3, -2.1, table_w])
    to_w = lambda X: X @ rot_z(yaw_true).T + off  # noqa: E731
    _, _, H = scene_demo()
    Hw = to_w(H[:1])
    A, B = to_w(P[seen_wild])[None], P[seen_scene][None]
    VA, VB = np.ones(A.shape[:2], bool), np.ones(B.shape[:2], bool)
    kw = dict(centroid_frames=1, refine_search_deg=60, object_fit="hull", wild_plane_height=table_w,
              scene_plane_height=table_s)
    T_true = np.linalg.inv(yaw_about_pivot(yaw_true, np.zeros(3), off - [0, 0, table_w]))
    at_press = lambda a: np.linalg.norm((apply_transform(a.T_base_world, to_w(press)) - press)[:2])  # noqa: E731
    alone = align_wild_to_scene(A, VA, Hw, B, VB, H[:1], **kw)
    pressed = align_wild_to_scene(A, VA, Hw, B, VB, H[:1], press=(to_w(press), press), press_weight=0.1, **kw)
    assert at_press(alone) > 0.005  # the faces left it somewhere along the box
    assert at_press(pressed) < 0.002 and pressed.press_offset_m < 0.002
    assert np.allclose(pressed.T_base_world[:3, :3], alone.T_base_world[:3, :3])  # the shape's yaw
    assert abs(pressed.object_fit_m - alone.object_fit_m) < 0.0005  # the slide is free
    assert np.allclose(apply_transform(pressed.T_base_world, to_w(press))[:2],
                       apply_transform(T_true, to_w(press))[:2], atol=0.002)
    assert alignment_doubts(pressed, min_yaw_contrast=0.1, max_object_fit_m=0.015, max_press_offset_m=0.02) == []
    elsewhere = press + [-0.25, 0.0, 0.0]  # a press at the other end: capped, no pull, doubted
    far = align_wild_to_scene(A, VA, Hw, B, VB, H[:1], press=(to_w(press), elsewhere), press_weight=0.1, **kw)
    assert np.allclose(far.T_base_world, alone.T_base_world, atol=1e-3)
    assert far.press_offset_m > 0.2
    doubts = alignment_doubts(far, min_yaw_contrast=0.1, max_object_fit_m=0.015, max_press_offset_m=0.02)
    assert len(doubts) == 1 and "presses elsewhere" in doubts[0]
    with pytest.raises(ValueError, match="press_weight"):
        align_wild_to_scene(A, VA, Hw, B, VB, H[:1], press=(to_w(press), press), press_weight=-1.0, **kw)


def test_upward_surface_registration_removes_the_view_bias_of_the_centroids():
    """The person sees the box's top and near face, the in-scene cameras its top and far faces: the
    centroids of what each sees are ~5 cm apart, so AINA's centroid offset is off by that much;
    registering the upward-facing points (the top, which both see) recovers yaw and offset."""
    from aina_pipe.geometry.align import register_yaw_xy, upward_surface

    rng = np.random.default_rng(2)
    P, N = _box_surface(rng)
    seen_scene = (np.einsum("ij,ij->i", np.array([0.9, 0.3, 0.7]) - P, N) > 0)
    seen_wild = (np.einsum("ij,ij->i", np.array([0.05, -0.45, 0.5]) - P, N) > 0)
    yaw_true, off = 2.1, np.array([1.5, -0.7, 0.0])
    Pw = P @ rot_z(yaw_true).T + off  # world = R base + off
    _, _, H = scene_demo()
    Hw = H[:1] @ rot_z(yaw_true).T + off
    Hw = (Hw - Hw[0].mean(0)) @ rot_z(np.radians(25)).T + Hw[0].mean(0)  # the hand is 25° off
    A, B = Pw[seen_wild][None], P[seen_scene][None]
    VA, VB = np.ones(A.shape[:2], bool), np.ones(B.shape[:2], bool)
    centred = align_wild_to_scene(A, VA, Hw, B, VB, H[:1], centroid_frames=1, refine_search_deg=60)
    fit = align_wild_to_scene(A, VA, Hw, B, VB, H[:1], centroid_frames=1, refine_search_deg=60, object_fit="yaw_xy")
    T_true = np.linalg.inv(yaw_about_pivot(yaw_true, np.zeros(3), off))
    centre = np.array([[0.0, 0.0, 0.1]]) @ rot_z(yaw_true).T + off  # the box's centre in the world
    err = lambda a: np.linalg.norm((apply_transform(a.T_base_world, centre) - apply_transform(T_true, centre))[0, :2])  # noqa: E731
    wrap = lambda x: abs(np.degrees((x + np.pi) % (2 * np.pi) - np.pi))  # noqa: E731
    assert err(centred) > 0.03
    assert err(fit) < 0.005 and wrap(fit.yaw + yaw_true) < 1.0
    assert np.allclose(fit.object_offset_m[2], 0.0)
    then = align_wild_to_scene(A, VA, Hw, B, VB, H[:1], centroid_frames=1, refine_search_deg=60,
                               object_fit="yaw_then_xy")  # the centred overlay's yaw, then the offset at it
    assert then.yaw == centred.yaw and err(then) < 0.5 * err(centred)
    top = upward_surface(P[seen_scene])
    assert 0.9 < len(top) / np.sum(seen_scene & (N[:, 2] > 0.5)) < 1.1 and np.all(top[:, 2] > 0.19)
    with pytest.raises(ValueError, match="trim"):
        register_yaw_xy(A[0], B[0], 0.0, trim=0.0)


def test_hull_registration_places_a_partial_cloud_on_the_in_scene_object():
    """The drawer's case: the in-scene cameras see the box's whole top and its far faces; the
    glasses' stereo finds only the near face and a strip of the top along its near edge (a white
    top has no texture). Overlaying the clouds' upward points slides the strip to the middle of
    the top (cm off); registering the wild cloud onto the faces of the in-scene hull does not."""
    from aina_pipe.geometry.align import ObjectHull

    rng = np.random.default_rng(7)
    P, N = _box_surface(rng, size=(0.35, 0.25, 0.18), n=6000)
    seen_scene = (np.einsum("ij,ij->i", np.array([0.9, 0.5, 0.7]) - P, N) > 0)
    near = np.einsum("ij,ij->i", np.array([0.0, -0.6, 0.45]) - P, N) > 0
    seen_wild = near & ((N[:, 2] < 0.5) | (P[:, 1] < -0.07))  # near face + a 5.5 cm strip of the top
    table_w, table_s = 0.71, 0.0  # support-plane heights in each frame
    yaw_true, off = -2.4, np.array([0.8, 1.9, table_w])
    Pw = P @ rot_z(yaw_true).T + off
    _, _, H = scene_demo()
    Hw = H[:1] @ rot_z(yaw_true).T + off
    Hw = (Hw - Hw[0].mean(0)) @ rot_z(np.radians(-20)).T + Hw[0].mean(0)  # the hand is 20° off
    A, B = Pw[seen_wild][None], P[seen_scene][None]
    VA, VB = np.ones(A.shape[:2], bool), np.ones(B.shape[:2], bool)
    kw = dict(centroid_frames=1, refine_search_deg=60)
    T_true = np.linalg.inv(yaw_about_pivot(yaw_true, np.zeros(3), off - [0, 0, table_w]))
    centre = np.array([[0.0, 0.0, 0.09]]) @ rot_z(yaw_true).T + off
    err = lambda a: np.linalg.norm((apply_transform(a.T_base_world, centre) - apply_transform(T_true, centre))[0, :2])  # noqa: E731
    wrap = lambda x: abs(np.degrees((x + np.pi) % (2 * np.pi) - np.pi))  # noqa: E731
    overlay = align_wild_to_scene(A, VA, Hw, B, VB, H[:1], object_fit="yaw_xy", **kw)
    hull = align_wild_to_scene(A, VA, Hw, B, VB, H[:1], object_fit="hull", wild_plane_height=table_w,
                               scene_plane_height=table_s, **kw)
    assert err(overlay) > 0.03
    assert err(hull) < 0.005 and wrap(hull.yaw + yaw_true) < 1.0 and hull.object_fit_m < 0.002
    assert hull.object_offset_m[2] == 0.0 and hull.yaw_contrast > 0.5
    kept = align_wild_to_scene(A, VA, Hw, B, VB, H[:1], object_fit="hull", wild_plane_height=table_w,
                               scene_plane_height=table_s, fit_yaw=False, **kw)
    assert kept.yaw == kept.hand_yaw and np.isnan(kept.yaw_contrast)
    with pytest.raises(ValueError, match="support-plane heights"):
        align_wild_to_scene(A, VA, Hw, B, VB, H[:1], object_fit="hull", **kw)
    # the hull's faces: a point on the top, one 2 cm outside a side, one inside below the top
    box = ObjectHull(P[seen_scene])
    d = box.distance(np.array([[0.0, 0.0, 0.18], [0.175 + 0.02, 0.0, 0.09], [0.0, 0.0, 0.1]]))
    assert np.allclose(d, [0.0, 0.02, 0.08], atol=0.004)
    # stray pixels far off and a mask's edge on the table do not stretch the footprint
    stray = np.r_[rng.normal([-0.5, -0.4, 0.05], 0.003, (30, 3)), rng.uniform([-0.4, -0.3, 0.0], [0.4, 0.3, 0.005], (200, 3))]
    dirty = ObjectHull(np.r_[P[seen_scene], stray])
    assert np.allclose(np.ptp(dirty.footprint, axis=0), np.ptp(box.footprint, axis=0), atol=0.002)


def test_fit_yaw_off_keeps_the_hands_yaw_and_the_anchor_prompt_alone_is_fitted():
    """A ball says nothing about the yaw: with fit_yaw off the hand's yaw stays and only the
    offset is fitted; a second object standing elsewhere in the in-scene demo (the bowl) is left
    out (the anchor's points only), which would otherwise turn the demo towards the two objects'
    layout."""
    from aina_pipe.geometry.align import register_yaw_xy

    rng = np.random.default_rng(5)

    def ball(n=1500, r=0.05, at=(0.55, 0.0)):
        v = rng.normal(size=(n, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        v[:, 2] = np.abs(v[:, 2])
        return v * r + [*at, r]

    _, _, H = scene_demo()
    yaw_true, off = 0.7, np.array([1.0, 2.0, 0.3])
    toy_s, bowl_s = ball(), ball(r=0.1, at=(0.55, 0.3))
    toy_w, bowl_w = ball() @ rot_z(yaw_true).T + off, ball(r=0.1, at=(0.8, -0.1)) @ rot_z(yaw_true).T + off
    Hw = H[:1] @ rot_z(yaw_true).T + off  # the hands agree exactly
    S, W = np.concatenate([toy_s, bowl_s])[None], np.concatenate([toy_w, bowl_w])[None]
    prompt = np.r_[np.zeros(len(toy_s), int), np.ones(len(bowl_s), int)]
    V = np.ones(S.shape[:2], bool)
    wrap = lambda x: abs(np.degrees((x + np.pi) % (2 * np.pi) - np.pi))  # noqa: E731
    kw = dict(centroid_frames=1, refine_search_deg=60, object_fit="yaw_xy")
    first = align_wild_to_scene(W, V, Hw, S, V, H[:1], wild_fit=prompt == 0, scene_fit=prompt == 0, fit_yaw=False, **kw)
    assert first.yaw == first.hand_yaw and wrap(first.yaw + yaw_true) < 0.5
    centre = apply_transform(first.T_base_world, toy_w.mean(axis=0, keepdims=True))[0]
    assert np.linalg.norm(centre[:2] - toy_s.mean(axis=0)[:2]) < 0.005  # the toy onto the toy
    both = align_wild_to_scene(W, V, Hw, S, V, H[:1], **kw)  # toy + bowl, yaw fitted: turned by the layout
    assert wrap(both.yaw + yaw_true) > 5.0
    # a box top seen whole picks its yaw sharply: the contrast diagnostic says so
    box = rng.uniform([-0.14, -0.08, 0.19], [0.14, 0.08, 0.19], (2000, 3))
    yaw, _, _, contrast = register_yaw_xy(box @ rot_z(0.4).T, box, 0.0)
    assert contrast > 0.5 and wrap(yaw + 0.4) < 1.0


def test_scene_object_pixels_lift_the_masked_depth_of_the_segment_frame():
    """The hull's dense cloud: the anchor prompt's mask at the segment stage's frame, every second
    pixel lifted with the camera's depth and pose (a camera 1 m above the table looking down)."""
    from aina_pipe.geometry.align_inputs import scene_object_pixels

    H, W, T = 48, 64, 3
    K = np.array([[50.0, 0, W / 2], [0, 50.0, H / 2], [0, 0, 1]])
    T_base_cam = np.diag([1.0, -1.0, -1.0, 1.0])  # looking down -z, image x along +x
    T_base_cam[2, 3] = 1.0
    depth = np.full((T, H, W), 0.8, np.float32)
    depth[1, :, :8] = np.nan  # unmeasured pixels stay out
    ingest = FakeEntry({"rgb_cam": np.zeros((T, H, W, 3), np.uint8), "depth_cam": depth, "K_cam": K,
                        "T_base_cam": T_base_cam}, {"cameras": ["cam"]})
    masks = np.zeros((1, 2, H, W), bool)
    masks[0, 0, 10:30, 4:40] = True  # prompt 0: partly over the unmeasured columns
    masks[0, 1, 35:45, 50:60] = True
    segment = FakeEntry({"masks": masks}, {"frame": 1, "views": ["cam"]})
    P = scene_object_pixels(ingest, segment, 0)
    assert len(P) == 10 * 16 and np.allclose(P[:, 2], 0.2, atol=1e-6)  # rows 10..28, columns 8..38, stride 2
    u = P[:, 0] / 0.8 * 50.0 + W / 2
    assert u.min() >= 8 - 1e-6 and u.max() <= 39 + 1e-6
    assert len(scene_object_pixels(ingest, segment, None)) == 10 * 16 + 5 * 5
    assert scene_object_pixels(None, segment, 0) is None


def test_align_view_shows_the_hull_the_demo_was_registered_onto(tmp_path):
    """`aina inspect align`: the demo, the in-scene demo and the in-scene object's hull (its
    footprint at the table and the top, from the entry's attrs), read back from the .rrd."""
    from aina_pipe.viz import session
    from stages.align import visualize

    scene, ingest, unproject, _ = _wild_entries(1)
    entry, attrs = run_stage(align_stage, tmp_path / "a", recording={"id": "wild-000"}, task=TASK,
                             ingest=ingest["wild-000"], unproject=unproject["wild-000"], scene={"scene-000": scene})
    assert attrs["hull_footprint_base"] is None  # no support planes: yaw_xy, no hull
    hulled = FakeEntry({k: entry[k] for k in entry.keys()},
                       {**attrs, "hull_footprint_base": [[0.4, -0.1], [0.7, -0.1], [0.7, 0.1], [0.4, 0.1]],
                        "hull_z_base": [0.0, 0.18]})
    rrd = tmp_path / "align.rrd"
    rec = session.open_recording("aina_align_test", mode="save", rrd_path=rrd)
    written = visualize(rec, hulled, item="wild-000", scene={"scene-000": scene})
    session.close_recording(rec)
    got = session.read_rrd(rrd)
    assert "align/in_scene/hull" in written and "LineStrips3D:strips" in got["/align/in_scene/hull"]
    assert "Points3D:positions" in got["/align/wild-000/objects_first_frame"]


def test_align_view_logs_what_the_demos_share_once_and_each_demo_in_its_own_colour(tmp_path):
    """`aina inspect align` overlays every demo: the in-scene demo and the hull go in once, each
    demo's colour differs from the others' and the in-scene one's, and one blueprint frames them."""
    from aina_pipe.viz import session
    from stages.align import visualize

    scene, ingest, unproject, _ = _wild_entries(2)
    hull = {"hull_footprint_base": [[0.4, -0.1], [0.7, -0.1], [0.7, 0.1]], "hull_z_base": [0.0, 0.2]}
    rrd = tmp_path / "align.rrd"
    rec = session.open_recording("aina_align_test", mode="save", rrd_path=rrd)
    written = []
    for index, rid in enumerate(("wild-000", "wild-001")):
        entry, attrs = run_stage(align_stage, tmp_path / rid, recording={"id": rid}, task=TASK, ingest=ingest[rid],
                                 unproject=unproject[rid], scene={"scene-000": scene})
        entry = FakeEntry({k: entry[k] for k in entry.keys()}, {**attrs, **hull})
        written += visualize(rec, entry, item=rid, index=index, logged=frozenset(written), scene={"scene-000": scene})
    session.close_recording(rec)
    assert sorted(written) == sorted(set(written))
    for shared in ("/align/in_scene/scene-000/objects_first_frame", "/align/in_scene/hull"):
        assert len(session.read_rrd_column(rrd, shared, "positions" if "objects" in shared else "strips")) == 1
    colours = [session.read_rrd_column(rrd, f"/align/{who}/objects_first_frame", "colors")[0][0]
               for who in ("wild-000", "wild-001", "in_scene/scene-000")]
    assert len(set(colours)) == 3
    views = session.read_rrd(rrd, blueprint=True)
    assert len([e for e, c in views.items() if "EyeControls3D:position" in c]) == 1
